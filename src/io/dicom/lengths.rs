//! A scan of a DICOM file's element lengths before dicom-rs parses it: every defined
//! length must fit in the bytes left in the file. dicom-rs reserves (and fills) a buffer of
//! the declared length before it reads a value, so a 10 KB file that declares a 3.5 GB
//! element would cost 3.5 GB (the fuzzer found one); this scan refuses it first.
//!
//! It walks the file meta group (explicit VR little endian) for the transfer syntax, then
//! the data set in that syntax: explicit or implicit VR, little or big endian. Sequences
//! and items are walked into, not skipped, so lengths inside them are checked too; an
//! implicit-VR value is taken as a sequence when it starts with an item tag. The fragments
//! of encapsulated pixel data are skipped by their lengths. A deflated data set is
//! inflated first (at most 1032-fold, deflate's limit) and its lengths checked against
//! the inflated bytes. It checks lengths only: it does not
//! validate VRs, values or element order, which dicom-rs does.

/// Undefined length (sequences, items and encapsulated pixel data).
const UNDEFINED: u32 = 0xFFFF_FFFF;
/// (7FE0,0010) Pixel Data.
const PIXEL_DATA: Tag = (0x7FE0, 0x0010);
/// Deflated explicit VR little endian.
const DEFLATED: &str = "1.2.840.10008.1.2.1.99";

/// How the data set is encoded.
#[derive(Clone, Copy)]
struct Encoding {
    explicit: bool,
    little: bool,
}

/// Reads what the scan needs from a prefix of a file of `file_len` bytes, failing at the
/// end of the prefix.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    file_len: usize,
}

impl Cursor<'_> {
    /// Bytes left in the file (not only in the prefix).
    fn left(&self) -> usize {
        self.file_len.saturating_sub(self.at)
    }

    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.bytes.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }

    fn u16(&mut self, little: bool) -> Option<u16> {
        let b: [u8; 2] = self.take(2)?.try_into().ok()?;
        Some(if little { u16::from_le_bytes(b) } else { u16::from_be_bytes(b) })
    }

    fn u32(&mut self, little: bool) -> Option<u32> {
        let b: [u8; 4] = self.take(4)?.try_into().ok()?;
        Some(if little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }
}

/// A tag: (group, element).
type Tag = (u16, u16);

/// One element header: its tag, VR (explicit only) and length.
fn header(c: &mut Cursor<'_>, e: Encoding) -> Option<(Tag, Option<[u8; 2]>, u32)> {
    let tag = (c.u16(e.little)?, c.u16(e.little)?);
    if tag.0 == 0xFFFE || !e.explicit {
        return Some((tag, None, c.u32(e.little)?));
    }
    let vr: [u8; 2] = c.take(2)?.try_into().ok()?;
    let long = matches!(
        &vr,
        b"OB" | b"OD" | b"OF" | b"OL" | b"OV" | b"OW" | b"SQ" | b"UC" | b"UN" | b"UR" | b"UT" | b"SV" | b"UV"
    );
    let len = if long {
        c.take(2)?;
        c.u32(e.little)?
    } else {
        u32::from(c.u16(e.little)?)
    };
    Some((tag, Some(vr), len))
}

/// What the scan of a prefix found.
#[derive(Debug, PartialEq, Eq)]
pub enum Scan {
    /// Every length up to the end of the file (or up to the pixel data, with
    /// `until_pixels`) fits.
    Fits,
    /// The prefix ended first: give more of the file.
    NeedMore,
}

/// Whether every defined length in `bytes` (the first bytes of a DICOM file of `file_len`
/// bytes) fits in what follows it in the file; with `until_pixels`, only up to the Pixel
/// Data element. `Err` names the first element that does not: "element (9E06,4906)
/// declares 3573982470 bytes, 9000 left in the file".
pub fn check(bytes: &[u8], file_len: u64, until_pixels: bool) -> Result<Scan, String> {
    let file_len = usize::try_from(file_len).unwrap_or(usize::MAX);
    let start = if bytes.len() >= 132 && &bytes[128..132] == b"DICM" { 132 } else { 0 };
    let mut c = Cursor { bytes, at: start, file_len };
    let more = |c: &Cursor<'_>| if c.bytes.len() < c.file_len { Scan::NeedMore } else { Scan::Fits };
    let meta = Encoding { explicit: true, little: true };
    let mut syntax = String::new();
    // The file meta group: (0002,xxxx), explicit VR little endian.
    while bytes.get(c.at..c.at + 2) == Some(&[0x02, 0x00]) {
        let Some((tag, _, len)) = header(&mut c, meta) else { return Ok(more(&c)) };
        if len == UNDEFINED || len as usize > c.left() {
            return Err(too_long(tag, len, c.left()));
        }
        let Some(value) = c.take(len as usize) else { return Ok(more(&c)) };
        if tag == (0x0002, 0x0010) {
            syntax = String::from_utf8_lossy(value).trim_end_matches(['\0', ' ']).to_string();
        }
    }
    if syntax == DEFLATED {
        return check_deflated(&c, until_pixels);
    }
    let e = Encoding { explicit: syntax != "1.2.840.10008.1.2", little: syntax != "1.2.840.10008.1.2.2" };
    scan_dataset(c, e, until_pixels)
}

