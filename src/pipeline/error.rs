//! The errors of a pipeline run. They carry typed data (the path, the value found, the range
//! expected) and name no command-line flag: the caller words the advice.

use crate::io::short_number as short;
use crate::io::{ReadError, WriteError};
use crate::mc33;
use std::path::PathBuf;

/// Errors of a pipeline run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading the input failed.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Writing the output file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// Extraction failed.
    #[error(transparent)]
    Extract(#[from] mc33::Error),
    /// Writing to the output stream failed.
    #[error("cannot write the mesh to the output stream after {written} bytes")]
    Stream {
        /// Bytes the stream had taken.
        written: u64,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Writing the report file failed.
    #[error("cannot write the report")]
    Report(#[source] WriteError),
    /// The label-names file could not be read.
    #[error("cannot read the label names")]
    LabelNames(#[source] ReadError),
    /// Writing the report to its stream failed.
    #[error("cannot write the report to its stream")]
    ReportStream(#[source] std::io::Error),
    /// A raw input without its layout.
    #[error("{path} is read as raw, but its layout (dimensions, sample type, spacing) is missing")]
    MissingRawLayout {
        /// The input.
        path: PathBuf,
    },
    /// The volume is not a label map.
    #[error("{path} is not a label map")]
    LabelMap {
        /// The input.
        path: PathBuf,
        /// What was found.
        #[source]
        source: crate::volume::Error,
    },
    /// A label map whose samples are all 0.
    #[error("{path} holds no label: every sample is 0 (the background)")]
    NoLabels {
        /// The input.
        path: PathBuf,
    },
    /// A label asked for that the map does not hold.
    #[error("label {label} is not in the volume; it holds: {present}")]
    LabelNotFound {
        /// The label asked for.
        label: i64,
        /// The labels present.
        present: String,
    },
    /// The output folder could not be made.
    #[error("cannot create the output folder {path}")]
    CreateFolder {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A label run whose output is not a folder or a file of a format that keeps parts apart,
    /// or a folder output without labels.
    #[error("{}", if *labels { "a label run writes one mesh per label into a folder, or every label as a part of one 3MF, PLY, OBJ or GLB file, and its output is neither" } else { "one mesh goes to a file, a stream or an estimate, not a folder (folders hold label meshes)" })]
    OutputKind {
        /// Whether the settings asked for a label run.
        labels: bool,
    },
    /// Slice-stack options for an input that is not a stack.
    #[error("{path} is not a slice stack (a folder of PNG, TIFF or raw slices, or a multi-page TIFF), so a slice spacing or a raw slice layout does not apply to it")]
    NotAStack {
        /// The input.
        path: PathBuf,
    },
    /// DICOM options for an input that is not DICOM.
    #[error("{path} is not DICOM, so a series choice or a gap allowance does not apply to it")]
    NotDicom {
        /// The input.
        path: PathBuf,
    },
    /// The iso value lies outside the data.
    #[error(
        "no surface at iso {}: values span {} to {}; choose an iso from {} up to (not including) {}{}",
        short(*iso), short(*min), short(*max), short(*min), short(*max),
        if self.looks_like_ct() { " (about 300 for bone and -500 for skin on CT)" } else { "" }
    )]
    IsoOutOfRange {
        /// The iso asked for.
        iso: f64,
        /// Smallest value.
        min: f64,
        /// Largest value.
        max: f64,
    },
    /// Every sample has the same value.
    #[error("every sample is {}, so there is no surface to extract", short(*value))]
    ConstantVolume {
        /// The value.
        value: f64,
    },
    /// Every sample is NaN.
    #[error("{path} has no finite samples (all are NaN)")]
    NoValues {
        /// The input.
        path: PathBuf,
    },
    /// The mesh failed the validation gate under `strict` (from the step functions; `run`
    /// returns a refused outcome instead).
    #[error("the mesh failed the validation gate after {after} ({}); no output was kept", defects.join(", "))]
    GateFailed {
        /// The stage whose output failed ("extraction", "smoothing", ...).
        after: &'static str,
        /// What was found ("3 boundary edges").
        defects: Vec<String>,
    },
    /// The output names the input file.
    #[error("the output {path} is the input file; writing it would destroy the input")]
    OutputIsInput {
        /// The output.
        path: PathBuf,
    },
    /// Two outputs name the same file.
    #[error("the {} and the {} would both be written to {path}", outputs[0], outputs[1])]
    SameOutput {
        /// The file.
        path: PathBuf,
        /// The two outputs: "mesh", "report", "preview".
        outputs: [&'static str; 2],
    },
    /// Writing the preview picture failed.
    #[error("cannot write the preview picture")]
    Preview(#[source] WriteError),
    /// A preview asked of an estimate, which makes no mesh to draw.
    #[error("an estimate writes nothing, so it draws no preview picture")]
    PreviewOfEstimate,
    /// More labels than the limit: likely an intensity image read as a label map.
    #[error(
        "{path} holds {count} labels, more than the limit of {limit}{}",
        if *negative { "; its values are signed and go below 0, so it looks like an intensity image, not a label map" } else { "" }
    )]
    TooManyLabels {
        /// The input.
        path: PathBuf,
        /// Labels found (other than 0).
        count: usize,
        /// The limit.
        limit: usize,
        /// The map has negative values.
        negative: bool,
    },
    /// The run was asked to stop (`crate::io::request_stop`).
    #[error("stopped on request (a signal) before it ended")]
    Interrupted,
    /// Smoothing a streamed mesh met what it cannot do as the whole mesh would.
    #[error("cannot smooth the streamed mesh of {path} as the whole mesh would be smoothed: {reason}")]
    StreamedSmoothing {
        /// The input.
        path: PathBuf,
        /// What stood in the way.
        reason: crate::mesh::BandError,
    },
    /// A label map over the memory limit whose meshes cannot be made from its windows: one
    /// file of parts, a folder in a format without a chunk writer (3MF), or a run with a
    /// preview picture is made from the map held whole.
    #[error("{path} needs {} for its samples, more than the memory limit of {}, and {} is made from the whole map", crate::io::describe_bytes(*bytes), crate::io::describe_bytes(*limit), whole.what())]
    LabelsOverMemoryLimit {
        /// The label map.
        path: PathBuf,
        /// Bytes its samples take.
        bytes: u64,
        /// The memory limit.
        limit: u64,
        /// What needs the whole map.
        whole: WholeMap,
    },
    /// A colour asked for an output that holds none.
    #[error("{what} holds no colour, and a colour was asked for")]
    ColourNotStored {
        /// The output: a format's name, or a folder of label files.
        what: &'static str,
    },
    /// The surface came out empty.
    #[error("the surface at iso {} is empty", short(*iso))]
    EmptySurface {
        /// The iso value.
        iso: f64,
    },
}

/// What makes a label run read its map whole (`Error::LabelsOverMemoryLimit`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum WholeMap {
    /// The output is one file of every label.
    OneFile,
    /// The output is a folder in a format written only whole (3MF, GLB).
    Format,
    /// A preview picture is drawn of the labels.
    Preview,
}

impl WholeMap {
    /// What is made from the whole map, as the error says it.
    fn what(self) -> &'static str {
        match self {
            WholeMap::OneFile => "one file of its labels",
            WholeMap::Format => "a folder of its labels in this format",
            WholeMap::Preview => "the preview picture of its labels",
        }
    }
}

/// `error` and its causes on one line, each after ": " (the report's `error.message`).
pub fn message(error: &dyn std::error::Error) -> String {
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        line += &format!(": {c}");
        cause = c.source();
    }
    line
}

impl Error {
    /// For `IsoOutOfRange`: whether the values span what a CT in HU does (so bone and skin
    /// values are worth suggesting).
    fn looks_like_ct(&self) -> bool {
        matches!(self, Error::IsoOutOfRange { min, max, .. } if *min < -500.0 && *max > 500.0)
    }
}

/// A band's error, the input not named yet (`Error::named` names it).
impl From<crate::mesh::BandError> for Error {
    fn from(reason: crate::mesh::BandError) -> Error {
        Error::StreamedSmoothing { path: PathBuf::new(), reason }
    }
}

impl Error {
    /// The error with `path` as the input it names, where it names none yet.
    pub(crate) fn named(self, path: &std::path::Path) -> Error {
        match self {
            Error::StreamedSmoothing { reason, .. } => {
                Error::StreamedSmoothing { path: path.to_path_buf(), reason }
            }
            e => e,
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn errors_are_send_sync_static() {
        fn check<T: Send + Sync + 'static>() {}
        check::<super::Error>();
        check::<crate::io::ReadError>();
        check::<crate::io::WriteError>();
    }
}
