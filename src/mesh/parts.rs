//! A mesh split into its parts for a file that keeps parts apart: each part an outer
//! surface with the walls of the cavities inside it (as component selection counts parts,
//! `select.rs`), largest enclosed volume first, its vertices and triangles together.
//!
//! The triangles keep their order within a part, and so do the vertices; nothing else
//! changes (positions, winding). It does not split a mesh with a triangle whose index is
//! out of range or repeated, or with a vertex no triangle uses.

use super::components::label_components;
use super::select::{closed_flags, containers, parts};
use super::Mesh;
use std::ops::Range;

/// One part of a split mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct PartRange {
    /// Its vertices in the split mesh.
    pub vertices: Range<usize>,
    /// Its triangles in the split mesh.
    pub triangles: Range<usize>,
    /// Its enclosed volume (its components' signed volumes summed).
    pub volume: f64,
}

/// `mesh` with its parts' vertices and triangles together, largest part first: the mesh,
/// the parts, and for each vertex of the split mesh its index in `mesh`; `None` when the
/// mesh has a triangle that is out of range or repeats an index, or an unused vertex.
///
/// # Cost
/// Component labelling, the edge sort for closed components, one ray-parity pass per
/// closed component that may hold others (as `select_components`), and a copy of the mesh.
pub fn split_parts(mesh: &Mesh) -> Option<(Mesh, Vec<PartRange>, Vec<u32>)> {
    let labels = label_components(mesh, false);
    if labels.of_triangle.contains(&u32::MAX) {
        return None;
    }
    let comps = &labels.components;
    let count = comps.len();
    let closed = closed_flags(mesh, &labels.of_triangle, count);
    let inside = containers(mesh, &labels.of_triangle, comps, &closed);
    let part = parts(comps, &inside);
    let mut volume = vec![0.0f64; count];
    let mut triangles = vec![0usize; count];
    for c in 0..count {
        volume[part[c]] += comps[c].volume;
        triangles[part[c]] += comps[c].triangles;
    }
    let mut roots: Vec<usize> = (0..count).filter(|&c| part[c] == c).collect();
    roots.sort_by(|&a, &b| {
        volume[b].total_cmp(&volume[a]).then(triangles[b].cmp(&triangles[a])).then(a.cmp(&b))
    });
    let mut rank = vec![0usize; count];
    for (r, &c) in roots.iter().enumerate() {
        rank[c] = r;
    }
    // Each vertex's part, from its triangles.
    let mut vertex_part = vec![usize::MAX; mesh.positions.len()];
    for (t, &l) in mesh.triangles.iter().zip(&labels.of_triangle) {
        for &v in t {
            vertex_part[v as usize] = rank[part[l as usize]];
        }
    }
    if vertex_part.contains(&usize::MAX) {
        return None;
    }
    let n = roots.len();
    let mut old_of: Vec<u32> = Vec::with_capacity(mesh.positions.len());
    let mut new_of = vec![0u32; mesh.positions.len()];
    let mut vertex_ranges = Vec::with_capacity(n);
    let mut by_part: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (v, &p) in vertex_part.iter().enumerate() {
        by_part[p].push(v as u32);
    }
    for list in by_part {
        let start = old_of.len();
        for v in list {
            new_of[v as usize] = old_of.len() as u32;
            old_of.push(v);
        }
        vertex_ranges.push(start..old_of.len());
    }
    let mut tri_part: Vec<Vec<[u32; 3]>> = vec![Vec::new(); n];
    for (t, &l) in mesh.triangles.iter().zip(&labels.of_triangle) {
        tri_part[rank[part[l as usize]]].push(t.map(|v| new_of[v as usize]));
    }
    let mut out = Mesh {
        positions: old_of.iter().map(|&v| mesh.positions[v as usize]).collect(),
        triangles: Vec::with_capacity(mesh.triangles.len()),
    };
    let mut ranges = Vec::with_capacity(n);
    for (k, tris) in tri_part.into_iter().enumerate() {
        let start = out.triangles.len();
        out.triangles.extend(tris);
        ranges.push(PartRange {
            vertices: vertex_ranges[k].clone(),
            triangles: start..out.triangles.len(),
            volume: volume[roots[k]],
        });
    }
    Some((out, ranges, old_of))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::smooth_joint::tests::box_mesh;

    #[test]
    fn parts_come_largest_first_with_their_cavities() {
        // A small box, a large box with a box-shaped cavity, a middle box.
        let small = box_mesh([20, 0, 0], [21, 1, 1]);
        let mut cavity = box_mesh([1, 1, 1], [3, 3, 3]);
        cavity.flip_winding();
        let large = box_mesh([0, 0, 0], [4, 4, 4]);
        let middle = box_mesh([10, 0, 0], [12, 2, 2]);
        let mut mesh = Mesh::default();
        for m in [&small, &cavity, &large, &middle] {
            let o = mesh.positions.len() as u32;
            mesh.positions.extend_from_slice(&m.positions);
            mesh.triangles.extend(m.triangles.iter().map(|t| t.map(|i| i + o)));
        }
        let (out, parts, old_of) = split_parts(&mesh).unwrap();
        assert_eq!(parts.len(), 3);
        let volumes: Vec<f64> = parts.iter().map(|p| p.volume).collect();
        assert_eq!(volumes, [64.0 - 8.0, 8.0, 1.0]);
        assert_eq!(parts[0].triangles.len(), cavity.triangles.len() + large.triangles.len());
        assert_eq!(out.triangles.len(), mesh.triangles.len());
        for (new, &old) in old_of.iter().enumerate() {
            assert_eq!(out.positions[new], mesh.positions[old as usize]);
        }
        for p in &parts {
            for t in &out.triangles[p.triangles.clone()] {
                assert!(t.iter().all(|&v| p.vertices.contains(&(v as usize))));
            }
        }
        assert!((crate::mesh::enclosed_volume(&out) - 65.0).abs() < 1e-9);
    }
}
