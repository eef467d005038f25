//! Label maps read in windows of planes (`load`'s `Source::Planes`): the meshes, files and
//! report `labels.rs` makes of the whole map, byte for byte, with the map never whole;
//! except that smoothing and decimation run label by label here, where the whole map's
//! labels are prepared together (`joint.rs`), which differs only where labels touch (and
//! a warning says so).
//!
//! Three passes. The first reads the map's windows and gathers the labels' boxes
//! (`volume::labels::window_label_boxes`), so that the same checks as in memory are made
//! before anything is written. The second reads the windows again and gives each to the
//! stream of every label whose region it crosses (`mc33::LabelStream`, in parallel over
//! the labels), which sweeps its own indicator window by window and hands its chunks to
//! one file beside the outputs for all the labels (`io::PartSpill`: one descriptor however
//! many labels). The third gives each label's chunks back, label after label, to the
//! streamed stages of a single mesh (`streamed::write_made`: print preparation in passes,
//! the check, the chunk writer) and its file.
//!
//! Memory: two windows of the map (one read while the other is used); for each label
//! that a plane crosses, one window of its indicator (a byte per sample of its region's
//! planes), the windows sized so that those of the labels crossing any one plane take a
//! quarter of the memory limit together (two planes each at least: a map whose labels'
//! regions overlap by the hundred across the whole plane needs more); the mesh of one
//! window per label; then one label's streamed stages at a time (in memory, labels are
//! meshed in parallel: here the limit holds for the largest label too).
//! A source read in order (compressed data, several data files) is opened again for the
//! second pass. Vertex normals (`--normals`: area-weighted, as in memory) are the streamed
//! stages' (`mesh::StreamedNormals`). Not done here: grids whose slices f32 cannot keep
//! apart (`streamed::fits_labels`; `run` reads those whole).

use super::labels::{make_folder, to_mesh, LabelResult, LabelsSummary};
use super::streamed::{slice_gap, write_made, Made, Written};
use super::surface::{window_planes, Extracted, Take};
use super::{
    Error, InputInfo, Known, LabelSelection, Observer, Settings, Silent, Streamed, Summary, Timings,
};
use crate::io::{self, LabelEntry, PartSpill, PlaneSource};
use crate::mc33::{self, LabelStream};
use crate::mesh::{Chunk, Mesh};
use crate::volume::labels::{merge_label_boxes, region_of, window_label_boxes, LabelBox};
use crate::volume::Samples;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The most planes of a label's indicator window when its mesh is smoothed (thin chunks
/// keep the smoothing bands small, as for a volume).
const SMOOTHED_LABEL_PLANES: usize = 17;

