//! The invariant checker: what every mesh that mcube writes (and every test) is held to.
//!
//! `validate` measures; it never repairs. It counts boundary, non-manifold and badly wound
//! edges, non-manifold vertices (two sheets touching at a point), duplicate, degenerate and
//! zero-area triangles, coincident and unused vertices, and the connected components with
//! their Euler characteristic (2 - 2 * genus for a closed component). The validation gate
//! in the pipeline and the tests read this report.

use super::Mesh;

/// What `validate` found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Report {
    /// Triangles whose indices are out of range or not distinct.
    pub invalid_triangles: usize,
    /// Positions with a NaN or infinite coordinate.
    pub non_finite_positions: usize,
    /// Edges used by exactly one triangle (holes, or the cut at an uncapped border).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges used twice in the same direction (the two triangles disagree on orientation).
    pub misoriented_edges: usize,
    /// Vertices whose triangles do not form one fan (sheets touching at a point).
    pub non_manifold_vertices: usize,
    /// Triangles that repeat another triangle's three vertices.
    pub duplicate_triangles: usize,
    /// Triangles with exactly zero area.
    pub zero_area_triangles: usize,
    /// Vertices sharing their position with another vertex (counted once per extra copy).
    pub coincident_vertices: usize,
    /// Vertices no triangle uses.
    pub unused_vertices: usize,
    /// Distinct undirected edges.
    pub edge_count: usize,
    /// Connected components (by shared vertices).
    pub components: usize,
    /// V - E + F summed over the mesh.
    pub euler_characteristic: i64,
}

impl Report {
    /// Closed: no boundary edges.
    pub fn is_closed(&self) -> bool {
        self.boundary_edges == 0
    }

    /// Edge- and vertex-manifold with valid indices.
    pub fn is_manifold(&self) -> bool {
        self.invalid_triangles == 0 && self.non_manifold_edges == 0 && self.non_manifold_vertices == 0
    }

    /// Consistently oriented: every shared edge is traversed once in each direction.
    pub fn is_oriented(&self) -> bool {
        self.misoriented_edges == 0
    }

    /// No zero-area or duplicate triangles, no coincident or unused vertices, all finite.
    pub fn is_clean(&self) -> bool {
        self.zero_area_triangles == 0
            && self.duplicate_triangles == 0
            && self.coincident_vertices == 0
            && self.unused_vertices == 0
            && self.non_finite_positions == 0
    }

    /// Closed, manifold, oriented and clean.
    pub fn is_watertight(&self) -> bool {
        self.is_closed() && self.is_manifold() && self.is_oriented() && self.is_clean()
    }

    /// Total genus, valid when the mesh is closed and manifold: `components - euler / 2`.
    pub fn genus(&self) -> i64 {
        self.components as i64 - self.euler_characteristic / 2
    }
}

struct Components {
    parent: Vec<u32>,
}

impl Components {
    fn new(n: usize) -> Self {
        Components { parent: (0..n as u32).collect() }
    }
    fn find(&mut self, mut v: u32) -> u32 {
        while self.parent[v as usize] != v {
            let p = self.parent[v as usize];
            self.parent[v as usize] = self.parent[p as usize];
            v = p;
        }
        v
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

fn zero_area(mesh: &Mesh, t: &[u32; 3]) -> bool {
    let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    n == [0.0; 3]
}

/// Counts edges by use and direction.
fn check_edges(triangles: &[[u32; 3]], report: &mut Report) {
    // Key: (low, high) vertex; value: +1 when traversed low -> high.
    let mut half_edges: Vec<(u64, bool)> = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
            half_edges.push((key, a < b));
        }
    }
    half_edges.sort_unstable();
    let mut i = 0;
    while i < half_edges.len() {
        let mut j = i;
        while j < half_edges.len() && half_edges[j].0 == half_edges[i].0 {
            j += 1;
        }
        report.edge_count += 1;
        match j - i {
            1 => report.boundary_edges += 1,
            2 => {
                if half_edges[i].1 == half_edges[i + 1].1 {
                    report.misoriented_edges += 1;
                }
            }
            _ => report.non_manifold_edges += 1,
        }
        i = j;
    }
}

