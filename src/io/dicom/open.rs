//! Opening one DICOM file for dicom-rs, after the length scan (`lengths.rs`) has proved
//! its lengths and nesting sound: the header alone (up to the top-level Pixel Data) for
//! the header pass, or the file up to the end of its pixel data for decoding.
//!
//! The bytes the scan read are handed to dicom-rs as the data set, in the transfer syntax
//! the meta group names; the meta group itself is rebuilt from that syntax and the data
//! set's SOP class and instance. That one path also reads what dicom-rs's file reader
//! refuses and mcube must read:
//! - files without a meta group (ACR-NEMA style: no preamble, no "DICM"), in the syntax
//!   the scan inferred (`Opened::inferred`);
//! - files with bytes after the pixel data that are not whole elements (zero padding, a
//!   cut element), which pydicom and dcm2niix read too: nothing after the pixel data is
//!   used (`Opened::damaged_tail` says when such bytes were left out);
//! - files in a transfer syntax dicom-rs does not know: their data set is explicit VR
//!   little endian (PS3.5 A.4), so the header reads and the syntax can be named when its
//!   pixels cannot be decoded.
//!
//! A deflated data set goes to dicom-rs's file reader as is (it inflates it).

use super::lengths::{self, LengthError};
use dicom_encoding::TransferSyntaxIndex;
use dicom_object::meta::FileMetaTableBuilder;
use dicom_object::{DefaultDicomObject, InMemDicomObject, OpenFileOptions};
use dicom_transfer_syntax_registry::TransferSyntaxRegistry;
use std::path::Path;

/// Explicit VR little endian: how a data set in an unknown syntax is read.
const EXPLICIT_LITTLE: &str = "1.2.840.10008.1.2.1";

/// A file dicom-rs parsed.
pub struct Opened {
    /// The object, with a meta group naming the file's transfer syntax.
    pub obj: DefaultDicomObject,
    /// The file has no meta group: its transfer syntax was inferred.
    pub inferred: bool,
    /// Bytes after the pixel data that are not whole elements were left out.
    pub damaged_tail: bool,
}

/// Why a file could not be opened.
#[derive(Debug)]
pub enum OpenError {
    /// The file could not be read.
    Io(std::io::Error),
    /// The length scan refused it (a length beyond the file, nesting too deep).
    Damaged(String),
    /// dicom-rs could not parse it.
    Parse(Box<dicom_object::ReadError>),
}

/// Opens `path`: up to (not including) the top-level Pixel Data with `until_pixels`,
/// else up to the end of the pixel data.
pub fn open(path: &Path, until_pixels: bool) -> Result<Opened, OpenError> {
    let (bytes, layout) = lengths::read_checked(path, until_pixels).map_err(|e| match e {
        LengthError::Io(e) => OpenError::Io(e),
        LengthError::Damaged(why) => OpenError::Damaged(why),
    })?;
    if layout.deflated() {
        let options = OpenFileOptions::new();
        let options =
            if until_pixels { options.read_until(dicom_dictionary_std::tags::PIXEL_DATA) } else { options };
        let obj = options.open_file(path).map_err(|e| OpenError::Parse(Box::new(e)))?;
        return Ok(Opened { obj, inferred: false, damaged_tail: false });
    }
    let end = if until_pixels { layout.pixels_at } else { layout.pixels_end };
    let end = end.unwrap_or(bytes.len()).min(bytes.len());
    let data = bytes.get(layout.data_start..end).unwrap_or_default();
    let registry = TransferSyntaxRegistry;
    let read_as = registry
        .get(&layout.syntax)
        .or_else(|| registry.get(EXPLICIT_LITTLE))
        .expect("the registry knows explicit VR little endian");
    let dataset =
        InMemDicomObject::read_dataset_with_ts(data, read_as).map_err(|e| OpenError::Parse(Box::new(e)))?;
    let obj = dataset
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(layout.syntax.as_str()))
        .map_err(|e| OpenError::Damaged(format!("its SOP class or instance UID cannot be read ({e})")))?;
    Ok(Opened { obj, inferred: !layout.meta, damaged_tail: layout.damaged_tail })
}
