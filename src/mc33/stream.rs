//! Extraction of a volume that is read in windows of consecutive z-planes instead of held
//! whole: the same sweep and join as in memory (`parallel.rs`), fed one window at a time,
//! so the mesh is the same, byte for byte, whatever the window size.
//!
//! A window of cell layers needs the sample planes on both sides of each layer, so
//! consecutive windows share one plane: it is read twice. The next window is read on a
//! thread of its own while the pool sweeps the current one, into the memory of the window
//! swept before (fresh pages cost as much to fault in as to fill), so at most two windows
//! of samples exist at once. The mesh is either joined whole, as in memory, or handed out
//! window by window (`Chunk`) and forgotten, so that only two windows of it exist at once.
//!
//! Handed out, the chunks can carry their new vertices' normals from the field's gradient
//! (`mc33::normals`), the ones the whole volume gives them: a window's vertices need the
//! plane below its first and the plane above its last, so its chunk waits for the next
//! window's samples, and one plane of it is kept for the window after. In patient space,
//! the positions the normals are computed at come from a second sweep of the same windows
//! in index space, as in memory (the same vertices in the same order).

use super::normals::{window_normals, Planes};
use super::parallel::{slabs_of, Join};
use super::slab::Grid;
use super::{ExtractOptions, Space};
use crate::mesh::{Chunk, Mesh};
use crate::volume::{Geometry, Rescale, Sample, Samples};
use std::ops::Range;

/// Why a streamed extraction stopped.
#[derive(Debug)]
pub enum StreamError<E> {
    /// Reading a window failed.
    Read(E),
    /// The consumer of the mesh's chunks failed.
    Consume(E),
    /// The mesh outgrew 32-bit vertex indices (the vertex count reached).
    TooManyVertices(u64),
}

/// The volume planes that grid layers `layers` read, for `pad` pad planes below the first
/// volume plane and a volume of `depth` planes.
fn planes_of(layers: &Range<usize>, pad: usize, depth: usize) -> Range<usize> {
    let first = layers.start.max(pad) - pad;
    let end = (layers.end + 1).saturating_sub(pad).min(depth);
    first..end.max(first)
}

/// What reads a window: the samples of a range of z-planes (x fastest, as in a `Volume`),
/// given the samples of a window already swept to reuse their memory, when there is one.
pub type Reader<'a, E> = dyn FnMut(Range<usize>, Option<Samples>) -> Result<Samples, E> + Send + 'a;

/// What takes the mesh chunk by chunk, when it is not kept whole.
pub type Consumer<'a, E> = dyn FnMut(Chunk<'_>) -> Result<(), E> + 'a;

/// What takes the mesh chunk by chunk with the unit outward normals from the field of the
/// chunk's new vertices (`Chunk::new_positions`, in that order).
pub type NormalConsumer<'a, E> = dyn FnMut(Chunk<'_>, &[[f32; 3]]) -> Result<(), E> + 'a;

/// Where a streamed extraction's mesh goes.
pub(super) enum Out<'c, 'a, E> {
    /// Kept whole.
    Whole,
    /// Handed out chunk by chunk.
    Chunks(&'c mut Consumer<'a, E>),
    /// Handed out chunk by chunk with the normals from the field.
    WithNormals(&'c mut NormalConsumer<'a, E>),
}

/// A sweep fed one window of planes at a time by its caller: the windows of cell layers
/// of a volume of `dims` samples, `window_planes` planes each, in order (a copy of the
/// geometry is kept: a per-slice one is a few vectors of one value per slice). `extract_windows`
/// drives one with a reader; the streamed label path (`mc33::label`) feeds one per label.
pub(crate) struct Sweep<'a> {
    dims: [usize; 3],
    pad: usize,
    size: [usize; 3],
    geometry: Geometry,
    rescale: Rescale,
    iso: f64,
    space: Space,
    flip: bool,
    /// The cell layers of each window, and the next one to sweep.
    windows: Vec<Range<usize>>,
    next: usize,
    threads: usize,
    join: Join<'a>,
}

