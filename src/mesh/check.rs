//! The invariant checker: what every mesh that mcube writes (and every test) is held to.
//!
//! `validate` measures; it never repairs. It counts boundary, non-manifold and badly wound
//! edges, non-manifold vertices (two sheets touching at a point), duplicate, degenerate and
//! zero-area triangles, coincident and unused vertices, and the connected components with
//! their Euler characteristic (2 - 2 * genus for a closed component). The validation gate
//! in the pipeline and the tests read these findings.

use super::shared_sets::SharedSets;
use super::union_find::UnionFind;
use super::Mesh;
use crate::geom::triangle_cross;

/// What `validate` found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Findings {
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

impl Findings {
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

    /// Each defect found, as "3 boundary edges"; boundary edges count only when
    /// `require_closed` (an uncapped mesh is open by request).
    pub fn defects(&self, require_closed: bool) -> Vec<String> {
        let counts = [
            (self.invalid_triangles, "invalid triangles"),
            (self.non_finite_positions, "non-finite positions"),
            (if require_closed { self.boundary_edges } else { 0 }, "boundary edges"),
            (self.non_manifold_edges, "non-manifold edges"),
            (self.non_manifold_vertices, "non-manifold vertices"),
            (self.misoriented_edges, "misoriented edges"),
            (self.duplicate_triangles, "duplicate triangles"),
            (self.zero_area_triangles, "zero-area triangles"),
            (self.coincident_vertices, "coincident vertices"),
            (self.unused_vertices, "unused vertices"),
        ];
        counts.iter().filter(|(n, _)| *n > 0).map(|(n, what)| format!("{n} {what}")).collect()
    }

    /// Total genus, valid when the mesh is closed and manifold: `components - euler / 2`.
    pub fn genus(&self) -> i64 {
        self.components as i64 - self.euler_characteristic / 2
    }
}

/// Whether triangle `t` has zero area as the checker measures it: the cross product of its
/// edges, in f64 from the f32 positions, is exactly zero. Smoothing tests its output with
/// this same predicate.
pub(crate) fn zero_area(positions: &[[f32; 3]], t: &[u32; 3]) -> bool {
    triangle_cross(positions, t) == [0.0; 3]
}

/// An index into the links: u32 while three per triangle fit, else u64.
pub(super) trait LinkIndex: Copy + Send + Sync + Default {
    fn of(i: usize) -> Self;
    fn get(self) -> usize;
}

impl LinkIndex for u32 {
    #[inline(always)]
    fn of(i: usize) -> u32 {
        i as u32
    }
    #[inline(always)]
    fn get(self) -> usize {
        self as usize
    }
}

impl LinkIndex for u64 {
    #[inline(always)]
    fn of(i: usize) -> u64 {
        i as u64
    }
    #[inline(always)]
    fn get(self) -> usize {
        self as usize
    }
}

/// The triangles around each vertex of a range `lo..lo + n` in compressed rows: for vertex
/// `lo + v`, `first[v]..first[v + 1]` in `triangles` holds the index of every valid
/// triangle that has it as a corner (in decreasing order). `around` turns a row into the
/// vertex's link.
///
/// Built in parallel without atomics: each worker owns a contiguous range of vertices (so
/// a contiguous part of `first` and of `triangles`) and reads every triangle, keeping the
/// corners in its range. A full read of the triangles per worker is cheap next to the
/// scattered writes (sequential, 12 bytes per triangle), and the writes are plain instead
/// of an atomic read-modify-write per corner. Rows hold triangle indices, not the two
/// other corners, and are filled from the end of each row so `first` needs no copy: 4
/// bytes per corner and per vertex instead of 8 and 12, the fresh memory whose page faults
/// cost as much as the work (docs/benchmarks.md, "third steps").
pub(super) struct Links<I> {
    lo: u32,
    first: Vec<I>,
    triangles: Vec<I>,
}

