//! Advice that names a flag: the library's errors say what was found and expected, and this
//! adds what to type to fix it. Only the command knows its flags, so only it gives this.

use mcube::io::{RawFit, ReadError};
use mcube::mesh::BandError;
use mcube::pipeline::{Error, WholeMap};
use mcube::volume;

/// The advice for `e`, with its leading punctuation, to follow the whole error chain;
/// `None` when there is none to give.
pub fn for_error(e: &Error) -> Option<String> {
    let advice = match e {
        Error::IsoOutOfRange { iso, max, .. } if iso >= max => {
            ", or pass --allow-empty to accept an empty mesh".to_string()
        }
        Error::EmptySurface { .. } => "; pass --allow-empty to accept an empty mesh".to_string(),
        Error::MissingRawLayout { .. } => ": give --dims, --dtype and --spacing".to_string(),
        Error::NotAStack { .. } => {
            "; --spacing and --dims X,Y describe a slice stack (for a raw volume file give --dims X,Y,Z and --dtype)"
                .to_string()
        }
        Error::NotDicom { .. } => "; --series and --allow-gaps apply to DICOM input only".to_string(),
        Error::StreamedSmoothing { reason: BandError::TooFar { .. }, .. } => {
            "; limit it with --smooth-max-mm, or raise --max-memory so the mesh is held whole".to_string()
        }
        Error::StreamedSmoothing { .. } => "; raise --max-memory so the mesh is held whole".to_string(),
        Error::LabelsOverMemoryLimit { whole: WholeMap::OneFile, .. } => {
            "; write a file per label into a folder (-o DIR), which reads the map in windows, or raise --max-memory"
                .to_string()
        }
        Error::LabelsOverMemoryLimit { whole: WholeMap::Format, .. } => {
            "; give --format stl, ply or obj, which read the map in windows, or raise --max-memory".to_string()
        }
        Error::LabelsOverMemoryLimit { .. } => {
            "; leave out --preview, which lets a folder of labels read the map in windows, or raise --max-memory"
                .to_string()
        }
        Error::PreviewOfEstimate => "; leave out --preview or --estimate".to_string(),
        Error::LabelMap { source: volume::Error::NotALabelMap { .. }, .. } => {
            "; mesh it with --iso instead of --labels".to_string()
        }
        Error::Read(read) | Error::LabelNames(read) => return for_read_error(read),
        _ => return None,
    };
    Some(advice)
}

/// The advice for a reader's error.
fn for_read_error(e: &ReadError) -> Option<String> {
    Some(match e {
        ReadError::UnknownFormat { .. } => " (give --dims, --dtype and --spacing)".to_string(),
        ReadError::FrameOutOfRange { frames, .. } => {
            format!("; choose one with --frame-index 0 to {}", frames.saturating_sub(1))
        }
        ReadError::RawSize { fits: Some(RawFit::Dims([x, y, z])), .. } => {
            format!("; the size fits --dims {x},{y},{z}")
        }
        ReadError::RawSize { fits: Some(RawFit::HeaderBytes(n)), .. } => {
            format!("; if the file has a header of {n} bytes, pass --header-bytes {n}")
        }
        ReadError::DicomSeriesNotFound { .. } => "; name one with --series".to_string(),
        ReadError::DicomSeriesAmbiguous { .. } => "; give more of the UID, or the series number".to_string(),
        ReadError::DicomMixedSeries { choices: [a, b], .. } => format!(" (--series {a} or --series {b})"),
        ReadError::DicomGap { .. } => {
            "; pass --allow-gaps to mesh across the gap on the true positions".to_string()
        }
        ReadError::MissingSpacing { .. } => "; give it with --spacing X,Y,Z (mm)".to_string(),
        ReadError::OverMemoryLimit { .. } => {
            "; free memory, or set the limit with --max-memory SIZE (default: the memory available at start)"
                .to_string()
        }
        ReadError::DataOutsideFolder { .. } => {
            "; move the data beside the header, or pass --allow-outside-data if you trust the header"
                .to_string()
        }
        _ => return None,
    })
}

/// Advice for a warning logged under `target` (see `mcube::io::LOG_TARGET_FRAMES`).
pub fn for_log_target(target: &str) -> Option<&'static str> {
    (target == mcube::io::LOG_TARGET_FRAMES).then_some(" (choose another with --frame-index N)")
}
