//! Splits the cell layers into z-slabs, sweeps them on rayon's pool and joins them.
//!
//! The vertex order is defined globally (see `slab.rs`), so the joined mesh is the same,
//! byte for byte, whatever the number of slabs or threads. The crossings on the plane
//! between two slabs belong to the lower slab; the upper slab refers to them by raster
//! rank, and the join rewrites those references once the lower slab's offset is known.
//! Slabs are swept in windows of a few per thread and appended in order, so that at most
//! one window's worth of mesh exists twice in memory.

use super::slab::{sweep, Grid, Scratch, SlabMesh, BOTTOM};
use crate::mesh::Mesh;
use crate::volume::Sample;
use rayon::prelude::*;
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
    let per_slab = slab_layers(layer_count, threads);
    let slabs: Vec<std::ops::Range<usize>> =
        (0..layer_count).step_by(per_slab).map(|z| z..(z + per_slab).min(layer_count)).collect();
    let done = AtomicUsize::new(0);
    let mut mesh = Mesh::default();
    // Global id of the first crossing on the top plane of the previous slab.
    let mut previous_top = 0u32;
    // Vertices and triangles per layer so far, to size the next slabs' buffers.
    let mut per_layer = (0.0f64, 0.0f64);
    let mut layers_done = 0usize;
    for window in slabs.chunks(threads * 4) {
        let guess = |layers: usize| {
            let scale = 1.25 * layers as f64;
            ((per_layer.0 * scale) as usize, (per_layer.1 * scale) as usize)
        };
        let parts: Vec<SlabMesh> = window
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
        for (part, layers) in parts.iter().zip(window) {
            let n = layers_done as f64;
            layers_done += layers.len();
            let total = layers_done as f64;
            per_layer.0 = (per_layer.0 * n + part.positions.len() as f64) / total;
            per_layer.1 = (per_layer.1 * n + part.triangles.len() as f64) / total;
        }
        // Offsets of each part; then the ids are rewritten in parallel and copied in order.
        let mut offsets = Vec::with_capacity(parts.len());
        let mut offset = mesh.positions.len() as u64;
        for part in &parts {
            offsets.push((offset as u32, previous_top));
            previous_top = (offset + u64::from(part.top_first)) as u32;
            offset += part.positions.len() as u64;
            if offset > u64::from(u32::MAX) {
                return Err(offset);
            }
        }
        for (mut part, &(offset, bottom)) in parts.into_iter().zip(&offsets) {
            if mesh.positions.is_empty() && mesh.triangles.is_empty() {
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
    }
    Ok(mesh)
}
