//! A scan of a DICOM file's element lengths before dicom-rs parses it: every defined
//! length must fit in the bytes left in the file, and sequences may not nest deeper than
//! `MAX_NESTING`. dicom-rs reserves (and fills) a buffer of the declared length before it
//! reads a value, so a 10 KB file that declares a 3.5 GB element would cost 3.5 GB (the
//! fuzzer found one), and it parses sequences recursively, so a 75 KB file of 2000 nested
//! sequences overflows its stack; this scan refuses both first.
//!
//! It walks the file meta group (explicit VR little endian) for the transfer syntax, then
//! the data set in that syntax: explicit or implicit VR, little or big endian. A file
//! without a meta group (ACR-NEMA style, as old scanners wrote) is little endian, with
//! explicit VR when a VR code follows the first tag (PS3.5 6.2) and implicit VR otherwise.
//! Sequences and items are walked into, not skipped, so lengths inside them are checked
//! too; an implicit-VR value is taken as a sequence when the data dictionary says SQ (as
//! dicom-rs reads it) or when it starts with an item tag. The
//! fragments of encapsulated pixel data are skipped by their lengths. A deflated data set
//! is inflated first (at most 1032-fold, deflate's limit) and its lengths checked against
//! the inflated bytes.
//!
//! It records where the top-level Pixel Data element starts and ends (`Layout`), so the
//! reader can hand dicom-rs the header alone or the file up to the end of the pixels;
//! bytes after the pixel data that are not whole elements (zero padding, an element cut
//! by the end of the file, as some scanners write) are a damaged tail, not a damaged
//! file. It checks lengths and nesting only: it does not validate VRs (except in that
//! tail), values or element order, which dicom-rs does.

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
    // An unknown VR code is read as UN, with a 4-byte length, as dicom-rs reads it (the
    // dicom_file fuzzer found a file whose unknown VR made dicom-rs allocate 4.2 GB).
    let long = !is_vr(&vr)
        || matches!(
            &vr,
            b"OB"
                | b"OD"
                | b"OF"
                | b"OL"
                | b"OV"
                | b"OW"
                | b"SQ"
                | b"UC"
                | b"UN"
                | b"UR"
                | b"UT"
                | b"SV"
                | b"UV"
        );
    let len = if long {
        c.take(2)?;
        c.u32(e.little)?
    } else {
        u32::from(c.u16(e.little)?)
    };
    Some((tag, Some(vr), len))
}

/// Deepest nesting of sequences and items the scan accepts (each sequence and each of its
/// items counts one: 32 sequences); real files nest fewer than ten sequences, and a
/// 2000-deep file would overflow dicom-rs's recursive parser.
pub const MAX_NESTING: usize = 64;

/// Where things are in a file whose lengths fit.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Layout {
    /// The transfer syntax UID: from the file meta group, or inferred without one.
    pub syntax: String,
    /// The file has a file meta group (Part 10); without one (ACR-NEMA style) the syntax
    /// is inferred from the first element: explicit VR when a VR follows its tag, else
    /// implicit VR, little endian either way.
    pub meta: bool,
    /// Where the data set starts (after the preamble and the meta group).
    pub data_start: usize,
    /// Where the top-level Pixel Data element starts, once the scan reached it.
    pub pixels_at: Option<usize>,
    /// Where it ends, when the scan went past it.
    pub pixels_end: Option<usize>,
    /// What follows the pixel data is not whole elements (padding, a cut element): the
    /// file is read up to `pixels_end` only.
    pub damaged_tail: bool,
}

impl Layout {
    /// The data set is deflated: offsets refer to the inflated bytes.
    pub fn deflated(&self) -> bool {
        self.syntax == DEFLATED
    }
}

/// What the scan of a prefix found.
#[derive(Debug, PartialEq, Eq)]
pub enum Scan {
    /// Every length up to the end of the file (or up to the pixel data, with
    /// `until_pixels`) fits.
    Fits(Layout),
    /// The prefix ended first: give more of the file.
    NeedMore,
}

