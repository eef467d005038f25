//! The stages after extraction for a mesh that goes to its file as it is made and is never
//! whole (a volume read in windows, `load`'s `Source::Planes`): each window's chunk is
//! written, checked, measured and added to the components, and then forgotten. What is
//! kept: two windows of the mesh, a union-find over the vertex ids (4 bytes per vertex) and
//! the running totals of each component.
//!
//! The outcome is the one the whole mesh would give: the same file, byte for byte (the
//! chunk writers write the whole mesh's bytes), the same findings (`mesh::StreamedCheck`),
//! area and volume summed in the same blocks (`mesh::StreamedMeasures`), the same
//! components to the bit (exact sums, `mesh::StreamedComponents`), the same bounding box.
//! Under `strict`, a mesh the gate refuses leaves no file, as always.
//!
//! Component selection (`--keep-largest`, `--min-volume`, `--drop-inner`) and smoothing
//! are done here too, in passes over the mesh kept on disk beside the output
//! (`write_prepared`), smoothing in bands of windows (`mesh::StreamedSmoothing`): the same
//! verdicts, positions, file and report as in memory. So is decimation
//! (`mesh::StreamedDecimation`), in bands too, a ratio or count met in proportion band by
//! band: the guarantees of the whole mesh's, not its exact triangles.
//!
//! The chunks come from a volume's extraction (`write`) or from anything else that makes
//! them in order (`write_made`: a label of a map read in windows, `labels_stream.rs`).
//!
//! With `center`, whose offset needs the final mesh's bounding box before its first vertex
//! is written, the final mesh goes to a second copy on disk and the file is written from
//! it at the end (`FinalOut`).
//!
//! Vertex normals go with each chunk: from the field's gradient for an extracted mesh, made
//! by the extraction window by window (`surface::streams_field_normals`); the final mesh's
//! own for a prepared mesh or a label (area-weighted, what they have in memory), once the
//! next chunk has come (`mesh::StreamedNormals`).
//!
//! Not done here, so `run` holds the mesh for them: outputs that are not files (a stream cannot have binary STL's triangle count filled in afterwards, nor
//! PLY's and OBJ's vertices put before triangles already written; the copy on disk needs a
//! folder beside a regular file).

use super::peak::{Measured, Windows};
use super::prepare::{accuracy_of, gate};
use super::surface::{extract_streamed, streams_field_normals, Extracted, Take};
use super::{
    Error, Estimate, InputInfo, Known, MeshOutcome, Observer, PeakEstimate, Refusal, Settings, Summary,
};
use super::{StageKind, StageRecord};
use crate::io::{
    self, ChunkedOutput, Frame, MeshFormat, MeshSpill, OutputFile, Placement, PlaneSource, SizeTally,
};
use crate::mc33::Space;
use crate::mesh::{
    Chunk, DecimatedStream, StreamedCheck, StreamedComponents, StreamedDecimation, StreamedMeasures,
    StreamedNormals, StreamedSelection, StreamedSmoothing, StreamedTarget,
};
use crate::volume::Geometry;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Whether the mesh of `planes` can go to `file` as it is made, with `settings`: no stage
/// that needs the whole mesh, a format and output that suit, and slices that stay apart in
/// the mesh's f32 positions (`planes_stay_apart`).
pub(super) fn fits(settings: &Settings, file: &OutputFile, planes: &PlaneSource) -> bool {
    let apart = settings.space() == Space::Index || planes_stay_apart(planes.geometry(), planes.dims());
    apart && fits_output(settings, file)
}

/// Whether the label meshes of `planes` can go to their files as they are made, with
/// `settings` (`labels_stream.rs`): as `fits` for a regular file of the format.
pub(super) fn fits_labels(settings: &Settings, planes: &PlaneSource) -> bool {
    let apart = settings.space() == Space::Index || planes_stay_apart(planes.geometry(), planes.dims());
    apart && ChunkedOutput::writes(settings.format, settings.normals) && !settings.check_intersections
}

/// Whether vertices a slice or more apart always have different f32 positions: the slice
/// gap is more than a few units in the last place of the largest coordinate (and of the
/// smallest normal f32). The streamed checker looks for coincident vertices only among
/// neighbouring windows (`mesh/check_stream.rs`), which finds every one exactly when this
/// holds; it fails only for grids far from the origin for their spacing or with slices
/// closer than f32 can tell apart (1 mm slices 1e6 mm from the origin, or slices closer
/// than 1e-37 mm), whose meshes are then held whole and checked as such.
fn planes_stay_apart(geometry: &Geometry, dims: [usize; 3]) -> bool {
    let ulp =
        (geometry.max_abs_coordinate_mm(dims) * f64::from(f32::EPSILON)).max(f64::from(f32::MIN_POSITIVE));
    geometry.min_slice_gap_mm() > 8.0 * ulp
}

/// `fits` without the geometry: print preparation and centring keep the mesh on disk beside
/// a regular file (`write_prepared`, `FinalOut`).
fn fits_output(settings: &Settings, file: &OutputFile) -> bool {
    let spill = !(needs_passes(settings) || settings.center) || !file.is_special();
    // The chunk writers write no colour: a coloured mesh is held whole.
    // Nor are parts written apart (`check::writes_parts`).
    // Nor is a mesh checked for crossings (`mesh::self_intersections` needs it whole).
    spill
        && settings.colour.is_none()
        && !settings.check_intersections
        && !super::check::writes_parts(settings)
        && ChunkedOutput::fits(settings.format, settings.normals, file)
}

/// Whether the mesh is read again from a copy on disk (`Passes`): for print preparation.
fn needs_passes(settings: &Settings) -> bool {
    let prep = &settings.prep;
    prep.select.is_active() || prep.smooth.is_some() || prep.decimate.is_some()
}