impl<I: LinkIndex> Links<I> {
    /// The links of vertices `lo..lo + vertex_count`; corners outside are ignored.
    pub(super) fn new(lo: u32, vertex_count: usize, triangles: &[[u32; 3]], valid: Valid<'_>) -> Self {
        use rayon::prelude::*;
        let parts = rayon::current_num_threads().clamp(1, 64);
        let bounds: Vec<usize> = (0..=parts).map(|k| vertex_count * k / parts).collect();
        // Degrees, each part counting its own vertices.
        let mut first = vec![I::default(); vertex_count + 1];
        split_by(&mut first[..vertex_count], &bounds).into_par_iter().enumerate().for_each(|(k, own)| {
            let lo = lo as usize + bounds[k];
            for (_, t) in valid.triangles(triangles) {
                for &v in t {
                    if let Some(d) = (v as usize).checked_sub(lo).and_then(|i| own.get_mut(i)) {
                        *d = I::of(d.get() + 1);
                    }
                }
            }
        });
        // Where each row ends; filling a row from its end leaves `first[v]` at its start.
        let mut sum = 0;
        for f in &mut first[..vertex_count] {
            sum += f.get();
            *f = I::of(sum);
        }
        first[vertex_count] = I::of(sum);
        let row_bounds: Vec<usize> =
            bounds.iter().map(|&v| if v == 0 { 0 } else { first[v - 1].get() }).collect();
        let mut rows = vec![I::default(); sum];
        let firsts = split_by(&mut first[..vertex_count], &bounds);
        let row_parts = split_by(&mut rows, &row_bounds);
        firsts.into_par_iter().zip(row_parts).enumerate().for_each(|(k, (ends, own))| {
            let (lo, base) = (lo as usize + bounds[k], row_bounds[k]);
            for (i, t) in valid.triangles(triangles) {
                for &v in t {
                    if let Some(end) = (v as usize).checked_sub(lo).and_then(|j| ends.get_mut(j)) {
                        let at = end.get() - 1;
                        *end = I::of(at);
                        own[at - base] = I::of(i);
                    }
                }
            }
        });
        Links { lo, first, triangles: rows }
    }

    /// The link of vertex `lo + k` (for each triangle around it, its other two corners in
    /// winding order: the edge opposite it), copied into `out`.
    fn around(&self, k: usize, triangles: &[[u32; 3]], out: &mut Vec<[u32; 2]>) {
        out.clear();
        let row = &self.triangles[self.first[k].get()..self.first[k + 1].get()];
        let v = self.lo + k as u32;
        out.extend(row.iter().map(|&i| {
            let [a, b, c] = triangles[i.get()];
            if a == v {
                [b, c]
            } else if b == v {
                [c, a]
            } else {
                [a, b]
            }
        }));
    }
}

/// Which triangles have valid indices: all of them (the common case, with nothing
/// stored), or those marked.
#[derive(Clone, Copy)]
pub(super) struct Valid<'a>(pub(super) Option<&'a [bool]>);

impl<'a> Valid<'a> {
    /// The valid triangles with their indices.
    fn triangles<'t>(
        self,
        triangles: &'t [[u32; 3]],
    ) -> impl Iterator<Item = (usize, &'t [u32; 3])> + use<'t, 'a> {
        triangles.iter().enumerate().filter(move |(i, _)| self.0.is_none_or(|ok| ok[*i]))
    }
}

/// `items` cut at the increasing `bounds` (from 0 to `items.len()`): one slice per part.
fn split_by<'a, T>(mut items: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (part, rest) = items.split_at_mut(w[1] - w[0]);
        parts.push(part);
        items = rest;
    }
    parts
}

/// Counts gathered vertex by vertex; each edge is judged at its smaller endpoint.
#[derive(Debug, Default, PartialEq)]
pub(super) struct LocalCounts {
    edges: usize,
    boundary: usize,
    non_manifold: usize,
    misoriented: usize,
    bad_fans: usize,
    duplicates: usize,
    unused: usize,
}