/// Meshes the labels of the map `planes` (as `load` opened it from `input.path`) chosen by
/// `selection`, named by `names`, into `folder`: `labels::mesh_labels`' outcome and files.
/// `reopen` opens the map again, for a source that is read in order.
///
/// # Errors
/// As `labels::mesh_labels`; `Read` for a window that cannot be read; `Write` for the
/// chunks' file beside the outputs; `Interrupted` once a stop was requested (checked
/// before each window and each label); `StreamedSmoothing` as for a single mesh.
#[allow(clippy::too_many_arguments)]
pub(super) fn mesh_labels(
    settings: &Settings,
    planes: PlaneSource,
    reopen: &dyn Fn() -> Result<PlaneSource, Error>,
    input: &InputInfo,
    selection: &LabelSelection,
    names: &BTreeMap<i64, LabelEntry>,
    folder: &Path,
    observer: &dyn Observer,
) -> Result<LabelsSummary, Error> {
    observer.stage("labels");
    let started = Instant::now();
    let window = window_planes(&planes, io::memory_limit());
    let mut boxes = Vec::new();
    let map_error = |source| Error::LabelMap { path: input.path.clone(), source };
    each_window(&planes, window, observer, &|| None, &mut |samples, first| {
        let found = window_label_boxes(samples, planes.dims(), first).map_err(map_error)?;
        merge_label_boxes(&mut boxes, &found);
        Ok(())
    })?;
    let labels = to_mesh(&boxes, selection, &input.path, planes.rescale())?;
    if super::joint::together(settings, labels.len()) {
        log::warn!(
            "{}: a label map read in windows is smoothed and decimated label by label, so where labels touch their shared faces may part; with a memory limit that holds the map whole, touching labels are prepared together",
            input.path.display()
        );
    }
    let scan_seconds = started.elapsed().as_secs_f64();
    let paths = make_folder(settings, folder, &labels, names)?;

    observer.stage("extract");
    let planes = if planes.reads_in_order() {
        let again = reopen()?;
        if (again.dims(), again.sample_type()) != (planes.dims(), planes.sample_type()) {
            return Err(changed(&input.path));
        }
        again
    } else {
        planes
    };
    let dims = planes.dims();
    let most = if settings.prep.smooth.is_some() { window.min(SMOOTHED_LABEL_PLANES) } else { window };
    let own = own_planes(dims, &labels, io::memory_limit() / 4, most);
    let mut streams: Vec<Fed> = labels
        .iter()
        .zip(&own)
        .map(|(label, &planes)| {
            let stream = LabelStream::new(dims, label, settings.space(), planes);
            Fed {
                covers: stream.planes(),
                windows: stream.windows(),
                stream: Some(stream),
                time: Duration::ZERO,
            }
        })
        .collect();
    let spill = Mutex::new(PartSpill::beside(&folder.join("labels"), labels.len())?);
    let made = AtomicU64::new(0);
    let geometry = planes.geometry();
    let windows = each_window(
        &planes,
        window,
        observer,
        &|| Some(made.load(Ordering::Relaxed)),
        &mut |samples, first| {
            let held = first..first + samples.len() / (dims[0] * dims[1]);
            streams
                .par_iter_mut()
                .enumerate()
                .filter(|(_, fed)| fed.covers.start < held.end && held.start < fed.covers.end)
                .try_for_each(|(part, fed)| {
                    let Some(stream) = fed.stream.as_mut() else { unreachable!("a label is fed until done") };
                    let feeding = Instant::now();
                    let mut keep = |chunk: Chunk<'_>| -> Result<(), Error> {
                        made.fetch_add(chunk.triangles.len() as u64, Ordering::Relaxed);
                        let mut spill = spill.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                        spill.push(part, chunk).map_err(Error::Write)
                    };
                    let result = stream.feed(samples, first, geometry, &mut keep);
                    fed.time += feeding.elapsed();
                    if stream.is_done() {
                        // Its buffers go: the labels after it need the memory.
                        fed.stream = None;
                    }
                    result.map_err(|e| match e {
                        mc33::StreamError::Read(e) | mc33::StreamError::Consume(e) => e,
                        mc33::StreamError::TooManyVertices(vertices) => {
                            Error::Extract(mc33::Error::TooManyVertices { vertices })
                        }
                    })
                })
        },
    )?;
    debug_assert!(streams.iter().all(|f| f.stream.is_none()), "every label's windows were swept");
    let mut spill = spill.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    spill.finish()?;

    observer.stage("mesh");
    let gap = slice_gap(settings, geometry);
    let shape = (dims, planes.sample_type(), geometry.spacing_mm());
    let mut results = Vec::with_capacity(labels.len());
    for (part, ((label, path), (&planes_per_window, fed))) in
        labels.iter().zip(&paths).zip(own.iter().zip(&streams)).enumerate()
    {
        let (own_windows, extract) = (fed.windows, fed.time);
        if io::stop_requested() {
            return Err(Error::Interrupted);
        }
        let writing = Instant::now();
        let (vertices, triangles) = spill.counts(part);
        let mut produce = |consume: &mut Take<'_>| -> Result<Extracted, Error> {
            spill.replay(part, |chunk| consume(chunk, None))?;
            let mut summary = Summary::of_mesh(shape, &Mesh::default(), (0.0, 1.0), 0.5);
            summary.input = input.clone();
            (summary.triangle_count, summary.vertex_count) = (triangles, vertices);
            summary.extracted = (triangles, vertices);
            summary.timings = Timings { extract, ..Timings::default() };
            let streamed =
                Streamed { window_planes: planes_per_window, windows: own_windows, mesh_streamed: true };
            Ok(Extracted { mesh: Mesh::default(), normals: None, summary, streamed, emptied: false })
        };
        let file = io::OutputFile::prepare(path)?;
        let made = Made { produce: &mut produce, gap };
        let written = write_made(settings, made, input, file, false, &Silent, &mut Known::default())?;
        let Written::Done(outcome, pending) = written else {
            unreachable!("a label's mesh is never replaced by an empty one")
        };
        if let Some(pending) = pending {
            pending.commit()?;
        }
        results.push(LabelResult {
            label: label.label,
            name: names.get(&label.label).map(|e| e.name.clone()),
            colour: None,
            path: path.clone(),
            region: *label,
            kept: outcome.refused.is_none(),
            summary: outcome.summary,
            seconds: (extract + writing.elapsed()).as_secs_f64(),
        });
        observer.advance(part + 1, labels.len());
    }
    drop(spill);
    let refused = results.iter().filter(|l| !l.kept).map(|l| l.label).collect();
    let mut input = input.clone();
    input.streamed = Some(Streamed { window_planes: window, windows, mesh_streamed: true });
    Ok(LabelsSummary {
        input,
        output: folder.to_path_buf(),
        one_file: false,
        file_bytes: None,
        refused,
        dims,
        sample_type: planes.sample_type().name(),
        spacing_mm: geometry.spacing_mm(),
        labels_present: boxes.len(),
        labels: results,
        load_seconds: 0.0,
        scan_seconds,
        mesh_seconds: started.elapsed().as_secs_f64() - scan_seconds,
        preview: None,
        joint: None,
    })
}