/// Whether an estimate with `settings` can count the mesh as it is made (`estimate`): a
/// scratch folder for the copy of the mesh that print preparation reads again, or that
/// centring counts the text formats from.
pub(super) fn fits_estimate(settings: &Settings) -> bool {
    // Centred, the text formats' sizes are counted from a copy too (`FinalSizes`).
    !(needs_passes(settings) || settings.center) || settings.scratch_folder.is_some()
}

/// Whether the run streams `planes` by itself: asked to, or the samples do not fit the
/// memory limit (or one buffer's cap), as `load` decides.
pub(super) fn run_streams(settings: &Settings, planes: &PlaneSource) -> bool {
    settings.stream || planes.volume_bytes() > io::memory_limit().min(io::MAX_SAMPLE_BYTES)
}

/// What a streamed mesh's chunks are tallied into beside its output: the checker (with
/// `check`), the component sets (with `components`), the measures and the bounding box.
struct Tallies {
    placement: Placement,
    check: Option<StreamedCheck>,
    sets: Option<StreamedComponents>,
    measures: StreamedMeasures,
    bounds: Option<([f32; 3], [f32; 3])>,
    /// Time in the output, and in the tallies beside it.
    out_time: Duration,
    side_time: Duration,
    /// The most triangles one chunk had.
    largest_window: usize,
}

impl Tallies {
    fn new(placement: Placement, check: bool, components: bool) -> Tallies {
        Tallies {
            placement,
            check: check.then(StreamedCheck::new),
            sets: components.then(StreamedComponents::new),
            measures: StreamedMeasures::new(),
            bounds: None,
            out_time: Duration::ZERO,
            side_time: Duration::ZERO,
            largest_window: 0,
        }
    }

    /// Gives `chunk` to `out` on this thread and to the tallies on the pool.
    ///
    /// # Errors
    /// What `out` returns.
    fn take(
        &mut self,
        chunk: Chunk<'_>,
        out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
    ) -> Result<(), Error> {
        self.largest_window = self.largest_window.max(chunk.triangles.len());
        let Tallies { placement, check, sets, measures, bounds, .. } = self;
        let (written, took) = rayon::join(
            || {
                let started = Instant::now();
                (out(chunk), started.elapsed())
            },
            || {
                let started = Instant::now();
                // Three independent tallies.
                rayon::join(
                    || {
                        measures.add(chunk);
                        *bounds = placement.extend_bounds(*bounds, chunk.new_positions());
                        if let Some(sets) = sets.as_mut() {
                            sets.add(chunk);
                        }
                    },
                    || {
                        if let Some(check) = check.as_mut() {
                            check.add(chunk);
                        }
                    },
                );
                started.elapsed()
            },
        );
        self.out_time += written.1;
        self.side_time += took;
        written.0
    }

    /// The findings, measures, bounding box, components (with `components`) and times of
    /// the mesh into `summary`, and the gate's defects.
    fn finish(self, settings: &Settings, summary: &mut Summary, components: bool) -> Vec<String> {
        let count = self.sets.as_ref().map_or(0, StreamedComponents::count);
        let findings = self.check.map(|c| c.finish(count));
        (summary.area, summary.volume) = self.measures.value();
        summary.bounding_box = self.bounds;
        let closed_manifold = findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
        if components {
            summary.components = self.sets.map_or_else(Vec::new, |s| s.finish(closed_manifold));
        }
        let defects = findings.as_ref().map_or_else(Vec::new, |f| gate(settings, f, summary.volume));
        summary.defects = defects.clone();
        summary.findings = findings;
        summary.timings.check = self.side_time;
        summary.timings.write = self.out_time;
        defects
    }
}

/// What `write` leaves.
pub(super) enum Written {
    /// The outcome (its summary with the bounding box and, when `components` was asked
    /// for, the component list) and the file not yet in place (`None` when refused).
    Done(Box<MeshOutcome>, Option<io::Pending>),
    /// The checks replaced the surface by an empty mesh (`allow_empty` with an iso outside
    /// the values): nothing was kept, and the empty mesh is the caller's to write.
    Emptied(Box<Summary>),
}

/// Extracts the surface of `planes` window by window into `file` (see the module
/// comment). `components` asks for the component list (the report's).
///
/// # Errors
/// As `extract_streamed`; `Write` when the file cannot be written.
pub(super) fn write(
    settings: &Settings,
    planes: &PlaneSource,
    info: &InputInfo,
    file: OutputFile,
    components: bool,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<Written, Error> {
    let mut produce =
        |consume: &mut Take<'_>| extract_streamed(settings, &info.path, planes, observer, Some(consume));
    let made = Made { produce: &mut produce, gap: slice_gap(settings, planes.geometry()) };
    write_made(settings, made, info, file, components, observer, known)
}

/// Where the chunks of a streamed mesh come from: `produce` gives each to the consumer it
/// is handed, in order (the extraction of a volume read in windows, with the field's
/// normals when `streams_field_normals`, or a label's chunks read back), and says what was
/// made; `gap` is the least distance between the mesh's
/// slices in its units (for smoothing in bands).
pub(super) struct Made<'a> {
    pub produce: &'a mut Produce<'a>,
    pub gap: f64,
}

/// What makes a streamed mesh's chunks (`Made`).
pub(super) type Produce<'a> = dyn FnMut(&mut Take<'_>) -> Result<Extracted, Error> + 'a;

/// The least slice gap of `geometry` in the units of the mesh `settings` make.
pub(super) fn slice_gap(settings: &Settings, geometry: &Geometry) -> f64 {
    match settings.space() {
        Space::Index => 1.0,
        Space::Patient => geometry.min_slice_gap_mm(),
    }
}

