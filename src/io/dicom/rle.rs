//! A check of one RLE Lossless frame (DICOM PS3.5 Annex G) before dicom-rs decodes it.
//!
//! dicom-rs's RLE decoder (dicom-transfer-syntax-registry 0.10) indexes the fragment and
//! the decoded segments without bounds checks: a fragment shorter than its header, a
//! segment count above 15 or a segment that decodes to fewer bytes than Rows x Columns
//! makes it panic (the `dicom_file` fuzzer found all three). This check proves the frame
//! well formed first, so the decoder only ever sees what it handles.
//!
//! Annex G: a frame is one fragment that starts with a 64-byte header, sixteen
//! little-endian u32: the number of segments (1 to 15), then each segment's offset from
//! the start of the fragment (the first is 64; the rest ascend, within the fragment).
//! There is one segment per byte of each sample (most significant first), each a PackBits
//! stream (G.3.1): a header byte n in 0..=127 copies the next n + 1 bytes, n in -127..=-1
//! repeats the next byte 1 - n times, and -128 does nothing. Each segment must decode to
//! at least Rows x Columns bytes. It does not decode the frame (dicom-rs does); it only
//! counts what each segment would decode to.

/// The RLE header: the segment count and up to fifteen offsets.
const HEADER_BYTES: usize = 64;
/// Most segments a frame can have (G.5).
const MAX_SEGMENTS: u32 = 15;

/// Whether `fragment` is a well-formed RLE frame of `rows` x `columns` pixels with
/// `segments` segments (samples per pixel x bytes per sample). `Err` says what is wrong.
pub fn check_frame(fragment: &[u8], rows: u16, columns: u16, segments: usize) -> Result<(), String> {
    if fragment.len() < HEADER_BYTES {
        return Err(format!(
            "the RLE frame holds {} bytes, shorter than its {HEADER_BYTES}-byte header",
            fragment.len()
        ));
    }
    let word = |i: usize| u32::from_le_bytes(fragment[4 * i..4 * i + 4].try_into().expect("4 bytes"));
    let count = word(0);
    if count == 0 || count > MAX_SEGMENTS {
        return Err(format!("the RLE header declares {count} segments; expected 1 to {MAX_SEGMENTS}"));
    }
    if (count as usize) < segments {
        return Err(format!("the RLE header declares {count} segments; this image needs {segments}"));
    }
    let mut offsets: Vec<usize> = (1..=count as usize).map(|i| word(i) as usize).collect();
    offsets.push(fragment.len());
    if offsets[0] != HEADER_BYTES {
        return Err(format!("the first RLE segment starts at byte {}; expected {HEADER_BYTES}", offsets[0]));
    }
    let needed = usize::from(rows) * usize::from(columns);
    for k in 0..count as usize {
        let (start, end) = (offsets[k], offsets[k + 1]);
        if start > end || end > fragment.len() {
            return Err(format!(
                "RLE segment {} runs from byte {start} to {end} of a {}-byte frame",
                k + 1,
                fragment.len()
            ));
        }
        if k < segments {
            let decoded = packbits_length(&fragment[start..end])
                .ok_or_else(|| format!("RLE segment {} ends inside a run", k + 1))?;
            if decoded < needed {
                return Err(format!(
                    "RLE segment {} decodes to {decoded} bytes; {columns}x{rows} pixels need {needed}",
                    k + 1
                ));
            }
        }
    }
    Ok(())
}

/// How many bytes a PackBits stream decodes to, or `None` when a replicate run lacks its
/// byte (a literal run cut short copies what is there, as the decoder does).
fn packbits_length(segment: &[u8]) -> Option<usize> {
    let mut at = 0;
    let mut out = 0usize;
    while at < segment.len() {
        let n = segment[at] as i8;
        at += 1;
        match n {
            0..=127 => {
                let run = n as usize + 1;
                out += run.min(segment.len() - at);
                at += run;
            }
            -127..=-1 => {
                segment.get(at)?;
                out += (1 - isize::from(n)) as usize;
                at += 1;
            }
            -128 => {}
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::check_frame;

    /// A frame of `segments` given as PackBits bytes.
    fn frame(segments: &[&[u8]]) -> Vec<u8> {
        let mut header = vec![0u8; 64];
        header[0..4].copy_from_slice(&(segments.len() as u32).to_le_bytes());
        let mut at = 64u32;
        let mut body = Vec::new();
        for (k, s) in segments.iter().enumerate() {
            header[4 + 4 * k..8 + 4 * k].copy_from_slice(&at.to_le_bytes());
            at += s.len() as u32;
            body.extend_from_slice(s);
        }
        header.extend(body);
        header
    }

    #[test]
    fn well_formed_frames_pass_and_damaged_ones_are_named() {
        // 4x3 pixels, 16-bit: two segments of 12 bytes: a literal run and a replicate run.
        let literal: Vec<u8> = std::iter::once(11).chain(1..=12).collect();
        let replicate = [(-11i8) as u8, 7];
        assert_eq!(check_frame(&frame(&[&literal, &replicate]), 3, 4, 2), Ok(()));
        // A no-op header byte and an odd padding byte after the runs are fine.
        let padded: Vec<u8> = [0x80].iter().chain(&literal).chain(&[0]).copied().collect();
        assert_eq!(check_frame(&frame(&[&padded, &replicate]), 3, 4, 2), Ok(()));
        // The three the fuzzer found, and their neighbours.
        assert!(check_frame(&[1, 0, 0], 3, 4, 1).unwrap_err().contains("shorter than"));
        let mut many = frame(&[&literal]);
        many[0] = 200;
        assert!(check_frame(&many, 3, 4, 1).unwrap_err().contains("200 segments"));
        let short = [(-4i8) as u8, 7];
        assert!(check_frame(&frame(&[&literal, &short]), 3, 4, 2)
            .unwrap_err()
            .contains("decodes to 5 bytes"));
        assert!(check_frame(&frame(&[&literal]), 3, 4, 2).unwrap_err().contains("needs 2"));
        let mut backwards = frame(&[&literal, &replicate]);
        backwards[8..12].copy_from_slice(&10_000u32.to_le_bytes());
        assert!(check_frame(&backwards, 3, 4, 2).unwrap_err().contains("runs from byte"));
        let cut = [(-11i8) as u8];
        assert!(check_frame(&frame(&[&literal, &cut]), 3, 4, 2).unwrap_err().contains("inside a run"));
    }
}
