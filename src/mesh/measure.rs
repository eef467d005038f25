//! Surface area and enclosed volume, accumulated in f64.
//!
//! The volume is the divergence-theorem sum of signed tetrahedra against the first vertex:
//! exact for a closed, consistently wound mesh, meaningless for an open one. Units are those
//! of the positions (mm^2 and mm^3 for a patient-space mesh). Both sums run in parallel over
//! fixed-size chunks added in order, so the result does not depend on the thread count.

use super::Mesh;
use crate::geom::{cross, dot, sub};
use rayon::prelude::*;

const CHUNK: usize = 1 << 16;

fn corners(mesh: &Mesh, t: &[u32; 3]) -> [[f64; 3]; 3] {
    t.map(|i| mesh.positions[i as usize].map(f64::from))
}

/// Area and signed volume contributions of one triangle (volume against origin `o`).
#[inline]
pub(super) fn triangle_measures(mesh: &Mesh, t: &[u32; 3], o: [f64; 3]) -> (f64, f64) {
    let [a, b, c] = corners(mesh, t).map(|p| sub(p, o));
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