/// Whether every defined length in `bytes` (the first bytes of a DICOM file of `file_len`
/// bytes) fits in what follows it in the file, and sequences nest at most `MAX_NESTING`
/// deep; with `until_pixels`, only up to the top-level Pixel Data element. `Err` names the
/// first element that does not fit: "element (9E06,4906) declares 3573982470 bytes, 9000
/// left in the file".
pub fn check(bytes: &[u8], file_len: u64, until_pixels: bool) -> Result<Scan, String> {
    let file_len = usize::try_from(file_len).unwrap_or(usize::MAX);
    let start = if bytes.len() >= 132 && &bytes[128..132] == b"DICM" { 132 } else { 0 };
    let mut c = Cursor { bytes, at: start, file_len };
    let meta = Encoding { explicit: true, little: true };
    let mut syntax = None;
    // The file meta group, explicit VR little endian. It ends where dicom-rs ends it: when
    // it opens with its group length (0002,0000), after the elements that length covers,
    // whatever their group (an element from another group inside it is read as meta);
    // without one, at the first element of another group. Ending it anywhere else would
    // scan, from a different byte, a data set other than the one dicom-rs reads (the
    // dicom_file fuzzer's deflated file whose (0002,0016) lost its group).
    let mut covered: Option<usize> = None;
    loop {
        let in_meta = match covered {
            Some(end) => c.at < end,
            None => bytes.get(c.at..c.at + 2) == Some(&[0x02, 0x00]),
        };
        if !in_meta {
            break;
        }
        let first = c.at == start;
        let cut = |c: &Cursor<'_>| match more(c) {
            Scan::NeedMore => Ok(Scan::NeedMore),
            Scan::Fits(_) => Err("the file ends inside its meta header".to_string()),
        };
        let Some((tag, _, len)) = header(&mut c, meta) else { return cut(&c) };
        if len == UNDEFINED || len as usize > c.left() {
            return Err(too_long(tag, len, c.left()));
        }
        let end = c.at + len as usize;
        let Some(value) = c.take(len as usize) else { return cut(&c) };
        if first && tag == (0x0002, 0x0000) && len == 4 {
            let group_length = u32::from_le_bytes([value[0], value[1], value[2], value[3]]);
            covered = Some(end.saturating_add(group_length as usize));
        }
        if tag == (0x0002, 0x0010) {
            syntax = Some(String::from_utf8_lossy(value).trim_end_matches(['\0', ' ']).to_string());
        }
    }
    let has_meta = syntax.is_some();
    let syntax = syntax.unwrap_or_else(|| {
        let explicit = bytes.get(c.at + 4..c.at + 6).is_some_and(is_vr);
        if explicit { "1.2.840.10008.1.2.1" } else { "1.2.840.10008.1.2" }.to_string()
    });
    let layout = Layout { syntax, meta: has_meta, data_start: c.at, ..Layout::default() };
    if layout.deflated() {
        return check_deflated(&c, until_pixels, layout);
    }
    let e = Encoding {
        explicit: layout.syntax != "1.2.840.10008.1.2",
        little: layout.syntax != "1.2.840.10008.1.2.2",
    };
    scan_dataset(c, e, until_pixels, layout)
}

/// Whether `v` is one of the two-letter value representations of PS3.5 6.2.
fn is_vr(v: &[u8]) -> bool {
    const VRS: [&[u8; 2]; 34] = [
        b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FD", b"FL", b"IS", b"LO", b"LT", b"OB", b"OD",
        b"OF", b"OL", b"OV", b"OW", b"PN", b"SH", b"SL", b"SQ", b"SS", b"ST", b"SV", b"TM", b"UC", b"UI",
        b"UL", b"UN", b"UR", b"US", b"UT", b"UV",
    ];
    VRS.iter().any(|r| r.as_slice() == v)
}

fn more(c: &Cursor<'_>) -> Scan {
    if c.bytes.len() < c.file_len {
        Scan::NeedMore
    } else {
        Scan::Fits(Layout::default())
    }
}

