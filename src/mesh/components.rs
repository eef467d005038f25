//! Connected components: which triangles belong together (sharing vertices), and each
//! component's size, area, enclosed volume and genus.
//!
//! Union-find with path halving over the triangles' vertices, then one pass that adds each
//! triangle to its component. The genus (from V - E + F = 2 - 2g) is given only when the
//! component is closed and edge-manifold, where every edge has two triangles, so E = 3F/2;
//! the caller says so (from `check::validate`). Volume signs follow the winding: outward
//! triangles give positive volumes. Used by the report and by component selection (`select.rs`).

use super::measure::triangle_measures;
use super::union_find::UnionFind;
use super::Mesh;

/// One connected component.
#[derive(Clone, Debug, PartialEq)]
pub struct Component {
    /// Triangles in it.
    pub triangles: usize,
    /// Vertices in it.
    pub vertices: usize,
    /// Surface area (units of the positions, squared).
    pub area: f64,
    /// Signed enclosed volume (positive for outward triangles).
    pub volume: f64,
    /// Genus, when the mesh is closed and manifold.
    pub genus: Option<i64>,
}

/// The genus of a closed, manifold component of `vertices` and `triangles`: V - E + F =
/// 2 - 2g, with E = 3F/2 on a closed triangle surface.
pub(crate) fn closed_genus(vertices: usize, triangles: usize) -> i64 {
    let chi = vertices as i64 - (3 * triangles as i64) / 2 + triangles as i64;
    (2 - chi) / 2
}

/// Every triangle's component, and each component's measures, in the order of their
/// first triangles (component `k` is the `k`-th to appear).
#[derive(Clone, Debug, PartialEq)]
pub struct Labels {
    /// Component of each triangle; `u32::MAX` for a triangle with out-of-range indices.
    pub of_triangle: Vec<u32>,
    /// The components, indexed by label.
    pub components: Vec<Component>,
}

/// Labels the components of `mesh` (see `Labels`); `closed_manifold` enables the genus.
///
/// # Cost
/// O(triangles + vertices), sequential; 8 bytes per vertex and 4 per triangle.
pub fn label_components(mesh: &Mesh, closed_manifold: bool) -> Labels {
    let n = mesh.positions.len();
    let valid = |t: &[u32; 3]| t.iter().all(|&i| (i as usize) < n);
    let mut sets = UnionFind::new(n);
    for t in mesh.triangles.iter().filter(|t| valid(t)) {
        sets.union(t[0], t[1]);
        sets.union(t[0], t[2]);
    }
    // Component index per root, in order of the first triangle that reaches it.
    let mut index = vec![u32::MAX; n];
    let mut out: Vec<Component> = Vec::new();
    let mut of_triangle = vec![u32::MAX; mesh.triangles.len()];
    let origin = mesh.positions.first().map_or([0.0; 3], |p| p.map(f64::from));
    for (ti, t) in mesh.triangles.iter().enumerate().filter(|(_, t)| valid(t)) {
        let root = sets.find(t[0]) as usize;
        if index[root] == u32::MAX {
            index[root] = out.len() as u32;
            out.push(Component { triangles: 0, vertices: 0, area: 0.0, volume: 0.0, genus: None });
        }
        of_triangle[ti] = index[root];
        let c = &mut out[index[root] as usize];
        let (area, volume) = triangle_measures(mesh, t, origin);
        c.area += area;
        c.volume += volume;
        c.triangles += 1;
    }
    for v in 0..n as u32 {
        let root = sets.find(v) as usize;
        if index[root] != u32::MAX {
            out[index[root] as usize].vertices += 1;
        }
    }
    if closed_manifold {
        for c in &mut out {
            c.genus = Some(closed_genus(c.vertices, c.triangles));
        }
    }
    Labels { of_triangle, components: out }
}

/// The components of `mesh`, largest enclosed volume first (ties: more triangles first,
/// then first triangle index). `closed_manifold` enables the genus. Triangles with
/// out-of-range indices are ignored.
///
/// # Cost
/// As `label_components`.
pub fn components(mesh: &Mesh, closed_manifold: bool) -> Vec<Component> {
    let mut out: Vec<(usize, Component)> =
        label_components(mesh, closed_manifold).components.into_iter().enumerate().collect();
    out.sort_by(|(ia, a), (ib, b)| {
        b.volume.total_cmp(&a.volume).then(b.triangles.cmp(&a.triangles)).then(ia.cmp(ib))
    });
    out.into_iter().map(|(_, c)| c).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_tetrahedra_are_two_genus_zero_components() {
        let tet = |o: f32, s: f32| {
            let p = vec![[o, 0.0, 0.0], [o + s, 0.0, 0.0], [o, s, 0.0], [o, 0.0, s]];
            (p, vec![[0u32, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
        };
        let (mut positions, mut triangles) = tet(0.0, 1.0);
        let (p2, t2) = tet(5.0, 2.0);
        positions.extend(p2);
        triangles.extend(t2.iter().map(|t| t.map(|i| i + 4)));
        let c = components(&Mesh { positions, triangles }, true);
        assert_eq!(c.len(), 2);
        assert!((c[0].volume - 8.0 / 6.0).abs() < 1e-12 && (c[1].volume - 1.0 / 6.0).abs() < 1e-12);
        assert_eq!((c[0].triangles, c[0].vertices, c[0].genus), (4, 4, Some(0)));
    }
}
