//! `run`: one job from input to outcome, through every stage, for a single mesh or a label
//! map. The command, a batch and a Rust caller all come through here; nothing else strings
//! the stages together.
//!
//! The run is a contract a script can rely on: every output path is checked (and its
//! temporary file made) before the input is opened, so a mistake there costs no work; the
//! mesh and the report are written completely beside their targets and renamed into place
//! together at the end; a failed run still writes a report that says what failed, where,
//! and what was known by then; and a stop requested by a signal handler
//! (`io::request_stop`) ends the run at its next stage or write block.

use super::load::Source;
use super::peak::{Measured, Windows};
use super::report::{self, OutputInfo};
use super::{
    check, extract, labels, labels_stream, normals_for, prepare, Error, Estimate, InputInfo, Job, Known,
    MeshOutcome, Observer, Outcome, Output, PeakEstimate, Refusal, Settings, StageRecord, Streamed, Summary,
    Target,
};
use crate::io::{self, Placement};
use crate::mesh::{self, Mesh};
use crate::volume::Volume;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Runs `job` with `settings`: check the outputs, load, extract (or mesh each label),
/// prepare, check, write the mesh and the report.
///
/// A mesh that the validation gate refuses under `settings.strict` is not an error: the
/// outcome says so (`MeshOutcome::refused`, `LabelsSummary::refused`), no file is kept for
/// it, and the report is still written. An `Output::Estimate` job writes no mesh; its
/// outcome (and report) carries the sizes. When the run fails, the report (if asked for and
/// its own path is sound) says so: `"status": "failed"`, the error's class and message, the
/// stage, and what was known.
///
/// # Errors
/// Before the input is opened: `SameOutput` when the mesh and the report name one file,
/// `OutputIsInput`, `Write` (`IsFolder`, `CreateFile`) or `Report` for an output that
/// cannot be written, `CreateFolder`, `OutputKind` when the output does not fit the
/// settings (a folder is for label maps and only for them). Then any error of `load`,
/// `extract`, `prepare`, `check_and_write` and `mesh_labels`; `LabelNames` for an
/// unreadable names file; `TooManyLabels`; `Report` or `ReportStream` when the report
/// cannot be written; `Interrupted` once a stop was requested.
///
/// # Cost
/// The stages' own; the volume is freed before the mesh stages. With a report, one
/// components pass over the final mesh (union-find, O(triangles)).
pub fn run(settings: &Settings, job: Job, observer: &dyn Observer) -> Result<Outcome, Error> {
    let Job { input, output, report, command_line, scanned, preview } = job;
    let report_path = match &report {
        Some(Target::File(r)) => Some(r.as_path()),
        _ => None,
    };
    let picture_path = preview.as_ref().map(|p| p.path.as_path());
    let named = [("mesh", output.file_path()), ("report", report_path), ("preview", picture_path)];
    for (i, (first, a)) in named.iter().enumerate() {
        let Some(a) = a else { continue };
        for (second, b) in &named[i + 1..] {
            if b.is_some_and(|b| same_file(a, b)) {
                return Err(Error::SameOutput { path: a.to_path_buf(), outputs: [first, second] });
            }
        }
    }
    for path in [report_path, picture_path].into_iter().flatten() {
        if same_file(path, &input) {
            return Err(Error::OutputIsInput { path: path.to_path_buf() });
        }
    }
    if preview.is_some() && matches!(output, Output::Estimate) {
        return Err(Error::PreviewOfEstimate);
    }
    // The report's own file first: without it, nothing can say what failed.
    let mut report = match report {
        Some(Target::File(path)) => {
            let file = io::OutputFile::prepare(&path).map_err(Error::Report)?;
            Some(ReportSink::File { file: Some(file), path })
        }
        Some(Target::Stream(out)) => Some(ReportSink::Stream(out)),
        None => None,
    };
    let picture = match preview {
        Some(p) => {
            Some(Picture { file: io::OutputFile::prepare(&p.path).map_err(Error::Preview)?, size: p.size })
        }
        None => None,
    };
    let tracker = Tracker { inner: observer, stage: Mutex::new("start".to_string()) };
    let mut known = Known::default();
    let with_report = report.is_some();
    let outputs = Outputs { mesh: output, picture, with_report };
    let result =
        body(settings, &input, scanned, outputs, &tracker, &mut known, &command_line).and_then(|done| {
            let Done { outcome, doc, mesh, picture } = done;
            finish(&mut report, &doc, picture, mesh)?;
            Ok(outcome)
        });
    result.map_err(|e| {
        let e = if io::stop_requested() { Error::Interrupted } else { e };
        if let Some(sink) = report.as_mut() {
            let stage = tracker.stage.lock().map(|s| s.clone()).unwrap_or_default();
            let doc = report::build_failed(settings, &input, &known, &stage, &e, &command_line);
            // The run's own error says more than one about its report.
            let _ =
                sink.write(&doc).and_then(|p| p.map_or(Ok(0), io::Pending::commit).map_err(Error::Report));
        }
        e
    })
}