/// `write` of a mesh whose chunks `made` makes (a volume's or a label's).
///
/// # Errors
/// What `made.produce` returns; `Write` when the file cannot be written.
pub(super) fn write_made(
    settings: &Settings,
    made: Made<'_>,
    info: &InputInfo,
    file: OutputFile,
    components: bool,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<Written, Error> {
    if needs_passes(settings) {
        return write_prepared(settings, made, info, file, components, observer, known);
    }
    let placement = Placement::new(settings.frame);
    let mut output = FinalOut::start(settings, file)?;
    // The check's count of components needs the sets.
    let mut tallies = Tallies::new(placement, settings.check, components || settings.check);
    let mut consume = |chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>| {
        tallies.take(chunk, &mut |chunk| output.chunk(chunk, normals))
    };
    let extracted = (made.produce)(&mut consume)?;
    let mut summary = extracted.summary;
    summary.input.streamed = Some(extracted.streamed);
    if extracted.emptied {
        // Dropping the output removes its temporary file.
        drop(output);
        return Ok(Written::Emptied(Box::new(summary)));
    }
    known.value_range = Some(summary.value_range);
    known.mesh = Some((summary.triangle_count, summary.vertex_count));
    let defects = tallies.finish(settings, &mut summary, components);
    let finishing = Instant::now();
    let pending = output.finish(&mut summary, observer)?;
    summary.timings.write += finishing.elapsed();
    summary.bytes_written = pending.bytes();
    if settings.strict && !defects.is_empty() {
        // Dropping the pending file removes it.
        drop(pending);
        let refused = Refusal { after: "extraction", defects };
        return Ok(Written::Done(
            Box::new(MeshOutcome { summary, refused: Some(refused), estimate: None, preview: None }),
            None,
        ));
    }
    let outcome = MeshOutcome { summary, refused: None, estimate: None, preview: None };
    Ok(Written::Done(Box::new(outcome), Some(pending)))
}

/// `write` with print preparation: component selection (`--keep-largest`, `--min-volume`,
/// `--drop-inner`), smoothing, decimation (`Passes`). The file and the report are those of
/// the in-memory run but for decimation's triangles (the stage records, and under `strict`
/// a mesh the gate refuses after a stage is not kept).
///
/// # Errors
/// As `write`; `Write` when the mesh's temporary copy cannot be written or read back;
/// `StreamedSmoothing` when smoothing cannot be done as in memory.
fn write_prepared(
    settings: &Settings,
    made: Made<'_>,
    info: &InputInfo,
    file: OutputFile,
    components: bool,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<Written, Error> {
    let beside = file.target().to_path_buf();
    let mut output = FinalOut::start(settings, file)?;
    let mut out = |chunk: Chunk<'_>| output.chunk(chunk, None);
    let passes = Passes { beside: &beside, check: settings.check, components };
    let (mut summary, defects, after) = match passes.run(settings, made, info, &mut out, observer, known)? {
        Passed::Emptied(summary) => return Ok(Written::Emptied(Box::new(summary))),
        Passed::Done { summary, defects, after, .. } => (summary, defects, after),
    };
    if settings.strict && !defects.is_empty() {
        // As in memory, the gate after a stage refuses the mesh before it is written: no
        // file, no bytes (dropping the output removes its temporary file).
        drop(output);
        summary.timings.write = Duration::ZERO;
        let refused = Refusal { after, defects };
        return Ok(Written::Done(
            Box::new(MeshOutcome { summary, refused: Some(refused), estimate: None, preview: None }),
            None,
        ));
    }
    if !defects.is_empty() {
        log::warn!("after {after} the mesh has defects: {}", defects.join(", "));
    }
    let finishing = Instant::now();
    let pending = output.finish(&mut summary, observer)?;
    summary.timings.write += finishing.elapsed();
    summary.bytes_written = pending.bytes();
    let outcome = MeshOutcome { summary, refused: None, estimate: None, preview: None };
    Ok(Written::Done(Box::new(outcome), Some(pending)))
}

/// Where a streamed mesh's final chunks go: straight into its file, or, with `center`, into
/// a copy on disk first (the offset is the centre of the final mesh's bounding box, known
/// after its last chunk), from which the file is written at the end. The normals are the
/// field's that come with each chunk, or the final mesh's own (`StreamedNormals`).
enum FinalOut {
    Direct(ChunkedOutput, Option<StreamedNormals>),
    Centred { file: OutputFile, format: MeshFormat, frame: Frame, normals: bool, copy: MeshSpill },
}

impl FinalOut {
    /// # Errors
    /// `Write` when the file or the copy cannot be started.
    fn start(settings: &Settings, file: OutputFile) -> Result<FinalOut, Error> {
        let normals = settings.normals;
        if !settings.center {
            let placement = Placement::new(settings.frame);
            let output = ChunkedOutput::start(file, settings.format, &placement, normals)?;
            let own = normals && !streams_field_normals(settings);
            return Ok(FinalOut::Direct(output, own.then(StreamedNormals::new)));
        }
        let copy = MeshSpill::beside_final(file.target())?;
        Ok(FinalOut::Centred { file, format: settings.format, frame: settings.frame, normals, copy })
    }

    /// Takes `chunk`, with the field's normals of its new vertices when they come with it.
    ///
    /// # Errors
    /// `Write`.
    fn chunk(&mut self, chunk: Chunk<'_>, field: Option<&[[f32; 3]]>) -> Result<(), Error> {
        match (self, field) {
            (FinalOut::Direct(output, None), field) => output.chunk_with(chunk, field).map_err(Error::Write),
            (FinalOut::Direct(output, Some(normals)), _) => {
                normals.add(chunk, &mut |c, n| output.chunk_with(c, Some(n)).map_err(Error::Write))
            }
            (FinalOut::Centred { copy, .. }, Some(field)) => {
                copy.push_with_normals(chunk, field).map_err(Error::Write)
            }
            (FinalOut::Centred { copy, .. }, None) => copy.push(chunk).map_err(Error::Write),
        }
    }

    /// The file, complete but not in place. Centred, it is written from the copy, moved by
    /// the centre of `summary.bounding_box` (the final mesh's, in the frame, as the tallies
    /// gathered it): what `Placement::centred` gives the whole mesh; the offset and the
    /// moved bounding box go into `summary`, as in memory.
    ///
    /// # Errors
    /// `Write`.
    fn finish(self, summary: &mut Summary, observer: &dyn Observer) -> Result<io::Pending, Error> {
        let (file, format, frame, normals, mut copy) = match self {
            FinalOut::Direct(mut output, normals) => {
                if let Some(normals) = normals {
                    normals.finish(&mut |c, n| output.chunk_with(c, Some(n)).map_err(Error::Write))?;
                }
                return Ok(output.finish()?);
            }
            FinalOut::Centred { file, format, frame, normals, copy } => (file, format, frame, normals, copy),
        };
        observer.stage("write");
        let placement = Placement::centred_on(frame, summary.bounding_box);
        // The field's normals were kept in the copy; else the final mesh's own are made.
        let own = normals && !copy.has_normals();
        let mut output = FinalOut::Direct(
            ChunkedOutput::start(file, format, &placement, normals)?,
            own.then(StreamedNormals::new),
        );
        let mut bounds = None;
        let mut read = Replayed::new(observer, summary.triangle_count);
        copy.replay_with_normals(|chunk, field| -> Result<(), Error> {
            read.add(chunk);
            bounds = placement.extend_bounds(bounds, chunk.new_positions());
            output.chunk(chunk, field)
        })?;
        drop(copy);
        let pending = output.finish(summary, observer)?;
        summary.center_offset = Some(placement.offset);
        summary.bounding_box = bounds;
        Ok(pending)
    }
}

/// `FinalOut` for an estimate: the sizes of every format tallied from the chunks as they
/// come (with their normals, as `FinalOut` writes them), or, with `center` (the text
/// formats' sizes depend on the offset), from a copy in the scratch folder once the
/// bounding box is known.
enum FinalSizes {
    Direct(SizeTally, Option<StreamedNormals>),
    Centred { frame: Frame, normals: bool, copy: MeshSpill },
}

impl FinalSizes {
    /// # Errors
    /// `Write` when the copy cannot be made.
    fn start(settings: &Settings) -> Result<FinalSizes, Error> {
        let normals = settings.normals;
        if !settings.center {
            let own = normals && !streams_field_normals(settings);
            let tally = SizeTally::new(&Placement::new(settings.frame));
            return Ok(FinalSizes::Direct(tally, own.then(StreamedNormals::new)));
        }
        let Some(folder) = settings.scratch_folder.as_deref() else {
            unreachable!("`fits_estimate` asks for a scratch folder with centring")
        };
        let copy = MeshSpill::beside_final(&folder.join("mcube-estimate"))?;
        Ok(FinalSizes::Centred { frame: settings.frame, normals, copy })
    }

    /// As `FinalOut::chunk`.
    ///
    /// # Errors
    /// `Write`.
    fn chunk(&mut self, chunk: Chunk<'_>, field: Option<&[[f32; 3]]>) -> Result<(), Error> {
        match (self, field) {
            (FinalSizes::Direct(tally, None), field) => {
                tally.add(chunk, field);
                Ok(())
            }
            (FinalSizes::Direct(tally, Some(normals)), _) => normals.add(chunk, &mut |c, n| {
                tally.add(c, Some(n));
                Ok(())
            }),
            (FinalSizes::Centred { copy, .. }, Some(field)) => {
                copy.push_with_normals(chunk, field).map_err(Error::Write)
            }
            (FinalSizes::Centred { copy, .. }, None) => copy.push(chunk).map_err(Error::Write),
        }
    }

    /// The sizes; centred, from the copy moved by the centre of `summary.bounding_box` (the
    /// final mesh's, as the tallies gathered it).
    ///
    /// # Errors
    /// `Write` when the copy cannot be read back.
    fn finish(self, summary: &Summary, observer: &dyn Observer) -> Result<Vec<io::SizeEstimate>, Error> {
        let (frame, normals, mut copy) = match self {
            FinalSizes::Direct(mut tally, normals) => {
                if let Some(normals) = normals {
                    normals.finish(&mut |c, n| -> Result<(), Error> {
                        tally.add(c, Some(n));
                        Ok(())
                    })?;
                }
                return Ok(tally.finish());
            }
            FinalSizes::Centred { frame, normals, copy } => (frame, normals, copy),
        };
        let own = normals && !copy.has_normals();
        let tally = SizeTally::new(&Placement::centred_on(frame, summary.bounding_box));
        let mut sizes = FinalSizes::Direct(tally, own.then(StreamedNormals::new));
        let mut read = Replayed::new(observer, summary.triangle_count);
        copy.replay_with_normals(|chunk, field| -> Result<(), Error> {
            read.add(chunk);
            sizes.chunk(chunk, field)
        })?;
        sizes.finish(summary, observer)
    }
}

/// Print preparation of a streamed mesh in passes over its copy on disk beside `beside`
/// (`io::MeshSpill`; `mesh/select_stream.rs`, `mesh/smooth_stream.rs` and
/// `mesh/decimate_stream.rs` say what each does): the extraction gathers the components, a
/// second pass tests the candidate containers when there are any, and the last one gives
/// the kept mesh's chunks, smoothed and decimated in bands, to the output, checked (with
/// `check`) and measured beside it.
struct Passes<'a> {
    beside: &'a std::path::Path,
    check: bool,
    /// Whether the report's component list is wanted.
    components: bool,
}

/// What `Passes::run` leaves.
enum Passed {
    /// The summary (with the stage records), the gate's defects after the last stage run
    /// and its name, and the most triangles one chunk had.
    Done { summary: Summary, defects: Vec<String>, after: &'static str, largest_window: usize },
    /// The checks replaced the surface by an empty mesh (as `Written::Emptied`).
    Emptied(Summary),
}

impl Passes<'_> {
    /// # Errors
    /// As `extract_streamed`; `Write` for the copy on disk; what `out` returns;
    /// `StreamedSmoothing`.
    fn run(
        &self,
        settings: &Settings,
        made: Made<'_>,
        info: &InputInfo,
        out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
        observer: &dyn Observer,
        known: &mut Known,
    ) -> Result<Passed, Error> {
        let prep = &settings.prep;
        let mut spill = MeshSpill::beside(self.beside)?;
        let mut selection = prep.select.is_active().then(StreamedSelection::new);
        // Prepared, the normals are the final mesh's own: none come with the chunks.
        let mut consume = |chunk: Chunk<'_>, _: Option<&[[f32; 3]]>| -> Result<(), Error> {
            let (pushed, ()) = rayon::join(
                || spill.push(chunk),
                || {
                    if let Some(s) = selection.as_mut() {
                        s.add(chunk);
                    }
                },
            );
            pushed.map_err(Error::Write)
        };
        let extracted = (made.produce)(&mut consume)?;
        let mut summary = extracted.summary;
        summary.input.streamed = Some(extracted.streamed);
        if extracted.emptied {
            return Ok(Passed::Emptied(summary));
        }
        known.value_range = Some(summary.value_range);
        known.mesh = Some((summary.triangle_count, summary.vertex_count));
        let extracted_triangles = summary.triangle_count;
        let mut selected = None;
        let mut kept_counts = (summary.vertex_count, summary.triangle_count);
        if let Some(selection) = selection {
            observer.stage("components");
            let started = Instant::now();
            let gathered = selection.finish();
            let hits = if gathered.needs_containers() {
                let mut containers = gathered.containers();
                let mut read = Replayed::new(observer, extracted_triangles);
                spill.replay(|chunk| -> Result<(), Error> {
                    read.add(chunk);
                    containers.add(chunk);
                    Ok(())
                })?;
                Some(containers.finish())
            } else {
                None
            };
            let (list, keep) = gathered.judge(hits, &prep.select);
            let kept = list.iter().filter(|s| s.verdict == crate::mesh::Verdict::Kept);
            kept_counts =
                kept.fold((0, 0), |(v, t), s| (v + s.component.vertices, t + s.component.triangles));
            selected = Some((list, keep, started.elapsed()));
        }
        // Each band a sixth of the memory limit: beside them the windows, the selection's
        // labels, the output's union-find and the checkers (3.2 GiB at 2048^3 with
        // `--preset print` and a 2 GiB limit with a quarter each; docs/benchmarks.md).
        let band = |bytes_per_vertex: u64| {
            (io::memory_limit() / BAND_SHARE / bytes_per_vertex).max(MIN_BAND_VERTICES) as usize
        };
        let smoothing = prep.smooth.map(|options| {
            let layers = extracted.streamed.window_planes.saturating_sub(1);
            let gap = made.gap;
            StreamedSmoothing::new(options, kept_counts, (layers, gap), band(SMOOTHING_BYTES_PER_VERTEX))
        });
        let target = prep.decimate.map_or(0, |d| super::prepare::target_triangles(&d, kept_counts.1));
        let decimation = prep.decimate.map(|d| {
            let target = (target > 0).then_some(StreamedTarget { triangles: target, of: kept_counts.1 });
            StreamedDecimation::new(d.max_error_mm, target, band(DECIMATION_BYTES_PER_VERTEX))
        });
        observer.stage(match (&smoothing, &decimation) {
            (Some(_), _) => "smooth",
            (None, Some(_)) => "decimate",
            (None, None) => "write",
        });
        let replaying = Instant::now();
        let later = smoothing.is_some() || decimation.is_some();
        let own_sets = settings.strict && self.components;
        let selecting_too = selected.is_some();
        let mut chain = Chain {
            keep: selected.as_mut().map(|s| &mut s.1),
            counts: (0, 0),
            reference: StreamedMeasures::new(),
            kept: (selecting_too && later).then(|| StageTally::new(self.check, own_sets)),
            smoothed: (smoothing.is_some() && decimation.is_some())
                .then(|| StageTally::new(self.check, own_sets)),
            before: VecDeque::new(),
            smoothing,
            decimation,
            // The check's count of components needs the sets.
            tallies: Tallies::new(Placement::new(settings.frame), self.check, true),
            times: [Duration::ZERO; 2],
        };
        let mut read = Replayed::new(observer, extracted_triangles);
        spill
            .replay(|chunk| {
                read.add(chunk);
                chain.take(chunk, out)
            })
            .map_err(|e| e.named(&info.path))?;
        let (smoothed, decimated) = chain.finish(out).map_err(|e| e.named(&info.path))?;
        drop(spill);
        let replay_time = replaying.elapsed();
        let Chain { counts, reference, kept: kept_tally, smoothed: smoothed_tally, tallies, times, .. } =
            chain;
        let largest_window = tallies.largest_window;
        let kept = (counts.1, counts.0);
        (summary.triangle_count, summary.vertex_count) = kept;
        known.mesh = Some(kept);
        let reference = reference.value();
        let count = tallies.sets.as_ref().map_or(0, StreamedComponents::count);
        // The gate after an intermediate stage, from what was gathered of its output; under
        // `strict` a failed one ends the run there, as in memory, with that stage's mesh.
        let record = |summary: &mut Summary,
                      tally: Option<StageTally>,
                      counts: (usize, usize),
                      seconds: Duration,
                      kind: StageKind|
         -> Option<Vec<String>> {
            let tally = tally?;
            let findings = tally.check.map(|c| c.finish(count));
            let measured = tally.measures.value();
            let defects = findings.as_ref().map_or_else(Vec::new, |f| gate(settings, f, measured.1));
            let record = StageRecord {
                seconds: seconds.as_secs_f64(),
                triangles: counts,
                defects: defects.clone(),
                kind,
            };
            let after = record.kind.describe();
            observer.stage_done(&record);
            summary.prep.push(record);
            (summary.area, summary.volume) = measured;
            if settings.strict && !defects.is_empty() {
                let closed_manifold = findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
                if self.components {
                    summary.components = tally.sets.map_or_else(Vec::new, |s| s.finish(closed_manifold));
                }
                summary.findings = findings;
                summary.defects = defects.clone();
                return Some(defects);
            }
            if !defects.is_empty() {
                log::warn!("after {after} the mesh has defects: {}", defects.join(", "));
            }
            None
        };
        let selection = selected.map(|(list, _, selecting)| (StageKind::Components(list), selecting));
        let mut last = None;
        if let Some((kind, selecting)) = selection {
            if !later {
                last = Some(((extracted_triangles, kept.0), selecting, kind));
            } else if let Some(defects) =
                record(&mut summary, kept_tally, (extracted_triangles, kept.0), selecting, kind)
            {
                let after = StageKind::Components(Vec::new()).describe();
                return Ok(Passed::Done { summary, defects, after, largest_window });
            }
        }
        if let (Some(options), Some((stats, deviation))) = (prep.smooth, smoothed) {
            let smoothing_time = if decimated.is_some() {
                times[0]
            } else {
                replay_time.saturating_sub(tallies.out_time + tallies.side_time)
            };
            // The accuracy needs the smoothed mesh's measures: from its tally, or the
            // output's when it is the last stage.
            let measured = smoothed_tally.as_ref().map(|t| t.measures.value());
            let kind = |measured: (f64, f64)| StageKind::Smooth {
                options,
                stats,
                accuracy: accuracy_of(measured, reference, deviation),
            };
            match measured {
                Some(measured) => {
                    if let Some(defects) =
                        record(&mut summary, smoothed_tally, (kept.0, kept.0), smoothing_time, kind(measured))
                    {
                        let after = kind((0.0, 0.0)).describe();
                        return Ok(Passed::Done { summary, defects, after, largest_window });
                    }
                }
                None => {
                    let measures = tallies.measures.value();
                    last = Some(((kept.0, kept.0), smoothing_time, kind(measures)));
                }
            }
        }
        if let (Some(d), Some(done)) = (prep.decimate, decimated) {
            let measured = tallies.measures.value();
            let kind = StageKind::Decimate {
                target_triangles: target,
                max_error_mm: d.max_error_mm,
                stats: done.stats,
                accuracy: accuracy_of(measured, reference, done.deviation),
                from_input: done.from_input,
            };
            let seconds = if prep.smooth.is_some() {
                times[1]
            } else {
                replay_time.saturating_sub(tallies.out_time + tallies.side_time)
            };
            (summary.vertex_count, summary.triangle_count) = done.counts;
            known.mesh = Some((done.counts.1, done.counts.0));
            last = Some(((kept.0, done.counts.1), seconds, kind));
        }
        let Some((triangles, seconds, kind)) = last else { unreachable!("the passes run for a stage") };
        if let Some(sets) = tallies.sets.as_ref() {
            debug_assert_eq!(sets.count(), count);
        }
        let defects = tallies.finish(settings, &mut summary, self.components);
        let record =
            StageRecord { seconds: seconds.as_secs_f64(), triangles, defects: defects.clone(), kind };
        let after = record.kind.describe();
        observer.stage_done(&record);
        summary.prep.push(record);
        Ok(Passed::Done { summary, defects, after, largest_window })
    }
}

