//! Vertex normals from the mesh itself: the sum of the incident triangles' normals weighted
//! by their areas (the cross products, unnormalised), normalised per vertex.
//!
//! Used after smoothing or decimation, when the vertices no longer lie on the extraction's
//! grid edges and the field's gradient there would need the volume again. A vertex with no
//! triangles, or whose triangles cancel, gets (0, 0, 0). Triangles with out-of-range indices
//! are skipped.

use super::Mesh;
use crate::geom::triangle_cross;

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