/// What a run that worked leaves to write: its outcome, its report, and the mesh file and
/// the preview picture not yet in place.
struct Done {
    outcome: Outcome,
    doc: serde_json::Value,
    mesh: Option<io::Pending>,
    picture: Option<io::Pending>,
}

/// The preview picture asked for: its file (checked before any work) and size.
struct Picture {
    file: io::OutputFile,
    size: (usize, usize),
}

/// The outputs besides the report: where the mesh goes, the picture, and whether a report
/// is written (which the outcome is then measured for).
struct Outputs {
    mesh: Output,
    picture: Option<Picture>,
    with_report: bool,
}

/// Every stage, after the outputs are checked. The picture is drawn and written here, not
/// yet in place; the report (when `with_report`) is built here (from the outcome and the
/// final mesh) but written by `run`.
fn body(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    outputs: Outputs,
    observer: &Tracker<'_>,
    known: &mut Known,
    command_line: &[String],
) -> Result<Done, Error> {
    let Outputs { mesh: output, picture, with_report } = outputs;
    match (&settings.labels, &output) {
        (Some(_), Output::Folder(_)) | (None, Output::File(_) | Output::Stream(_) | Output::Estimate) => {}
        (Some(_), Output::File(_)) if settings.format.stores_parts() => {}
        (labels, _) => return Err(Error::OutputKind { labels: labels.is_some() }),
    }
    // An estimate gives every format's size (the colour's bytes where it is held).
    if settings.colour.is_some() && !matches!(output, Output::Estimate) {
        if !settings.format.stores_parts() {
            return Err(Error::ColourNotStored { what: settings.format.name() });
        }
        if matches!(output, Output::Folder(_)) {
            return Err(Error::ColourNotStored { what: "a folder of label files" });
        }
    }
    let sink = match output {
        Output::File(path) => {
            if same_file(&path, input) {
                return Err(Error::OutputIsInput { path });
            }
            Sink::File(io::OutputFile::prepare(&path)?, path)
        }
        Output::Folder(folder) => {
            prepare_folder(&folder)?;
            Sink::Folder(folder)
        }
        Output::Stream(out) => Sink::Stream(out),
        Output::Estimate => Sink::Estimate { base: io::resident_memory() },
    };
    let names = match settings.labels.as_ref().and_then(|l| l.names_file.as_deref()) {
        Some(path) => io::read_label_names(path).map_err(Error::LabelNames)?,
        None => Default::default(),
    };
    io::set_memory_limit(settings.max_memory.or_else(io::available_memory).unwrap_or(u64::MAX));
    stop()?;
    observer.stage("load");
    let started = Instant::now();
    // An estimate reads in windows whatever can be: its counts are the same either way,
    // and it can then tell the peak of both ways (`peak.rs`).
    let estimate = matches!(sink, Sink::Estimate { .. });
    let streaming;
    let load_settings = if estimate && !settings.stream {
        streaming = Settings { stream: true, ..settings.clone() };
        &streaming
    } else {
        settings
    };
    let (source, info) = super::load::open_scanned(load_settings, input, scanned.clone(), observer, true)?;
    let load_time = started.elapsed();
    known.input = Some(info.clone());
    let output_path = sink.display_path();
    let (mesh, mut outcome, pending) = match source {
        Source::Whole(volume) => {
            known.volume = Some((volume.dims(), volume.samples().sample_type().name(), volume.spacing_mm()));
            stop()?;
            if let Some(selection) = &settings.labels {
                let names = with_segments(names, &info)?;
                let labels = LabelRun { info: &info, selection, names: &names };
                let (mut summary, picture) =
                    labels_whole(settings, &volume, &labels, sink, picture, observer)?;
                summary.load_seconds = load_time.as_secs_f64();
                let doc = report::build_labels(settings, &summary, command_line);
                return Ok(Done { outcome: Outcome::Labels(summary), doc, mesh: None, picture });
            }
            mesh_one(settings, volume, info, sink, observer, known)?
        }
        Source::Planes(planes) => {
            known.volume = Some((planes.dims(), planes.sample_type().name(), planes.geometry().spacing_mm()));
            stop()?;
            if let Some(selection) = &settings.labels {
                let names = with_segments(names, &info)?;
                let labels = LabelRun { info: &info, selection, names: &names };
                // A picture is drawn from the map held whole (`labels.rs`).
                let (mut summary, picture) = if let (true, None, Sink::Folder(folder)) =
                    (super::streamed::fits_labels(settings, &planes), &picture, &sink)
                {
                    // The second pass of a source read in order opens it again, streamed.
                    let streaming = Settings { stream: true, ..settings.clone() };
                    let reopen = || match super::load::open_scanned(
                        &streaming,
                        input,
                        scanned.clone(),
                        &super::Silent,
                        true,
                    )? {
                        (Source::Planes(planes), _) => Ok(planes),
                        // Only another file would: it changed between the passes.
                        (Source::Whole(_), _) => Err(super::labels_stream::changed(input)),
                    };
                    let mesh = labels_stream::mesh_labels;
                    (mesh(settings, planes, &reopen, &info, selection, &names, folder, observer)?, None)
                } else {
                    let (bytes, limit) = (planes.volume_bytes(), io::memory_limit());
                    if bytes > limit {
                        let whole = match (&sink, &picture) {
                            (Sink::File(..), _) => super::WholeMap::OneFile,
                            (_, Some(_)) => super::WholeMap::Preview,
                            _ => super::WholeMap::Format,
                        };
                        return Err(Error::LabelsOverMemoryLimit {
                            path: info.path.clone(),
                            bytes,
                            limit,
                            whole,
                        });
                    }
                    let volume = planes.into_volume()?;
                    labels_whole(settings, &volume, &labels, sink, picture, observer)?
                };
                summary.load_seconds = load_time.as_secs_f64();
                let doc = report::build_labels(settings, &summary, command_line);
                return Ok(Done { outcome: Outcome::Labels(summary), doc, mesh: None, picture });
            }
            // A picture is drawn from the mesh held whole.
            let streams = picture.is_none();
            mesh_streamed(settings, planes, info, sink, streams, observer, known, with_report)?
        }
    };
    outcome.summary.timings.load = load_time;
    let picture = match (picture, &mesh) {
        (Some(Picture { file, size }), Some(mesh)) => {
            stop()?;
            observer.stage("preview");
            let draw = super::preview::mesh_picture;
            let (pending, info) = draw(settings, size, mesh, &outcome, output_path.as_deref(), file)?;
            outcome.preview = Some(info);
            Some(pending)
        }
        _ => None,
    };
    if !with_report {
        return Ok(Done {
            outcome: Outcome::Mesh(outcome),
            doc: serde_json::Value::Null,
            mesh: pending,
            picture,
        });
    }
    // Measured here, only for the report: the command's summary line needs neither (a
    // mesh streamed to its file was measured as it went).
    if let Some(mesh) = mesh {
        let summary = &mut outcome.summary;
        let placement = Placement::offset(settings.frame, summary.center_offset.unwrap_or([0.0; 3]));
        summary.bounding_box = placement.bounds(&mesh);
        let closed_manifold = summary.findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
        summary.components = mesh::components(&mesh, closed_manifold);
    }
    let written =
        output_path.map(|path| OutputInfo { path, format: settings.format, kept: outcome.refused.is_none() });
    let doc = report::build(settings, &outcome, written.as_ref(), command_line);
    Ok(Done { outcome: Outcome::Mesh(outcome), doc, mesh: pending, picture })
}

