//! The library's front door: everything the `mcube` command does, for one job at a time.
//!
//! `run(&Settings, Job, &dyn Observer)` loads the input, extracts the isosurface (or one
//! mesh per label), runs the print-preparation stages, checks and writes the mesh, draws
//! the preview picture, writes the JSON report, and returns the `Outcome`: everything the command prints and the report
//! records. `Settings` is what a batch shares; a `Job` is one input and its outputs. A Rust
//! caller can also use the steps on their own (`load`, `extract`, `prepare`,
//! `check_and_write`).
//!
//! Values are typed here and errors carry data: flag names, the terminal, exit codes and the
//! advice that names a flag belong to the caller (`cli`).

pub mod batch;
mod check;
mod error;
mod job;
mod joint;
mod labels;
mod labels_stream;
mod load;
mod outcome;
mod peak;
mod prepare;
mod preview;
pub mod report;
mod run;
mod settings;
mod status;
mod streamed;
mod surface;

pub use check::{check_and_write, Destination};
pub use error::{message, Error, WholeMap};
pub use job::{Job, Output, PreviewTarget, Target};
pub use joint::JointRecord;
pub use labels::{mesh_labels, LabelResult, LabelsOut, LabelsSummary};
pub use load::load;
pub(crate) use outcome::Known;
pub use outcome::{
    Accuracy, DicomInfo, Estimate, InputInfo, MeshOutcome, Outcome, Refusal, StageKind, StageRecord,
    Streamed, Summary, Timings, WrittenPart,
};
pub use peak::PeakEstimate;
pub use prepare::prepare;
pub use preview::PreviewInfo;
pub use run::run;
pub use settings::{Decimation, LabelSelection, Prep, Settings, DEFAULT_MAX_LABELS};
pub use status::Status;
pub use surface::{extract, field_normals, normals_for};

/// Receives what a run is doing; every method has a no-op default. Called from worker
/// threads too (label runs), hence `Sync`.
pub trait Observer: Sync {
    /// A stage starts ("scan", "decode", "load", "extract", "components", "smooth",
    /// "decimate", "write"; for label maps "labels", then "mesh"; "preview" last when a
    /// picture is drawn).
    fn stage(&self, _name: &str) {}
    /// The stage advanced to `done` of `total` (files scanned, slices decoded, cell layers
    /// extracted, smoothing iterations, triangles removed by decimation, MiB written,
    /// labels meshed).
    fn advance(&self, _done: usize, _total: usize) {}
    /// A print-preparation stage ended (single-mesh runs), with what it did.
    fn stage_done(&self, _record: &StageRecord) {}
    /// A window of a streamed volume was read: `read` of the `total` bytes of samples
    /// (each slice counted once), and the triangles made so far when the mesh is handed
    /// out window by window (`None` when it is held whole).
    fn streamed(&self, _read: u64, _total: u64, _triangles: Option<u64>) {}
    /// A pass over the copy of a streamed mesh (component selection's, smoothing's and
    /// decimation's, in the stage running) has read `done` of its `total` triangles.
    fn replayed(&self, _done: u64, _total: u64) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}
