//! Connected components: which triangles belong together (sharing vertices), and each
//! component's size, area, enclosed volume and genus.
//!
//! Union-find with path halving over the triangles' vertices, then one pass that adds each
//! triangle to its component; area and volume are exact sums rounded once (`sum.rs`), so
//! they do not depend on the order the triangles are added in, and `Streamed` gathers the
//! same components, to the bit, from a mesh that arrives in chunks and is never whole.
//! Triangles with an index out of range or repeated (which the checker counts as invalid)
//! belong to no component. The genus (from V - E + F = 2 - 2g) is given only when the
//! component is closed and edge-manifold, where every edge has two triangles, so E = 3F/2;
//! the caller says so (from `check::validate`). Volume signs follow the winding: outward
//! triangles give positive volumes. Used by the report and by component selection (`select.rs`).

use super::measure::{corner_measures, triangle_measures};
use super::sum::ExactSum;
use super::union_find::UnionFind;
use super::{Chunk, Mesh};
use std::collections::HashMap;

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
    /// Component of each triangle; `u32::MAX` for a triangle with an out-of-range or
    /// repeated index.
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
    let valid = |t: &[u32; 3]| is_valid(t, n as u64);
    let mut sets = UnionFind::new(n);
    for t in mesh.triangles.iter().filter(|t| valid(t)) {
        sets.union(t[0], t[1]);
        sets.union(t[0], t[2]);
    }
    // Component index per root, in order of the first triangle that reaches it.
    let mut index = vec![u32::MAX; n];
    let mut out: Vec<Component> = Vec::new();
    let mut sums: Vec<[ExactSum; 2]> = Vec::new();
    let mut of_triangle = vec![u32::MAX; mesh.triangles.len()];
    let origin = mesh.positions.first().map_or([0.0; 3], |p| p.map(f64::from));
    for (ti, t) in mesh.triangles.iter().enumerate().filter(|(_, t)| valid(t)) {
        let root = sets.find(t[0]) as usize;
        if index[root] == u32::MAX {
            index[root] = out.len() as u32;
            out.push(Component { triangles: 0, vertices: 0, area: 0.0, volume: 0.0, genus: None });
            sums.push(Default::default());
        }
        of_triangle[ti] = index[root];
        let k = index[root] as usize;
        let (area, volume) = triangle_measures(mesh, t, origin);
        sums[k][0].add(area);
        sums[k][1].add(volume);
        out[k].triangles += 1;
    }
    for (c, [area, volume]) in out.iter_mut().zip(&sums) {
        c.area = area.value();
        c.volume = volume.value();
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

/// Whether triangle `t` has three distinct indices below `n`.
fn is_valid(t: &[u32; 3], n: u64) -> bool {
    t.iter().all(|&i| u64::from(i) < n) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
}

/// The components of `mesh`, largest enclosed volume first (ties: more triangles first,
/// then first triangle index). `closed_manifold` enables the genus. Triangles with
/// out-of-range or repeated indices are ignored.
///
/// # Cost
/// As `label_components`.
pub fn components(mesh: &Mesh, closed_manifold: bool) -> Vec<Component> {
    ordered(label_components(mesh, closed_manifold).components)
}

/// `components` in the order of their first triangles, sorted as `components` lists them.
fn ordered(components: Vec<Component>) -> Vec<Component> {
    let mut out: Vec<(usize, Component)> = components.into_iter().enumerate().collect();
    out.sort_by(|(ia, a), (ib, b)| {
        b.volume.total_cmp(&a.volume).then(b.triangles.cmp(&a.triangles)).then(ia.cmp(ib))
    });
    out.into_iter().map(|(_, c)| c).collect()
}

/// A set's running totals while the mesh streams in.
#[derive(Clone, Debug)]
struct Running {
    /// Index of its first triangle (`u64::MAX` before it has one).
    first: u64,
    /// The position of that triangle's first corner (component selection's probe).
    probe: [f32; 3],
    /// The bounding box of its triangles' corners.
    lo: [f32; 3],
    hi: [f32; 3],
    triangles: usize,
    vertices: usize,
    area: ExactSum,
    volume: ExactSum,
}

impl Default for Running {
    fn default() -> Running {
        Running {
            first: u64::MAX,
            probe: [0.0; 3],
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
            triangles: 0,
            vertices: 0,
            area: ExactSum::default(),
            volume: ExactSum::default(),
        }
    }
}

impl Running {
    /// Adds everything `other` holds (exact sums: the order does not matter).
    fn merge(&mut self, other: &Running) {
        if other.first < self.first {
            self.first = other.first;
            self.probe = other.probe;
        }
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(other.lo[k]);
            self.hi[k] = self.hi[k].max(other.hi[k]);
        }
        self.triangles += other.triangles;
        self.vertices += other.vertices;
        self.area.merge(&other.area);
        self.volume.merge(&other.volume);
    }
}

