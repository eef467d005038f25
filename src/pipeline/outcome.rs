//! What a run returns: what was read, what each stage did and measured, the check's
//! findings and verdict, what was written (or would be: the estimate), and the times. The
//! command prints from it and the JSON report is built from it; nothing is printed here.

use crate::io::{SizeEstimate, StackInfo};
use crate::mesh::{self, check, Mesh};
use crate::volume::{SampleType, Volume};
use std::time::Duration;

use super::labels::LabelsSummary;
use super::peak::PeakEstimate;

/// What was known when a run failed, for its report.
#[derive(Default)]
pub(crate) struct Known {
    /// What was read, once loading ended.
    pub(crate) input: Option<InputInfo>,
    /// Samples per axis, sample type, spacing (mm), once loaded.
    pub(crate) volume: Option<([usize; 3], &'static str, [f64; 3])>,
    /// The value range, once extraction checked it.
    pub(crate) value_range: Option<(f64, f64)>,
    /// Triangles and vertices of the mesh after the last stage that ended.
    pub(crate) mesh: Option<(usize, usize)>,
}

/// What `run` did with a job.
// One is made per job and matched at once, so boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
#[non_exhaustive]
pub enum Outcome {
    /// One isosurface.
    Mesh(MeshOutcome),
    /// One mesh per label of a label map.
    Labels(LabelsSummary),
}

impl Outcome {
    /// `CheckFailed` when a mesh failed its check (written for inspection, or refused under
    /// `strict`), else `Ok`.
    pub fn status(&self) -> super::Status {
        let failed = match self {
            Outcome::Mesh(m) => m.refused.is_some() || !m.summary.defects.is_empty(),
            Outcome::Labels(l) => {
                !l.refused.is_empty() || l.labels.iter().any(|r| !r.summary.defects.is_empty())
            }
        };
        if failed {
            super::Status::CheckFailed
        } else {
            super::Status::Ok
        }
    }
}

/// The outcome of a single-mesh run.
#[derive(Clone, Debug)]
pub struct MeshOutcome {
    /// Counts, measures, stages, the check and the times.
    pub summary: Summary,
    /// Set when `strict` refused the mesh (no file was kept; a stream may hold what was sent
    /// before the check ended).
    pub refused: Option<Refusal>,
    /// For an `Output::Estimate` job: the size of the file each format would write and the
    /// peak memory the run would take.
    pub estimate: Option<Estimate>,
    /// The preview picture, when the job asked for one.
    pub preview: Option<super::PreviewInfo>,
}

/// What an `Output::Estimate` job found.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// The size of the file each format would write, in the order of `io::FORMATS`.
    pub sizes: Vec<SizeEstimate>,
    /// The peak memory of the run, read whole and streamed.
    pub peak: PeakEstimate,
}

/// Why the validation gate refused a mesh under `strict`.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// The stage whose output failed: "extraction", "component selection", "smoothing" or
    /// "decimation".
    pub after: &'static str,
    /// What was found ("3 boundary edges").
    pub defects: Vec<String>,
}

/// What a run produced and measured.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Samples per axis.
    pub dims: [usize; 3],
    /// Sample type of the input.
    pub sample_type: &'static str,
    /// Spacing in mm.
    pub spacing_mm: [f64; 3],
    /// Physical value range of the input.
    pub value_range: (f64, f64),
    /// Iso value.
    pub iso: f64,
    /// Triangles in the mesh (after print preparation, if any).
    pub triangle_count: usize,
    /// Vertices in the mesh.
    pub vertex_count: usize,
    /// Triangles and vertices as extracted, before print preparation.
    pub extracted: (usize, usize),
    /// Surface area (mm^2, or voxel units in the voxel frame).
    pub area: f64,
    /// Enclosed volume (mm^3, or voxel units in the voxel frame).
    pub volume: f64,
    /// The invariant checker's findings, when checking was on.
    pub findings: Option<check::Findings>,
    /// The triangles that cross each other (`mesh::self_intersections`), when
    /// `Settings::check_intersections` asked.
    pub intersections: Option<mesh::Intersections>,
    /// What was read.
    pub input: InputInfo,
    /// Bytes of mesh written.
    pub bytes_written: u64,
    /// What the validation gate found ("3 boundary edges"); empty when it passed or did
    /// not run.
    pub defects: Vec<String>,
    /// With `center`, the bounding-box centre (in the output frame) subtracted from every
    /// written position.
    pub center_offset: Option<[f32; 3]>,
    /// Smallest and largest written coordinate per axis, in the output frame (after the
    /// centring); `None` for an empty mesh, and until measured (`run` measures it for the
    /// report and for every label).
    pub bounding_box: Option<([f32; 3], [f32; 3])>,
    /// Connected components with their measures and genus (filled when a report is
    /// written).
    pub components: Vec<mesh::Component>,
    /// Time spent per stage.
    pub timings: Timings,
    /// What each print-preparation stage did, in order.
    pub prep: Vec<StageRecord>,
    /// The parts the file holds apart, largest first: the parts kept by `keep_largest` of
    /// more than one, in a format that stores parts; empty when the mesh went as one.
    pub parts: Vec<WrittenPart>,
}