/// A deflated data set: inflated here (deflate expands at most 1032-fold, which bounds
/// the buffer by the file), then scanned as explicit VR little endian, the lengths
/// against the inflated bytes.
fn check_deflated(c: &Cursor<'_>, until_pixels: bool) -> Result<Scan, String> {
    use std::io::Read;
    if c.bytes.len() < c.file_len {
        return Ok(Scan::NeedMore);
    }
    let raw = &c.bytes[c.at..];
    let mut inflated = Vec::new();
    let limit = (raw.len() as u64).saturating_mul(1032) + 1024;
    if flate2::read::DeflateDecoder::new(raw).take(limit).read_to_end(&mut inflated).is_err() {
        return Err("the deflated data set does not inflate".to_string());
    }
    let inner = Cursor { bytes: &inflated, at: 0, file_len: inflated.len() };
    scan_dataset(inner, Encoding { explicit: true, little: true }, until_pixels)
}

/// The data set from the cursor on, in encoding `e`.
fn scan_dataset(mut c: Cursor<'_>, e: Encoding, until_pixels: bool) -> Result<Scan, String> {
    let more = |c: &Cursor<'_>| if c.bytes.len() < c.file_len { Scan::NeedMore } else { Scan::Fits };
    let bytes = c.bytes;
    let mut fragments = false;
    while c.at < c.bytes.len() {
        // A header cut by the prefix asks for more; one cut by the end of the file is
        // dicom-rs's to report.
        let Some((tag, vr, len)) = header(&mut c, e) else { return Ok(more(&c)) };
        if until_pixels && tag == PIXEL_DATA {
            return Ok(Scan::Fits);
        }
        match (tag, len) {
            ((0xFFFE, 0xE0DD), _) => fragments = false,
            ((0xFFFE, 0xE000), UNDEFINED) if !fragments => {}
            ((0xFFFE, 0xE000), _) if !fragments => {
                // An item of defined length: its elements follow, and are scanned.
                if len as usize > c.left() {
                    return Err(too_long(tag, len, c.left()));
                }
            }
            ((0xFFFE, _), _) if len as usize > c.left() => return Err(too_long(tag, len, c.left())),
            ((0xFFFE, _), _) => {
                if c.take(len as usize).is_none() {
                    return Ok(more(&c));
                }
            }
            (PIXEL_DATA, UNDEFINED) => fragments = true,
            (_, UNDEFINED) => {} // a sequence (or UN of undefined length): walk into it
            _ if len as usize > c.left() => return Err(too_long(tag, len, c.left())),
            _ => {
                let sequence = vr.map_or_else(|| bytes[c.at..].starts_with(&item_tag(e)), |v| &v == b"SQ");
                if !sequence && c.take(len as usize).is_none() {
                    return Ok(more(&c));
                }
            }
        }
    }
    Ok(more(&c))
}

/// `check` on the file at `path`: its first MiB, then all of it if the scan needs more.
/// `Ok` also when the file cannot be read (dicom-rs then says why).
pub fn check_file(path: &std::path::Path, until_pixels: bool) -> Result<(), String> {
    use std::io::Read;
    let Ok(mut file) = std::fs::File::open(path) else { return Ok(()) };
    let Ok(file_len) = file.metadata().map(|m| m.len()) else { return Ok(()) };
    let mut prefix = Vec::new();
    if (&mut file).take(1 << 20).read_to_end(&mut prefix).is_err() {
        return Ok(());
    }
    if check(&prefix, file_len, until_pixels)? == Scan::NeedMore && file.read_to_end(&mut prefix).is_ok() {
        check(&prefix, prefix.len() as u64, until_pixels)?;
    }
    Ok(())
}

