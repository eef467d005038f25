//! What must hold before DICOM pixels are allocated and decoded, so that neither mcube
//! nor a third-party decoder allocates from a lying header, panics or misreads: the
//! sample layout of each slice (bits, high bit, rescale, transfer syntax), the file
//! lengths behind the declared pixels, and each compressed frame's own description of
//! itself (RLE and JPEG 2000, whose dicom-rs decoders index without bounds checks).
//! It decodes nothing; `pixels.rs` does, once these hold.

use super::header::SliceHeader;
use crate::io::ReadError;
use std::path::Path;

/// The sample layout of `s` is one mcube reads exactly: BitsAllocated 8, 16 or 32,
/// BitsStored 1 to BitsAllocated, HighBit BitsStored - 1 (PS3.5 8.1.1: the stored bits
/// are the low ones), and a rescale whose values stay within single precision.
pub fn layout(s: &SliceHeader) -> Result<(), ReadError> {
    let refuse = |detail: String| Err(ReadError::DicomMismatch { path: s.path.clone(), detail });
    if !matches!(s.bits_allocated, 8 | 16 | 32) {
        return refuse(format!(
            "BitsAllocated {}; mcube reads 8, 16 and 32-bit samples (packed 12-bit and 1-bit pixels are not read)",
            s.bits_allocated
        ));
    }
    if !(1..=s.bits_allocated).contains(&s.bits_stored) {
        return refuse(format!(
            "BitsStored {} with BitsAllocated {}; expected 1 to {}",
            s.bits_stored, s.bits_allocated, s.bits_allocated
        ));
    }
    if let Some(high) = s.high_bit.filter(|&h| u32::from(h) + 1 != u32::from(s.bits_stored)) {
        return refuse(format!(
            "HighBit {high} with BitsStored {}; mcube reads the stored bits as the low ones (HighBit {})",
            s.bits_stored,
            s.bits_stored - 1
        ));
    }
    // The largest stored magnitude BitsStored allows.
    let b = u32::from(s.bits_stored);
    let stored = if s.signed { 1u64 << (b - 1) } else { (1u64 << b) - 1 };
    let largest = (stored as f64) * s.slope.abs() + s.intercept.abs();
    if largest.is_nan() || largest > f64::from(f32::MAX) {
        return refuse(format!(
            "RescaleSlope {} and RescaleIntercept {} map stored values up to {stored} beyond single precision (3.4e38)",
            crate::io::short_number(s.slope),
            crate::io::short_number(s.intercept)
        ));
    }
    if !can_decode(&s.transfer_syntax) {
        use dicom_encoding::TransferSyntaxIndex;
        let syntax = match dicom_transfer_syntax_registry::TransferSyntaxRegistry.get(&s.transfer_syntax) {
            Some(ts) => {
                format!("transfer syntax {} ({}) has no decoder in mcube", ts.name(), s.transfer_syntax)
            }
            None => format!("transfer syntax {} is not one mcube knows", s.transfer_syntax),
        };
        return refuse(format!(
            "its {syntax}; convert the series to an uncompressed syntax (for example with gdcmconv --raw)" // layering: gdcmconv's flag, not ours
        ));
    }
    Ok(())
}

/// Transfer syntaxes whose pixel data is stored as is (implicit and explicit VR little
/// endian, explicit VR big endian): their files must hold every frame's bytes.
const NATIVE_SYNTAXES: [&str; 3] = ["1.2.840.10008.1.2", "1.2.840.10008.1.2.1", "1.2.840.10008.1.2.2"];

/// A compressed frame this large must come from at least 1/64 of its size in the file
/// (dicom-rs refuses to decode one that does not, after mcube would have allocated it).
const LARGE_FRAME: u64 = 16 << 20;
const MOST_COMPRESSION: u64 = 64;

