//! One input and where its results go: the mesh (a file, a stream, a folder of label
//! meshes, or only a size estimate) and the JSON report. A batch makes one `Job` per input
//! and runs each with the same `Settings`.

use std::path::PathBuf;

/// One run's input and outputs.
pub struct Job {
    /// The input: a file, a folder (DICOM series, slice stack) or a wildcard pattern.
    pub input: PathBuf,
    /// Where the mesh goes.
    pub output: Output,
    /// Where the JSON report goes (docs/report.md); `None` writes none.
    pub report: Option<Target>,
    /// The command line that asked for the run, recorded in the report.
    pub command_line: Vec<String>,
    /// The input folder's DICOM scan, when the caller has made it (a batch's discovery has
    /// read every header): the run uses it instead of reading the headers again. It must
    /// be what `io::dicom::scan(input)` gives.
    pub scanned: Option<std::sync::Arc<crate::io::dicom::Scan>>,
    /// The preview picture to draw of the mesh (or of every label's), `None` for none.
    pub preview: Option<PreviewTarget>,
}

/// Where a preview picture goes and how large it is (`render::Preview`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PreviewTarget {
    /// The PNG file, written through a temporary file renamed into place.
    pub path: PathBuf,
    /// Width and height in pixels (brought into `render::MIN_SIZE` ..= `render::MAX_SIZE`).
    pub size: (usize, usize),
}

impl Job {
    /// A job that reads `input` and writes its mesh to `output`, with no report.
    pub fn new(input: impl Into<PathBuf>, output: Output) -> Job {
        Job {
            input: input.into(),
            output,
            report: None,
            command_line: Vec::new(),
            scanned: None,
            preview: None,
        }
    }

    /// The same job, drawing a preview picture of `size` pixels (width, height) to the PNG
    /// file `path`.
    pub fn preview(self, path: impl Into<PathBuf>, size: (usize, usize)) -> Job {
        Job { preview: Some(PreviewTarget { path: path.into(), size }), ..self }
    }

    /// The same job, with its report going to `report`.
    pub fn report(self, report: Target) -> Job {
        Job { report: Some(report), ..self }
    }

    /// The same job, recording `command_line` in its report.
    pub fn command_line(self, command_line: Vec<String>) -> Job {
        Job { command_line, ..self }
    }
}

/// Where a job's mesh goes.
pub enum Output {
    /// A file, written through a temporary file renamed into place.
    File(PathBuf),
    /// A stream, such as standard output; it is flushed before the run returns.
    Stream(Box<dyn std::io::Write + Send>),
    /// A folder that receives one file per label (label maps only; created when missing).
    Folder(PathBuf),
    /// Nothing is written: the outcome carries the size each format would have.
    Estimate,
}

impl Output {
    /// A file output.
    pub fn file(path: impl Into<PathBuf>) -> Output {
        Output::File(path.into())
    }

    /// The file a file output names.
    pub(crate) fn file_path(&self) -> Option<&std::path::Path> {
        match self {
            Output::File(p) => Some(p),
            _ => None,
        }
    }
}

/// Where a text output (the report) goes.
pub enum Target {
    /// A file, written through a temporary file renamed into place.
    File(PathBuf),
    /// A stream, such as standard output.
    Stream(Box<dyn std::io::Write + Send>),
}