impl<'a> Sweep<'a> {
    /// A sweep of a volume of `dims` samples with `geometry` and `rescale`, in windows of
    /// `window_planes` (two or more) planes; `progress(done, total)` counts cell layers.
    pub(crate) fn new(
        dims: [usize; 3],
        geometry: Geometry,
        rescale: Rescale,
        options: &ExtractOptions,
        window_planes: usize,
        progress: &'a (dyn Fn(usize, usize) + Sync),
    ) -> Sweep<'a> {
        let pad = options.cap as usize;
        let size = dims.map(|d| d + 2 * pad);
        let layer_count = size[2] - 1;
        let step = window_planes.max(2) - 1;
        let windows = (0..layer_count).step_by(step).map(|z| z..(z + step).min(layer_count)).collect();
        let flip = options.space == Space::Patient && geometry.is_mirroring();
        Sweep {
            dims,
            pad,
            size,
            geometry,
            rescale,
            iso: options.iso,
            space: options.space,
            flip,
            windows,
            next: 0,
            threads: rayon::current_num_threads(),
            join: Join::new(layer_count, progress),
        }
    }

    /// The volume planes the `k`-th window reads.
    fn planes(&self, k: usize) -> Option<Range<usize>> {
        self.windows.get(k).map(|layers| planes_of(layers, self.pad, self.dims[2]))
    }

    /// The windows, swept or to sweep.
    pub(crate) fn window_count(&self) -> usize {
        self.windows.len()
    }

    /// The volume planes the next window reads, `None` once every window is swept.
    pub(crate) fn next_planes(&self) -> Option<Range<usize>> {
        self.planes(self.next)
    }

    /// Sweeps the next window from `data`, the samples of its planes (`next_planes`), and
    /// gives what it added to `consume` when there is one. `Err` carries the vertex count
    /// reached when the mesh outgrows 32-bit indices.
    ///
    /// # Panics
    /// When every window is swept, or `data` does not hold the window's planes.
    pub(crate) fn push<T: Sample, E>(
        &mut self,
        data: &[T],
        consume: Option<&mut Consumer<'_, E>>,
    ) -> Result<(), StreamError<E>> {
        let layers = self.windows[self.next].clone();
        let planes = self.planes(self.next).expect("a window is left to sweep");
        assert_eq!(
            data.len(),
            self.dims[0] * self.dims[1] * planes.len(),
            "a window was given the wrong number of samples"
        );
        self.next += 1;
        let grid = Grid {
            data,
            first_plane: planes.start,
            dims: self.dims,
            pad: self.pad,
            size: self.size,
            rescale: self.rescale,
            iso: self.iso,
            geometry: &self.geometry,
            space: self.space,
            flip: self.flip,
        };
        self.join.window(&grid, &slabs_of(layers, self.threads)).map_err(StreamError::TooManyVertices)?;
        if let Some(consume) = consume {
            self.join.drain(consume).map_err(StreamError::Consume)?;
        }
        Ok(())
    }

    /// The mesh joined (all of it when no window was consumed; else the last window's
    /// vertices).
    pub(crate) fn finish(self) -> Mesh {
        self.join.mesh
    }
}