impl LocalCounts {
    pub(super) fn add(mut self, o: LocalCounts) -> LocalCounts {
        self.edges += o.edges;
        self.boundary += o.boundary;
        self.non_manifold += o.non_manifold;
        self.misoriented += o.misoriented;
        self.bad_fans += o.bad_fans;
        self.duplicates += o.duplicates;
        self.unused += o.unused;
        self
    }
}

/// Scratch for `check_vertex`, reused across vertices.
#[derive(Default)]
struct VertexScratch {
    /// The vertex's link.
    link: Vec<[u32; 2]>,
    /// (other endpoint, outgoing from v) for edges to larger vertices.
    edges: Vec<(u32, bool)>,
    neighbours: Vec<u32>,
    sets: UnionFind,
    keys: Vec<[u32; 2]>,
}

fn check_vertex(v: u32, link: &[[u32; 2]], s: &mut VertexScratch, c: &mut LocalCounts) {
    if link.is_empty() {
        c.unused += 1;
        return;
    }
    if link.len() >= 3 && is_one_cycle(link) {
        // The link is one cycle in which each `prev` is the `next` of exactly one other
        // triangle: every neighbour w is `next` once (edge v -> w) and `prev` once (w -> v),
        // so each edge at v has two triangles wound oppositely, and the fan is one disc.
        // With three or more triangles no two can repeat each other (the cycle would close
        // early). Only the edge count is left: edges to larger neighbours are judged here.
        c.edges += link.iter().filter(|l| l[0] > v).count();
        return;
    }
    judge_by_sorting(v, link, s, c);
}

/// `check_vertex` for any link: the edges to larger neighbours sorted and counted, the
/// triangles judged at v compared, the fan tested with a union-find.
fn judge_by_sorting(v: u32, link: &[[u32; 2]], s: &mut VertexScratch, c: &mut LocalCounts) {
    s.edges.clear();
    s.keys.clear();
    for &[next, prev] in link {
        if next > v {
            s.edges.push((next, true));
        }
        if prev > v {
            s.edges.push((prev, false));
            if next > v {
                // Each triangle is judged once, at its smallest vertex.
                s.keys.push([next.min(prev), next.max(prev)]);
            }
        }
    }
    s.edges.sort_unstable();
    let mut i = 0;
    while i < s.edges.len() {
        let mut j = i;
        while j < s.edges.len() && s.edges[j].0 == s.edges[i].0 {
            j += 1;
        }
        c.edges += 1;
        match j - i {
            1 => c.boundary += 1,
            2 => c.misoriented += (s.edges[i].1 == s.edges[i + 1].1) as usize,
            _ => c.non_manifold += 1,
        }
        i = j;
    }
    s.keys.sort_unstable();
    c.duplicates += s.keys.windows(2).filter(|w| w[0] == w[1]).count();
    c.bad_fans += !is_connected(link, &mut s.neighbours, &mut s.sets) as usize;
}

/// Whether the link of a vertex (the edges `[next, prev]` opposite it in its triangles) is
/// a single cycle in which each triangle's `prev` is the `next` of exactly one triangle:
/// the consistently wound closed fan, the common case, walked directly.
fn is_one_cycle(link: &[[u32; 2]]) -> bool {
    let mut at = 0;
    for step in 1..=link.len() {
        let prev = link[at][1];
        let mut found = None;
        for (k, l) in link.iter().enumerate() {
            if l[0] == prev {
                if found.is_some() {
                    return false;
                }
                found = Some(k);
            }
        }
        let Some(k) = found else { return false };
        at = k;
        if at == 0 {
            // Back at the start: a cycle through every triangle only if it took them all
            // (a shorter one would have returned sooner, and repeated none on the way).
            return step == link.len();
        }
    }
    false
}