/// Writes the report and then renames the picture, the mesh and the report into place, each
/// only once all are complete.
fn finish(
    report: &mut Option<ReportSink>,
    doc: &serde_json::Value,
    picture: Option<io::Pending>,
    mesh: Option<io::Pending>,
) -> Result<(), Error> {
    let staged = match report.as_mut() {
        Some(sink) => sink.write(doc)?,
        None => None,
    };
    if let Some(picture) = picture {
        picture.commit().map_err(Error::Preview)?;
    }
    if let Some(mesh) = mesh {
        mesh.commit()?;
    }
    if let Some(staged) = staged {
        staged.commit().map_err(Error::Report)?;
    }
    Ok(())
}

/// `Interrupted` once a stop was requested.
fn stop() -> Result<(), Error> {
    if io::stop_requested() {
        return Err(Error::Interrupted);
    }
    Ok(())
}

/// Whether `a` and `b` are one file: the same file on disk when both exist, else the same
/// path once symbolic links are followed and it is made absolute.
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    let full = |p: &Path| std::path::absolute(io::resolve_links(p)).unwrap_or_else(|_| p.to_path_buf());
    full(a) == full(b)
}

/// The names and colours of the labels: those of the names file, and for a segmentation
/// (an NRRD with Slicer's segment fields) its segments' for the labels the file does not name.
///
/// # Errors
/// `Read` when the NRRD's header cannot be read again.
fn with_segments(
    mut names: BTreeMap<i64, io::LabelEntry>,
    info: &InputInfo,
) -> Result<BTreeMap<i64, io::LabelEntry>, Error> {
    if info.format == "NRRD" {
        for (label, entry) in io::read_nrrd_segments(&info.path)? {
            names.entry(label).or_insert(entry);
        }
    }
    Ok(names)
}

