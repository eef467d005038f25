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

use super::prepare::gate;
use super::surface::extract_streamed;
use super::{Error, InputInfo, Known, MeshOutcome, Observer, Refusal, Settings, Summary};
use crate::io::{self, ChunkedOutput, OutputFile, Placement, PlaneSource};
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
    !settings.prep.is_active()
        && !settings.center
        && !settings.normals
        && ChunkedOutput::fits(settings.format, file)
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
    let mut check = settings.check.then(StreamedCheck::new);
    let mut sets = StreamedComponents::new();
    let mut measures = StreamedMeasures::new();
    let mut bounds = None;
    let (mut check_time, mut write_time) = (Duration::ZERO, Duration::ZERO);
    let mut consume = |chunk: Chunk<'_>| -> Result<(), Error> {
        // The file on one thread, the rest on the pool.
        let (written, took) = rayon::join(
            || {
                let started = Instant::now();
                (output.chunk(chunk), started.elapsed())
            },
            || {
                let started = Instant::now();
                // Three independent tallies.
                rayon::join(
                    || {
                        measures.add(chunk);
                        bounds = placement.extend_bounds(bounds, chunk.new_positions());
                        sets.add(chunk);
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
        write_time += written.1;
        check_time += took;
        written.0.map_err(Error::Write)
    };
    let extracted = extract_streamed(settings, &info.path, planes, observer, Some(&mut consume))?;
    let mut summary = extracted.summary;
    summary.input.streamed = Some(extracted.streamed);
    if extracted.emptied {
        // Dropping the output removes its temporary file.
        drop(output);
        return Ok(Written::Emptied(summary));
    }
    known.value_range = Some(summary.value_range);
    known.mesh = Some((summary.triangle_count, summary.vertex_count));
    let findings = check.map(|c| c.finish(sets.count()));
    (summary.area, summary.volume) = measures.value();
    summary.bounding_box = bounds;
    let closed_manifold = findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
    if components {
        summary.components = sets.finish(closed_manifold);
    }
    let defects = findings.as_ref().map_or_else(Vec::new, |f| gate(settings, f, summary.volume));
    summary.defects = defects.clone();
    summary.findings = findings;
    summary.timings.check = check_time;
    summary.timings.write = write_time;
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