/// Whether the link of a vertex is connected (the triangles around it form one fan), by a
/// small union-find over its neighbours.
fn is_connected(link: &[[u32; 2]], neighbours: &mut Vec<u32>, sets: &mut UnionFind) -> bool {
    neighbours.clear();
    neighbours.extend(link.iter().flatten());
    neighbours.sort_unstable();
    neighbours.dedup();
    sets.reset(neighbours.len());
    for &[a, b] in link {
        let ia = neighbours.binary_search(&a).unwrap();
        let ib = neighbours.binary_search(&b).unwrap();
        sets.union(ia as u32, ib as u32);
    }
    sets.set_count() == 1
}

/// Measures the invariants of `mesh`.
///
/// # Cost
/// O(T) for T triangles plus a sort of position hashes; parallel throughout. Scratch:
/// about 12 bytes per triangle (one more when some triangle is invalid) and 24 per
/// vertex.
pub fn validate(mesh: &Mesh) -> Findings {
    use rayon::prelude::*;
    let n = mesh.positions.len();
    let triangles = &mesh.triangles;
    let is_valid =
        |t: &[u32; 3]| t.iter().all(|&i| (i as usize) < n) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
    // Invalid and zero-area triangles in one pass; which ones are invalid is kept only
    // when there are any.
    let (invalid, zero_area_count) = triangles
        .par_chunks(1 << 14)
        .map(|chunk| {
            chunk.iter().fold((0, 0), |(bad, zero), t| {
                if is_valid(t) {
                    (bad, zero + zero_area(&mesh.positions, t) as usize)
                } else {
                    (bad + 1, zero)
                }
            })
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    let marks: Option<Vec<bool>> = (invalid > 0).then(|| triangles.par_iter().map(is_valid).collect());
    let valid = Valid(marks.as_deref());
    let mut findings = Findings {
        invalid_triangles: invalid,
        zero_area_triangles: zero_area_count,
        non_finite_positions: mesh.positions.par_iter().filter(|p| !p.iter().all(|c| c.is_finite())).count(),
        ..Findings::default()
    };

    // Three independent jobs, each parallel inside.
    let (counts, (roots, coincident)) = rayon::join(
        || {
            if 3 * triangles.len() <= u32::MAX as usize {
                vertex_counts(&Links::<u32>::new(0, n, triangles, valid), triangles)
            } else {
                vertex_counts(&Links::<u64>::new(0, n, triangles, valid), triangles)
            }
        },
        || rayon::join(|| component_roots(n, triangles, valid), || coincident_vertices(mesh)),
    );
    findings.coincident_vertices = coincident;
    findings.add_counts(&counts, roots - counts.unused, n, triangles.len());
    findings
}

impl Findings {
    /// Fills in what the vertex-by-vertex counts and the component count give, for a mesh
    /// of `vertices` and `triangles` whose invalid triangles are already counted.
    pub(super) fn add_counts(
        &mut self,
        counts: &LocalCounts,
        components: usize,
        vertices: usize,
        triangles: usize,
    ) {
        self.edge_count = counts.edges;
        self.boundary_edges = counts.boundary;
        self.non_manifold_edges = counts.non_manifold;
        self.misoriented_edges = counts.misoriented;
        self.non_manifold_vertices = counts.bad_fans;
        self.duplicate_triangles = counts.duplicates;
        self.unused_vertices = counts.unused;
        self.components = components;
        let face_count = triangles - self.invalid_triangles;
        let used_count = vertices - self.unused_vertices;
        self.euler_characteristic = used_count as i64 - self.edge_count as i64 + face_count as i64;
    }
}

/// The counts of `check_vertex` over every vertex, in blocks of vertices with one scratch
/// per worker, so no state moves per vertex.
pub(super) fn vertex_counts<I: LinkIndex>(links: &Links<I>, triangles: &[[u32; 3]]) -> LocalCounts {
    use rayon::prelude::*;
    const BLOCK: usize = 4096;
    let n = links.first.len() - 1;
    (0..n.div_ceil(BLOCK))
        .into_par_iter()
        .map_init(VertexScratch::default, |scratch, block| {
            let mut counts = LocalCounts::default();
            let mut link = std::mem::take(&mut scratch.link);
            for v in block * BLOCK..n.min((block + 1) * BLOCK) {
                links.around(v, triangles, &mut link);
                check_vertex(links.lo + v as u32, &link, scratch, &mut counts);
            }
            scratch.link = link;
            counts
        })
        .reduce(LocalCounts::default, LocalCounts::add)
}

/// Connected sets of vertices (an unused vertex counts as its own set).
fn component_roots(n: usize, triangles: &[[u32; 3]], valid: Valid<'_>) -> usize {
    use rayon::prelude::*;
    let components = SharedSets::new(n);
    triangles.par_iter().enumerate().with_min_len(1 << 14).for_each(|(i, t)| {
        if valid.0.is_none_or(|ok| ok[i]) {
            components.union3(*t);
        }
    });
    components.set_count()
}

/// Vertices that share their exact position with another (one per extra copy).
fn coincident_vertices(mesh: &Mesh) -> usize {
    let suspects = suspects(&mesh.positions);
    suspects.windows(2).filter(|w| w[0].0 == w[1].0).count()
}

/// Every vertex whose exact position (its f32 bits) another vertex has too, with those
/// bits, sorted by them: each group of vertices at one position is a run. Smoothing pulls
/// these back.
pub(crate) fn coincident(positions: &[[f32; 3]]) -> Vec<([u32; 3], u32)> {
    let suspects = suspects(positions);
    let repeated = |i: usize| {
        (i > 0 && suspects[i - 1].0 == suspects[i].0)
            || (i + 1 < suspects.len() && suspects[i + 1].0 == suspects[i].0)
    };
    (0..suspects.len()).filter(|&i| repeated(i)).map(|i| suspects[i]).collect()
}

/// The vertices whose position hash repeats (coincident ones, and rare collisions), with
/// their positions' bits, sorted by those bits: equal positions end up side by side.
///
/// Sorts 64-bit hashes of the positions; only vertices whose hash repeats are compared
/// exactly.
pub(super) fn suspects(positions: &[[f32; 3]]) -> Vec<([u32; 3], u32)> {
    use rayon::prelude::*;
    let key = |p: &[f32; 3]| p.map(f32::to_bits);
    let hash = |p: &[f32; 3]| {
        let [x, y, z] = key(p).map(u64::from);
        let mut h = (x | (y << 32)) ^ z.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^ (h >> 31)
    };
    let repeated = repeated_hashes(positions, hash);
    if repeated.is_empty() {
        return Vec::new();
    }
    let mut suspects: Vec<([u32; 3], u32)> = positions
        .par_iter()
        .enumerate()
        .filter(|(_, p)| repeated.binary_search(&hash(p)).is_ok())
        .map(|(v, p)| (key(p), v as u32))
        .collect();
    suspects.par_sort_unstable();
    suspects
}

/// The hashes (uniformly spread 64-bit values) that occur more than once among those of
/// `items`, each once, in increasing order.
///
/// A two-level bucket sort instead of one global sort: each block of hashes is split by
/// its top `BUCKET_BITS` bits (a counting sort, in parallel over blocks), then each bucket
/// gathers its parts from every block and sorts them: a few hundred values that fit in
/// cache. About a third of the instructions of a comparison sort of the whole.
fn repeated_hashes<T: Sync>(items: &[T], hash: impl Fn(&T) -> u64 + Sync) -> Vec<u64> {
    use rayon::prelude::*;
    const BUCKET_BITS: u32 = 14;
    const BLOCK: usize = 1 << 18;
    let buckets = 1usize << BUCKET_BITS;
    let bucket = |h: u64| (h >> (64 - BUCKET_BITS)) as usize;
    // Each block in bucket order, with where each bucket starts in it.
    let blocks: Vec<(Vec<u64>, Vec<u32>)> = items
        .par_chunks(BLOCK)
        .map(|items| {
            let block: Vec<u64> = items.iter().map(&hash).collect();
            let mut start = vec![0u32; buckets + 1];
            for &h in &block {
                start[bucket(h) + 1] += 1;
            }
            for b in 0..buckets {
                start[b + 1] += start[b];
            }
            let mut fill = start.clone();
            let mut sorted = vec![0u64; block.len()];
            for &h in &block {
                let at = &mut fill[bucket(h)];
                sorted[*at as usize] = h;
                *at += 1;
            }
            (sorted, start)
        })
        .collect();
    (0..buckets)
        .into_par_iter()
        .with_min_len(64)
        .fold(
            || (Vec::new(), Vec::new()),
            |(mut scratch, mut found): (Vec<u64>, Vec<u64>), b| {
                scratch.clear();
                for (sorted, start) in &blocks {
                    scratch.extend_from_slice(&sorted[start[b] as usize..start[b + 1] as usize]);
                }
                scratch.sort_unstable();
                for w in scratch.windows(2) {
                    if w[0] == w[1] && found.last() != Some(&w[0]) {
                        found.push(w[0]);
                    }
                }
                (scratch, found)
            },
        )
        .map(|(_, found)| found)
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_hashes_are_the_sorted_repeats() {
        let mut x = 0x0123_4567_89AB_CDEFu64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for n in [0usize, 1, 2, 1000, (1 << 18) + 3, 700_000] {
            let mut hashes: Vec<u64> = (0..n).map(|_| next()).collect();
            // Repeats: twice, three times, and in different blocks.
            for k in (0..n).step_by(997) {
                let h = hashes[k];
                hashes.push(h);
                if k % 3 == 0 {
                    hashes.push(h);
                }
            }
            hashes.extend([0, 0, u64::MAX, u64::MAX]);
            let mut sorted = hashes.clone();
            sorted.sort_unstable();
            let mut want: Vec<u64> = sorted.windows(2).filter(|w| w[0] == w[1]).map(|w| w[0]).collect();
            want.dedup();
            assert_eq!(repeated_hashes(&hashes, |h| *h), want, "{n}");
        }
    }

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
    fn the_closed_fan_shortcut_counts_what_sorting_counts() {
        // Links of vertex 3 (neighbours on both sides of it): closed fans of 3 to 8
        // triangles, then damaged by flips, removals, repeats and a second fan.
        let mut x = 0x1234_5678u32;
        let mut next = move |n: u32| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x % n
        };
        for case in 0..20_000 {
            let k = 3 + next(6);
            let ring: Vec<u32> = (0..k).map(|i| if i < 3 { i } else { i + 1 }).collect();
            let mut link: Vec<[u32; 2]> =
                (0..k as usize).map(|i| [ring[i], ring[(i + 1) % k as usize]]).collect();
            match case % 6 {
                0 => {}
                1 => {
                    let i = next(k) as usize;
                    link[i].swap(0, 1);
                }
                2 => {
                    link.remove(next(k) as usize);
                }
                3 => {
                    let i = next(k) as usize;
                    link.push(link[i]);
                }
                4 => link.extend([[20, 21], [21, 22], [22, 20]]),
                _ => {
                    let i = next(k) as usize;
                    link.push([link[i][1], link[i][0]]);
                }
            }
            let turn = next(link.len() as u32) as usize;
            link.rotate_left(turn);
            let (mut fast, mut slow) = (LocalCounts::default(), LocalCounts::default());
            let mut scratch = VertexScratch::default();
            check_vertex(3, &link, &mut scratch, &mut fast);
            judge_by_sorting(3, &link, &mut scratch, &mut slow);
            assert_eq!(fast, slow, "{link:?}");
            // Only the undamaged closed fan takes the shortcut.
            assert_eq!(is_one_cycle(&link), case % 6 == 0, "{link:?}");
        }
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