/// A deflated data set: inflated here (deflate expands at most 1032-fold, which bounds
/// the buffer by the file), then scanned as explicit VR little endian, the lengths
/// against the inflated bytes. With `until_pixels` it is inflated in growing steps and
/// scanned after each until the pixel data is reached, so the header pass does not
/// inflate the pixels: every element before the top-level pixel data then lies inside
/// the inflated prefix, so its length fits whatever follows.
fn check_deflated(c: &Cursor<'_>, until_pixels: bool, layout: Layout) -> Result<Scan, String> {
    use std::io::Read;
    if c.bytes.len() < c.file_len {
        return Ok(Scan::NeedMore);
    }
    let raw = &c.bytes[c.at..];
    let explicit_little = Encoding { explicit: true, little: true };
    let limit = (raw.len() as u64).saturating_mul(1032) + 1024;
    let mut decoder = flate2::read::DeflateDecoder::new(raw).take(limit);
    let mut inflated = Vec::new();
    let mut step: u64 = if until_pixels { 1 << 16 } else { u64::MAX };
    loop {
        let got = (&mut decoder).take(step).read_to_end(&mut inflated);
        let Ok(got) = got else { return Err("the deflated data set does not inflate".to_string()) };
        if (got as u64) < step {
            break; // the whole data set (or the 1032-fold bound) is inflated
        }
        // A prefix: lengths are checked against a file without an end, so the scan fits
        // only once it reaches the pixel data and otherwise asks for more.
        let prefix = Cursor { bytes: &inflated, at: 0, file_len: usize::MAX };
        if let Scan::Fits(_) = scan_dataset(prefix, explicit_little, true, Layout::default())? {
            return Ok(Scan::Fits(layout));
        }
        step = step.saturating_mul(2);
    }
    let inner = Cursor { bytes: &inflated, at: 0, file_len: inflated.len() };
    let scan = scan_dataset(inner, explicit_little, until_pixels, Layout::default())?;
    // Offsets into the inflated bytes mean nothing in the file.
    Ok(match scan {
        Scan::Fits(_) => Scan::Fits(layout),
        Scan::NeedMore => Scan::NeedMore,
    })
}