/// Counts vertices whose link (the edges opposite them) has more than one component.
fn check_vertex_fans(triangles: &[[u32; 3]]) -> usize {
    let mut link: Vec<(u32, u32, u32)> = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for i in 0..3 {
            link.push((t[i], t[(i + 1) % 3], t[(i + 2) % 3]));
        }
    }
    link.sort_unstable();
    let mut bad = 0;
    let mut i = 0;
    let mut local: Vec<u32> = Vec::new();
    while i < link.len() {
        let mut j = i;
        while j < link.len() && link[j].0 == link[i].0 {
            j += 1;
        }
        local.clear();
        local.extend(link[i..j].iter().flat_map(|&(_, b, c)| [b, c]));
        local.sort_unstable();
        local.dedup();
        let id = |v: u32, local: &[u32]| local.binary_search(&v).unwrap() as u32;
        let mut fan = Components::new(local.len());
        for &(_, b, c) in &link[i..j] {
            fan.union(id(b, &local), id(c, &local));
        }
        let roots = (0..local.len() as u32).filter(|&v| fan.find(v) == v).count();
        if roots > 1 {
            bad += 1;
        }
        i = j;
    }
    bad
}

/// Measures the invariants of `mesh`.
///
/// # Cost
/// O(T log T) for T triangles (sorts of half-edges, vertex fans and positions); about
/// 40 bytes of scratch per triangle. Sequential.
pub fn validate(mesh: &Mesh) -> Report {
    let n = mesh.positions.len();
    let mut report = Report {
        non_finite_positions: mesh.positions.iter().filter(|p| !p.iter().all(|c| c.is_finite())).count(),
        ..Report::default()
    };
    let valid: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .filter(|t| {
            let ok = t.iter().all(|&i| (i as usize) < n) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
            if !ok {
                report.invalid_triangles += 1;
            }
            ok
        })
        .copied()
        .collect();
    report.zero_area_triangles = valid.iter().filter(|t| zero_area(mesh, t)).count();
    let mut sorted: Vec<[u32; 3]> = valid
        .iter()
        .map(|t| {
            let mut s = *t;
            s.sort_unstable();
            s
        })
        .collect();
    sorted.sort_unstable();
    report.duplicate_triangles = sorted.windows(2).filter(|w| w[0] == w[1]).count();
    check_edges(&valid, &mut report);
    report.non_manifold_vertices = check_vertex_fans(&valid);

    let mut used = vec![false; n];
    let mut components = Components::new(n);
    for t in &valid {
        for &v in t {
            used[v as usize] = true;
        }
        components.union(t[0], t[1]);
        components.union(t[1], t[2]);
    }
    report.unused_vertices = used.iter().filter(|u| !**u).count();
    report.components = (0..n as u32).filter(|&v| used[v as usize] && components.find(v) == v).count();
    let used_count = n - report.unused_vertices;
    report.euler_characteristic = used_count as i64 - report.edge_count as i64 + valid.len() as i64;

    let mut keys: Vec<[u32; 3]> = mesh.positions.iter().map(|p| p.map(f32::to_bits)).collect();
    keys.sort_unstable();
    report.coincident_vertices = keys.windows(2).filter(|w| w[0] == w[1]).count();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn tetrahedron_is_a_watertight_sphere() {
        let r = validate(&tetrahedron());
        assert!(r.is_watertight(), "{r:?}");
        assert_eq!((r.components, r.euler_characteristic, r.genus(), r.edge_count), (1, 2, 0, 6));
    }

    #[test]
    fn finds_holes_flips_and_pinches() {
        let mut open = tetrahedron();
        open.triangles.pop();
        let r = validate(&open);
        assert_eq!(r.boundary_edges, 3);
        assert_eq!(r.unused_vertices, 0);

        let mut flipped = tetrahedron();
        flipped.triangles[0].swap(1, 2);
        assert_eq!(validate(&flipped).misoriented_edges, 3);

        // Two tetrahedra sharing one vertex: closed and edge-manifold, not vertex-manifold.
        let mut pinch = tetrahedron();
        pinch.positions.extend([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
        pinch.triangles.extend([[0, 4, 5], [0, 6, 4], [0, 5, 6], [4, 6, 5]]);
        let r = validate(&pinch);
        assert!(r.is_closed() && r.non_manifold_edges == 0);
        assert_eq!(r.non_manifold_vertices, 1);
    }

    #[test]
    fn finds_degenerate_and_duplicate_geometry() {
        let mut m = tetrahedron();
        m.positions.push([0.0, 0.0, 0.0]);
        m.positions.push([2.0, 0.0, 0.0]);
        m.triangles.push([0, 1, 5]);
        m.triangles.push([1, 2, 0]);
        m.triangles.push([0, 0, 1]);
        let r = validate(&m);
        assert_eq!(r.coincident_vertices, 1);
        assert_eq!(r.unused_vertices, 1);
        assert_eq!(r.zero_area_triangles, 1);
        assert_eq!(r.duplicate_triangles, 1);
        assert_eq!(r.invalid_triangles, 1);
        assert!(!r.is_clean());
    }
}
