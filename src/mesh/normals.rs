//! Vertex normals from the mesh itself: the sum of the incident triangles' normals weighted
//! by their areas (the cross products, unnormalised), normalised per vertex.
//!
//! Used after smoothing or decimation, when the vertices no longer lie on the extraction's
//! grid edges and the field's gradient there would need the volume again. A vertex with no
//! triangles, or whose triangles cancel, gets (0, 0, 0). Triangles with out-of-range indices
//! are skipped. `StreamedNormals` gives the same normals to a mesh that arrives in chunks.

use super::{Chunk, Mesh};
use crate::geom::{triangle_cross, V3};

/// Unit outward vertex normals (the winding's side), area-weighted.
///
/// # Cost
/// O(triangles + vertices), sequential; 24 bytes per vertex.
pub fn area_weighted_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    let n = mesh.positions.len();
    let mut sum = vec![[0.0f64; 3]; n];
    for t in mesh.triangles.iter().filter(|t| t.iter().all(|&i| (i as usize) < n)) {
        let w = triangle_cross(&mesh.positions, t);
        for &i in t {
            let s = &mut sum[i as usize];
            *s = crate::geom::add(*s, w);
        }
    }
    sum.iter().map(|&s| crate::geom::unit_f32(s)).collect()
}
/// What takes a chunk with the normals of its new vertices.
pub type WithNormals<'a, E> = dyn FnMut(Chunk<'_>, &[[f32; 3]]) -> Result<(), E> + 'a;

/// The chunk not yet handed on: its first vertex id and first new id, the positions from
/// its first vertex on, and its triangles.
struct Held(u32, u32, Vec<[f32; 3]>, Vec<[u32; 3]>);

/// `area_weighted_normals` of a mesh that arrives in chunks (`Chunk`, in order) and is
/// never whole: each chunk is handed on with the normals of its new vertices once the next
/// chunk has come (the last whose triangles can name them), the last one by `finish`. The
/// sums run over the triangles in the mesh's order, so the normals are those of the whole
/// mesh to the bit. Holds one chunk and 24 bytes per vertex of two chunks.
#[derive(Default)]
pub struct StreamedNormals {
    held: Option<Held>,
    /// The sums of the vertices from `sums_from` on.
    sums: Vec<V3>,
    sums_from: u32,
}

impl StreamedNormals {
    /// Nothing received yet.
    pub fn new() -> StreamedNormals {
        StreamedNormals::default()
    }

    /// Takes `chunk`, and hands the one before it to `out` with its new vertices' normals.
    ///
    /// # Errors
    /// What `out` returns.
    pub fn add<E>(&mut self, chunk: Chunk<'_>, out: &mut WithNormals<'_, E>) -> Result<(), E> {
        if self.held.is_none() {
            self.sums_from = chunk.base;
        }
        debug_assert!(chunk.base >= self.sums_from, "a chunk names no vertex handed on");
        self.sums.resize((chunk.end() - self.sums_from) as usize, [0.0; 3]);
        for t in chunk.triangles {
            let local = t.map(|v| v - chunk.base);
            let w = triangle_cross(chunk.positions, &local);
            for &v in t {
                let s = &mut self.sums[(v - self.sums_from) as usize];
                *s = crate::geom::add(*s, w);
            }
        }
        self.hand_on(chunk.new_from, out)?;
        self.held =
            Some(Held(chunk.base, chunk.new_from, chunk.positions.to_vec(), chunk.triangles.to_vec()));
        Ok(())
    }

    /// Hands on the chunk held (if any), whose new vertices end at `complete`.
    fn hand_on<E>(&mut self, complete: u32, out: &mut WithNormals<'_, E>) -> Result<(), E> {
        let Some(Held(base, new_from, positions, triangles)) = self.held.take() else { return Ok(()) };
        let done = (complete - self.sums_from) as usize;
        let first = (new_from - self.sums_from) as usize;
        let normals: Vec<[f32; 3]> =
            self.sums[first..done].iter().map(|&s| crate::geom::unit_f32(s)).collect();
        out(Chunk { base, positions: &positions, new_from, triangles: &triangles }, &normals)?;
        self.sums.drain(..done);
        self.sums_from = complete;
        Ok(())
    }

    /// Hands on the last chunk.
    ///
    /// # Errors
    /// What `out` returns.
    pub fn finish<E>(mut self, out: &mut WithNormals<'_, E>) -> Result<(), E> {
        let end = self.sums_from + self.sums.len() as u32;
        self.hand_on(end, out)
    }
}
