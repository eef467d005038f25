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
use crate::volume::{Geometry, Rescale, Samples};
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
    let pad = options.cap as usize;
    let size = dims.map(|d| d + 2 * pad);
    let layer_count = size[2] - 1;
    let step = window_planes.max(2) - 1;
    let windows: Vec<Range<usize>> =
        (0..layer_count).step_by(step).map(|z| z..(z + step).min(layer_count)).collect();
    let threads = rayon::current_num_threads();
    let mut join = Join::new(layer_count, progress);
    let flip = options.space == Space::Patient && geometry.is_mirroring();
    let planes = |layers: &Range<usize>| planes_of(layers, pad, dims[2]);
    std::thread::scope(|scope| {
        let mut reader = Some(read);
        let mut next = windows.first().map(|w| {
            let (r, range) = (reader.take().expect("the reader is free"), planes(w));
            scope.spawn(move || (r(range, None), r))
        });
        // The samples of the window swept last: the next read but one goes into them.
        let mut spare: Option<Samples> = None;
        for (k, layers) in windows.iter().enumerate() {
            let (samples, r) =
                next.take().expect("each window is asked for").join().expect("a read never panics");
            let samples = samples.map_err(StreamError::Read)?;
            let first_plane = planes(layers).start;
            assert_eq!(
                samples.len(),
                dims[0] * dims[1] * planes(layers).len(),
                "a window reader gave the wrong number of samples"
            );
            if let Some(w) = windows.get(k + 1) {
                let (range, spare) = (planes(w), spare.take());
                next = Some(scope.spawn(move || (r(range, spare), r)));
            }
            macro_rules! sweep {
                ($v:expr) => {{
                    let grid = Grid {
                        data: $v,
                        first_plane,
                        dims,
                        pad,
                        size,
                        rescale,
                        iso: options.iso,
                        geometry,
                        space: options.space,
                        flip,
                    };
                    join.window(&grid, &slabs_of(layers.clone(), threads))
                }};
            }
            match &samples {
                Samples::U8(v) => sweep!(v),
                Samples::I8(v) => sweep!(v),
                Samples::U16(v) => sweep!(v),
                Samples::I16(v) => sweep!(v),
                Samples::U32(v) => sweep!(v),
                Samples::I32(v) => sweep!(v),
                Samples::F32(v) => sweep!(v),
                Samples::F64(v) => sweep!(v),
            }
            .map_err(StreamError::TooManyVertices)?;
            spare = Some(samples);
            if let Some(consume) = consume.as_mut() {
                join.drain(*consume).map_err(StreamError::Consume)?;
            }
        }
        Ok(join.mesh)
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