/// Gives the chunk of the window `sweep` swept last to `consume`, with the normals of its
/// new vertices computed from `parts` (that window's planes and its neighbours') at their
/// positions in index space (`index`'s same vertices, in patient space; its own
/// otherwise); `index` then forgets them too.
fn hand_with_normals<E>(
    sweep: &mut Sweep<'_>,
    index: Option<&mut Sweep<'_>>,
    parts: &[Planes<'_>],
    consume: &mut NormalConsumer<'_, E>,
) -> Result<(), StreamError<E>> {
    let fresh = sweep.join.fresh();
    let at = index.as_ref().map_or(fresh, |index| index.join.fresh());
    assert_eq!(at.len(), fresh.len(), "the index-space sweep makes the same vertices");
    let normals = window_normals(sweep.dims, &sweep.geometry, sweep.rescale, parts, at, sweep.space);
    if let Some(index) = index {
        index.join.drain(&mut |_| Ok::<(), std::convert::Infallible>(())).unwrap_or_else(|n| match n {});
    }
    sweep.join.drain(&mut |chunk| consume(chunk, &normals)).map_err(StreamError::Consume)
}

/// Keeps plane `plane` of `held` (which holds planes `held_planes`) in `below`, reusing its
/// memory; leaves `below` as it is when `held` does not hold that plane.
fn keep_plane(
    below: &mut Option<(Samples, Range<usize>)>,
    held: &Samples,
    held_planes: &Range<usize>,
    plane: usize,
) {
    if !held_planes.contains(&plane) {
        return;
    }
    let size = held.len() / held_planes.len();
    let mut kept = match below.take() {
        Some((mut samples, _)) if samples.sample_type() == held.sample_type() => {
            samples.clear();
            samples
        }
        _ => Samples::empty(held.sample_type()),
    };
    let at = (plane - held_planes.start) * size;
    kept.extend_from(held, at..at + size);
    *below = Some((kept, plane..plane + 1));
}

/// Extracts the isosurface of a volume of `dims` samples read through `read`, at most
/// `window_planes` (two or more) planes at once. `progress(done, total)` counts cell
/// layers. Handed `out` (chunks, or chunks with normals), each window's part of the mesh
/// goes to it once joined (with normals, once the next window is read), and the mesh
/// returned holds only the last window's vertices; kept whole, the whole mesh.
#[allow(clippy::too_many_arguments)]
pub(super) fn extract_windows<E: Send>(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    options: &ExtractOptions,
    window_planes: usize,
    read: &mut Reader<'_, E>,
    mut out: Out<'_, '_, E>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, StreamError<E>> {
    let mut sweep = Sweep::new(dims, geometry.clone(), rescale, options, window_planes, progress);
    let with_normals = matches!(out, Out::WithNormals(_));
    let quiet: &(dyn Fn(usize, usize) + Sync) = &|_, _| {};
    let mut index = (with_normals && options.space == Space::Patient).then(|| {
        let options = options.clone().space(Space::Index);
        Sweep::new(dims, geometry.clone(), rescale, &options, window_planes, quiet)
    });
    std::thread::scope(|scope| {
        let mut reader = Some(read);
        let mut next = sweep.next_planes().map(|range| {
            let r = reader.take().expect("the reader is free");
            scope.spawn(move || (r(range, None), r))
        });
        // The samples of the window swept last: the next read but one goes into them.
        let mut spare: Option<Samples> = None;
        // With normals: the window swept last, whose chunk waits for the next window, and
        // the plane below it.
        let mut waiting: Option<(Samples, Range<usize>)> = None;
        let mut below: Option<(Samples, Range<usize>)> = None;
        while let Some(planes) = sweep.next_planes() {
            let (samples, r) =
                next.take().expect("each window is asked for").join().expect("a read never panics");
            let samples = samples.map_err(StreamError::Read)?;
            assert_eq!(
                samples.len(),
                dims[0] * dims[1] * planes.len(),
                "a window reader gave the wrong number of samples"
            );
            if let (Some((held, held_planes)), Out::WithNormals(consume)) = (waiting.take(), &mut out) {
                let mut parts = vec![Planes { samples: &held, planes: &held_planes }];
                parts.extend(below.as_ref().map(|(samples, planes)| Planes { samples, planes }));
                parts.push(Planes { samples: &samples, planes: &planes });
                hand_with_normals(&mut sweep, index.as_mut(), &parts, &mut **consume)?;
                if let Some(plane) = planes.start.checked_sub(1) {
                    keep_plane(&mut below, &held, &held_planes, plane);
                }
                spare = Some(held);
            }
            if let Some(range) = sweep.planes(sweep.next + 1) {
                let spare = spare.take();
                next = Some(scope.spawn(move || (r(range, spare), r)));
            }
            let consume = match &mut out {
                Out::Chunks(consume) => Some(&mut **consume),
                Out::Whole | Out::WithNormals(_) => None,
            };
            push_samples(&mut sweep, &samples, consume)?;
            if let Some(index) = index.as_mut() {
                push_samples(index, &samples, None)?;
            }
            if with_normals {
                waiting = Some((samples, planes));
            } else {
                spare = Some(samples);
            }
        }
        if let (Some((held, held_planes)), Out::WithNormals(consume)) = (waiting.take(), &mut out) {
            let mut parts = vec![Planes { samples: &held, planes: &held_planes }];
            parts.extend(below.as_ref().map(|(samples, planes)| Planes { samples, planes }));
            hand_with_normals(&mut sweep, index.as_mut(), &parts, &mut **consume)?;
        }
        Ok(sweep.finish())
    })
}

/// `Sweep::push` of samples of any type.
fn push_samples<E>(
    sweep: &mut Sweep<'_>,
    samples: &Samples,
    consume: Option<&mut Consumer<'_, E>>,
) -> Result<(), StreamError<E>> {
    match samples {
        Samples::U8(v) => sweep.push(v, consume),
        Samples::I8(v) => sweep.push(v, consume),
        Samples::U16(v) => sweep.push(v, consume),
        Samples::I16(v) => sweep.push(v, consume),
        Samples::U32(v) => sweep.push(v, consume),
        Samples::I32(v) => sweep.push(v, consume),
        Samples::F32(v) => sweep.push(v, consume),
        Samples::F64(v) => sweep.push(v, consume),
    }
}

#[cfg(test)]
mod tests {
    use super::planes_of;

    #[test]
    fn windows_read_the_planes_their_layers_touch() {
        // Capped: grid layer 0 lies between the pad plane and volume plane 0.
        assert_eq!(planes_of(&(0..3), 1, 10), 0..3);
        assert_eq!(planes_of(&(3..6), 1, 10), 2..6);
        assert_eq!(planes_of(&(9..11), 1, 10), 8..10);
        // Uncapped: layer z lies between planes z and z + 1.
        assert_eq!(planes_of(&(0..3), 0, 10), 0..4);
        assert_eq!(planes_of(&(6..9), 0, 10), 6..10);
    }
}