/// One part of a file that holds a mesh's parts apart (`Summary::parts`).
#[derive(Clone, Debug, PartialEq)]
pub struct WrittenPart {
    /// Its name in the file ("part 1", ...).
    pub name: String,
    /// Its colour in the file.
    pub colour: Option<crate::io::Rgba>,
    /// Its triangles.
    pub triangles: usize,
    /// Its vertices.
    pub vertices: usize,
    /// Its enclosed volume (mm^3, or voxel units in the voxel frame).
    pub volume: f64,
}

impl Summary {
    /// The summary of `mesh` as extracted from `volume` (values spanning `value_range`) at
    /// `iso`: its counts, area and volume; nothing checked, written or timed yet.
    pub(crate) fn of_extracted(volume: &Volume, mesh: &Mesh, value_range: (f64, f64), iso: f64) -> Summary {
        let shape = (volume.dims(), volume.samples().sample_type(), volume.spacing_mm());
        Summary::of_mesh(shape, mesh, value_range, iso)
    }

    /// As `of_extracted`, for a volume of `(dims, sample type, spacing)` that is not held.
    pub(crate) fn of_mesh(
        (dims, sample_type, spacing_mm): ([usize; 3], SampleType, [f64; 3]),
        mesh: &Mesh,
        value_range: (f64, f64),
        iso: f64,
    ) -> Summary {
        let (area, enclosed) = mesh::area_and_volume(mesh);
        Summary {
            dims,
            sample_type: sample_type.name(),
            spacing_mm,
            value_range,
            iso,
            triangle_count: mesh.triangle_count(),
            vertex_count: mesh.vertex_count(),
            extracted: (mesh.triangle_count(), mesh.vertex_count()),
            area,
            volume: enclosed,
            findings: None,
            intersections: None,
            center_offset: None,
            bounding_box: None,
            components: Vec::new(),
            input: InputInfo::default(),
            bytes_written: 0,
            defects: Vec::new(),
            timings: Timings::default(),
            prep: Vec::new(),
            parts: Vec::new(),
        }
    }
}

/// How far a stage's output is from the surface before smoothing (after component
/// selection): volume and area change in percent, and the deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Accuracy {
    /// Enclosed volume change, percent of the reference volume.
    pub volume_change_pct: f64,
    /// Area change, percent of the reference area.
    pub area_change_pct: f64,
    /// Distance from the output's vertices and centroids to the reference surface.
    pub deviation: mesh::Deviation,
}

/// One print-preparation stage.
#[derive(Clone, Debug)]
pub struct StageRecord {
    /// Time it took, gate included.
    pub seconds: f64,
    /// Triangles before and after.
    pub triangles: (usize, usize),
    /// What the validation gate found on its output.
    pub defects: Vec<String>,
    /// The stage and its own findings.
    pub kind: StageKind,
}

/// What a stage was and found.
#[derive(Clone, Debug)]
pub enum StageKind {
    /// Component selection: every component with its verdict.
    Components(Vec<mesh::Selected>),
    /// Smoothing.
    Smooth {
        /// The filter.
        options: mesh::SmoothOptions,
        /// What it did.
        stats: mesh::SmoothStats,
        /// Against the unsmoothed surface.
        accuracy: Accuracy,
    },
    /// Decimation.
    Decimate {
        /// The triangle count it aimed at (0: none).
        target_triangles: usize,
        /// The error budget, mm.
        max_error_mm: Option<f64>,
        /// What it did.
        stats: mesh::DecimateStats,
        /// Against the unsmoothed surface.
        accuracy: Accuracy,
        /// Against the surface decimation started from (what the budget bounds).
        from_input: mesh::Deviation,
    },
}

