//! The class of a run's outcome, one per thing a batch script does next: go on, fix the
//! command line, skip the input, look at the mesh, fix the output, accept that the scan
//! lacks the structure, or stop. The command turns each into its exit code
//! (docs/reliability.md, "The run contract"); the report names it (`status`,
//! `error.kind`). Every `Error` has exactly one.

use super::Error;

/// What became of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// The mesh was written and passed its check (or checking was off).
    Ok,
    /// The request itself is wrong or incomplete: options that do not fit each other or
    /// the input's format, the same file named twice, a raw input without its layout.
    Usage,
    /// The input cannot be read or understood, or does not hold what was asked for.
    Input,
    /// The mesh failed its check (written for inspection, or refused under `strict`).
    CheckFailed,
    /// The mesh or the report cannot be written.
    Output,
    /// There is no surface at this iso (or no label in a label map).
    NoSurface,
    /// The caller asked the run to stop (`crate::io::request_stop`, from a signal handler).
    Interrupted,
}

impl Status {
    /// The name the report gives it: "ok", "usage", "input", "check failed", "output",
    /// "no surface", "interrupted".
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Usage => "usage",
            Status::Input => "input",
            Status::CheckFailed => "check failed",
            Status::Output => "output",
            Status::NoSurface => "no surface",
            Status::Interrupted => "interrupted",
        }
    }
}

impl Status {
    /// The command's exit code for this class (docs/reliability.md, "The run contract"):
    /// 0 ok, 1 input, 2 usage, 3 check failed, 4 output, 5 no surface; `None` for
    /// `Interrupted`, whose code is 128 plus the number of the signal that stopped the run.
    pub fn exit_code(self) -> Option<u8> {
        match self {
            Status::Ok => Some(0),
            Status::Input => Some(1),
            Status::Usage => Some(2),
            Status::CheckFailed => Some(3),
            Status::Output => Some(4),
            Status::NoSurface => Some(5),
            Status::Interrupted => None,
        }
    }
}

impl Error {
    /// The class of outcome this error is.
    pub fn status(&self) -> Status {
        use Error as E;
        match self {
            E::Read(_) | E::LabelNames(_) | E::LabelMap { .. } | E::LabelNotFound { .. } => Status::Input,
            E::NoValues { .. } | E::TooManyLabels { .. } => Status::Input,
            // Extraction fails only when the mesh outgrows what its indices address: the
            // input is too large for one mesh.
            E::Extract(_) => Status::Input,
            E::Write(_)
            | E::Stream { .. }
            | E::Report(_)
            | E::ReportStream(_)
            | E::CreateFolder { .. }
            | E::Preview(_) => Status::Output,
            E::MissingRawLayout { .. } | E::OutputKind { .. } | E::NotAStack { .. } | E::NotDicom { .. } => {
                Status::Usage
            }
            E::OutputIsInput { .. } | E::SameOutput { .. } | E::StreamedSmoothing { .. } => Status::Usage,
            E::LabelsOverMemoryLimit { .. } | E::ColourNotStored { .. } | E::PreviewOfEstimate => {
                Status::Usage
            }
            E::IsoOutOfRange { .. }
            | E::ConstantVolume { .. }
            | E::EmptySurface { .. }
            | E::NoLabels { .. } => Status::NoSurface,
            E::GateFailed { .. } => Status::CheckFailed,
            E::Interrupted => Status::Interrupted,
        }
    }
}
