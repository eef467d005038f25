//! The library's front door: load a volume, extract the isosurface, prepare it for
//! printing, check it, write it.
//!
//! `run(&Config, Destination, &dyn Progress)` is what the `mcube` command does; a Rust caller
//! can use the steps (`load`, `extract`, `prepare`, `check_and_write`) on their own. Values are
//! typed here; flag strings and the terminal belong to `cli`.

use crate::io::{
    self, DicomOptions, Frame, InputFormat, MeshFormat, NiftiOptions, Placement, RawOptions, ReadError,
    StackInfo, StackOptions, WriteError,
};
use crate::mc33::{self, ExtractOptions, Space};
use crate::mesh::{self, check, Mesh};
use crate::volume::Volume;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod labels;
pub use labels::{mesh_labels, run_labels, LabelOptions, LabelResult, LabelsSummary};

/// What to do, fully resolved.
#[derive(Clone, Debug)]
pub struct Config {
    /// The input file.
    pub input: PathBuf,
    /// The input format; `None` detects it from the name and content.
    pub input_format: Option<InputFormat>,
    /// Layout of a raw input (required for raw).
    pub raw: Option<RawOptions>,
    /// Slice-stack options: the spacing, and the layout of raw slices.
    pub stack: StackOptions,
    /// NIfTI options.
    pub nifti: NiftiOptions,
    /// DICOM options.
    pub dicom: DicomOptions,
    /// Iso value in physical units (HU for CT).
    pub iso: f64,
    /// Close objects at the volume border.
    pub cap: bool,
    /// Output frame.
    pub frame: Frame,
    /// Output format.
    pub format: MeshFormat,
    /// Translate the mesh so its bounding box is centred at the origin of the output frame.
    pub center: bool,
    /// Write per-vertex normals from the field's gradient (PLY and OBJ).
    pub normals: bool,
    /// Accept an empty surface (an iso at or above every sample) instead of failing.
    pub allow_empty: bool,
    /// Run the invariant checker on the mesh (closed, manifold, oriented, clean).
    pub check: bool,
    /// Make any defect the checker finds an error (`GateFailed`); a file is then not kept.
    pub strict: bool,
    /// Print preparation: the mesh stages between extraction and writing.
    pub prep: Prep,
}

/// The mesh stages, run in this order: components, smoothing, decimation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prep {
    /// Which components to keep.
    pub select: mesh::SelectOptions,
    /// Smoothing; `None` is off.
    pub smooth: Option<mesh::SmoothOptions>,
    /// Decimation; `None` is off.
    pub decimate: Option<Decimation>,
}

impl Prep {
    /// Whether any stage runs.
    pub fn is_active(&self) -> bool {
        self.select.is_active() || self.smooth.is_some() || self.decimate.is_some()
    }
}

/// How far to decimate: to a fraction or a count of triangles, within an error budget;
/// whichever limit comes first stops it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Decimation {
    /// Keep this fraction of the triangles, in (0, 1].
    pub ratio: Option<f64>,
    /// Keep at most this many triangles.
    pub target_triangles: Option<usize>,
    /// Largest distance (mm) from the surface decimation starts from.
    pub max_error_mm: Option<f64>,
}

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
    #[error("cannot write the mesh to the output stream")]
    Stream(#[source] std::io::Error),
    /// A raw input without its layout.
    #[error("{path} is read as raw but its layout is missing: give --dims, --dtype and --spacing")]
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
    /// Slice-stack options for an input that is not a stack.
    #[error("--spacing and --dims X,Y describe a slice stack (a folder of PNG, TIFF or raw slices, or a multi-page TIFF), and {path} is not one; for a raw volume file give --dims X,Y,Z and --dtype")]
    NotAStack {
        /// The input.
        path: PathBuf,
    },
    /// DICOM options for an input that is not DICOM.
    #[error("--series and --allow-gaps apply to DICOM input, and {path} is not DICOM")]
    NotDicom {
        /// The input.
        path: PathBuf,
    },
    /// The iso value lies outside the data.
    #[error(
        "no surface at iso {iso}: values span {}..={}; choose an iso from {} up to (not including) {}{hint}",
        short(*min), short(*max), short(*min), short(*max)
    )]
    IsoOutOfRange {
        /// The iso asked for.
        iso: f64,
        /// Smallest value.
        min: f64,
        /// Largest value.
        max: f64,
        /// Extra advice.
        hint: &'static str,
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
    /// The mesh failed the validation gate under `strict`.
    #[error("the mesh failed the validation gate after {after} ({}); --strict kept no output", defects.join(", "))]
    GateFailed {
        /// The stage whose output failed ("extraction", "smoothing", ...).
        after: &'static str,
        /// What was found ("3 boundary edges").
        defects: Vec<String>,
    },
    /// The surface came out empty.
    #[error("the surface at iso {iso} is empty; pass --allow-empty to accept an empty mesh")]
    EmptySurface {
        /// The iso value.
        iso: f64,
    },
}