/// What a label run reads: the map's description, the labels asked for, and their names
/// and colours.
struct LabelRun<'a> {
    info: &'a InputInfo,
    selection: &'a super::LabelSelection,
    names: &'a BTreeMap<i64, io::LabelEntry>,
}

/// A label run over a volume in memory, into the folder or the file of `sink`, each label
/// drawn into the picture when one is asked for: the summary, and the picture written but
/// not yet in place.
///
/// # Errors
/// As `labels::mesh_labels`; `Preview`.
fn labels_whole(
    settings: &Settings,
    volume: &crate::volume::Volume,
    run: &LabelRun<'_>,
    sink: Sink,
    picture: Option<Picture>,
    observer: &dyn Observer,
) -> Result<(labels::LabelsSummary, Option<io::Pending>), Error> {
    let out = match sink {
        Sink::Folder(ref folder) => labels::LabelsOut::Folder(folder),
        Sink::File(file, _) => labels::LabelsOut::File(file),
        Sink::Stream(_) | Sink::Estimate { .. } => {
            unreachable!("`body` sends a label run to a folder or a file")
        }
    };
    let (file, size) = match picture {
        Some(Picture { file, size }) => (Some(file), Some(size)),
        None => (None, None),
    };
    let LabelRun { info, selection, names } = *run;
    let (mut summary, drawn) =
        labels::mesh_labels_drawn(settings, volume, info, selection, names, out, size, observer)?;
    let (Some(file), Some((preview, seconds))) = (file, drawn) else { return Ok((summary, None)) };
    stop()?;
    observer.stage("preview");
    let picture = super::preview::labels_picture;
    let (pending, info) = picture(settings, preview, &summary, names, file, seconds)?;
    summary.preview = Some(info);
    Ok((summary, Some(pending)))
}