/// A pass's progress: the triangles of the copy read back, for the observer.
struct Replayed<'o> {
    observer: &'o dyn Observer,
    done: u64,
    total: u64,
}

impl Replayed<'_> {
    fn new(observer: &dyn Observer, total: usize) -> Replayed<'_> {
        Replayed { observer, done: 0, total: total as u64 }
    }

    fn add(&mut self, chunk: Chunk<'_>) {
        self.done += chunk.triangles.len() as u64;
        self.observer.replayed(self.done, self.total);
    }
}

/// A stage's output gathered as it passes, for the gate after it: its check, measures and
/// (for a report of a run the gate may stop there) components.
struct StageTally {
    check: Option<StreamedCheck>,
    measures: StreamedMeasures,
    sets: Option<StreamedComponents>,
}

impl StageTally {
    fn new(check: bool, sets: bool) -> StageTally {
        StageTally {
            check: check.then(StreamedCheck::new),
            measures: StreamedMeasures::new(),
            sets: sets.then(StreamedComponents::new),
        }
    }

    fn add(&mut self, chunk: Chunk<'_>) {
        self.measures.add(chunk);
        if let Some(check) = self.check.as_mut() {
            check.add(chunk);
        }
        if let Some(sets) = self.sets.as_mut() {
            sets.add(chunk);
        }
    }
}

