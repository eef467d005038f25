//! Surface area and enclosed volume, accumulated in f64.
//!
//! The volume is the divergence-theorem sum of signed tetrahedra against the first vertex:
//! exact for a closed, consistently wound mesh, meaningless for an open one. Units are those
//! of the positions (mm^2 and mm^3 for a patient-space mesh). Both sums run in parallel over
//! fixed-size chunks added in order, so the result does not depend on the thread count.

use super::{Chunk, Mesh};
use crate::geom::{cross, dot, sub};
use rayon::prelude::*;

const CHUNK: usize = 1 << 16;

fn corners(mesh: &Mesh, t: &[u32; 3]) -> [[f64; 3]; 3] {
    t.map(|i| mesh.positions[i as usize].map(f64::from))
}

/// Area and signed volume contributions of one triangle (volume against origin `o`).
#[inline]
pub(super) fn triangle_measures(mesh: &Mesh, t: &[u32; 3], o: [f64; 3]) -> (f64, f64) {
    measures_of(corners(mesh, t), o)
}

/// `triangle_measures` of the triangle with corners `p`.
#[inline]
pub(super) fn corner_measures(p: [[f32; 3]; 3], o: [f64; 3]) -> (f64, f64) {
    measures_of(p.map(|c| c.map(f64::from)), o)
}

#[inline]
fn measures_of(p: [[f64; 3]; 3], o: [f64; 3]) -> (f64, f64) {
    let [a, b, c] = p.map(|p| sub(p, o));
    let n = cross(sub(b, a), sub(c, a));
    (0.5 * dot(n, n).sqrt(), dot(a, cross(b, c)) / 6.0)
}

/// Surface area and signed enclosed volume in one pass.
///
/// The volume is positive when the triangles face outward. Positions are taken relative to
/// the first vertex to keep the sum well conditioned far from the origin.
///
/// # Cost
/// O(triangles), parallel; one read of the mesh.
pub fn area_and_volume(mesh: &Mesh) -> (f64, f64) {
    let Some(first) = mesh.positions.first() else {
        return (0.0, 0.0);
    };
    let o = first.map(f64::from);
    let partial: Vec<(f64, f64)> = mesh
        .triangles
        .par_chunks(CHUNK)
        .map(|chunk| {
            chunk.iter().fold((0.0, 0.0), |(area, volume), t| {
                let (a, v) = triangle_measures(mesh, t, o);
                (area + a, volume + v)
            })
        })
        .collect();
    partial.iter().fold((0.0, 0.0), |(a, v), p| (a + p.0, v + p.1))
}

/// `area_and_volume` of a mesh that arrives in chunks (`Chunk`, in order), to the bit: the
/// same blocks of triangles summed in the same order.
#[derive(Clone, Debug, Default)]
pub struct StreamedMeasures {
    origin: Option<[f64; 3]>,
    /// The sums of the block being filled, and how many triangles it has.
    block: (f64, f64),
    in_block: usize,
    total: (f64, f64),
}

impl StreamedMeasures {
    /// Nothing yet.
    pub fn new() -> StreamedMeasures {
        StreamedMeasures::default()
    }

    /// Adds `chunk`'s triangles.
    pub fn add(&mut self, chunk: Chunk<'_>) {
        if self.origin.is_none() && chunk.base == 0 {
            self.origin = chunk.positions.first().map(|p| p.map(f64::from));
        }
        let o = self.origin.unwrap_or([0.0; 3]);
        for t in chunk.triangles {
            if self.in_block == CHUNK {
                self.total = (self.total.0 + self.block.0, self.total.1 + self.block.1);
                (self.block, self.in_block) = ((0.0, 0.0), 0);
            }
            let (a, v) = corner_measures(t.map(|i| chunk.position(i)), o);
            self.block = (self.block.0 + a, self.block.1 + v);
            self.in_block += 1;
        }
    }

    /// Surface area and signed enclosed volume of the triangles so far.
    pub fn value(&self) -> (f64, f64) {
        if self.in_block == 0 {
            return self.total;
        }
        (self.total.0 + self.block.0, self.total.1 + self.block.1)
    }
}

/// Total triangle area.
///
/// # Cost
/// As `area_and_volume`.
pub fn surface_area(mesh: &Mesh) -> f64 {
    area_and_volume(mesh).0
}

/// Signed enclosed volume: positive when the triangles face outward.
///
/// # Cost
/// As `area_and_volume`.
pub fn enclosed_volume(mesh: &Mesh) -> f64 {
    area_and_volume(mesh).1
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The unit cube's surface, two triangles per face, wound outward.
    pub(crate) fn unit_cube() -> Mesh {
        let positions =
            (0..8).map(|c| [(c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32]).collect();
        // Two triangles per face, wound outward.
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh { positions, triangles }
    }

    #[test]
    fn unit_cube_has_area_6_and_volume_1() {
        let mut m = unit_cube();
        assert!((surface_area(&m) - 6.0).abs() < 1e-12);
        assert!((enclosed_volume(&m) - 1.0).abs() < 1e-12);
        m.flip_winding();
        assert!((enclosed_volume(&m) + 1.0).abs() < 1e-12);
        assert_eq!(enclosed_volume(&Mesh::default()), 0.0);
    }
}