/// Proves before any work that the label folder takes files, or, when it is missing, that
/// the nearest folder above it that exists does (`mesh_labels` makes it, once the labels
/// are known to be there).
fn prepare_folder(folder: &Path) -> Result<(), Error> {
    let error = |source| Error::CreateFolder { path: folder.to_path_buf(), source };
    if folder.exists() && !folder.is_dir() {
        let file = std::io::Error::new(std::io::ErrorKind::AlreadyExists, "it is a file, not a folder");
        return Err(error(file));
    }
    let absolute = std::path::absolute(folder).map_err(error)?;
    let existing = absolute.ancestors().find(|p| p.is_dir()).unwrap_or(Path::new("/"));
    // A temporary file made and removed at once: the folder takes files.
    io::OutputFile::prepare(&existing.join("mcube-probe")).map(drop).map_err(|e| match e {
        io::WriteError::CreateFile { source, .. } => error(source),
        e => Error::Write(e),
    })
}

/// Where the mesh goes, after the checks.
enum Sink {
    File(io::OutputFile, PathBuf),
    Folder(PathBuf),
    Stream(Box<dyn std::io::Write + Send>),
    /// Nowhere: the sizes and the peak memory are estimated. `base` is the memory the
    /// process held before any work (`None` where the system does not say).
    Estimate {
        base: Option<u64>,
    },
}

impl Sink {
    /// For an estimate, the memory held before any work (`Some(None)` where the system
    /// does not say); `None` for any other sink.
    fn estimate_base(&self) -> Option<Option<u64>> {
        match self {
            Sink::Estimate { base } => Some(*base),
            _ => None,
        }
    }

    /// The path the report records: the file or folder, "-" for a stream, `None` for an
    /// estimate.
    fn display_path(&self) -> Option<String> {
        match self {
            Sink::File(_, p) | Sink::Folder(p) => Some(p.display().to_string()),
            Sink::Stream(_) => Some("-".to_string()),
            Sink::Estimate { .. } => None,
        }
    }
}

/// Where the report goes.
enum ReportSink {
    /// A file: its temporary file (made before the work; `None` once used) and its path.
    File {
        file: Option<io::OutputFile>,
        path: PathBuf,
    },
    Stream(Box<dyn std::io::Write + Send>),
}

impl ReportSink {
    /// Writes `doc` (pretty JSON, one trailing newline): to a stream at once, to a file
    /// completely beside its target, returned for the caller to commit.
    fn write(&mut self, doc: &serde_json::Value) -> Result<Option<io::Pending>, Error> {
        let text = serde_json::to_string_pretty(doc).expect("a JSON value always formats") + "\n";
        match self {
            ReportSink::File { file, path } => {
                let file = match file.take() {
                    Some(f) => f,
                    None => io::OutputFile::prepare(path).map_err(Error::Report)?,
                };
                file.write(|w| w.write_all(text.as_bytes())).map(Some).map_err(Error::Report)
            }
            ReportSink::Stream(out) => {
                out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(Error::ReportStream)?;
                Ok(None)
            }
        }
    }
}

/// Passes everything on to the caller's observer and remembers the stage that runs (for
/// the report of a failed run).
struct Tracker<'a> {
    inner: &'a dyn Observer,
    stage: Mutex<String>,
}

impl Observer for Tracker<'_> {
    fn stage(&self, name: &str) {
        if let Ok(mut s) = self.stage.lock() {
            name.clone_into(&mut s);
        }
        self.inner.stage(name);
    }
    fn advance(&self, done: usize, total: usize) {
        self.inner.advance(done, total);
    }
    fn stage_done(&self, record: &StageRecord) {
        self.inner.stage_done(record);
    }
    fn streamed(&self, read: u64, total: u64, triangles: Option<u64>) {
        self.inner.streamed(read, total, triangles);
    }
    fn replayed(&self, done: u64, total: u64) {
        self.inner.replayed(done, total);
    }
}

/// Counts what the stream has taken, below its buffer (what reached the reader).
struct Tally<W> {
    inner: W,
    bytes: u64,
}

impl<W: std::io::Write> std::io::Write for Tally<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// What the single-mesh stages leave: the final mesh (for the report's measures; `None`
/// when it was streamed to its file and measured on the way), the outcome and the mesh
/// file not yet in place.
type Meshed = (Option<Mesh>, MeshOutcome, Option<io::Pending>);

