//! The library's front door: load a volume, extract the isosurface, check it, write it.
//!
//! `run(&Config, Destination, &dyn Progress)` is what the `mcube` command does; a Rust caller
//! can use the steps (`load`, `extract`, `check_and_write`) on their own. Values are
//! typed here; flag strings and the terminal belong to `cli`.

use crate::io::{
    self, DicomOptions, Frame, InputFormat, MeshFormat, NiftiOptions, Placement, RawOptions, ReadError,
    WriteError,
};
use crate::mc33::{self, ExtractOptions, Space};
use crate::mesh::{self, check, Mesh};
use crate::volume::Volume;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What to do, fully resolved.
#[derive(Clone, Debug)]
pub struct Config {
    /// The input file.
    pub input: PathBuf,
    /// The input format; `None` detects it from the name and content.
    pub input_format: Option<InputFormat>,
    /// Layout of a raw input (required for raw).
    pub raw: Option<RawOptions>,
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
    /// Accept an empty surface (an iso at or above every sample) instead of failing.
    pub allow_empty: bool,
    /// Run the invariant checker on the mesh (closed, manifold, oriented, clean).
    pub check: bool,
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
    /// A stage starts ("scan", "decode", "load", "extract", "check", "write").
    fn stage(&self, _name: &str) {}
    /// The stage advanced to `done` of `total` (files scanned, slices decoded, cell layers
    /// extracted).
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
    /// Triangles in the mesh.
    pub triangle_count: usize,
    /// Vertices in the mesh.
    pub vertex_count: usize,
    /// Surface area (mm^2, or voxel units in the voxel frame).
    pub area: f64,
    /// Enclosed volume (mm^3, or voxel units in the voxel frame).
    pub volume: f64,
    /// The invariant report, when checking was on.
    pub report: Option<check::Report>,
    /// With `center`, the bounding-box centre (in the output frame) subtracted from every
    /// written position.
    pub center_offset: Option<[f32; 3]>,
    /// Time spent per stage.
    pub timings: Timings,
}

/// Wall time per stage.
#[derive(Clone, Debug, Default)]
pub struct Timings {
    /// Reading the input.
    pub load: Duration,
    /// Extracting the surface.
    pub extract: Duration,
    /// Checking the mesh.
    pub check: Duration,
    /// Writing the output.
    pub write: Duration,
}

/// Loads the input volume.
///
/// # Errors
/// `Read` for any reader error; `MissingRawLayout` for raw input without a layout;
/// `NotDicom` for DICOM options on another format.
pub fn load(config: &Config, progress: &dyn Progress) -> Result<Volume, Error> {
    let format = match config.input_format {
        Some(f) => f,
        None if config.raw.is_some() => InputFormat::Raw,
        None => io::detect_format(&config.input)?,
    };
    if format != InputFormat::Dicom && (config.dicom.series.is_some() || config.dicom.allow_gaps) {
        return Err(Error::NotDicom { path: config.input.clone() });
    }
    match format {
        InputFormat::Dicom => load_dicom(config, progress),
        InputFormat::Nifti => Ok(io::read_nifti(&config.input, &config.nifti)?),
        InputFormat::Raw => {
            let layout =
                config.raw.as_ref().ok_or_else(|| Error::MissingRawLayout { path: config.input.clone() })?;
            Ok(io::read_raw(&config.input, layout)?)
        }
    }
}

/// Scans the DICOM folder, chooses a series (saying which, and what else was there) and
/// reads it.
fn load_dicom(config: &Config, progress: &dyn Progress) -> Result<Volume, Error> {
    progress.stage("scan");
    let scan = io::dicom::scan(&config.input, &|done, total| progress.advance(done, total))?;
    let chosen = io::dicom::choose(&scan, config.dicom.series.as_deref())?;
    let c = &scan.candidates[chosen];
    log::info!("{}", describe_choice(&scan, chosen));
    progress.stage("decode");
    let volume =
        io::dicom::read_candidate(c, config.dicom.allow_gaps, &|done, total| progress.advance(done, total))?;
    Ok(volume)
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
    let (area, enclosed) = mesh::area_and_volume(&mesh);
    let summary = Summary {
        dims: volume.dims(),
        sample_type: volume.samples().type_name(),
        spacing_mm: volume.spacing_mm(),
        value_range: (min, max),
        iso: config.iso,
        triangle_count: mesh.triangle_count(),
        vertex_count: mesh.vertex_count(),
        area,
        volume: enclosed,
        report: None,
        center_offset: None,
        timings,
    };
    Ok((mesh, summary))
}

/// Where the mesh goes.
pub enum Destination<'a> {
    /// A file, written through a temporary file renamed into place.
    File(&'a Path),
    /// A stream, such as standard output.
    Stream(&'a mut dyn std::io::Write),
}

/// Checks the mesh (when the configuration asks for it) while writing it: the checker runs
/// on a second thread (and the rayon pool) as the writer formats and writes. The report
/// and both times go into `summary`.
///
/// # Errors
/// `Write` for a file, `Stream` for a stream.
pub fn check_and_write(
    config: &Config,
    mesh: &Mesh,
    summary: &mut Summary,
    destination: Destination<'_>,
    progress: &dyn Progress,
) -> Result<(), Error> {
    progress.stage("write");
    let placement =
        if config.center { Placement::centred(config.frame, mesh) } else { Placement::new(config.frame) };
    let (report, check_time, written, write_time) = std::thread::scope(|scope| {
        let checker = scope.spawn(|| {
            let started = Instant::now();
            let report = config.check.then(|| check::validate(mesh));
            (report, started.elapsed())
        });
        let started = Instant::now();
        let written = match destination {
            Destination::File(path) => {
                io::write_mesh_file(mesh, config.format, &placement, path).map_err(Error::Write)
            }
            Destination::Stream(out) => {
                io::write_mesh(mesh, config.format, &placement, out).map_err(Error::Stream)
            }
        };
        let write_time = started.elapsed();
        let (report, check_time) = checker.join().expect("the mesh checker does not panic");
        (report, check_time, written, write_time)
    });
    summary.center_offset = config.center.then_some(placement.offset);
    summary.report = report;
    summary.timings.check = check_time;
    summary.timings.write = write_time;
    written
}

/// Loads, extracts, checks and writes (the volume is freed before checking and writing).
///
/// # Errors
/// Any error of the steps.
pub fn run(config: &Config, destination: Destination<'_>, progress: &dyn Progress) -> Result<Summary, Error> {
    progress.stage("load");
    let started = Instant::now();
    let volume = load(config, progress)?;
    let load_time = started.elapsed();
    let (mesh, mut summary) = extract(config, &volume, progress)?;
    drop(volume);
    summary.timings.load = load_time;
    check_and_write(config, &mesh, &mut summary, destination, progress)?;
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