impl StageKind {
    /// "components", "smooth", "decimate".
    pub fn name(&self) -> &'static str {
        match self {
            StageKind::Components(_) => "components",
            StageKind::Smooth { .. } => "smooth",
            StageKind::Decimate { .. } => "decimate",
        }
    }

    /// How the gate names the stage: "component selection", "smoothing", "decimation".
    pub fn describe(&self) -> &'static str {
        match self {
            StageKind::Components(_) => "component selection",
            StageKind::Smooth { .. } => "smoothing",
            StageKind::Decimate { .. } => "decimation",
        }
    }
}

/// Wall time per stage.
#[derive(Clone, Debug, Default)]
pub struct Timings {
    /// Reading the input.
    pub load: Duration,
    /// Extracting the surface.
    pub extract: Duration,
    /// Checking the mesh as written.
    pub check: Duration,
    /// Looking for self-intersections (on the checker's thread, after the check).
    pub intersections: Duration,
    /// Writing the output.
    pub write: Duration,
}

/// What was read, for the report.
#[derive(Clone, Debug, Default)]
pub struct InputInfo {
    /// The input as given.
    pub path: std::path::PathBuf,
    /// "DICOM", "NIfTI-1", "NIfTI-2", "NRRD", "MetaImage", "raw" or "stack".
    pub format: &'static str,
    /// For a slice stack, what it was made of.
    pub stack: Option<StackInfo>,
    /// The geometry keeps one origin per slice (tilted or unevenly spaced stack).
    pub per_slice_geometry: bool,
    /// For DICOM, the series chosen and what else was there.
    pub dicom: Option<DicomInfo>,
    /// For a volume read in windows of planes instead of whole: how.
    pub streamed: Option<Streamed>,
}

/// How a volume was streamed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Streamed {
    /// Planes per window at most (consecutive windows share one).
    pub window_planes: usize,
    /// Windows read.
    pub windows: usize,
    /// Whether the mesh went to the output (checked and measured) window by window as it
    /// was made, instead of being held whole.
    pub mesh_streamed: bool,
}

/// The DICOM series read and the rest of the folder.
#[derive(Clone, Debug, Default)]
pub struct DicomInfo {
    /// The candidate's label (the series choice accepts it).
    pub label: String,
    /// SeriesInstanceUID.
    pub series_uid: String,
    /// SeriesNumber.
    pub series_number: Option<i64>,
    /// Modality.
    pub modality: String,
    /// SeriesDescription.
    pub description: String,
    /// Slices in the candidate (before dropping identical repeats).
    pub slices: usize,
    /// Gantry tilt from the positions, degrees.
    pub tilt_deg: f64,
    /// Smallest, median and largest slice step, mm.
    pub step_mm: Option<(f64, f64, f64)>,
    /// Steps longer than about twice their neighbours (meshed across when gaps are allowed).
    pub gaps: usize,
    /// Transfer syntax names.
    pub transfer_syntaxes: Vec<String>,
    /// Labels of the other candidates.
    pub others: Vec<String>,
    /// Files skipped, by reason.
    pub skipped: Vec<(String, usize)>,
}

/// `sizes` of a mesh of these counts, with what its colour adds to each format when the
/// settings give one (`io::add_colour`).
pub(super) fn coloured(
    settings: &super::Settings,
    mut sizes: Vec<SizeEstimate>,
    vertices: usize,
    triangles: usize,
) -> Vec<SizeEstimate> {
    // Parts written apart (`check::keeps_parts`) are counted as one part of the first
    // part's colour: their names and groups are not, and their number is not known.
    let parts = super::check::keeps_parts(settings);
    let colour = settings.colour.or_else(|| parts.then(|| crate::io::palette(1)));
    if let Some(colour) = colour {
        crate::io::add_colour(&mut sizes, colour, vertices as u64, triangles as u64, settings.normals);
    }
    for s in sizes.iter_mut().filter(|s| parts && s.format.stores_parts()) {
        s.exact = false;
    }
    sizes
}