/// The data set from the cursor on, in encoding `e`.
fn scan_dataset(
    mut c: Cursor<'_>,
    e: Encoding,
    until_pixels: bool,
    mut layout: Layout,
) -> Result<Scan, String> {
    let bytes = c.bytes;
    let whole = c.bytes.len() >= c.file_len;
    let mut fragments = false;
    // The ends of the sequences and items the cursor is inside (`None`: undefined length,
    // closed by a delimitation item).
    let mut open: Vec<Option<usize>> = Vec::new();
    let finish = |layout: Layout, c: &Cursor<'_>| match more(c) {
        Scan::NeedMore => Scan::NeedMore,
        Scan::Fits(_) => Scan::Fits(layout),
    };
    while c.at < c.bytes.len() {
        while let Some(Some(end)) = open.last() {
            if c.at < *end {
                break;
            }
            open.pop();
        }
        let at = c.at;
        let top = open.is_empty() && !fragments;
        // After the pixel data, anything that is not a whole element is a damaged tail:
        // the file is read up to the end of the pixels.
        let tail = layout.pixels_end.is_some() && top;
        let damaged = |mut layout: Layout| {
            layout.damaged_tail = true;
            Ok(Scan::Fits(layout))
        };
        // A header cut by the prefix asks for more; one cut by the end of the file is
        // dicom-rs's to report.
        let Some((tag, vr, len)) = header(&mut c, e) else {
            return if tail && whole { damaged(layout) } else { Ok(finish(layout, &c)) };
        };
        if tail && vr.is_some_and(|v| !is_vr(&v)) {
            return damaged(layout);
        }
        if top && tag == PIXEL_DATA {
            layout.pixels_at = Some(at);
            if until_pixels {
                return Ok(Scan::Fits(layout));
            }
        }
        let fits = len == UNDEFINED || len as usize <= c.left();
        if !fits {
            return if tail { damaged(layout) } else { Err(too_long(tag, len, c.left())) };
        }
        let end = (len != UNDEFINED).then(|| c.at + len as usize);
        match tag {
            (0xFFFE, 0xE0DD) if fragments => {
                fragments = false;
                layout.pixels_end = Some(c.at);
            }
            (0xFFFE, 0xE0DD | 0xE00D) => {
                if open.last() == Some(&None) {
                    open.pop();
                }
            }
            (0xFFFE, 0xE000) if !fragments => open.push(end), // an item: its elements follow
            (0xFFFE, _) if len == UNDEFINED => {
                return Err(format!(
                    "item ({:04X},{:04X}) of undefined length inside pixel data",
                    tag.0, tag.1
                ))
            }
            (0xFFFE, _) => {
                if c.take(len as usize).is_none() {
                    return Ok(finish(layout, &c));
                }
            }
            PIXEL_DATA if top && len == UNDEFINED => fragments = true,
            _ if len == UNDEFINED => open.push(None), // a sequence (or UN of undefined length)
            _ => {
                // Implicit VR: a sequence when the dictionary says SQ (as dicom-rs reads it:
                // the dicom_folder fuzzer found a 407-byte file whose dictionary-SQ element
                // held lengths of 4 GB the scan had skipped), or when it starts with an item.
                let read_as = vr.or_else(|| dictionary_vr(tag));
                let sequence = tag != PIXEL_DATA
                    && (read_as == Some(*b"SQ") || (vr.is_none() && bytes[c.at..].starts_with(&item_tag(e))));
                let size = read_as.map_or(1, value_size);
                if !sequence && len as usize % size != 0 {
                    if tail {
                        return damaged(layout);
                    }
                    let code = String::from_utf8_lossy(&read_as.unwrap_or_default()).into_owned();
                    return Err(format!(
                        "element ({:04X},{:04X}) of VR {code} holds {len} bytes, not a multiple of {size}",
                        tag.0, tag.1
                    ));
                }
                if sequence {
                    open.push(end);
                } else if c.take(len as usize).is_none() {
                    return Ok(finish(layout, &c));
                } else if top && tag == PIXEL_DATA {
                    layout.pixels_end = Some(c.at);
                }
            }
        }
        if open.len() > MAX_NESTING {
            return Err(format!(
                "sequences nest more than {} deep at byte {at} (real files nest fewer than 10)",
                MAX_NESTING / 2
            ));
        }
    }
    Ok(finish(layout, &c))
}

/// `check` on the file at `path`: its first MiB, then all of it if the scan needs more.
/// Returns the bytes read with the layout.
pub fn read_checked(path: &std::path::Path, until_pixels: bool) -> Result<(Vec<u8>, Layout), LengthError> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(LengthError::Io)?;
    let file_len = file.metadata().map_err(LengthError::Io)?.len();
    let mut prefix = Vec::new();
    (&mut file).take(1 << 20).read_to_end(&mut prefix).map_err(LengthError::Io)?;
    let mut scan = check(&prefix, file_len, until_pixels).map_err(LengthError::Damaged)?;
    if scan == Scan::NeedMore {
        file.read_to_end(&mut prefix).map_err(LengthError::Io)?;
        scan = check(&prefix, prefix.len() as u64, until_pixels).map_err(LengthError::Damaged)?;
    }
    match scan {
        Scan::Fits(layout) => Ok((prefix, layout)),
        Scan::NeedMore => unreachable!("the whole file was read"),
    }
}

/// Why `read_checked` failed.
#[derive(Debug)]
pub enum LengthError {
    /// The file could not be read.
    Io(std::io::Error),
    /// A length does not fit, or sequences nest too deep.
    Damaged(String),
}