/// The stages after the selection that a chunk of the kept mesh goes through on its way
/// to the output: smoothing (in bands), decimation (in bands), each stage's output tallied
/// for its gate, the last one's into `tallies` beside the output.
struct Chain<'k> {
    keep: Option<&'k mut crate::mesh::Keep>,
    /// The kept mesh's vertices and triangles so far.
    counts: (usize, usize),
    /// The kept mesh's measures: what smoothing and decimation are measured against.
    reference: StreamedMeasures,
    kept: Option<StageTally>,
    smoothing: Option<StreamedSmoothing>,
    smoothed: Option<StageTally>,
    /// The kept positions of the chunks in the smoothing's band, for the decimation's
    /// deviation from the surface before smoothing.
    before: VecDeque<Vec<[f32; 3]>>,
    decimation: Option<StreamedDecimation>,
    tallies: Tallies,
    /// Time in smoothing and in decimation, each but what it handed on took.
    times: [Duration; 2],
}

/// A smoothed chunk on its way: tallied, then decimated or given to the output.
fn smoothed(
    smoothed: &mut Option<StageTally>,
    before: &mut VecDeque<Vec<[f32; 3]>>,
    decimation: &mut Option<StreamedDecimation>,
    tallies: &mut Tallies,
    time: &mut Duration,
    out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
    chunk: Chunk<'_>,
) -> Result<(), Error> {
    if let Some(t) = smoothed.as_mut() {
        t.add(chunk);
    }
    let Some(decimation) = decimation.as_mut() else {
        return tallies.take(chunk, out);
    };
    let positions = before.pop_front();
    debug_assert!(positions.as_ref().is_some_and(|p| p.len() == chunk.positions.len()));
    timed(time, &mut |c| tallies.take(c, out), |o| decimation.add(chunk, positions.as_deref(), o))
}