/// The bytes of the item tag (FFFE,E000) in this encoding.
fn item_tag(e: Encoding) -> [u8; 4] {
    if e.little {
        [0xFE, 0xFF, 0x00, 0xE0]
    } else {
        [0xFF, 0xFE, 0xE0, 0x00]
    }
}

fn too_long(tag: Tag, len: u32, left: usize) -> String {
    format!("element ({:04X},{:04X}) declares {len} bytes, {left} left in the file", tag.0, tag.1)
}

#[cfg(test)]
mod tests {
    use super::{check, Scan};

    fn whole(b: &[u8]) -> Result<Scan, String> {
        check(b, b.len() as u64, false)
    }

    /// A file: preamble, DICM, a meta group naming `syntax`, then `body`.
    fn file(syntax: &str, body: &[u8]) -> Vec<u8> {
        let mut b = vec![0u8; 128];
        b.extend_from_slice(b"DICM");
        let mut uid = syntax.as_bytes().to_vec();
        if uid.len() % 2 == 1 {
            uid.push(0);
        }
        b.extend_from_slice(&[0x02, 0x00, 0x10, 0x00, b'U', b'I']);
        b.extend_from_slice(&(uid.len() as u16).to_le_bytes());
        b.extend_from_slice(&uid);
        b.extend_from_slice(body);
        b
    }

    fn explicit(group: u16, element: u16, vr: &[u8; 2], value: &[u8]) -> Vec<u8> {
        let mut b = group.to_le_bytes().to_vec();
        b.extend_from_slice(&element.to_le_bytes());
        b.extend_from_slice(vr);
        b.extend_from_slice(&(value.len() as u16).to_le_bytes());
        b.extend_from_slice(value);
        b
    }

    #[test]
    fn declared_lengths_must_fit() {
        let ok = file("1.2.840.10008.1.2.1", &explicit(0x0010, 0x0010, b"PN", b"DOE^JOHN"));
        assert_eq!(whole(&ok), Ok(Scan::Fits));
        // A prefix that ends inside a value asks for more.
        assert_eq!(check(&ok[..ok.len() - 3], ok.len() as u64, false), Ok(Scan::NeedMore));
        // An OB of 0xD5000000 bytes in a tiny file.
        let mut body = vec![0x09, 0x00, 0x10, 0x00, b'O', b'B', 0, 0];
        body.extend_from_slice(&0xD500_0000u32.to_le_bytes());
        body.extend_from_slice(&[0; 16]);
        let bad = file("1.2.840.10008.1.2.1", &body);
        assert!(whole(&bad).unwrap_err().contains("(0009,0010) declares 3573547008 bytes"));
        // The same inside a sequence item of undefined length.
        let mut seq = vec![0x08, 0x00, 0x15, 0x11, b'S', b'Q', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF];
        seq.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 0xFF, 0xFF, 0xFF, 0xFF]);
        seq.extend_from_slice(&body);
        assert!(whole(&file("1.2.840.10008.1.2.1", &seq)).is_err());
        // Implicit VR: a 4-byte length.
        let mut implicit = vec![0x10, 0x00, 0x10, 0x00];
        implicit.extend_from_slice(&100_000u32.to_le_bytes());
        assert!(whole(&file("1.2.840.10008.1.2", &implicit)).is_err());
        // Encapsulated pixel data: fragments skipped by their lengths.
        let mut pixels = vec![0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF];
        pixels.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 4, 0, 0, 0, 0xFE, 0xFF, 0x00, 0xE0]);
        pixels.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 2, 0, 0, 0, 0xAB, 0xCD]);
        pixels.extend_from_slice(&[0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
        assert_eq!(whole(&file("1.2.840.10008.1.2.4.90", &pixels)), Ok(Scan::Fits));
        // A deflated data set is scanned once inflated (found by the dicom_file fuzzer).
        let deflate = |b: &[u8]| {
            use std::io::Write;
            let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(b).unwrap();
            e.finish().unwrap()
        };
        let deflated = "1.2.840.10008.1.2.1.99";
        assert!(whole(&file(deflated, &deflate(&body))).unwrap_err().contains("declares 3573547008 bytes"));
        let fine = explicit(0x0010, 0x0010, b"PN", b"DOE^JOHN");
        assert_eq!(whole(&file(deflated, &deflate(&fine))), Ok(Scan::Fits));
    }
}