/// The VR the data dictionary gives `tag`, as dicom-rs reads an implicit-VR element (its
/// two-letter code); `None` for tags it does not know (read as UN).
fn dictionary_vr(tag: Tag) -> Option<[u8; 2]> {
    use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry};
    if tag == PIXEL_DATA {
        return Some(*b"OW"); // as dicom-rs reads it in implicit VR
    }
    let entry = dicom_dictionary_std::StandardDataDictionary.by_tag(dicom_core::Tag(tag.0, tag.1))?;
    entry.vr().relaxed().to_string().as_bytes().try_into().ok()
}

/// The size of one value of a binary VR (dicom-rs reads `length / size` values and moves
/// on by `length`, so a length that is not a multiple would put it off the element
/// boundaries this scan walks).
fn value_size(vr: [u8; 2]) -> usize {
    match &vr {
        b"OW" | b"SS" | b"US" => 2,
        b"AT" | b"FL" | b"OF" | b"OL" | b"SL" | b"UL" => 4,
        b"FD" | b"OD" | b"OV" | b"SV" | b"UV" => 8,
        _ => 1,
    }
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
        check(b, b.len() as u64, false).map(|s| match s {
            Scan::Fits(_) => Scan::Fits(Default::default()),
            more => more,
        })
    }

    fn fits() -> Scan {
        Scan::Fits(Default::default())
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
        assert_eq!(whole(&ok), Ok(fits()));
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
        assert_eq!(whole(&file("1.2.840.10008.1.2.4.90", &pixels)), Ok(fits()));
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
        assert_eq!(whole(&file(deflated, &deflate(&fine))), Ok(fits()));
        // A meta group whose group length covers an element of another group: the data
        // set starts where the length says, as dicom-rs reads it, not at that element.
        let uid = b"1.2.840.10008.1.2.1.99";
        let mut meta = explicit(0x0002, 0x0010, b"UI", uid);
        meta.extend(explicit(0x0C02, 0x0000, b"AE", b"CLUNIE1 "));
        let mut lying = vec![0u8; 128];
        lying.extend_from_slice(b"DICM");
        lying.extend(explicit(0x0002, 0x0000, b"UL", &(meta.len() as u32).to_le_bytes()));
        lying.extend(&meta);
        lying.extend(deflate(&body));
        assert!(whole(&lying).unwrap_err().contains("declares 3573547008 bytes"), "{:?}", whole(&lying));
        let mut honest = lying[..lying.len() - deflate(&body).len()].to_vec();
        honest.extend(deflate(&fine));
        let Ok(Scan::Fits(layout)) = check(&honest, honest.len() as u64, false) else {
            panic!("{:?}", whole(&honest))
        };
        assert_eq!(
            (layout.syntax.as_str(), layout.data_start),
            ("1.2.840.10008.1.2.1.99", 132 + 12 + meta.len())
        );
        // Implicit VR: a tag the dictionary calls SQ (Referenced Series Sequence) is walked
        // into even when its value does not start with an item, as dicom-rs reads it (the
        // dicom_folder fuzzer's 407-byte file).
        let mut sq = vec![0x08, 0x00, 0x15, 0x11, 12, 0, 0, 0];
        sq.extend_from_slice(&[0x09, 0x00, 0x10, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0]);
        assert!(whole(&file("1.2.840.10008.1.2", &sq)).unwrap_err().contains("declares 4294967040 bytes"));
        // A UL of 39 bytes: dicom-rs reads 9 values, moves on by 39 and reads the next
        // header from bytes this scan skipped (the same fuzzer's find, at tag (0000,0000)).
        let mut ul = vec![0x00, 0x00, 0x00, 0x00, 39, 0, 0, 0];
        ul.extend_from_slice(&[0; 39]);
        assert!(whole(&file("1.2.840.10008.1.2", &ul))
            .unwrap_err()
            .contains("of VR UL holds 39 bytes, not a multiple of 4"));
        assert!(whole(&file("1.2.840.10008.1.2.1", &explicit(0x0028, 0x0010, b"US", &[1, 2, 3]))).is_err());
    }

    #[test]
    fn deflated_header_pass_stops_at_the_pixels() {
        use std::io::Write;
        let deflate = |b: &[u8]| {
            let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(b).unwrap();
            e.finish().unwrap()
        };
        let ob = |group: u16, len: u32, value: &[u8]| {
            let mut b = group.to_le_bytes().to_vec();
            b.extend_from_slice(&[0x10, 0x00, b'O', b'B', 0, 0]);
            b.extend_from_slice(&len.to_le_bytes());
            b.extend_from_slice(value);
            b
        };
        let deflated = "1.2.840.10008.1.2.1.99";
        // 300 KB before the pixel data (past several inflate steps), then 2 MB of pixels
        // whose deflated end is damaged.
        let mut body = ob(0x0009, 300_000, &vec![7; 300_000]);
        let pixels = vec![0; 2 << 20];
        let mut pixel_element = vec![0xE0, 0x7F, 0x10, 0x00, b'O', b'W', 0, 0];
        pixel_element.extend_from_slice(&(pixels.len() as u32).to_le_bytes());
        pixel_element.extend_from_slice(&pixels);
        body.extend(&pixel_element);
        let mut stream = deflate(&body);
        let n = stream.len();
        stream[n - 16..].fill(0xFF);
        let f = file(deflated, &stream);
        // The header pass stops before the damage; the whole-file pass inflates into it.
        let Ok(Scan::Fits(layout)) = check(&f, f.len() as u64, true) else { panic!("fits") };
        assert_eq!(layout.syntax, deflated);
        assert!(whole(&f).unwrap_err().contains("does not inflate"), "{:?}", whole(&f));
        // A lie before the pixels, found whether it lies inside the first inflate step,
        // past it, or claims more than the whole data set.
        for (at, len) in [(100, 0xD500_0000), (200_000, 0xD500_0000), (100, 2_500_000)] {
            let mut body = ob(0x0009, at, &vec![7; at as usize]);
            body.extend(ob(0x0011, len, &[0; 8]));
            body.extend(&pixel_element);
            let f = file(deflated, &deflate(&body));
            let found = check(&f, f.len() as u64, true).unwrap_err();
            assert!(found.contains(&format!("(0011,0010) declares {len} bytes")), "{found}");
        }
    }

    #[test]
    fn nesting_tails_and_files_without_meta() {
        // 40 nested sequences are refused; 8 are fine.
        let nest = |depth: usize| {
            let open = [
                0x40, 0x00, 0x30, 0xA7, b'S', b'Q', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFE, 0xFF, 0x00, 0xE0,
                0xFF, 0xFF, 0xFF, 0xFF,
            ];
            let close = [0xFE, 0xFF, 0x0D, 0xE0, 0, 0, 0, 0, 0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0];
            let mut b = open.repeat(depth);
            b.extend(close.repeat(depth));
            b
        };
        assert_eq!(whole(&file("1.2.840.10008.1.2.1", &nest(8))), Ok(fits()));
        assert!(whole(&file("1.2.840.10008.1.2.1", &nest(40))).unwrap_err().contains("more than 32 deep"));
        // Pixel data, then zeros: a damaged tail, read up to the end of the pixels.
        // (A short-length VR keeps the helper simple; the scan reads the length the VR has.)
        let mut body = explicit(0x7FE0, 0x0010, b"US", &[1, 2, 3, 4]);
        body.extend_from_slice(&[0; 6]);
        let padded = file("1.2.840.10008.1.2.1", &body);
        let end = padded.len() - 6;
        let Ok(Scan::Fits(layout)) = check(&padded, padded.len() as u64, false) else { panic!("fits") };
        assert_eq!((layout.pixels_end, layout.damaged_tail), (Some(end), true));
        // No meta group: explicit VR inferred from the VR code after the first tag.
        let bare = explicit(0x0008, 0x0060, b"CS", b"CT");
        let Ok(Scan::Fits(layout)) = check(&bare, bare.len() as u64, false) else { panic!("fits") };
        assert_eq!(
            (layout.meta, layout.syntax.as_str(), layout.data_start),
            (false, "1.2.840.10008.1.2.1", 0)
        );
    }
}
