//! Component selection for printing: keep the largest parts, drop small ones, drop the
//! surfaces inside others (cavities and what floats in them).
//!
//! The components come from `components.rs`. A component is closed when every one of its
//! edges has exactly two triangles (edges sorted by their vertex pair). For each closed
//! component the smallest closed component that contains it is found: its bounding box
//! must hold the other's, and a vertex of it must be inside by ray parity (`inside.rs`).
//! A *part* is what a print would keep together: a component with positive volume (an
//! outer surface) plus the negative-volume components it contains directly (the walls of
//! its cavities); the part's volume is the sum of theirs, the material between. An object
//! floating in a cavity is a part of its own.
//!
//! The rules apply in a fixed order: `drop_inner` drops every closed component that has a
//! container, so a hollow object prints solid; `min_volume` drops the parts whose volume
//! (of what is still kept) is below it; `keep_largest` keeps that many parts, largest
//! volume first. It does not repair open components (they are never containers and never
//! dropped as inner) and does not split components that touch.

use super::components::{closed_genus, label_components, Component};
use super::inside::points_inside;
use super::Mesh;

/// What to keep.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SelectOptions {
    /// Keep this many parts, largest enclosed volume first.
    pub keep_largest: Option<usize>,
    /// Drop parts whose enclosed volume is below this (units of the positions, cubed).
    pub min_volume: Option<f64>,
    /// Drop closed components that lie inside another component.
    pub drop_inner: bool,
}

impl SelectOptions {
    /// Whether any rule is set.
    pub fn is_active(&self) -> bool {
        self.keep_largest.is_some() || self.min_volume.is_some() || self.drop_inner
    }
}

/// Why a component was kept or dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Kept.
    Kept,
    /// Dropped: it lies inside another component (`drop_inner`).
    Inner,
    /// Dropped: its part's volume is below `min_volume`.
    BelowMinVolume,
    /// Dropped: its part is not among the `keep_largest` largest.
    NotLargest,
}

impl Verdict {
    /// "kept", "inner", "below min volume", "not among the largest".
    pub fn describe(self) -> &'static str {
        match self {
            Verdict::Kept => "kept",
            Verdict::Inner => "inner",
            Verdict::BelowMinVolume => "below min volume",
            Verdict::NotLargest => "not among the largest",
        }
    }
}

/// One component and what happened to it.
#[derive(Clone, Debug, PartialEq)]
pub struct Selected {
    /// Its measures (genus when it is closed).
    pub component: Component,
    /// Every edge has two triangles.
    pub closed: bool,
    /// The smallest closed component containing it (an index into the same list).
    pub inside: Option<usize>,
    /// The part it belongs to (the index of the part's outer component).
    pub part: usize,
    /// What happened to it.
    pub verdict: Verdict,
}

/// Closed flag per component: each undirected edge of a closed component has exactly two
/// triangles.
pub(super) fn closed_flags(mesh: &Mesh, of_triangle: &[u32], count: usize) -> Vec<bool> {
    let mut vertex_label = vec![u32::MAX; mesh.positions.len()];
    let mut edges: Vec<u64> = Vec::with_capacity(mesh.triangles.len() * 3);
    for (t, &label) in mesh.triangles.iter().zip(of_triangle) {
        if label == u32::MAX {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            vertex_label[a as usize] = label;
            edges.push((u64::from(a.min(b)) << 32) | u64::from(a.max(b)));
        }
    }
    rayon::slice::ParallelSliceMut::par_sort_unstable(edges.as_mut_slice());
    let mut closed = vec![true; count];
    for run in edges.chunk_by(|a, b| a == b) {
        if run.len() != 2 {
            let label = vertex_label[(run[0] >> 32) as usize];
            closed[label as usize] = false;
        }
    }
    closed
}