/// What component selection needs of a mesh gathered by `Streamed`, by label (the order
/// of the components' first triangles, as `label_components` numbers them).
pub(crate) struct Labelled {
    /// The components (no genus).
    pub components: Vec<Component>,
    /// The bounding box of each.
    pub boxes: Vec<([f32; 3], [f32; 3])>,
    /// The first corner of each one's first triangle.
    pub probes: Vec<[f64; 3]>,
    /// The label of each vertex; `u32::MAX` for a vertex no valid triangle uses.
    pub of_vertex: Vec<u32>,
}

/// Hashes a vertex id by one multiplication (Fibonacci hashing): ids are dense and
/// unpredictable enough, and the map is on the hot path.
#[derive(Default)]
struct IdHasher(u64);

impl std::hash::Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, v: u32) {
        self.0 = u64::from(v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type ById<T> = HashMap<u32, T, std::hash::BuildHasherDefault<IdHasher>>;

/// The components of a mesh that arrives in chunks (`Chunk`, in order), gathered as it
/// comes: the same as `components` of the whole mesh, to the bit.
///
/// One union-find over every vertex id so far (4 bytes per vertex) and the running totals
/// of each set with a triangle, keyed by its root. Per chunk: the unions of its triangles
/// (sequential), the totals of sets that joined merged, the chunk's roots flattened, then
/// its triangles' measures and the previous chunk's vertices (which have all their
/// triangles by now) summed per root in parallel blocks and merged in. Exact sums make
/// every grouping give the same bits.
#[derive(Default)]
pub struct Streamed {
    sets: UnionFind,
    running: ById<Running>,
    origin: Option<[f64; 3]>,
    triangles: u64,
    /// The last chunk's new vertices, not counted yet.
    pending: std::ops::Range<u32>,
    /// Scratch: the roots that joined another set in this chunk.
    gone: Vec<u32>,
}

/// Triangles or vertices per block summed on one worker.
const BLOCK: usize = 1 << 15;

impl Streamed {
    /// Nothing yet.
    pub fn new() -> Streamed {
        Streamed::default()
    }

    /// Adds `chunk`'s triangles.
    pub fn add(&mut self, chunk: Chunk<'_>) {
        use rayon::prelude::*;
        let (base, end) = (chunk.base, chunk.end());
        self.sets.grow(end as usize);
        if self.origin.is_none() && base == 0 {
            self.origin = chunk.positions.first().map(|p| p.map(f64::from));
        }
        let origin = self.origin.unwrap_or([0.0; 3]);
        let valid = |t: &[u32; 3]| is_valid(t, u64::from(end)) && t.iter().all(|&v| v >= base);
        self.gone.clear();
        for t in chunk.triangles.iter().filter(|t| valid(t)) {
            for b in [t[1], t[2]] {
                if let Some((_, gone)) = self.sets.union_roots(t[0], b) {
                    self.gone.push(gone);
                }
            }
        }
        for &gone in &self.gone {
            if let Some(r) = self.running.remove(&gone) {
                let root = self.sets.find(gone);
                self.running.entry(root).or_default().merge(&r);
            }
        }
        // Every root of the chunk's vertices one step away, so the blocks below read it.
        for v in base..end {
            let root = self.sets.find(v);
            self.sets.set_parent(v, root);
        }
        let first = self.triangles;
        self.triangles += chunk.triangles.len() as u64;
        let parent = self.sets.parents();
        let root = |v: u32| parent[v as usize];
        let triangles: Vec<(u32, Running)> = chunk
            .triangles
            .par_chunks(BLOCK)
            .enumerate()
            .map(|(b, block)| {
                let mut sums = Grouped::default();
                for (k, t) in block.iter().enumerate().filter(|(_, t)| valid(t)) {
                    let r = sums.of(root(t[0]));
                    let corners = t.map(|v| chunk.position(v));
                    let (area, volume) = corner_measures(corners, origin);
                    let index = first + (b * BLOCK + k) as u64;
                    if index < r.first {
                        r.first = index;
                        r.probe = corners[0];
                    }
                    for c in corners {
                        for (k, &x) in c.iter().enumerate() {
                            r.lo[k] = r.lo[k].min(x);
                            r.hi[k] = r.hi[k].max(x);
                        }
                    }
                    r.triangles += 1;
                    r.area.add(area);
                    r.volume.add(volume);
                }
                sums.0
            })
            .flatten()
            .collect();
        let counted: Vec<(u32, Running)> = (self.pending.start..self.pending.end)
            .collect::<Vec<u32>>()
            .par_chunks(BLOCK)
            .map(|block| {
                let mut sums = Grouped::default();
                for &v in block {
                    sums.of(root(v)).vertices += 1;
                }
                sums.0
            })
            .flatten()
            .collect();
        self.absorb(triangles);
        self.absorb_vertices(counted);
        self.pending = chunk.new_from..end;
    }

    fn absorb(&mut self, parts: Vec<(u32, Running)>) {
        for (root, r) in parts {
            self.running.entry(root).or_default().merge(&r);
        }
    }

    /// Adds vertex counts to the sets they belong to; a vertex of no set with a triangle
    /// is unused and belongs to no component.
    fn absorb_vertices(&mut self, parts: Vec<(u32, Running)>) {
        for (root, r) in parts {
            if let Some(running) = self.running.get_mut(&root) {
                running.vertices += r.vertices;
            }
        }
    }

    /// How many components there are (sets of vertices joined by valid triangles).
    pub fn count(&self) -> usize {
        self.running.len()
    }

    /// The components, as `components` lists them; `closed_manifold` enables the genus.
    pub fn finish(self, closed_manifold: bool) -> Vec<Component> {
        let list = self
            .finish_running()
            .into_iter()
            .map(|(_, r)| Component {
                genus: closed_manifold.then(|| closed_genus(r.vertices, r.triangles)),
                ..component(&r)
            })
            .collect();
        ordered(list)
    }

    /// The components by label, with what selection needs (`Labelled`).
    ///
    /// # Cost
    /// One pass over the vertex ids; the union-find's memory becomes the labels.
    pub(crate) fn finish_labelled(mut self) -> Labelled {
        self.count_pending();
        let n = self.sets.parents().len();
        for v in 0..n as u32 {
            let root = self.sets.find(v);
            self.sets.set_parent(v, root);
        }
        let running = self.sorted_running();
        let label: ById<u32> = running.iter().enumerate().map(|(k, (root, _))| (*root, k as u32)).collect();
        let mut of_vertex = std::mem::take(&mut self.sets).into_parents();
        for l in &mut of_vertex {
            *l = label.get(&*l).copied().unwrap_or(u32::MAX);
        }
        Labelled {
            components: running.iter().map(|(_, r)| component(r)).collect(),
            boxes: running.iter().map(|(_, r)| (r.lo, r.hi)).collect(),
            probes: running.iter().map(|(_, r)| r.probe.map(f64::from)).collect(),
            of_vertex,
        }
    }

    /// Counts the last chunk's vertices, which have all their triangles by now.
    fn count_pending(&mut self) {
        let counted: Vec<(u32, Running)> = (self.pending.start..self.pending.end)
            .map(|v| (self.sets.find(v), Running { vertices: 1, ..Running::default() }))
            .collect();
        self.absorb_vertices(counted);
        self.pending = 0..0;
    }

    /// Every set's totals with its root, in the order of their first triangles.
    fn sorted_running(&mut self) -> Vec<(u32, Running)> {
        let mut running: Vec<(u32, Running)> = std::mem::take(&mut self.running).into_iter().collect();
        running.sort_by_key(|(_, r)| r.first);
        running
    }

    fn finish_running(mut self) -> Vec<(u32, Running)> {
        self.count_pending();
        self.sorted_running()
    }
}

/// The component a set's totals describe (no genus).
fn component(r: &Running) -> Component {
    Component {
        triangles: r.triangles,
        vertices: r.vertices,
        area: r.area.value(),
        volume: r.volume.value(),
        genus: None,
    }
}

/// Running totals of a block, per root: the last root looked up is tried first
/// (consecutive triangles are nearly always of one component), then an index.
#[derive(Default)]
struct Grouped(Vec<(u32, Running)>, ById<usize>);

impl Grouped {
    fn of(&mut self, root: u32) -> &mut Running {
        let at = match self.0.last() {
            Some((r, _)) if *r == root => self.0.len() - 1,
            _ => {
                let Grouped(list, index) = self;
                let at = *index.entry(root).or_insert_with(|| {
                    list.push((root, Running::default()));
                    list.len() - 1
                });
                // Keep the root found last at the end of the list: swap it there.
                let last = list.len() - 1;
                if at != last {
                    list.swap(at, last);
                    index.insert(list[at].0, at);
                    index.insert(root, last);
                }
                last
            }
        };
        &mut self.0[at].1
    }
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