/// The single-mesh stages: extract, normals from the field, prepare, then check and write
/// (or estimate).
fn mesh_one(
    settings: &Settings,
    volume: Volume,
    info: InputInfo,
    sink: Sink,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<Meshed, Error> {
    let (mesh, mut summary) =
        extract(settings, &info.path, &volume, observer).inspect_err(|e| note_range(known, e))?;
    known.value_range = Some(summary.value_range);
    known.mesh = Some((mesh.triangle_count(), mesh.vertex_count()));
    summary.input = info;
    let field_normals = normals_for(settings, &volume, &mesh)?;
    let measured = sink.estimate_base().map(|base| Measured {
        base,
        samples: (volume.samples().len() * volume.samples().sample_type().width()) as u64,
        extraction: io::peak_resident_memory(),
        run_streams: false,
        windows: None,
        ..Measured::default()
    });
    // The checker's scratch can reuse the volume's memory.
    drop(volume);
    finish_one(settings, mesh, summary, field_normals, sink, observer, known, measured)
}

/// `mesh_one` for a volume read in windows of planes, the normals from the field made
/// window by window. The mesh goes to its file as it is made when `streams` (the caller
/// needs no mesh held whole), the output and the settings allow (`streamed::fits`), and is
/// held whole otherwise.
#[allow(clippy::too_many_arguments)]
fn mesh_streamed(
    settings: &Settings,
    planes: io::PlaneSource,
    mut info: InputInfo,
    sink: Sink,
    streams: bool,
    observer: &dyn Observer,
    known: &mut Known,
    with_report: bool,
) -> Result<Meshed, Error> {
    let sink = match sink {
        Sink::File(file, path) if streams && super::streamed::fits(settings, &file, &planes) => {
            let written =
                super::streamed::write(settings, &planes, &info, file, with_report, observer, known)
                    .inspect_err(|e| note_range(known, e))?;
            match written {
                super::streamed::Written::Done(mut outcome, pending) => {
                    let streamed = outcome.summary.input.streamed.take();
                    info.streamed = streamed.or(info.streamed);
                    outcome.summary.input = info;
                    return Ok((None, *outcome, pending));
                }
                super::streamed::Written::Emptied(summary) => {
                    // The empty mesh is written the ordinary way, to a fresh temporary file.
                    info.streamed = summary.input.streamed.map(|s| Streamed { mesh_streamed: false, ..s });
                    let mut summary = *summary;
                    summary.input = info;
                    known.value_range = Some(summary.value_range);
                    let file = io::OutputFile::prepare(&path)?;
                    // The empty mesh's normals, none, as in memory.
                    let normals = super::surface::streams_field_normals(settings).then(Vec::new);
                    return finish_one(
                        settings,
                        Mesh::default(),
                        summary,
                        normals,
                        Sink::File(file, path),
                        observer,
                        known,
                        None,
                    );
                }
            }
        }
        Sink::Estimate { base } if super::streamed::fits_estimate(settings) => {
            let estimate = super::streamed::estimate;
            let mut outcome = estimate(settings, &planes, &info, base, with_report, observer, known)
                .inspect_err(|e| note_range(known, e))?;
            let streamed = outcome.summary.input.streamed.take();
            info.streamed = streamed.or(info.streamed);
            outcome.summary.input = info;
            return Ok((None, outcome, None));
        }
        sink => sink,
    };
    let extracted = super::surface::extract_streamed(settings, &info.path, &planes, observer, None)
        .inspect_err(|e| note_range(known, e))?;
    let measured = sink.estimate_base().map(|base| Measured {
        base,
        samples: planes.volume_bytes(),
        extraction: io::peak_resident_memory(),
        windows: Some(Windows {
            window_bytes: extracted.streamed.window_planes as u64 * planes.plane_bytes(),
            mesh_streamed: false,
            largest_window_triangles: 0,
            union_find_measured: false,
            check_measured: false,
        }),
        run_streams: super::streamed::run_streams(settings, &planes),
        ..Measured::default()
    });
    drop(planes);
    let (mesh, mut summary, field_normals) = (extracted.mesh, extracted.summary, extracted.normals);
    known.value_range = Some(summary.value_range);
    known.mesh = Some((mesh.triangle_count(), mesh.vertex_count()));
    info.streamed = Some(extracted.streamed);
    summary.input = info;
    finish_one(settings, mesh, summary, field_normals, sink, observer, known, measured)
}

/// Keeps the value range an `IsoOutOfRange` error found, for the failed run's report.
fn note_range(known: &mut Known, e: &Error) {
    if let Error::IsoOutOfRange { min, max, .. } = e {
        known.value_range = Some((*min, *max));
    }
}

/// The stages after extraction: prepare, then check and write (or estimate, from what
/// `measured` holds of the extraction).
#[allow(clippy::too_many_arguments)]
fn finish_one(
    settings: &Settings,
    mut mesh: Mesh,
    mut summary: Summary,
    field_normals: Option<Vec<[f32; 3]>>,
    sink: Sink,
    observer: &dyn Observer,
    known: &mut Known,
    measured: Option<Measured>,
) -> Result<Meshed, Error> {
    stop()?;
    let outcome = |summary: Summary, refused| MeshOutcome { summary, refused, estimate: None, preview: None };
    // The preparation's peak, apart from the extraction's, for an estimate.
    let apart = measured.is_some() && settings.prep.is_active() && io::reset_peak_resident_memory();
    let prepared = prepare(settings, &mut mesh, &mut summary, observer);
    let preparation = if apart { io::peak_resident_memory() } else { None };
    known.mesh = Some((mesh.triangle_count(), mesh.vertex_count()));
    match prepared {
        Ok(()) => {}
        Err(Error::GateFailed { after, defects }) => {
            summary.defects = defects.clone();
            return Ok((Some(mesh), outcome(summary, Some(Refusal { after, defects })), None));
        }
        Err(e) => return Err(e),
    }
    stop()?;
    let normals = field_normals.or_else(|| {
        (settings.normals && settings.prep.is_active()).then(|| mesh::area_weighted_normals(&mesh))
    });
    let written = match sink {
        Sink::Estimate { .. } => {
            let placement = if settings.center {
                Placement::centred(settings.frame, &mesh)
            } else {
                Placement::new(settings.frame)
            };
            let sizes = io::estimate_sizes(&mesh, &placement, normals.as_deref());
            let sizes = super::outcome::coloured(settings, sizes, mesh.vertex_count(), mesh.triangle_count());
            let measured = Measured {
                extracted: (summary.extracted.1, summary.extracted.0),
                prepared: (mesh.vertex_count(), mesh.triangle_count()),
                preparation,
                ..measured.unwrap_or_default()
            };
            let estimate = Estimate { sizes, peak: PeakEstimate::from_run(&measured) };
            return Ok((
                Some(mesh),
                MeshOutcome { summary, refused: None, estimate: Some(estimate), preview: None },
                None,
            ));
        }
        Sink::File(file, _) => {
            check::stage(settings, &mesh, normals.as_deref(), &mut summary, check::Sink::File(file), observer)
        }
        Sink::Stream(stream) => {
            let mut out =
                std::io::BufWriter::with_capacity(io::WRITE_BUFFER_BYTES, Tally { inner: stream, bytes: 0 });
            let staged = check::stage(
                settings,
                &mesh,
                normals.as_deref(),
                &mut summary,
                check::Sink::Stream(&mut out),
                observer,
            )
            .and_then(|p| out.flush().map(|()| p).map_err(|source| Error::Stream { written: 0, source }));
            // What reached the reader, not what the buffer took.
            staged.map_err(|e| match e {
                Error::Stream { source, .. } => Error::Stream { written: out.get_ref().bytes, source },
                e => e,
            })
        }
        Sink::Folder(_) => return Err(Error::OutputKind { labels: false }),
    };
    match written {
        Ok(pending) => Ok((Some(mesh), outcome(summary, None), pending)),
        Err(Error::GateFailed { after, defects }) => {
            Ok((Some(mesh), outcome(summary, Some(Refusal { after, defects })), None))
        }
        Err(e) => Err(e),
    }
}
