//! Surface area and enclosed volume, accumulated in f64.
//!
//! The volume is the divergence-theorem sum of signed tetrahedra against the first vertex:
//! exact for a closed, consistently wound mesh, meaningless for an open one. Units are those
//! of the positions (mm^2 and mm^3 for a patient-space mesh). Both sums run in parallel over
//! fixed-size chunks added in order, so the result does not depend on the thread count.

use super::Mesh;
use rayon::prelude::*;

const CHUNK: usize = 1 << 16;

fn corners(mesh: &Mesh, t: &[u32; 3]) -> [[f64; 3]; 3] {
    t.map(|i| mesh.positions[i as usize].map(f64::from))
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Sums `f` over the triangles in a thread-count-independent order.
fn sum_over_triangles(mesh: &Mesh, f: impl Fn(&[u32; 3]) -> f64 + Sync) -> f64 {
    let partial: Vec<f64> = mesh.triangles.par_chunks(CHUNK).map(|c| c.iter().map(&f).sum::<f64>()).collect();
    partial.iter().sum()
}

/// Total triangle area.
///
/// # Cost
/// O(triangles), parallel.
pub fn surface_area(mesh: &Mesh) -> f64 {
    sum_over_triangles(mesh, |t| {
        let [a, b, c] = corners(mesh, t);
        let n = cross(sub(b, a), sub(c, a));
        0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    })
}

/// Signed enclosed volume: positive when the triangles face outward.
///
/// Positions are taken relative to the first vertex to keep the sum well conditioned far
/// from the origin.
///
/// # Cost
/// O(triangles), parallel.
pub fn enclosed_volume(mesh: &Mesh) -> f64 {
    let Some(first) = mesh.positions.first() else {
        return 0.0;
    };
    let o = first.map(f64::from);
    sum_over_triangles(mesh, |t| {
        let [a, b, c] = corners(mesh, t).map(|p| sub(p, o));
        let n = cross(b, c);
        (a[0] * n[0] + a[1] * n[1] + a[2] * n[2]) / 6.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> Mesh {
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
