//! A check of one JPEG 2000 frame before dicom-rs decodes it: the image its codestream
//! describes must be the one the DICOM header declares.
//!
//! dicom-rs's JPEG 2000 adapter (dicom-transfer-syntax-registry 0.10) copies every decoded
//! sample into a buffer of Rows x Columns x SamplesPerPixel without a bound, so a
//! codestream 72 rows high in a 64-row image makes it panic (the `dicom_file` fuzzer
//! found it). This check reads the codestream's SIZ marker segment (ITU-T T.800 A.5.1):
//! the image is Xsiz - XOsiz columns by Ysiz - YOsiz rows of Csiz components, each
//! sampled every XRsiz, YRsiz; they must be Columns, Rows, SamplesPerPixel, 1 and 1.
//!
//! The frame is a raw codestream (SOC then SIZ at its start), or a JP2 file whose boxes
//! (ISO/IEC 15444-1 I.4) are walked to the contiguous codestream box `jp2c`. It does not
//! decode or validate anything past SIZ; OpenJPEG does.

/// SOC then SIZ: the first four bytes of a codestream.
const SOC_SIZ: [u8; 4] = [0xFF, 0x4F, 0xFF, 0x51];
/// The JP2 signature box.
const JP2_SIGNATURE: [u8; 12] = [0, 0, 0, 0x0C, b'j', b'P', b' ', b' ', 0x0D, 0x0A, 0x87, 0x0A];

/// Whether `frame` describes `rows` x `columns` pixels of `samples` components. `Err`
/// says what it describes instead.
pub fn check_frame(frame: &[u8], rows: u16, columns: u16, samples: u16) -> Result<(), String> {
    let codestream = if frame.starts_with(&JP2_SIGNATURE) { contiguous_codestream(frame)? } else { frame };
    if !codestream.starts_with(&SOC_SIZ) {
        return Err("the JPEG 2000 frame does not start with the SOC and SIZ markers".to_string());
    }
    let siz = &codestream[4..];
    let u16_at = |i: usize| siz.get(i..i + 2).map(|b| u16::from_be_bytes([b[0], b[1]]));
    let u32_at = |i: usize| siz.get(i..i + 4).map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
    let cut = || "the JPEG 2000 SIZ marker is cut short".to_string();
    // Lsiz, Rsiz, then Xsiz, Ysiz, XOsiz, YOsiz at bytes 4, 8, 12, 16; Csiz at 36.
    let [x, y, x0, y0] = [4, 8, 12, 16].map(u32_at);
    let (Some(x), Some(y), Some(x0), Some(y0), Some(components)) = (x, y, x0, y0, u16_at(36)) else {
        return Err(cut());
    };
    let width =
        x.checked_sub(x0).ok_or_else(|| format!("the JPEG 2000 image starts at x {x0}, past its end {x}"))?;
    let height =
        y.checked_sub(y0).ok_or_else(|| format!("the JPEG 2000 image starts at y {y0}, past its end {y}"))?;
    if width != u32::from(columns) || height != u32::from(rows) || components != samples {
        let of = |n: u16| if n == 1 { "1 component".to_string() } else { format!("{n} components") };
        return Err(format!(
            "the JPEG 2000 frame holds {width}x{height} pixels of {}; the header declares {columns}x{rows} of {}",
            of(components),
            of(samples)
        ));
    }
    for k in 0..usize::from(components) {
        // Ssiz, XRsiz, YRsiz per component, from byte 38.
        let (Some(xr), Some(yr)) = (siz.get(39 + 3 * k), siz.get(40 + 3 * k)) else { return Err(cut()) };
        if (*xr, *yr) != (1, 1) {
            return Err(format!(
                "JPEG 2000 component {} is subsampled {xr}x{yr}; mcube reads full resolution",
                k + 1
            ));
        }
    }
    Ok(())
}

/// The content of the first `jp2c` box of a JP2 file.
fn contiguous_codestream(file: &[u8]) -> Result<&[u8], String> {
    let mut at = 0usize;
    while let Some(header) = file.get(at..at + 8) {
        let length = u32::from_be_bytes([header[0], header[1], header[2], header[3]]) as u64;
        let (content, length) = match length {
            0 => (at + 8, (file.len() - at) as u64), // to the end of the file
            1 => {
                let Some(extended) = file.get(at + 8..at + 16) else { break };
                (at + 16, u64::from_be_bytes(extended.try_into().expect("8 bytes")))
            }
            n => (at + 8, n),
        };
        let end = usize::try_from(length)
            .ok()
            .and_then(|l| at.checked_add(l))
            .filter(|&e| e <= file.len() && e >= content);
        let Some(end) = end else { break };
        if &header[4..8] == b"jp2c" {
            return Ok(&file[content..end]);
        }
        at = end;
    }
    Err("the JPEG 2000 file has no codestream box".to_string())
}

#[cfg(test)]
mod tests {
    use super::check_frame;

    /// A codestream's SOC and SIZ for `width` x `height` of `components` unsubsampled
    /// 16-bit components, then an EOC.
    fn codestream(width: u32, height: u32, components: u16) -> Vec<u8> {
        let mut b = vec![0xFF, 0x4F, 0xFF, 0x51];
        b.extend_from_slice(&(38 + 3 * components).to_be_bytes());
        b.extend_from_slice(&0u16.to_be_bytes());
        for v in [width, height, 0, 0, width, height, 0, 0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.extend_from_slice(&components.to_be_bytes());
        for _ in 0..components {
            b.extend_from_slice(&[15, 1, 1]);
        }
        b.extend_from_slice(&[0xFF, 0xD9]);
        b
    }

    #[test]
    fn the_codestream_must_describe_the_declared_image() {
        assert_eq!(check_frame(&codestream(64, 64, 1), 64, 64, 1), Ok(()));
        // The fuzzer's find: 72 rows in a 64-row image.
        assert!(check_frame(&codestream(64, 72, 1), 64, 64, 1).unwrap_err().contains("64x72 pixels"));
        assert!(check_frame(&codestream(64, 64, 2), 64, 64, 1).unwrap_err().contains("2 components"));
        let mut sub = codestream(64, 64, 1);
        sub[4 + 40] = 2;
        assert!(check_frame(&sub, 64, 64, 1).unwrap_err().contains("subsampled"));
        assert!(check_frame(&codestream(64, 64, 1)[..20], 64, 64, 1).unwrap_err().contains("cut short"));
        assert!(check_frame(&[0; 40], 64, 64, 1).is_err());
        // Wrapped in JP2 boxes: signature, a header box, then the codestream box.
        let mut jp2 = vec![0, 0, 0, 0x0C, b'j', b'P', b' ', b' ', 0x0D, 0x0A, 0x87, 0x0A];
        jp2.extend_from_slice(&[0, 0, 0, 12, b'j', b'p', b'2', b'h', 1, 2, 3, 4]);
        let cs = codestream(64, 64, 1);
        jp2.extend_from_slice(&(8 + cs.len() as u32).to_be_bytes());
        jp2.extend_from_slice(b"jp2c");
        jp2.extend_from_slice(&cs);
        assert_eq!(check_frame(&jp2, 64, 64, 1), Ok(()));
        assert!(check_frame(&jp2, 64, 32, 1).is_err());
        jp2.truncate(30);
        assert!(check_frame(&jp2, 64, 64, 1).unwrap_err().contains("no codestream box"));
    }
}