/// Before anything is allocated from Rows and Columns: a file in a native transfer syntax
/// must be at least as long as the pixels its header declares for the frames it holds; a
/// compressed file, at least 1/64 of its frames of 16 MiB or more (the bound dicom-rs's
/// decoders apply to each frame).
pub fn pixels_fit(slices: &[&SliceHeader]) -> Result<(), ReadError> {
    // Per file, in slice order (so the file named does not depend on hashing).
    let mut declared: Vec<(&Path, u64, bool)> = Vec::new();
    let mut at: std::collections::HashMap<&Path, usize> = Default::default();
    for s in slices {
        let native = NATIVE_SYNTAXES.contains(&s.transfer_syntax.as_str());
        let bytes = u64::from(s.rows) * u64::from(s.columns) * u64::from(s.bits_allocated.max(1)).div_ceil(8);
        let needed = match native {
            true => bytes,
            false if bytes >= LARGE_FRAME => bytes / MOST_COMPRESSION,
            false => 0,
        };
        let k = *at.entry(s.path.as_path()).or_insert_with(|| {
            declared.push((s.path.as_path(), 0, native));
            declared.len() - 1
        });
        declared[k].1 += needed;
    }
    for (path, bytes, native) in declared.into_iter().filter(|d| d.1 > 0) {
        let found = std::fs::metadata(path)
            .map_err(|source| ReadError::ReadFile { path: path.to_path_buf(), source })?
            .len();
        if found < bytes {
            let detail = if native {
                format!("the file is truncated: it holds {found} bytes in all, fewer than the {bytes} bytes of pixels its header declares")
            } else {
                format!(
                    "its compressed frames declare {} bytes of pixels, more than {MOST_COMPRESSION} times the {found} bytes of the file",
                    bytes * MOST_COMPRESSION
                )
            };
            return Err(ReadError::DicomMismatch { path: path.to_path_buf(), detail });
        }
    }
    Ok(())
}

const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

/// JPEG 2000 (lossless only, lossy; and their Part 2 multi-component forms).
const JPEG_2000: [&str; 4] =
    ["1.2.840.10008.1.2.4.90", "1.2.840.10008.1.2.4.91", "1.2.840.10008.1.2.4.92", "1.2.840.10008.1.2.4.93"];

/// Frame `frame` of `obj`, in `syntax`, is one dicom-rs's decoder handles: an RLE frame
/// well formed (`rle.rs`), a JPEG 2000 frame of the declared image (`j2k.rs`).
pub fn frame(obj: &dicom_object::DefaultDicomObject, syntax: &str, frame: u32) -> Result<(), String> {
    if syntax == RLE_LOSSLESS {
        check_rle(obj, frame)
    } else if JPEG_2000.contains(&syntax) || HTJ2K.contains(&syntax) {
        check_j2k(obj, frame)
    } else {
        Ok(())
    }
}

/// A JPEG 2000 frame must describe the image the header declares before dicom-rs's
/// adapter sees it (`j2k.rs`).
fn check_j2k(obj: &dicom_object::DefaultDicomObject, frame: u32) -> Result<(), String> {
    use dicom_encoding::adapters::PixelDataObject;
    let (Some(rows), Some(columns), Some(data)) = (obj.rows(), obj.cols(), obj.frame_pixel_data(frame))
    else {
        return Ok(()); // dicom-rs says what is missing
    };
    super::j2k::check_frame(&data, rows, columns, obj.samples_per_pixel().unwrap_or(1))
}

/// An RLE frame must be well formed before dicom-rs's decoder sees it (`rle.rs`).
fn check_rle(obj: &dicom_object::DefaultDicomObject, frame: u32) -> Result<(), String> {
    use dicom_encoding::adapters::PixelDataObject;
    let (Some(rows), Some(columns), Some(fragment)) = (obj.rows(), obj.cols(), obj.fragment(frame as usize))
    else {
        return Ok(()); // dicom-rs says what is missing
    };
    let samples = usize::from(obj.samples_per_pixel().unwrap_or(1));
    let bytes = usize::from(obj.bits_allocated().unwrap_or(16)).div_ceil(8);
    super::rle::check_frame(&fragment, rows, columns, samples * bytes)
}

/// High-throughput JPEG 2000 (lossless, RPCL lossless, lossy).
pub const HTJ2K: [&str; 3] =
    ["1.2.840.10008.1.2.4.201", "1.2.840.10008.1.2.4.202", "1.2.840.10008.1.2.4.203"];

/// Whether mcube can decode pixel data in this transfer syntax at all.
pub fn can_decode(uid: &str) -> bool {
    use dicom_encoding::TransferSyntaxIndex;
    dicom_transfer_syntax_registry::TransferSyntaxRegistry.get(uid).is_some_and(|ts| ts.can_decode_all())
}
