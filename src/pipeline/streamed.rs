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
//! Not done here, so `run` holds the mesh for them: print preparation (smoothing,
//! decimation, component selection need the whole mesh), `center` (the offset needs the
//! bounding box before the first vertex is written), vertex normals, and outputs that are
//! not files (a stream cannot have binary STL's triangle count filled in afterwards, nor
//! PLY's and OBJ's vertices put before triangles already written).

use super::peak::{Measured, Windows};
use super::prepare::gate;
use super::surface::extract_streamed;
use super::surface::Extracted;
use super::{
    Error, Estimate, InputInfo, Known, MeshOutcome, Observer, PeakEstimate, Refusal, Settings, Summary,
};
use crate::io::{self, ChunkedOutput, OutputFile, Placement, PlaneSource, SizeTally};
use crate::mc33::Space;
use crate::mesh::{Chunk, StreamedCheck, StreamedComponents, StreamedMeasures};
use crate::volume::Geometry;
use std::time::{Duration, Instant};

/// Whether the mesh of `planes` can go to `file` as it is made, with `settings`: no stage
/// that needs the whole mesh, a format and output that suit, and slices that stay apart in
/// the mesh's f32 positions (`planes_stay_apart`).
pub(super) fn fits(settings: &Settings, file: &OutputFile, planes: &PlaneSource) -> bool {
    let apart = settings.space() == Space::Index || planes_stay_apart(planes.geometry(), planes.dims());
    apart && fits_output(settings, file)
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

/// `fits` without the geometry.
fn fits_output(settings: &Settings, file: &OutputFile) -> bool {
    fits_settings(settings) && ChunkedOutput::fits(settings.format, file)
}

/// Whether `settings` ask for no stage that needs the whole mesh: no print preparation,
/// no `center`, no vertex normals.
pub(super) fn fits_settings(settings: &Settings) -> bool {
    !settings.prep.is_active() && !settings.center && !settings.normals
}

/// Whether the run streams `planes` by itself: asked to, or the samples do not fit the
/// memory limit (or one buffer's cap), as `load` decides.
pub(super) fn run_streams(settings: &Settings, planes: &PlaneSource) -> bool {
    settings.stream || planes.volume_bytes() > io::memory_limit().min(io::MAX_SAMPLE_BYTES)
}

/// What one pass over the windows tallied beside the output.
struct Pass {
    extracted: Extracted,
    check: Option<StreamedCheck>,
    sets: Option<StreamedComponents>,
    measures: StreamedMeasures,
    bounds: Option<([f32; 3], [f32; 3])>,
    /// Time in `out`, and in the tallies beside it.
    out_time: Duration,
    side_time: Duration,
    /// The most triangles one window made.
    largest_window: usize,
}

/// Extracts the surface of `planes` window by window, giving each window's chunk to `out`
/// while the checker (with `check`), the component sets (with `components`), the measures
/// and the bounding box take it on the pool.
///
/// # Errors
/// As `extract_streamed`; what `out` returns.
#[allow(clippy::too_many_arguments)]
fn pass(
    settings: &Settings,
    planes: &PlaneSource,
    info: &InputInfo,
    placement: &Placement,
    out: &mut (dyn FnMut(Chunk<'_>) -> Result<(), Error> + Send),
    check: bool,
    components: bool,
    observer: &dyn Observer,
) -> Result<Pass, Error> {
    let mut check = check.then(StreamedCheck::new);
    let mut sets = components.then(StreamedComponents::new);
    let mut measures = StreamedMeasures::new();
    let mut bounds = None;
    let (mut out_time, mut side_time) = (Duration::ZERO, Duration::ZERO);
    let mut largest_window = 0;
    let mut consume = |chunk: Chunk<'_>| -> Result<(), Error> {
        largest_window = largest_window.max(chunk.triangles.len());
        // The output on one thread, the rest on the pool.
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
                        bounds = placement.extend_bounds(bounds, chunk.new_positions());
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
        out_time += written.1;
        side_time += took;
        written.0
    };
    let extracted = extract_streamed(settings, &info.path, planes, observer, Some(&mut consume))?;
    Ok(Pass { extracted, check, sets, measures, bounds, out_time, side_time, largest_window })
}

/// What `write` leaves.
pub(super) enum Written {
    /// The outcome (its summary with the bounding box and, when `components` was asked
    /// for, the component list) and the file not yet in place (`None` when refused).
    Done(MeshOutcome, Option<io::Pending>),
    /// The checks replaced the surface by an empty mesh (`allow_empty` with an iso outside
    /// the values): nothing was kept, and the empty mesh is the caller's to write.
    Emptied(Summary),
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
    let placement = Placement::new(settings.frame);
    let mut output = ChunkedOutput::start(file, settings.format, &placement)?;
    let mut out = |chunk: Chunk<'_>| output.chunk(chunk).map_err(Error::Write);
    // The check's count of components needs the sets.
    let with_sets = components || settings.check;
    let pass = pass(settings, planes, info, &placement, &mut out, settings.check, with_sets, observer)?;
    let mut summary = pass.extracted.summary;
    summary.input.streamed = Some(pass.extracted.streamed);
    if pass.extracted.emptied {
        // Dropping the output removes its temporary file.
        drop(output);
        return Ok(Written::Emptied(summary));
    }
    known.value_range = Some(summary.value_range);
    known.mesh = Some((summary.triangle_count, summary.vertex_count));
    let count = pass.sets.as_ref().map_or(0, StreamedComponents::count);
    let findings = pass.check.map(|c| c.finish(count));
    (summary.area, summary.volume) = pass.measures.value();
    summary.bounding_box = pass.bounds;
    let closed_manifold = findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
    if components {
        summary.components = pass.sets.map_or_else(Vec::new, |s| s.finish(closed_manifold));
    }
    let defects = findings.as_ref().map_or_else(Vec::new, |f| gate(settings, f, summary.volume));
    summary.defects = defects.clone();
    summary.findings = findings;
    summary.timings.check = pass.side_time;
    summary.timings.write = pass.out_time;
    let finishing = Instant::now();
    let pending = output.finish()?;
    summary.timings.write += finishing.elapsed();
    summary.bytes_written = pending.bytes();
    if settings.strict && !defects.is_empty() {
        // Dropping the pending file removes it.
        drop(pending);
        let refused = Refusal { after: "extraction", defects };
        return Ok(Written::Done(MeshOutcome { summary, refused: Some(refused), estimate: None }, None));
    }
    Ok(Written::Done(MeshOutcome { summary, refused: None, estimate: None }, Some(pending)))
}

/// `--estimate` for a mesh that can go out as it is made (`fits_settings`): one pass over
/// the windows that counts the triangles and the bytes of every format (`io::SizeTally`)
/// and measures the extraction's peak, without writing or checking, as the in-memory
/// estimate does neither. `base` is the memory held before any work; `components` asks for the component list (the report's).
/// An iso outside the values with `allow_empty` estimates the empty mesh.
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
    let placement = Placement::new(settings.frame);
    let mut tally = SizeTally::new(&placement);
    let mut out = |chunk: Chunk<'_>| {
        tally.add(chunk);
        Ok(())
    };
    let pass = pass(settings, planes, info, &placement, &mut out, false, components, observer)?;
    let extraction = io::peak_resident_memory();
    let mut summary = pass.extracted.summary;
    summary.input.streamed = Some(pass.extracted.streamed);
    let sizes = if pass.extracted.emptied {
        io::estimate_sizes(&crate::mesh::Mesh::default(), &placement, None)
    } else {
        (summary.area, summary.volume) = pass.measures.value();
        summary.bounding_box = pass.bounds;
        if components {
            summary.components = pass.sets.map_or_else(Vec::new, |s| s.finish(false));
        }
        tally.finish()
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
        windows: Some(Windows {
            window_bytes: pass.extracted.streamed.window_planes as u64 * planes.plane_bytes(),
            mesh_streamed: true,
            largest_window_triangles: pass.largest_window,
            union_find_measured: components,
        }),
        run_streams: run_streams(settings, planes),
    };
    let estimate = Estimate { sizes, peak: PeakEstimate::from_run(&measured) };
    summary.timings.check = pass.side_time;
    Ok(MeshOutcome { summary, refused: None, estimate: Some(estimate) })
}
