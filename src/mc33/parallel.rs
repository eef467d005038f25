//! Splits the cell layers into z-slabs, sweeps them on rayon's pool and joins them.
//!
//! The vertex order is defined globally (see `slab.rs`), so the joined mesh is the same,
//! byte for byte, whatever the number of slabs or threads. The crossings on the plane
//! between two slabs belong to the lower slab; the upper slab refers to them by raster
//! rank, and the join rewrites those references once the lower slab's offset is known.
//! Slabs are swept in windows of a few per thread and appended in order, so that at most
//! one window's worth of mesh exists twice in memory.

use super::slab::{sweep, Grid, Scratch, SlabMesh, BOTTOM};
use crate::mesh::{Chunk, Mesh};
use crate::volume::Sample;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Cell layers per slab: enough work per task, small enough to balance two to many cores.
fn slab_layers(layer_count: usize, threads: usize) -> usize {
    (layer_count / (threads * 8).max(1)).clamp(4, 12)
}

/// Sweeps every layer and joins the slabs into one mesh; `progress(done, total)` is
/// called as layers finish (from worker threads).
/// `Err` carries the vertex count reached when the mesh outgrows 32-bit indices.
pub(super) fn extract_slabs<T: Sample>(
    grid: &Grid<'_, T>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, u64> {
    let layer_count = grid.size[2] - 1;
    let threads = rayon::current_num_threads();
    let slabs = slabs_of(0..layer_count, threads);
    let mut join = Join::new(layer_count, progress);
    for window in slabs.chunks(threads * 4) {
        join.window(grid, window)?;
    }
    Ok(join.mesh)
}

/// `layers` cut into slabs for `threads` workers.
pub(super) fn slabs_of(layers: Range<usize>, threads: usize) -> Vec<Range<usize>> {
    let per_slab = slab_layers(layers.len(), threads);
    layers.clone().step_by(per_slab).map(|z| z..(z + per_slab).min(layers.end)).collect()
}

/// The mesh joined so far, and what the next slabs need from it.
pub(super) struct Join<'p> {
    /// The vertices from global id `base` on, and the triangles since the last `drain`
    /// (all of them when it is never called).
    pub(super) mesh: Mesh,
    /// Global id of `mesh.positions[0]`.
    base: u32,
    /// Global id of the first vertex added since the last `drain`.
    new_from: u32,
    /// Global id of the first crossing on the top plane of the previous slab.
    previous_top: u32,
    /// Vertices and triangles per layer so far, to size the next slabs' buffers.
    per_layer: (f64, f64),
    layers_done: usize,
    layer_count: usize,
    done: AtomicUsize,
    progress: &'p (dyn Fn(usize, usize) + Sync),
}

impl<'p> Join<'p> {
    pub(super) fn new(layer_count: usize, progress: &'p (dyn Fn(usize, usize) + Sync)) -> Self {
        Join {
            mesh: Mesh::default(),
            base: 0,
            new_from: 0,
            previous_top: 0,
            per_layer: (0.0, 0.0),
            layers_done: 0,
            layer_count,
            done: AtomicUsize::new(0),
            progress,
        }
    }

    /// Sweeps `slabs` (consecutive, the first starting where the last window ended) on the
    /// pool and appends them in order. `Err` carries the vertex count reached when the mesh
    /// outgrows 32-bit indices.
    pub(super) fn window<T: Sample>(
        &mut self,
        grid: &Grid<'_, T>,
        slabs: &[Range<usize>],
    ) -> Result<(), u64> {
        let per_layer = self.per_layer;
        let guess = |layers: usize| {
            let scale = 1.25 * layers as f64;
            ((per_layer.0 * scale) as usize, (per_layer.1 * scale) as usize)
        };
        let (done, progress, layer_count) = (&self.done, self.progress, self.layer_count);
        let parts: Vec<SlabMesh> = slabs
            .par_iter()
            .map_init(
                || Scratch::new(grid.size),
                |scratch, layers| {
                    let part = sweep(grid, layers.clone(), scratch, guess(layers.len()));
                    let n = done.fetch_add(layers.len(), Ordering::Relaxed) + layers.len();
                    progress(n, layer_count);
                    part
                },
            )
            .collect();
        for (part, layers) in parts.iter().zip(slabs) {
            let n = self.layers_done as f64;
            self.layers_done += layers.len();
            let total = self.layers_done as f64;
            self.per_layer.0 = (self.per_layer.0 * n + part.positions.len() as f64) / total;
            self.per_layer.1 = (self.per_layer.1 * n + part.triangles.len() as f64) / total;
        }
        // Offsets of each part; then the ids are rewritten in parallel and copied in order.
        let mesh = &mut self.mesh;
        let mut offsets = Vec::with_capacity(parts.len());
        let mut offset = u64::from(self.base) + mesh.positions.len() as u64;
        for part in &parts {
            offsets.push((offset as u32, self.previous_top));
            self.previous_top = (offset + u64::from(part.top_first)) as u32;
            offset += part.positions.len() as u64;
            if offset > u64::from(u32::MAX) {
                return Err(offset);
            }
        }
        for (mut part, &(offset, bottom)) in parts.into_iter().zip(&offsets) {
            if offset == 0 && mesh.positions.is_empty() && mesh.triangles.is_empty() {
                // The first part has offset 0 and no bottom references: keep its buffers.
                debug_assert_eq!(offset, 0);
                mesh.positions = std::mem::take(&mut part.positions);
                mesh.triangles = std::mem::take(&mut part.triangles);
                continue;
            }
            // Copy in parallel (rayon writes straight into the reserved capacity).
            mesh.triangles.par_extend(
                part.triangles
                    .par_iter()
                    .with_min_len(1 << 14)
                    .map(|t| t.map(|v| if v & BOTTOM != 0 { bottom + (v & !BOTTOM) } else { offset + v })),
            );
            mesh.positions.par_extend(part.positions.par_iter().with_min_len(1 << 14).copied());
        }
        Ok(())
    }

    /// The vertices added since the last `drain` (all of them when it was never called).
    pub(super) fn fresh(&self) -> &[[f32; 3]] {
        &self.mesh.positions[(self.new_from - self.base) as usize..]
    }

    /// Hands what the windows since the last call added to `consume` (with the vertices
    /// added by the call before, which only now have all their triangles), then forgets
    /// the triangles and every vertex but those just added: the next window's triangles
    /// refer to none older.
    pub(super) fn drain<E>(&mut self, consume: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>) -> Result<(), E> {
        let end = self.base + self.mesh.positions.len() as u32;
        consume(Chunk {
            base: self.base,
            positions: &self.mesh.positions,
            new_from: self.new_from,
            triangles: &self.mesh.triangles,
        })?;
        self.mesh.positions.drain(..(self.new_from - self.base) as usize);
        self.mesh.triangles.clear();
        self.base = self.new_from;
        self.new_from = end;
        Ok(())
    }
}