/// One label's stream while it is fed (dropped once done), the map's planes it covers, its
/// windows and the time spent feeding it.
struct Fed {
    stream: Option<LabelStream>,
    covers: std::ops::Range<usize>,
    windows: usize,
    time: Duration,
}

/// The error for a map at `path` that is not the same file when opened again.
pub(super) fn changed(path: &Path) -> Error {
    let source =
        std::io::Error::other("it changed between the passes over it (opened again, it is another volume)");
    Error::Read(io::ReadError::ReadFile { path: path.to_path_buf(), source })
}

/// Reads every plane of `planes` once, in windows of `window` planes (none shared), the
/// next window read while `each` takes the current one with its first plane; tells the
/// observer the bytes read (and `made()`, the triangles so far). Returns the windows read.
///
/// # Errors
/// `Read`; `Interrupted` once a stop was requested; what `each` returns.
fn each_window(
    planes: &PlaneSource,
    window: usize,
    observer: &dyn Observer,
    made: &(dyn Fn() -> Option<u64> + Sync),
    each: &mut dyn FnMut(&Samples, usize) -> Result<(), Error>,
) -> Result<usize, Error> {
    let depth = planes.dims()[2];
    let starts: Vec<usize> = (0..depth).step_by(window.max(1)).collect();
    let range = |z: usize| z..(z + window).min(depth);
    let read = |z: usize, spare: Option<Samples>| -> Result<Samples, Error> {
        if io::stop_requested() {
            return Err(Error::Interrupted);
        }
        Ok(planes.read_reusing(range(z), spare)?.0)
    };
    std::thread::scope(|scope| {
        let mut next = starts.first().map(|&z| scope.spawn(move || read(z, None)));
        // The window used last: the read after the next goes into its memory.
        let mut spare: Option<Samples> = None;
        for (k, &z) in starts.iter().enumerate() {
            let samples = next.take().expect("each window is read").join().expect("a read never panics")?;
            if let Some(&after) = starts.get(k + 1) {
                let spare = spare.take();
                next = Some(scope.spawn(move || read(after, spare)));
            }
            each(&samples, z)?;
            observer.streamed(range(z).end as u64 * planes.plane_bytes(), planes.volume_bytes(), made());
            spare = Some(samples);
        }
        Ok(starts.len())
    })
}

/// Planes per indicator window of each of `labels` (of a map of `dims` samples): the
/// windows of the labels whose regions share a plane take `budget` bytes at most together
/// (a byte per sample of a region's plane), each two planes at least and `most` at most.
fn own_planes(dims: [usize; 3], labels: &[LabelBox], budget: u64, most: usize) -> Vec<usize> {
    let regions: Vec<([usize; 3], [usize; 3])> = labels.iter().map(|l| region_of(dims, l)).collect();
    let mut crowd = vec![0u64; dims[2]];
    for (start, size) in &regions {
        let area = (size[0] * size[1]) as u64;
        for at in &mut crowd[start[2]..start[2] + size[2]] {
            *at += area;
        }
    }
    regions
        .iter()
        .map(|(start, size)| {
            let most_crowded = crowd[start[2]..start[2] + size[2]].iter().copied().max().unwrap_or(1);
            ((budget / most_crowded.max(1)) as usize).clamp(2, most.max(2))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indicator_windows_share_the_budget_where_regions_overlap() {
        let dims = [100, 100, 50];
        let label = |label, min: [usize; 3], max: [usize; 3]| LabelBox { label, min, max, voxels: 1 };
        // Regions (grown by one): a 100x100 slab over z 0..21, a 10x10 column over z
        // 10..41 that shares planes with it, and a 10x10 one alone over z 44..50.
        let labels = [
            label(1, [0, 0, 0], [99, 99, 19]),
            label(2, [1, 1, 11], [8, 8, 39]),
            label(3, [1, 1, 45], [8, 8, 49]),
        ];
        let own = own_planes(dims, &labels, 100_000, 64);
        // 100 000 / (10 000 + 100) planes; the column the same where they meet; the lone
        // one up to the most.
        assert_eq!(own, [9, 9, 64]);
        assert_eq!(own_planes(dims, &labels, 1_000, 64), [2, 2, 10]);
    }
}
