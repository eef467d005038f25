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
//! What it does not do: compute normals from the field (they need samples around every
//! vertex after the windows are gone).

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

/// Extracts the isosurface of a volume of `dims` samples read through `read`, at most
/// `window_planes` (two or more) planes at once. `progress(done, total)` counts cell
/// layers. With `consume`, each window's part of the mesh goes to it once joined, and the
/// mesh returned holds only the last window's vertices; without, the whole mesh.
#[allow(clippy::too_many_arguments)]
pub(super) fn extract_windows<E: Send>(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    options: &ExtractOptions,
    window_planes: usize,
    read: &mut Reader<'_, E>,
    mut consume: Option<&mut Consumer<'_, E>>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, StreamError<E>> {
    let mut sweep = Sweep::new(dims, geometry.clone(), rescale, options, window_planes, progress);
    std::thread::scope(|scope| {
        let mut reader = Some(read);
        let mut next = sweep.next_planes().map(|range| {
            let r = reader.take().expect("the reader is free");
            scope.spawn(move || (r(range, None), r))
        });
        // The samples of the window swept last: the next read but one goes into them.
        let mut spare: Option<Samples> = None;
        while let Some(planes) = sweep.next_planes() {
            let (samples, r) =
                next.take().expect("each window is asked for").join().expect("a read never panics");
            let samples = samples.map_err(StreamError::Read)?;
            assert_eq!(
                samples.len(),
                dims[0] * dims[1] * planes.len(),
                "a window reader gave the wrong number of samples"
            );
            if let Some(range) = sweep.planes(sweep.next + 1) {
                let spare = spare.take();
                next = Some(scope.spawn(move || (r(range, spare), r)));
            }
            let consume = consume.as_deref_mut();
            match &samples {
                Samples::U8(v) => sweep.push(v, consume),
                Samples::I8(v) => sweep.push(v, consume),
                Samples::U16(v) => sweep.push(v, consume),
                Samples::I16(v) => sweep.push(v, consume),
                Samples::U32(v) => sweep.push(v, consume),
                Samples::I32(v) => sweep.push(v, consume),
                Samples::F32(v) => sweep.push(v, consume),
                Samples::F64(v) => sweep.push(v, consume),
            }?;
            spare = Some(samples);
        }
        Ok(sweep.finish())
    })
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