/// Runs `stage` with `hand` for its output, adding to `time` what the stage took but what
/// `hand` did.
fn timed<T>(
    time: &mut Duration,
    hand: &mut dyn FnMut(Chunk<'_>) -> Result<(), Error>,
    stage: impl FnOnce(&mut dyn FnMut(Chunk<'_>) -> Result<(), Error>) -> Result<T, Error>,
) -> Result<T, Error> {
    let started = Instant::now();
    let mut inner = Duration::ZERO;
    let done = stage(&mut |c| {
        let handing = Instant::now();
        let r = hand(c);
        inner += handing.elapsed();
        r
    });
    *time += started.elapsed().saturating_sub(inner);
    done
}

impl Chain<'_> {
    /// Takes a chunk of the mesh as extracted.
    ///
    /// # Errors
    /// What the output returns; `StreamedSmoothing`.
    fn take(
        &mut self,
        chunk: Chunk<'_>,
        out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
    ) -> Result<(), Error> {
        let Chain {
            keep,
            counts,
            reference,
            kept,
            smoothing,
            smoothed: tally,
            before,
            decimation,
            tallies,
            times,
        } = self;
        let chunk = match keep.as_mut() {
            Some(keep) => keep.chunk(chunk),
            None => chunk,
        };
        *counts = (chunk.end() as usize, counts.1 + chunk.triangles.len());
        if smoothing.is_none() && decimation.is_none() {
            return tallies.take(chunk, out);
        }
        reference.add(chunk);
        if let Some(t) = kept.as_mut() {
            t.add(chunk);
        }
        let [smoothing_time, decimation_time] = times;
        match (smoothing.as_mut(), decimation.as_mut()) {
            (Some(smoothing), _) => {
                if decimation.is_some() {
                    before.push_back(chunk.positions.to_vec());
                }
                let mut hand =
                    |c: Chunk<'_>| smoothed(tally, before, decimation, tallies, decimation_time, out, c);
                timed(smoothing_time, &mut hand, |o| smoothing.add(chunk, o))
            }
            (None, Some(decimation)) => decimation.add(chunk, None, &mut |c| tallies.take(c, out)),
            (None, None) => unreachable!("handled above"),
        }
    }

    /// Hands on what the bands still hold: the smoothing's statistics and deviation, and
    /// the decimation's outcome.
    ///
    /// # Errors
    /// As `take`.
    #[allow(clippy::type_complexity)]
    fn finish(
        &mut self,
        out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
    ) -> Result<(Option<(crate::mesh::SmoothStats, crate::mesh::Deviation)>, Option<DecimatedStream>), Error>
    {
        let Chain { smoothing, smoothed: tally, before, decimation, tallies, times, .. } = self;
        let [smoothing_time, decimation_time] = times;
        let smoothed_out = match smoothing.take() {
            Some(s) => {
                let mut hand =
                    |c: Chunk<'_>| smoothed(tally, before, decimation, tallies, decimation_time, out, c);
                Some(timed(smoothing_time, &mut hand, |o| s.finish(o))?)
            }
            None => None,
        };
        let decimated = match decimation.take() {
            Some(d) => Some(timed(decimation_time, &mut |c| tallies.take(c, out), |o| d.finish(o))?),
            None => None,
        };
        Ok((smoothed_out, decimated))
    }
}

/// Bytes a band of streamed decimation takes per vertex (`mesh/decimate_stream.rs`): the
/// decimation's state, the input chunks and the grids of their surfaces.
const DECIMATION_BYTES_PER_VERTEX: u64 = 400;

/// Bytes a band of streamed smoothing takes per vertex (`mesh/smooth_stream.rs`).
const SMOOTHING_BYTES_PER_VERTEX: u64 = 200;

/// The fraction of the memory limit a band of streamed smoothing or decimation is given.
const BAND_SHARE: u64 = 6;

/// The fewest vertices a band of streamed smoothing is given.
const MIN_BAND_VERTICES: u64 = 1 << 16;

/// `estimate` with print preparation (component selection, smoothing, decimation): the
/// passes of a streamed run (`Passes`), the mesh's copy in `settings.scratch_folder`, the
/// result counted instead of written and checked as the in-memory estimate checks it (the
/// gate after each stage), so the peak measured is the run's but for the writer.
///
/// # Errors
/// As `estimate`; `Write` for the copy on disk.
fn estimate_prepared(
    settings: &Settings,
    planes: &PlaneSource,
    info: &InputInfo,
    base: Option<u64>,
    components: bool,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<MeshOutcome, Error> {
    let placement = Placement::new(settings.frame);
    let mut tally = FinalSizes::start(settings)?;
    let mut out = |chunk: Chunk<'_>| tally.chunk(chunk, None);
    let Some(folder) = settings.scratch_folder.as_deref() else {
        unreachable!("`fits_estimate` asks for a scratch folder with print preparation")
    };
    let beside = folder.join("mcube-estimate");
    let passes = Passes { beside: &beside, check: settings.check, components };
    let mut produce =
        |consume: &mut Take<'_>| extract_streamed(settings, &info.path, planes, observer, Some(consume));
    let made = Made { produce: &mut produce, gap: slice_gap(settings, planes.geometry()) };
    let passed = passes.run(settings, made, info, &mut out, observer, known)?;
    let measured_peak = io::peak_resident_memory();
    let (mut summary, largest_window, sizes) = match passed {
        Passed::Emptied(summary) => {
            (summary, 0, io::estimate_sizes(&crate::mesh::Mesh::default(), &placement, None))
        }
        Passed::Done { summary, largest_window, .. } => {
            let sizes = tally.finish(&summary, observer)?;
            (summary, largest_window, sizes)
        }
    };
    summary.timings.write = Duration::ZERO;
    let measured = Measured {
        base,
        samples: planes.volume_bytes(),
        extracted: (summary.extracted.1, summary.extracted.0),
        prepared: (summary.vertex_count, summary.triangle_count),
        extraction: measured_peak,
        preparation: None,
        whole_preparation: super::peak::whole_preparation_peak(
            base,
            summary.extracted.0,
            settings.prep.smooth.is_some(),
            settings.prep.decimate.is_some(),
        ),
        windows: Some(Windows {
            window_bytes: summary.input.streamed.map_or(0, |s| s.window_planes as u64) * planes.plane_bytes(),
            mesh_streamed: true,
            largest_window_triangles: largest_window,
            union_find_measured: true,
            check_measured: settings.check,
        }),
        run_streams: run_streams(settings, planes),
    };
    let sizes = super::outcome::coloured(settings, sizes, summary.vertex_count, summary.triangle_count);
    let estimate = Estimate { sizes, peak: PeakEstimate::from_run(&measured) };
    Ok(MeshOutcome { summary, refused: None, estimate: Some(estimate), preview: None })
}

/// `--estimate` for a mesh that can go out as it is made (`fits_estimate`): one pass over
/// the windows that counts the triangles and the bytes of every format (`io::SizeTally`)
/// and measures the extraction's peak, without writing or checking, as the in-memory
/// estimate does neither (with print preparation, its passes: `estimate_prepared`).
/// `base` is the memory held before any work; `components` asks for the component list
/// (the report's). An iso outside the values with `allow_empty` estimates the empty mesh.
///
/// # Errors
/// As `extract_streamed`.
pub(super) fn estimate(
    settings: &Settings,
    planes: &PlaneSource,
    info: &InputInfo,
    base: Option<u64>,
    components: bool,
    observer: &dyn Observer,
    known: &mut Known,
) -> Result<MeshOutcome, Error> {
    if needs_passes(settings) {
        return estimate_prepared(settings, planes, info, base, components, observer, known);
    }
    let placement = Placement::new(settings.frame);
    let mut tally = FinalSizes::start(settings)?;
    let mut tallies = Tallies::new(placement, false, components);
    let mut consume = |chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>| {
        tallies.take(chunk, &mut |chunk| tally.chunk(chunk, normals))
    };
    let extracted = extract_streamed(settings, &info.path, planes, observer, Some(&mut consume))?;
    let extraction = io::peak_resident_memory();
    let largest_window = tallies.largest_window;
    let mut summary = extracted.summary;
    summary.input.streamed = Some(extracted.streamed);
    let sizes = if extracted.emptied {
        io::estimate_sizes(&crate::mesh::Mesh::default(), &placement, None)
    } else {
        tallies.finish(settings, &mut summary, components);
        // Nothing was written.
        summary.timings.write = Duration::ZERO;
        tally.finish(&summary, observer)?
    };
    known.value_range = Some(summary.value_range);
    known.mesh = Some((summary.triangle_count, summary.vertex_count));
    let counts = (summary.vertex_count, summary.triangle_count);
    let measured = Measured {
        base,
        samples: planes.volume_bytes(),
        extracted: counts,
        prepared: counts,
        extraction,
        preparation: None,
        whole_preparation: 0,
        windows: Some(Windows {
            window_bytes: extracted.streamed.window_planes as u64 * planes.plane_bytes(),
            mesh_streamed: true,
            largest_window_triangles: largest_window,
            union_find_measured: components,
            check_measured: false,
        }),
        run_streams: run_streams(settings, planes),
    };
    let sizes = super::outcome::coloured(settings, sizes, summary.vertex_count, summary.triangle_count);
    let estimate = Estimate { sizes, peak: PeakEstimate::from_run(&measured) };
    Ok(MeshOutcome { summary, refused: None, estimate: Some(estimate), preview: None })
}