/// A value printed with at most 4 decimals and no trailing zeros.
fn short(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Receives progress; every method has a no-op default.
pub trait Progress: Sync {
    /// A stage starts ("scan", "decode", "load", "extract", "components", "smooth",
    /// "decimate", "write"; for label maps "labels", then "mesh").
    fn stage(&self, _name: &str) {}
    /// The stage advanced to `done` of `total` (files scanned, slices decoded, cell layers
    /// extracted, labels meshed).
    fn advance(&self, _done: usize, _total: usize) {}
}

/// Progress that reports nothing.
pub struct NoProgress;
impl Progress for NoProgress {}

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
    /// The invariant report, when checking was on.
    pub report: Option<check::Report>,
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
    /// Time spent per stage.
    pub timings: Timings,
    /// What each print-preparation stage did, in order.
    pub prep: Vec<StageRecord>,
}

impl Summary {
    /// The summary of `mesh` as extracted from `volume` (values spanning `value_range`) at
    /// `iso`: its counts, area and volume; nothing checked, written or timed yet.
    fn of_extracted(volume: &Volume, mesh: &Mesh, value_range: (f64, f64), iso: f64) -> Summary {
        let (area, enclosed) = mesh::area_and_volume(mesh);
        Summary {
            dims: volume.dims(),
            sample_type: volume.samples().type_name(),
            spacing_mm: volume.spacing_mm(),
            value_range,
            iso,
            triangle_count: mesh.triangle_count(),
            vertex_count: mesh.vertex_count(),
            extracted: (mesh.triangle_count(), mesh.vertex_count()),
            area,
            volume: enclosed,
            report: None,
            center_offset: None,
            input: InputInfo::default(),
            bytes_written: 0,
            defects: Vec::new(),
            timings: Timings::default(),
            prep: Vec::new(),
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

    /// How the gate names the stage in errors: "component selection", ...
    fn describe(&self) -> &'static str {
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
    /// Writing the output.
    pub write: Duration,
}

/// Loads the input volume, and says what it was.
///
/// # Errors
/// `Read` for any reader error; `MissingRawLayout` for raw input without a layout;
/// `NotDicom` for DICOM options on another format.
pub fn load(config: &Config, progress: &dyn Progress) -> Result<(Volume, InputInfo), Error> {
    let format = match config.input_format {
        Some(f) => f,
        None if config.raw.is_some() => InputFormat::Raw,
        None if config.stack.raw.is_some() => InputFormat::Stack,
        None => io::detect_format(&config.input)?,
    };
    if format != InputFormat::Dicom && (config.dicom.series.is_some() || config.dicom.allow_gaps) {
        return Err(Error::NotDicom { path: config.input.clone() });
    }
    if format != InputFormat::Stack && (config.stack.raw.is_some() || config.stack.spacing_mm.is_some()) {
        return Err(Error::NotAStack { path: config.input.clone() });
    }
    let mut info = InputInfo::default();
    let volume = match format {
        InputFormat::Dicom => {
            let (volume, dicom) = load_dicom(config, progress)?;
            info.format = "DICOM";
            info.dicom = Some(dicom);
            volume
        }
        InputFormat::Nifti => {
            let (volume, version) = io::read_nifti_versioned(&config.input, &config.nifti)?;
            info.format = version;
            volume
        }
        InputFormat::Nrrd => {
            info.format = "NRRD";
            io::read_nrrd(&config.input)?
        }
        InputFormat::MetaImage => {
            info.format = "MetaImage";
            io::read_metaimage(&config.input)?
        }
        InputFormat::Raw => {
            let layout =
                config.raw.as_ref().ok_or_else(|| Error::MissingRawLayout { path: config.input.clone() })?;
            info.format = "raw";
            io::read_raw(&config.input, layout)?
        }
        InputFormat::Stack => {
            let (volume, stack) = io::read_stack(&config.input, &config.stack)?;
            log::info!("{}", describe_stack(&stack));
            info.format = "stack";
            info.stack = Some(stack);
            volume
        }
    };
    info.per_slice_geometry = matches!(volume.geometry(), crate::volume::Geometry::Slices { .. });
    Ok((volume, info))
}

/// "raw stack of 113 slices CThead.<n>; skipped: desc.txt".
fn describe_stack(stack: &StackInfo) -> String {
    let pattern = if stack.pattern.is_empty() { String::new() } else { format!(" {}", stack.pattern) };
    let mut line = format!(
        "{} stack of {} slices{pattern}, spacing from {}",
        stack.kind, stack.slices, stack.spacing_source
    );
    if !stack.skipped.is_empty() {
        const SHOWN: usize = 5;
        let mut names = stack.skipped.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
        if stack.skipped.len() > SHOWN {
            names += &format!(" and {} more", stack.skipped.len() - SHOWN);
        }
        line += &format!("; skipped (not slices of the stack): {names}");
    }
    line
}

/// What was read, for the report.
#[derive(Clone, Debug, Default)]
pub struct InputInfo {
    /// "DICOM", "NIfTI-1", "NIfTI-2", "NRRD", "MetaImage", "raw" or "stack".
    pub format: &'static str,
    /// For a slice stack, what it was made of.
    pub stack: Option<StackInfo>,
    /// The geometry keeps one origin per slice (tilted or unevenly spaced stack).
    pub per_slice_geometry: bool,
    /// For DICOM, the series chosen and what else was there.
    pub dicom: Option<DicomInfo>,
}

/// The DICOM series read and the rest of the folder.
#[derive(Clone, Debug, Default)]
pub struct DicomInfo {
    /// The candidate's label (`--series` accepts it).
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
    /// Steps longer than about twice their neighbours (meshed across with --allow-gaps).
    pub gaps: usize,
    /// Transfer syntax names.
    pub transfer_syntaxes: Vec<String>,
    /// Labels of the other candidates.
    pub others: Vec<String>,
    /// Files skipped, by reason.
    pub skipped: Vec<(String, usize)>,
}

/// Scans the DICOM folder, chooses a series (saying which, and what else was there) and
/// reads it.
fn load_dicom(config: &Config, progress: &dyn Progress) -> Result<(Volume, DicomInfo), Error> {
    progress.stage("scan");
    let scan = io::dicom::scan(&config.input, &|done, total| progress.advance(done, total))?;
    let chosen = io::dicom::choose(&scan, config.dicom.series.as_deref())?;
    let c = &scan.candidates[chosen];
    log::info!("{}", describe_choice(&scan, chosen));
    progress.stage("decode");
    let volume =
        io::dicom::read_candidate(c, config.dicom.allow_gaps, &|done, total| progress.advance(done, total))?;
    let stack = c.stack();
    let info = DicomInfo {
        label: c.label.clone(),
        series_uid: c.series_uid.clone(),
        series_number: c.series_number,
        modality: c.modality.clone(),
        description: c.description.clone(),
        slices: c.slices.len(),
        tilt_deg: stack.tilt_deg,
        step_mm: stack.step_stats(),
        gaps: stack.gaps.len(),
        transfer_syntaxes: c.transfer_syntaxes().iter().map(|t| io::dicom::transfer_syntax_name(t)).collect(),
        others: scan.candidates.iter().filter(|o| o.label != c.label).map(|o| o.label.clone()).collect(),
        skipped: scan.skipped.iter().map(|s| (s.reason.describe().to_string(), s.count)).collect(),
    };
    Ok((volume, info))
}

/// "DICOM series 2 (CT, "Head", 28 slices); also there: ...; skipped: ...".
fn describe_choice(scan: &io::dicom::Scan, chosen: usize) -> String {
    let c = &scan.candidates[chosen];
    let name = |c: &io::dicom::Candidate| {
        let desc = if c.description.is_empty() { String::new() } else { format!(" \"{}\"", c.description) };
        let part = c.part.as_deref().map(|p| format!(", {p}")).unwrap_or_default();
        let kind = if c.localizer { ", localizer" } else { "" };
        let n = c.slices.len();
        let slices = if n == 1 { "1 slice".to_string() } else { format!("{n} slices") };
        format!("series {} ({}{desc}, {slices}{part}{kind})", c.label, c.modality)
    };
    let others: Vec<String> =
        scan.candidates.iter().enumerate().filter(|(i, _)| *i != chosen).map(|(_, c)| name(c)).collect();
    let mut line = format!("DICOM {}", name(c));
    if !others.is_empty() {
        line += &format!("; also there: {}", others.join(", "));
    }
    if !scan.skipped.is_empty() {
        line += &format!("; skipped: {}", scan.skipped_summary());
    }
    line
}

/// Extracts and measures the surface of `volume`. The report is filled in by
/// `check_and_write`: drop the volume first (the checker's scratch then reuses its memory).
///
/// # Errors
/// `ConstantVolume`, `NoValues`; `IsoOutOfRange` for an iso below every sample (all would
/// be inside) or, unless `allow_empty`, at or above every sample; `EmptySurface` when the
/// mesh is empty anyway and `allow_empty` is off.
pub fn extract(config: &Config, volume: &Volume, progress: &dyn Progress) -> Result<(Mesh, Summary), Error> {
    let (min, max) = volume.value_range().ok_or_else(|| Error::NoValues { path: config.input.clone() })?;
    if min == max {
        return Err(Error::ConstantVolume { value: min });
    }
    let empty = config.iso >= max;
    if config.iso < min || (empty && !config.allow_empty) {
        let hint = match (min < -500.0 && max > 500.0, empty) {
            (true, true) => {
                " (about 300 for bone and -500 for skin on CT), or pass --allow-empty to accept an empty mesh"
            }
            (true, false) => " (about 300 for bone and -500 for skin on CT)",
            (false, true) => ", or pass --allow-empty to accept an empty mesh",
            (false, false) => "",
        };
        return Err(Error::IsoOutOfRange { iso: config.iso, min, max, hint });
    }
    let mut timings = Timings::default();
    progress.stage("extract");
    let started = Instant::now();
    let space = if config.frame == Frame::Voxel { Space::Index } else { Space::Patient };
    let options = ExtractOptions::new().iso(config.iso).cap(config.cap).space(space);
    let mesh = mc33::extract_with_progress(volume, &options, &|done, total| progress.advance(done, total))?;
    timings.extract = started.elapsed();
    if mesh.is_empty() && !config.allow_empty {
        return Err(Error::EmptySurface { iso: config.iso });
    }
    let mut summary = Summary::of_extracted(volume, &mesh, (min, max), config.iso);
    summary.timings = timings;
    Ok((mesh, summary))
}

/// Unit outward vertex normals of `mesh` (as `extract` made it from `volume`), from the
/// field's gradient, in the internal frame of the positions.
///
/// # Errors
/// `Extract` when the index-space extraction fails.
///
/// # Cost
/// For a patient-space mesh, a second extraction in index space (the same vertices in the
/// same order) and 12 bytes per vertex while it lasts; then 8 central differences per vertex.
pub fn vertex_normals(config: &Config, volume: &Volume, mesh: &Mesh) -> Result<Vec<[f32; 3]>, Error> {
    if config.frame == Frame::Voxel {
        return Ok(mc33::vertex_normals(volume, &mesh.positions, false));
    }
    let options = ExtractOptions::new().iso(config.iso).cap(config.cap).space(Space::Index);
    let index = mc33::extract(volume, &options)?;
    debug_assert_eq!(index.positions.len(), mesh.positions.len());
    Ok(mc33::vertex_normals(volume, &index.positions, true))
}

/// The validation gate on `mesh`: what the checker finds (boundary edges only when
/// capping), plus a negative enclosed volume on a closed mesh (inward normals).
fn gate(config: &Config, report: &check::Report, volume: f64) -> Vec<String> {
    let mut defects = report.defects(config.cap);
    if report.is_closed() && volume < 0.0 {
        defects.push(format!("negative enclosed volume {volume:.3} (inward normals)"));
    }
    defects
}

/// Area and volume change (percent of the reference's) and deviation from the reference.
/// `measured` is the mesh's own (area, volume).
fn accuracy(
    mesh: &Mesh,
    measured: (f64, f64),
    reference: (f64, f64),
    index: &mesh::SurfaceIndex,
) -> Accuracy {
    let (area, volume) = measured;
    let pct = |now: f64, was: f64| if was != 0.0 { 100.0 * (now - was) / was } else { 0.0 };
    Accuracy {
        volume_change_pct: pct(volume, reference.1),
        area_change_pct: pct(area, reference.0),
        deviation: mesh::deviation(mesh, index),
    }
}

/// Runs the print-preparation stages of `config.prep` on `mesh` in their fixed order
/// (components, smoothing, decimation), each followed by the validation gate, and records
/// what each did in `summary.prep`; the mesh's counts and measures in `summary` become
/// those of the result. On a gate error `mesh` is the output of the stage that failed.
///
/// # Errors
/// Under `strict`, `GateFailed` when a stage's output has a defect or smoothing flipped a
/// triangle; without it those are warnings (and recorded).
///
/// # Cost
/// Each stage's own (see `mesh`), plus a validation per stage. With smoothing or
/// decimation, a grid of the unsmoothed surface (about 80 bytes per triangle) for the
/// deviation, and with both a second one of the smoothed surface for the error budget.
pub fn prepare(
    config: &Config,
    mesh: &mut Mesh,
    summary: &mut Summary,
    progress: &dyn Progress,
) -> Result<(), Error> {
    let prep = &config.prep;
    if !prep.is_active() {
        return Ok(());
    }
    // The gate on a stage's output (unless checking is off); its report stands for the
    // final check when this is the last stage.
    let record = |summary: &mut Summary,
                  mesh: &Mesh,
                  (area, volume): (f64, f64),
                  started: Instant,
                  before: usize,
                  kind: StageKind,
                  extra: Vec<String>| {
        let report = config.check.then(|| check::validate(mesh));
        let mut defects = report.as_ref().map_or_else(Vec::new, |r| gate(config, r, volume));
        defects.extend(extra);
        summary.report = report;
        let after = kind.describe();
        summary.prep.push(StageRecord {
            seconds: started.elapsed().as_secs_f64(),
            triangles: (before, mesh.triangle_count()),
            defects: defects.clone(),
            kind,
        });
        summary.triangle_count = mesh.triangle_count();
        summary.vertex_count = mesh.vertex_count();
        summary.area = area;
        summary.volume = volume;
        if defects.is_empty() {
            return Ok(());
        }
        if config.strict {
            return Err(Error::GateFailed { after, defects });
        }
        log::warn!("after {after} the mesh has defects: {}", defects.join(", "));
        Ok(())
    };
    if prep.select.is_active() {
        progress.stage("components");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let (kept, list) = mesh::select_components(mesh, &prep.select);
        *mesh = kept;
        let measured = mesh::area_and_volume(mesh);
        record(summary, mesh, measured, started, before, StageKind::Components(list), Vec::new())?;
    }
    if prep.smooth.is_none() && prep.decimate.is_none() {
        return Ok(());
    }
    let reference = mesh::area_and_volume(mesh);
    let reference_index = mesh::SurfaceIndex::new(mesh);
    let mut smoothed = false;
    if let Some(options) = &prep.smooth {
        progress.stage("smooth");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let stats = mesh::smooth(mesh, options);
        let measured = mesh::area_and_volume(mesh);
        let accuracy = accuracy(mesh, measured, reference, &reference_index);
        let flips = if stats.flipped_triangles > 0 {
            vec![format!("{} triangles flipped by smoothing", stats.flipped_triangles)]
        } else {
            Vec::new()
        };
        record(
            summary,
            mesh,
            measured,
            started,
            before,
            StageKind::Smooth { options: *options, stats, accuracy },
            flips,
        )?;
        smoothed = true;
    }
    if let Some(d) = &prep.decimate {
        progress.stage("decimate");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let by_ratio = d.ratio.map(|r| (before as f64 * r).floor() as usize);
        let target_triangles = match (by_ratio, d.target_triangles) {
            (Some(a), Some(b)) => a.max(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0,
        };
        let input_index = smoothed.then(|| mesh::SurfaceIndex::new(mesh));
        let surface = input_index.as_ref().unwrap_or(&reference_index);
        let options = mesh::DecimateOptions { target_triangles, max_error: d.max_error_mm };
        let (out, stats) = mesh::decimate(mesh, &options, Some(surface));
        *mesh = out;
        let measured = mesh::area_and_volume(mesh);
        let accuracy = accuracy(mesh, measured, reference, &reference_index);
        let from_input = match &input_index {
            Some(index) => mesh::deviation(mesh, index),
            None => accuracy.deviation,
        };
        let kind = StageKind::Decimate {
            target_triangles,
            max_error_mm: d.max_error_mm,
            stats,
            accuracy,
            from_input,
        };
        record(summary, mesh, measured, started, before, kind, Vec::new())?;
    }
    Ok(())
}

/// Where the mesh goes.
pub enum Destination<'a> {
    /// A file, written through a temporary file renamed into place.
    File(&'a Path),
    /// A stream, such as standard output.
    Stream(&'a mut dyn std::io::Write),
}

/// Checks the mesh (when the configuration asks for it) while writing it: the checker runs
/// on a second thread (and the rayon pool) as the writer formats and writes. A report
/// already in `summary.report` (the last mesh stage's gate, from `prepare`, on this same
/// mesh) is used instead of checking again. The report and both times go into `summary`.
///
/// # Errors
/// `Write` for a file, `Stream` for a stream.
pub fn check_and_write(
    config: &Config,
    mesh: &Mesh,
    normals: Option<&[[f32; 3]]>,
    summary: &mut Summary,
    destination: Destination<'_>,
    progress: &dyn Progress,
) -> Result<(), Error> {
    progress.stage("write");
    let prepared = summary.report.take();
    let placement =
        if config.center { Placement::centred(config.frame, mesh) } else { Placement::new(config.frame) };
    let volume = summary.volume;
    let gate = |report: &Option<check::Report>| -> Vec<String> {
        report.as_ref().map_or_else(Vec::new, |r| gate(config, r, volume))
    };
    let (report, check_time, written, write_time) = std::thread::scope(|scope| {
        let checker = scope.spawn(|| {
            let started = Instant::now();
            let report = prepared.or_else(|| config.check.then(|| check::validate(mesh)));
            (report, started.elapsed())
        });
        let started = Instant::now();
        let mut checked = None;
        let mut join = Some(checker);
        let mut data_written = None;
        // Called by the file writer after the data is written, before the rename.
        let mut keep = || {
            data_written = Some(started.elapsed());
            let result = join.take().map(|c| c.join().expect("the mesh checker does not panic"));
            let passes = result.as_ref().is_none_or(|(r, _)| !config.strict || gate(r).is_empty());
            checked = result;
            passes
        };
        let written = match destination {
            Destination::File(path) => {
                io::write_mesh_file(io::MeshOut { mesh, normals }, config.format, &placement, path, &mut keep)
                    .map_err(Error::Write)
            }
            Destination::Stream(out) => {
                io::write_mesh_counted(io::MeshOut { mesh, normals }, config.format, &placement, out)
                    .map_err(Error::Stream)
                    .map(|bytes| io::Written { bytes, kept: true })
            }
        };
        // The time to write the data, not the wait for the checker before the rename.
        let write_time = data_written.unwrap_or_else(|| started.elapsed());
        let (report, check_time) = match (checked, join) {
            (Some(r), _) => r,
            (None, Some(c)) => c.join().expect("the mesh checker does not panic"),
            (None, None) => (None, Duration::ZERO),
        };
        (report, check_time, written, write_time)
    });
    summary.center_offset = config.center.then_some(placement.offset);
    let defects = gate(&report);
    summary.defects = defects.clone();
    summary.report = report;
    summary.timings.check = check_time;
    summary.timings.write = write_time;
    summary.bytes_written = written?.bytes;
    if config.strict && !defects.is_empty() {
        let after = summary.prep.last().map_or("extraction", |r| r.kind.describe());
        return Err(Error::GateFailed { after, defects });
    }
    Ok(())
}

/// The normals to write: from the field's gradient for an extracted mesh, from the mesh
/// (area-weighted) once print preparation has moved or dropped vertices. `None` unless
/// `config.normals`.
///
/// # Errors
/// As `vertex_normals`.
pub fn normals_for(config: &Config, volume: &Volume, mesh: &Mesh) -> Result<Option<Vec<[f32; 3]>>, Error> {
    if !config.normals || config.prep.is_active() {
        return Ok(None);
    }
    vertex_normals(config, volume, mesh).map(Some)
}

/// Loads, extracts, prepares (`config.prep`), checks and writes (the volume is freed before
/// the mesh stages).
///
/// # Errors
/// Any error of the steps.
pub fn run(config: &Config, destination: Destination<'_>, progress: &dyn Progress) -> Result<Summary, Error> {
    progress.stage("load");
    let started = Instant::now();
    let (volume, input) = load(config, progress)?;
    let load_time = started.elapsed();
    let (mesh, mut summary) = extract(config, &volume, progress)?;
    let field_normals = normals_for(config, &volume, &mesh)?;
    drop(volume);
    summary.timings.load = load_time;
    summary.input = input;
    let mut mesh = mesh;
    prepare(config, &mut mesh, &mut summary, progress)?;
    let normals = field_normals
        .or_else(|| (config.normals && config.prep.is_active()).then(|| mesh::vertex_normals(&mesh)));
    check_and_write(config, &mesh, normals.as_deref(), &mut summary, destination, progress)?;
    Ok(summary)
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