/// Bounding box of each component.
fn boxes(mesh: &Mesh, of_triangle: &[u32], count: usize) -> Vec<([f32; 3], [f32; 3])> {
    let mut b = vec![([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]); count];
    for (t, &label) in mesh.triangles.iter().zip(of_triangle) {
        if label == u32::MAX {
            continue;
        }
        let (lo, hi) = &mut b[label as usize];
        for &i in t {
            let p = mesh.positions[i as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    b
}

fn box_holds(outer: &([f32; 3], [f32; 3]), inner: &([f32; 3], [f32; 3])) -> bool {
    (0..3).all(|k| outer.0[k] <= inner.0[k] && inner.1[k] <= outer.1[k])
}

/// The closed components that may contain others, smallest first (by the size of their
/// enclosed volume, then label), each with the components it may contain: closed, smaller,
/// and inside its bounding box. Whether they are inside is the ray test's
/// (`resolve_inside`).
pub(crate) fn container_queries(
    components: &[Component],
    closed: &[bool],
    boxes: &[([f32; 3], [f32; 3])],
) -> Vec<(usize, Vec<usize>)> {
    let count = components.len();
    let size = |c: usize| components[c].volume.abs();
    let mut order: Vec<usize> = (0..count).filter(|&c| closed[c]).collect();
    order.sort_by(|&a, &b| size(a).total_cmp(&size(b)).then(a.cmp(&b)));
    order
        .into_iter()
        .map(|outer| {
            let queries: Vec<usize> = (0..count)
                .filter(|&c| {
                    c != outer && closed[c] && size(c) < size(outer) && box_holds(&boxes[outer], &boxes[c])
                })
                .collect();
            (outer, queries)
        })
        .filter(|(_, queries)| !queries.is_empty())
        .collect()
}

/// For each component, the smallest closed component that contains it: the first
/// container of `queries` (smallest first) whose ray test says so (`hits`, one per query).
pub(crate) fn resolve_inside(
    count: usize,
    queries: &[(usize, Vec<usize>)],
    hits: &[Vec<bool>],
) -> Vec<Option<usize>> {
    let mut inside: Vec<Option<usize>> = vec![None; count];
    for ((outer, queries), hits) in queries.iter().zip(hits) {
        for (&c, &hit) in queries.iter().zip(hits) {
            if hit && inside[c].is_none() {
                inside[c] = Some(*outer);
            }
        }
    }
    inside
}

/// For each component, the smallest closed component that contains it.
pub(super) fn containers(
    mesh: &Mesh,
    of_triangle: &[u32],
    components: &[Component],
    closed: &[bool],
) -> Vec<Option<usize>> {
    let count = components.len();
    let bbox = boxes(mesh, of_triangle, count);
    // One vertex of each component, and its triangles grouped by label.
    let mut probe = vec![[0.0f64; 3]; count];
    let mut start = vec![0usize; count + 1];
    for &label in of_triangle.iter().filter(|&&l| l != u32::MAX) {
        start[label as usize + 1] += 1;
    }
    for i in 0..count {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut grouped = vec![[0u32; 3]; start[count]];
    for (t, &label) in mesh.triangles.iter().zip(of_triangle) {
        if label == u32::MAX {
            continue;
        }
        let l = label as usize;
        if fill[l] == start[l] {
            probe[l] = mesh.positions[t[0] as usize].map(f64::from);
        }
        grouped[fill[l]] = *t;
        fill[l] += 1;
    }
    let queries = container_queries(components, closed, &bbox);
    let hits: Vec<Vec<bool>> = queries
        .iter()
        .map(|(outer, queries)| {
            let points: Vec<[f64; 3]> = queries.iter().map(|&c| probe[c]).collect();
            points_inside(&mesh.positions, &grouped[start[*outer]..start[*outer + 1]], &points)
        })
        .collect();
    resolve_inside(count, &queries, &hits)
}

/// The part each component belongs to: a negative-volume component (a cavity wall) joins
/// its container's part; any other component is its own part.
pub(super) fn parts(components: &[Component], inside: &[Option<usize>]) -> Vec<usize> {
    (0..components.len())
        .map(|c| match inside[c] {
            Some(outer) if components[c].volume < 0.0 && components[outer].volume >= 0.0 => outer,
            _ => c,
        })
        .collect()
}

/// Applies `options` to `mesh`: the kept triangles (in their order) with their vertices
/// (in theirs), and every component with its verdict, largest enclosed volume first.
///
/// # Cost
/// O(triangles log triangles) for the edge sort, plus one ray-parity pass over each
/// closed component that may contain others.
pub fn select_components(mesh: &Mesh, options: &SelectOptions) -> (Mesh, Vec<Selected>) {
    let labels = label_components(mesh, false);
    let comps = labels.components;
    let count = comps.len();
    let closed = closed_flags(mesh, &labels.of_triangle, count);
    let inside = containers(mesh, &labels.of_triangle, &comps, &closed);
    let (verdict, list) = judge(comps, &closed, &inside, options);
    let kept = keep_triangles(mesh, &labels.of_triangle, &verdict);
    (kept, list)
}

/// The rules of `options` applied to the components (by label) with their closed flags
/// and containers: each one's verdict (by label), and the list of every component with
/// its verdict, largest enclosed volume first. Closed components get their genus.
pub(crate) fn judge(
    mut comps: Vec<Component>,
    closed: &[bool],
    inside: &[Option<usize>],
    options: &SelectOptions,
) -> (Vec<Verdict>, Vec<Selected>) {
    let count = comps.len();
    for (c, &is_closed) in comps.iter_mut().zip(closed) {
        if is_closed {
            c.genus = Some(closed_genus(c.vertices, c.triangles));
        }
    }
    let part = parts(&comps, inside);
    let mut verdict = vec![Verdict::Kept; count];
    if options.drop_inner {
        for c in 0..count {
            if inside[c].is_some() {
                verdict[c] = Verdict::Inner;
            }
        }
    }
    // Each part's volume over what is still kept.
    let part_volume = |verdict: &[Verdict]| {
        let mut v = vec![0.0f64; count];
        for c in (0..count).filter(|&c| verdict[c] == Verdict::Kept) {
            v[part[c]] += comps[c].volume;
        }
        v
    };
    if let Some(min) = options.min_volume {
        let v = part_volume(&verdict);
        for c in 0..count {
            if verdict[c] == Verdict::Kept && v[part[c]] < min {
                verdict[c] = Verdict::BelowMinVolume;
            }
        }
    }
    if let Some(n) = options.keep_largest {
        let v = part_volume(&verdict);
        let mut roots: Vec<usize> =
            (0..count).filter(|&c| part[c] == c && verdict[c] == Verdict::Kept).collect();
        roots.sort_by(|&a, &b| {
            v[b].total_cmp(&v[a]).then(comps[b].triangles.cmp(&comps[a].triangles)).then(a.cmp(&b))
        });
        let mut chosen = vec![false; count];
        for &r in roots.iter().take(n) {
            chosen[r] = true;
        }
        for c in 0..count {
            if verdict[c] == Verdict::Kept && !chosen[part[c]] {
                verdict[c] = Verdict::NotLargest;
            }
        }
    }
    // Largest enclosed volume first, as `components` orders them; indices follow.
    let mut order: Vec<usize> = (0..count).collect();
    order.sort_by(|&a, &b| {
        comps[b]
            .volume
            .total_cmp(&comps[a].volume)
            .then(comps[b].triangles.cmp(&comps[a].triangles))
            .then(a.cmp(&b))
    });
    let mut rank = vec![0usize; count];
    for (r, &c) in order.iter().enumerate() {
        rank[c] = r;
    }
    let list = order
        .iter()
        .map(|&c| Selected {
            component: comps[c].clone(),
            closed: closed[c],
            inside: inside[c].map(|o| rank[o]),
            part: rank[part[c]],
            verdict: verdict[c],
        })
        .collect();
    (verdict, list)
}

/// The triangles whose component is kept, with the vertices they use (order preserved).
fn keep_triangles(mesh: &Mesh, of_triangle: &[u32], verdict: &[Verdict]) -> Mesh {
    let triangles: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .zip(of_triangle)
        .filter(|(_, &l)| l != u32::MAX && verdict[l as usize] == Verdict::Kept)
        .map(|(t, _)| *t)
        .collect();
    Mesh::with_used_vertices(&mesh.positions, triangles)
}
