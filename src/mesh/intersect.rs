//! Self-intersections: pairs of triangles of one mesh that have a point in common beyond
//! the corners they share, found with a uniform grid and decided exactly.
//!
//! Every decision is a sign of `geom::orient3d` or `geom::orient2d` on the f32 positions,
//! so it is exact: no tolerance, no rounding. Two closed triangles meet exactly when an
//! edge of one meets the other (the ends of their common segment, or the corners of their
//! common polygon when coplanar, lie on an edge of one of them). A closed segment meets a
//! closed triangle when it reaches the triangle's plane and the line through it passes
//! within all three edges (three orientations not of mixed signs), or, when it lies in the
//! plane, when an end is inside or it crosses an edge in a coordinate plane where the
//! triangle keeps its area. Corners are shared when their positions are equal. Triangles
//! that share one corner cross when the edge opposite it in either meets the other (the
//! common segment from the shared corner ends on one of them); sharing an edge, when they
//! are coplanar and on the same side of it; sharing all three, never (the same face).
//! Touching counts: a corner on another triangle's face, or two edges that meet, is an
//! intersection (a slicer cannot tell which side of the contact is inside either).
//!
//! Most pairs end early: when the corners of one triangle lie strictly on one side of the
//! other's plane (or, sharing a corner, its two other corners do), they do not meet; the
//! plane's part of the orientation filter is computed once per triangle
//! (`geom::OrientPlane`).
//!
//! A degenerate triangle (its corners on a line) is taken to cross whatever it touches:
//! the check may report too much but never too little. (The gate counts such triangles
//! as zero-area anyway.)
//!
//! The grid (`TriangleGrid`) has box cells of three times the triangles' mean extent per
//! axis (at most 2^24 cells), so the long triangles of thick slices get long cells; a pair
//! of triangles is tested in the one cell that holds the low corner of the overlap of their
//! bounding boxes, so no pair is tested twice and none needs a set. The method is the
//! usual broad phase / narrow phase split; the narrow phase's predicates are Shewchuk's
//! ("Adaptive precision floating-point arithmetic and fast robust geometric predicates",
//! 1997), in `geom::exact`.
//!
//! Not done: the shape or length of an intersection (a location is one point of it, see
//! `Crossing`), repairs (the check reports; it never moves a vertex).

use crate::geom::{orient2d, orient3d, OrientPlane};

/// A triangle by its corner positions.
pub type Corners = [[f32; 3]; 3];

/// Whether the closed segment `p`-`q` and the closed triangle `t` have a point in common.
pub fn segment_meets_triangle(p: [f32; 3], q: [f32; 3], t: &Corners) -> bool {
    let [a, b, c] = *t;
    meets_with_sides(p, q, (orient3d(a, b, c, p), orient3d(a, b, c, q)), t)
}

/// `segment_meets_triangle` with the sides of `p` and `q` of the triangle's plane (the
/// signs of `orient3d(t[0], t[1], t[2], p)` and of `q`) known.
fn meets_with_sides(p: [f32; 3], q: [f32; 3], (sp, sq): (i8, i8), t: &Corners) -> bool {
    let [a, b, c] = *t;
    if sp != 0 && sp == sq {
        return false;
    }
    if sp == 0 && sq == 0 {
        return coplanar_segment_meets_triangle(p, q, t);
    }
    // The segment reaches the plane at one point: inside when the line through p and q
    // passes the three edges on one side (or on them).
    let s = [orient3d(p, q, a, b), orient3d(p, q, b, c), orient3d(p, q, c, a)];
    !(s.contains(&1) && s.contains(&-1))
}

/// The coordinate plane (two axes) where the triangle `t` keeps its area, if any.
fn projection(t: &Corners) -> Option<(usize, usize)> {
    [(1, 2), (2, 0), (0, 1)].into_iter().find(|&(i, j)| orient2d(t[0], t[1], t[2], i, j) != 0)
}

fn coplanar_segment_meets_triangle(p: [f32; 3], q: [f32; 3], t: &Corners) -> bool {
    let Some((i, j)) = projection(t) else {
        return true;
    };
    let inside = |x: [f32; 3]| {
        let s = [orient2d(t[0], t[1], x, i, j), orient2d(t[1], t[2], x, i, j), orient2d(t[2], t[0], x, i, j)];
        !(s.contains(&1) && s.contains(&-1))
    };
    if inside(p) || inside(q) {
        return true;
    }
    (0..3).any(|k| segments_meet_2d(p, q, t[k], t[(k + 1) % 3], i, j))
}

/// Whether two closed segments meet in the coordinate plane of axes `i`, `j`.
fn segments_meet_2d(p: [f32; 3], q: [f32; 3], r: [f32; 3], s: [f32; 3], i: usize, j: usize) -> bool {
    let (d1, d2) = (orient2d(p, q, r, i, j), orient2d(p, q, s, i, j));
    let (d3, d4) = (orient2d(r, s, p, i, j), orient2d(r, s, q, i, j));
    if d1 * d2 < 0 && d3 * d4 < 0 {
        return true;
    }
    let within = |a: [f32; 3], b: [f32; 3], x: [f32; 3]| {
        (0..3).all(|k| a[k].min(b[k]) <= x[k] && x[k] <= a[k].max(b[k]))
    };
    (d1 == 0 && within(p, q, r))
        || (d2 == 0 && within(p, q, s))
        || (d3 == 0 && within(r, s, p))
        || (d4 == 0 && within(r, s, q))
}

/// Whether the closed triangles `t` and `u` have a point in common. When the corners of
/// one lie strictly on one side of the other's plane they do not (three orientations
/// each: most pairs end there); else an edge of one meets the other.
pub fn triangles_meet(t: &Corners, u: &Corners) -> bool {
    meet(&plane(t), t, u)
}

fn plane(t: &Corners) -> OrientPlane {
    OrientPlane::new(t[0], t[1], t[2])
}

/// `triangles_meet` with `t`'s plane known.
fn meet(of_t: &OrientPlane, t: &Corners, u: &Corners) -> bool {
    let one_side = |s: [i8; 3]| s[0] != 0 && s[0] == s[1] && s[1] == s[2];
    let of_t = u.map(|p| of_t.side(p));
    if one_side(of_t) {
        return false;
    }
    let of_u = plane(u);
    let of_u = t.map(|p| of_u.side(p));
    if one_side(of_u) {
        return false;
    }
    (0..3).any(|k| meets_with_sides(t[k], t[(k + 1) % 3], (of_u[k], of_u[(k + 1) % 3]), u))
        || (0..3).any(|k| meets_with_sides(u[k], u[(k + 1) % 3], (of_t[k], of_t[(k + 1) % 3]), t))
}

/// Whether `t` and `u` have a point in common beyond the corners they share (corners at
/// equal positions).
pub fn triangles_cross(t: &Corners, u: &Corners) -> bool {
    cross(&plane(t), t, u)
}

/// `triangles_cross` with `t`'s plane known.
fn cross(of_t: &OrientPlane, t: &Corners, u: &Corners) -> bool {
    let mut shared = [(0, 0); 9];
    let mut count = 0;
    for (a, p) in t.iter().enumerate() {
        for (b, q) in u.iter().enumerate() {
            if p == q {
                shared[count] = (a, b);
                count += 1;
            }
        }
    }
    match count {
        0 => meet(of_t, t, u),
        1 => {
            // When the two corners of one beside the shared one lie strictly on one side of
            // the other's plane, the first meets that plane at the shared corner only.
            let (a, b) = shared[0];
            let far = |x: &Corners, k: usize| (x[(k + 1) % 3], x[(k + 2) % 3]);
            let ((p, q), (r, s)) = (far(t, a), far(u, b));
            let (sr, ss) = (of_t.side(r), of_t.side(s));
            if sr != 0 && sr == ss {
                return false;
            }
            let of_u = plane(u);
            let (sp, sq) = (of_u.side(p), of_u.side(q));
            if sp != 0 && sp == sq {
                return false;
            }
            meets_with_sides(p, q, (sp, sq), u) || meets_with_sides(r, s, (sr, ss), t)
        }
        2 if shared[0].0 == shared[1].0 || shared[0].1 == shared[1].1 => true,
        2 => {
            let (v, w) = (t[shared[0].0], t[shared[1].0]);
            let third = |x: &Corners, used: [usize; 2]| x[3 - used[0] - used[1]];
            let a = third(t, [shared[0].0, shared[1].0]);
            let c = third(u, [shared[0].1, shared[1].1]);
            if of_t.side(c) != 0 {
                return false;
            }
            let Some((i, j)) = projection(t) else {
                return true;
            };
            let (sa, sc) = (orient2d(v, w, a, i, j), orient2d(v, w, c, i, j));
            sc == 0 || sa == sc
        }
        // Three shared corners: the same face. More: a corner repeated, degenerate.
        3 => t.iter().any(|x| t.iter().filter(|&y| y == x).count() > 1),
        _ => true,
    }
}

/// Two triangles of a mesh that cross (`triangles_cross`), and a point where they do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    /// The two triangles' indices, the smaller first.
    pub triangles: [u32; 2],
    /// A point of the intersection (in f64 from the f32 positions, to rounding): where an
    /// edge of one triangle meets the other (the edge's middle when it lies in the other's
    /// plane; the corners' mean for two coplanar triangles folded over a shared edge).
    pub point: [f64; 3],
}

/// What `self_intersections` found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Intersections {
    /// Pairs of triangles that cross.
    pub pairs: usize,
    /// Triangles in at least one such pair.
    pub triangles: usize,
    /// The first pairs (by the smaller index, then the larger), with a point of each, up to
    /// the number asked for.
    pub first: Vec<Crossing>,
}

/// The pairs of `triangles` (indices into `positions`) that have a point in common beyond
/// the corners they share, and the first `locations` of them with a point each.
/// Triangles with an index out of range or a corner that is not finite are left out (the
/// gate counts them).
///
/// # Cost
/// Parallel over the triangles; the result does not depend on the thread count. Memory:
/// about 60 bytes a triangle (bounds, cells, the grid's lists) and 8 a cell.
pub fn self_intersections(positions: &[[f32; 3]], triangles: &[[u32; 3]], locations: usize) -> Intersections {
    use rayon::prelude::*;
    let grid = TriangleGrid::new(positions, triangles);
    const BLOCK: usize = 1 << 12;
    let blocks: Vec<(Vec<(u32, u32)>, usize)> = (0..triangles.len().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut found = Vec::new();
            let mut pairs = 0;
            for t in b * BLOCK..((b + 1) * BLOCK).min(triangles.len()) {
                grid.crossings_above(t as u32, |u| {
                    pairs += 1;
                    found.push((t as u32, u));
                });
            }
            (found, pairs)
        })
        .collect();
    let pairs = blocks.iter().map(|b| b.1).sum();
    let mut involved = vec![false; triangles.len()];
    let mut first = Vec::new();
    for (found, _) in &blocks {
        for &(t, u) in found {
            involved[t as usize] = true;
            involved[u as usize] = true;
        }
        let mut sorted = found.clone();
        sorted.sort_unstable();
        for &(t, u) in sorted.iter().take(locations.saturating_sub(first.len())) {
            let (a, b) = (grid.corners(t).expect("listed"), grid.corners(u).expect("listed"));
            first.push(Crossing { triangles: [t, u], point: crossing_point(&a, &b) });
        }
    }
    Intersections { pairs, triangles: involved.iter().filter(|&&x| x).count(), first }
}

/// The pairs of `triangles` that cross (as `self_intersections` decides) with at least one
/// of the two among `these` (indices into `triangles`; repeats and out-of-range indices are
/// ignored), each as `[smaller, larger]`, sorted. For a few triangles that moved in a mesh
/// already checked: each of them is tested against every triangle whose bounds overlap its
/// own.
///
/// # Cost
/// One parallel pass over the triangles (their bounds against the box of `these`), plus a
/// test per overlapping pair: O(triangles x these) at worst, so meant for a few hundred
/// `these` at most; more are checked as `self_intersections` checks the whole mesh.
pub fn crossings_with(positions: &[[f32; 3]], triangles: &[[u32; 3]], these: &[u32]) -> Vec<[u32; 2]> {
    use rayon::prelude::*;
    const DIRECT: usize = 256;
    let mut these: Vec<u32> = these.iter().copied().filter(|&t| (t as usize) < triangles.len()).collect();
    these.sort_unstable();
    these.dedup();
    if these.len() > DIRECT {
        let grid = TriangleGrid::new(positions, triangles);
        // Each pair is found from its smaller triangle: those in `these`, then the others.
        let mut found = Vec::new();
        for &t in &these {
            grid.crossings_above(t, |u| found.push([t, u]));
        }
        let outside: Vec<[u32; 2]> = (0..triangles.len() as u32)
            .into_par_iter()
            .filter(|t| these.binary_search(t).is_err())
            .flat_map_iter(|t| {
                let mut pairs = Vec::new();
                grid.crossings_above(t, |u| {
                    if these.binary_search(&u).is_ok() {
                        pairs.push([t, u]);
                    }
                });
                pairs
            })
            .collect();
        found.extend(outside);
        found.sort_unstable();
        found.dedup();
        return found;
    }
    let corners = |t: u32| -> Option<Corners> {
        let c = triangles[t as usize].map(|v| positions.get(v as usize).copied());
        let c = [c[0]?, c[1]?, c[2]?];
        c.iter().flatten().all(|x| x.is_finite()).then_some(c)
    };
    let listed: Vec<(u32, Corners, [[f32; 3]; 2], OrientPlane)> =
        these.iter().filter_map(|&t| corners(t).map(|c| (t, c, bounds(&c), plane(&c)))).collect();
    let Some(first) = listed.first() else { return Vec::new() };
    let mut all = first.2;
    for (_, _, b, _) in &listed {
        for k in 0..3 {
            all[0][k] = all[0][k].min(b[0][k]);
            all[1][k] = all[1][k].max(b[1][k]);
        }
    }
    let mut found: Vec<[u32; 2]> = (0..triangles.len() as u32)
        .into_par_iter()
        .flat_map_iter(|u| {
            let mut pairs = Vec::new();
            if let Some(cu) = corners(u) {
                let bu = bounds(&cu);
                if overlap(&all, &bu) {
                    for (t, ct, bt, of_t) in &listed {
                        if *t != u && overlap(bt, &bu) && cross(of_t, ct, &cu) {
                            pairs.push([u.min(*t), u.max(*t)]);
                        }
                    }
                }
            }
            pairs
        })
        .collect();
    found.sort_unstable();
    found.dedup();
    found
}

/// A point of the intersection of two crossing triangles: where the first edge (of `t`,
/// then of `u`, the edges from a shared corner left out) that meets the other triangle
/// does, in f64; the middle of the corners when no edge does (two coplanar triangles
/// folded over a shared edge).
fn crossing_point(t: &Corners, u: &Corners) -> [f64; 3] {
    let shared = |x: [f32; 3], other: &Corners| other.contains(&x);
    let edges = |x: &Corners, other: &Corners| {
        (0..3)
            .map(|k| (x[k], x[(k + 1) % 3]))
            .filter(|&(p, q)| !(shared(p, other) || shared(q, other)))
            .collect::<Vec<_>>()
    };
    let on = |(p, q): ([f32; 3], [f32; 3]), x: &Corners| -> Option<[f64; 3]> {
        if !segment_meets_triangle(p, q, x) {
            return None;
        }
        let [a, b, c] = x.map(|v| v.map(f64::from));
        let n = crate::geom::cross(crate::geom::sub(b, a), crate::geom::sub(c, a));
        let (p, q) = (p.map(f64::from), q.map(f64::from));
        let (dp, dq) =
            (crate::geom::dot(n, crate::geom::sub(p, a)), crate::geom::dot(n, crate::geom::sub(q, a)));
        let s = if dp == dq { 0.5 } else { (dp / (dp - dq)).clamp(0.0, 1.0) };
        Some([0, 1, 2].map(|k| p[k] + (q[k] - p[k]) * s))
    };
    edges(t, u)
        .into_iter()
        .find_map(|e| on(e, u))
        .or_else(|| edges(u, t).into_iter().find_map(|e| on(e, t)))
        .unwrap_or_else(|| {
            let all = t.iter().chain(u);
            let mut m = [0.0; 3];
            for p in all {
                for k in 0..3 {
                    m[k] += f64::from(p[k]) / 6.0;
                }
            }
            m
        })
}

/// The triangles of a mesh in a uniform grid of box cells, to find the pairs that cross.
pub(super) struct TriangleGrid<'a> {
    positions: &'a [[f32; 3]],
    triangles: &'a [[u32; 3]],
    /// Each triangle's bounds, low then high corner (NaN for a triangle left out).
    bounds: Vec<[[f32; 3]; 2]>,
    /// The cell of each triangle's low corner, per axis.
    low_cells: Vec<[u32; 3]>,
    lo: [f32; 3],
    /// The cells' sides per axis.
    cell: [f32; 3],
    dims: [usize; 3],
    /// Cell `c`'s triangles are `items[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

/// Most cells a grid has.
const MAX_CELLS: usize = 1 << 24;

/// A cell's side in mean triangle extents along its axis.
const CELL_SPAN: f64 = 3.0;

fn bounds(t: &Corners) -> [[f32; 3]; 2] {
    let lo = [0, 1, 2].map(|k| t[0][k].min(t[1][k]).min(t[2][k]));
    let hi = [0, 1, 2].map(|k| t[0][k].max(t[1][k]).max(t[2][k]));
    [lo, hi]
}

fn overlap(a: &[[f32; 3]; 2], b: &[[f32; 3]; 2]) -> bool {
    (0..3).all(|k| a[0][k] <= b[1][k] && b[0][k] <= a[1][k])
}

impl<'a> TriangleGrid<'a> {
    /// `triangles` (indices into `positions`) in a grid. Triangles with an index out of
    /// range, or a corner that is not finite, are left out.
    pub(super) fn new(positions: &'a [[f32; 3]], triangles: &'a [[u32; 3]]) -> TriangleGrid<'a> {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
        let corners = |t: &[u32; 3]| -> Option<Corners> {
            let c = t.map(|v| positions.get(v as usize).copied());
            let c = [c[0]?, c[1]?, c[2]?];
            c.iter().flatten().all(|x| x.is_finite()).then_some(c)
        };
        let bounds: Vec<[[f32; 3]; 2]> =
            triangles.par_iter().map(|t| corners(t).map_or([[f32::NAN; 3]; 2], |c| bounds(&c))).collect();
        // The box of all, and the triangles' summed extents per axis.
        let empty = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3], [0.0f64; 3], 0usize);
        let (lo, hi, extents, listed) = bounds
            .par_iter()
            .filter(|b| !b[0][0].is_nan())
            .fold(
                || empty,
                |(lo, hi, e, n), b| {
                    let e = [0, 1, 2].map(|k| e[k] + f64::from(b[1][k] - b[0][k]));
                    ([0, 1, 2].map(|k| lo[k].min(b[0][k])), [0, 1, 2].map(|k| hi[k].max(b[1][k])), e, n + 1)
                },
            )
            .reduce(
                || empty,
                |a, b| {
                    (
                        [0, 1, 2].map(|k| a.0[k].min(b.0[k])),
                        [0, 1, 2].map(|k| a.1[k].max(b.1[k])),
                        [0, 1, 2].map(|k| a.2[k] + b.2[k]),
                        a.3 + b.3,
                    )
                },
            );
        let mut grid = TriangleGrid {
            positions,
            triangles,
            bounds,
            low_cells: Vec::new(),
            lo,
            cell: [1.0; 3],
            dims: [1; 3],
            starts: vec![0, 0],
            items: Vec::new(),
        };
        if listed == 0 {
            grid.lo = [0.0; 3];
            grid.low_cells = vec![[0; 3]; triangles.len()];
            return grid;
        }
        // Per axis, CELL_SPAN times the triangles' mean extent (a mesh of long thin
        // triangles, as from thick slices, gets long cells), no less than a millionth of
        // the largest extent.
        let extent = [0, 1, 2].map(|k| f64::from(hi[k]) - f64::from(lo[k]));
        let largest = extent.iter().fold(0.0f64, |a, &e| a.max(e));
        let mut cell = extents.map(|e| (CELL_SPAN * e / listed as f64).max(largest * 1e-6).max(1e-30));
        let count =
            |cell: &[f64; 3]| (0..3).map(|k| (extent[k] / cell[k]).floor() as usize + 1).product::<usize>();
        while count(&cell) > MAX_CELLS {
            cell = cell.map(|c| c * 1.25);
        }
        grid.cell = cell.map(|c| c as f32);
        grid.dims = [0, 1, 2].map(|k| (extent[k] / f64::from(grid.cell[k])).floor() as usize + 1);
        let cells_of = |b: &[[f32; 3]; 2]| [0, 1].map(|e| [0, 1, 2].map(|k| grid.index(b[e][k], k) as u32));
        let spans: Vec<[[u32; 3]; 2]> = grid.bounds.par_iter().map(cells_of).collect();
        // Count, then place (atomically, so the order within a cell may vary: nothing
        // depends on it).
        let starts: Vec<AtomicU32> =
            (0..grid.dims.iter().product::<usize>() + 1).map(|_| AtomicU32::new(0)).collect();
        let listed_span = |t: usize| !grid.bounds[t][0][0].is_nan();
        (0..triangles.len()).into_par_iter().filter(|&t| listed_span(t)).for_each(|t| {
            grid.for_span(&spans[t], |cell| {
                starts[cell + 1].fetch_add(1, Relaxed);
            });
        });
        let mut starts: Vec<u32> = starts.into_iter().map(AtomicU32::into_inner).collect();
        for c in 1..starts.len() {
            starts[c] += starts[c - 1];
        }
        let fill: Vec<AtomicU32> = starts.iter().map(|&s| AtomicU32::new(s)).collect();
        let items: Vec<AtomicU32> = (0..starts[starts.len() - 1]).map(|_| AtomicU32::new(0)).collect();
        (0..triangles.len()).into_par_iter().filter(|&t| listed_span(t)).for_each(|t| {
            grid.for_span(&spans[t], |cell| {
                items[fill[cell].fetch_add(1, Relaxed) as usize].store(t as u32, Relaxed);
            });
        });
        let items: Vec<u32> = items.into_iter().map(AtomicU32::into_inner).collect();
        grid.low_cells = spans.into_iter().map(|s| s[0]).collect();
        grid.starts = starts;
        grid.items = items;
        grid
    }

    /// Triangle `t`'s corners, when it is in the grid.
    fn corners(&self, t: u32) -> Option<Corners> {
        let b = self.bounds.get(t as usize)?;
        if b[0][0].is_nan() {
            return None;
        }
        Some(self.triangles[t as usize].map(|v| self.positions[v as usize]))
    }

    /// The cell index along axis `k` of coordinate `x` (clamped to the grid).
    fn index(&self, x: f32, k: usize) -> usize {
        let i = ((x - self.lo[k]) / self.cell[k]).floor();
        if i.is_nan() || i < 0.0 {
            0
        } else {
            (i as usize).min(self.dims[k] - 1)
        }
    }

    /// Calls `f` with every cell from `span[0]` to `span[1]` (per axis, inclusive).
    fn for_span(&self, span: &[[u32; 3]; 2], mut f: impl FnMut(usize)) {
        let [a, z] = span.map(|c| c.map(|i| i as usize));
        for k in a[2]..=z[2] {
            for j in a[1]..=z[1] {
                for i in a[0]..=z[0] {
                    f((k * self.dims[1] + j) * self.dims[0] + i);
                }
            }
        }
    }

    /// Calls `f` with every triangle of larger index than `t` that crosses it, once each.
    fn crossings_above(&self, t: u32, mut f: impl FnMut(u32)) {
        let Some(a) = self.corners(t) else {
            return;
        };
        let of_a = plane(&a);
        let bt = self.bounds[t as usize];
        let low_t = self.low_cells[t as usize];
        let span = [low_t, [0, 1, 2].map(|k| self.index(bt[1][k], k) as u32)];
        let [first, last] = span.map(|c| c.map(|i| i as usize));
        for k in first[2]..=last[2] {
            for j in first[1]..=last[1] {
                for i in first[0]..=last[0] {
                    let cell = (k * self.dims[1] + j) * self.dims[0] + i;
                    let list = &self.items[self.starts[cell] as usize..self.starts[cell + 1] as usize];
                    for &u in list.iter().filter(|&&u| u > t) {
                        let bu = &self.bounds[u as usize];
                        if !overlap(&bt, bu) {
                            continue;
                        }
                        // The pair is tested in the cell of the low corner of the boxes'
                        // overlap only.
                        let low_u = self.low_cells[u as usize];
                        if [i, j, k] != [0, 1, 2].map(|x| low_t[x].max(low_u[x]) as usize) {
                            continue;
                        }
                        let b = self.triangles[u as usize].map(|v| self.positions[v as usize]);
                        if cross(&of_a, &a, &b) {
                            f(u);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mesh::Mesh;

    const T: Corners = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 4.0, 0.0]];

    #[test]
    fn segments_through_on_and_past_a_triangle() {
        assert!(segment_meets_triangle([1.0, 1.0, -1.0], [1.0, 1.0, 1.0], &T));
        // Ending on the face, through an edge, through a corner.
        assert!(segment_meets_triangle([1.0, 1.0, 0.0], [1.0, 1.0, 1.0], &T));
        assert!(segment_meets_triangle([2.0, 0.0, -1.0], [2.0, 0.0, 1.0], &T));
        assert!(segment_meets_triangle([4.0, 0.0, -1.0], [4.0, 0.0, 1.0], &T));
        // Past the hypotenuse, short of the plane, beside it in the plane.
        assert!(!segment_meets_triangle([2.5, 2.5, -1.0], [2.5, 2.5, 1.0], &T));
        assert!(!segment_meets_triangle([1.0, 1.0, 0.5], [1.0, 1.0, 1.0], &T));
        assert!(!segment_meets_triangle([5.0, 0.0, 0.0], [0.0, 5.0, 0.0], &T));
        // In the plane: across, touching an edge end to end, inside.
        assert!(segment_meets_triangle([-1.0, 1.0, 0.0], [5.0, 1.0, 0.0], &T));
        assert!(segment_meets_triangle([4.0, 0.0, 0.0], [6.0, 0.0, 0.0], &T));
        assert!(segment_meets_triangle([1.0, 1.0, 0.0], [1.5, 1.0, 0.0], &T));
        assert!(!segment_meets_triangle([4.5, 0.0, 0.0], [6.0, 0.0, 0.0], &T));
    }

    #[test]
    fn triangles_meet_and_cross_beyond_their_shared_corners() {
        // Pierced through the middle, apart, touching at a corner only.
        let pierce: Corners = [[1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [1.5, 1.5, 1.0]];
        assert!(triangles_meet(&T, &pierce) && triangles_cross(&T, &pierce));
        let apart: Corners = [[1.0, 1.0, 0.5], [1.0, 1.0, 1.0], [1.5, 1.5, 1.0]];
        assert!(!triangles_meet(&T, &apart));
        // One shared corner: a fan neighbour out of the plane does not cross; one folded
        // into the first does.
        let fan: Corners = [[0.0, 0.0, 0.0], [-1.0, 3.0, 2.0], [-2.0, -1.0, 1.0]];
        assert!(triangles_meet(&T, &fan) && !triangles_cross(&T, &fan));
        let folded: Corners = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, -1.0]];
        assert!(triangles_cross(&T, &folded));
        // One shared corner, coplanar: beside the first, or overlapping it.
        let beside: Corners = [[0.0, 0.0, 0.0], [-4.0, 0.0, 0.0], [0.0, -4.0, 0.0]];
        assert!(!triangles_cross(&T, &beside));
        let over: Corners = [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 2.0, 0.0]];
        assert!(triangles_cross(&T, &over));
        // A shared edge: a bent neighbour, the flat one on the far side, one folded back.
        let bent: Corners = [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, -1.0, 1.0]];
        assert!(!triangles_cross(&T, &bent));
        let flat: Corners = [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, -3.0, 0.0]];
        assert!(!triangles_cross(&T, &flat));
        let back: Corners = [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
        assert!(triangles_cross(&T, &back));
        // The same face, in another order.
        assert!(!triangles_cross(&T, &[T[2], T[0], T[1]]));
    }

    /// Whether `t` and `u` meet, by the intervals their planes cut on the line where the
    /// planes meet (Moller, "A fast triangle-triangle intersection test", 1997), in f64;
    /// `None` when a corner is too near the other plane for that to be sure.
    fn meet_by_intervals(t: &Corners, u: &Corners) -> Option<bool> {
        use crate::geom::{cross, dot, sub, V3};
        let f = |x: &Corners| x.map(|p| p.map(f64::from));
        let (t, u) = (f(t), f(u));
        let normal = |x: &[V3; 3]| cross(sub(x[1], x[0]), sub(x[2], x[0]));
        let (nt, nu) = (normal(&t), normal(&u));
        let side = |n: V3, o: V3, x: &[V3; 3]| x.map(|p| dot(n, sub(p, o)));
        let (du, dt) = (side(nt, t[0], &u), side(nu, u[0], &t));
        if du.iter().chain(&dt).any(|d| d.abs() < 1e-6) {
            return None;
        }
        if du.iter().all(|&d| d > 0.0) || du.iter().all(|&d| d < 0.0) {
            return Some(false);
        }
        if dt.iter().all(|&d| d > 0.0) || dt.iter().all(|&d| d < 0.0) {
            return Some(false);
        }
        let line = cross(nt, nu);
        let interval = |x: &[V3; 3], d: [f64; 3]| {
            let mut ends = Vec::new();
            for k in 0..3 {
                let (i, j) = (k, (k + 1) % 3);
                if (d[i] > 0.0) != (d[j] > 0.0) {
                    let s = d[i] / (d[i] - d[j]);
                    let p = [0, 1, 2].map(|c| x[i][c] + (x[j][c] - x[i][c]) * s);
                    ends.push(dot(line, p));
                }
            }
            (ends[0].min(ends[1]), ends[0].max(ends[1]))
        };
        let (a, b) = (interval(&t, dt), interval(&u, du));
        Some(a.0 <= b.1 && b.0 <= a.1)
    }

    #[test]
    fn random_pairs_meet_as_their_intervals_say() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32 * 4.0
        };
        let (mut meet, mut apart) = (0, 0);
        for _ in 0..20_000 {
            let t: Corners = [(); 3].map(|_| [next(), next(), next()]);
            let u: Corners = [(); 3].map(|_| [next(), next(), next()]);
            if let Some(expected) = meet_by_intervals(&t, &u) {
                assert_eq!(triangles_meet(&t, &u), expected, "{t:?} {u:?}");
                assert_eq!(triangles_cross(&t, &u), expected);
                if expected {
                    meet += 1;
                } else {
                    apart += 1;
                }
            }
        }
        assert!(meet > 1000 && apart > 1000, "{meet} {apart}");
    }

    /// A closed sphere of radius 1: `rings` rings of `2 * rings` vertices between the poles.
    pub(crate) fn sphere(rings: usize) -> Mesh {
        use std::f64::consts::PI;
        let around = 2 * rings;
        let mut positions = vec![[0.0, 0.0, 1.0]];
        for r in 1..=rings {
            let theta = PI * r as f64 / (rings + 1) as f64;
            for a in 0..around {
                let phi = 2.0 * PI * a as f64 / around as f64;
                positions
                    .push([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()].map(|x| x as f32));
            }
        }
        positions.push([0.0, 0.0, -1.0]);
        let at = |r: usize, a: usize| (1 + (r - 1) * around + a % around) as u32;
        let south = positions.len() as u32 - 1;
        let mut triangles = Vec::new();
        for a in 0..around {
            triangles.push([0, at(1, a), at(1, a + 1)]);
            for r in 1..rings {
                triangles.push([at(r, a), at(r + 1, a), at(r + 1, a + 1)]);
                triangles.push([at(r, a), at(r + 1, a + 1), at(r, a + 1)]);
            }
            triangles.push([at(rings, a), south, at(rings, a + 1)]);
        }
        Mesh { positions, triangles }
    }

    /// Every pair, without the grid.
    fn crossing_pairs_by_brute_force(mesh: &Mesh) -> Vec<[u32; 2]> {
        let corners = |t: usize| mesh.triangles[t].map(|v| mesh.positions[v as usize]);
        let mut pairs = Vec::new();
        for t in 0..mesh.triangles.len() {
            for u in t + 1..mesh.triangles.len() {
                if triangles_cross(&corners(t), &corners(u)) {
                    pairs.push([t as u32, u as u32]);
                }
            }
        }
        pairs
    }

    #[test]
    fn a_closed_sphere_has_no_self_intersection() {
        let mesh = sphere(24);
        crate::mesh::check::validate(&mesh).is_watertight().then_some(()).expect("a watertight sphere");
        assert_eq!(self_intersections(&mesh.positions, &mesh.triangles, 10), Intersections::default());
    }

    #[test]
    fn a_vertex_pushed_through_the_sphere_crosses_the_far_side_where_brute_force_says() {
        let mut mesh = sphere(12);
        // The north pole pushed to below the south pole: its fan crosses the far side.
        mesh.positions[0] = [0.05, 0.02, -1.5];
        let found = self_intersections(&mesh.positions, &mesh.triangles, usize::MAX);
        let expected = crossing_pairs_by_brute_force(&mesh);
        assert!(expected.len() > 10, "{}", expected.len());
        assert_eq!(found.pairs, expected.len());
        assert_eq!(found.first.iter().map(|c| c.triangles).collect::<Vec<_>>(), expected);
        let involved: std::collections::BTreeSet<u32> = expected.iter().flatten().copied().collect();
        assert_eq!(found.triangles, involved.len());
        // Every pair has a triangle of the pole's fan, and its point lies on both triangles
        // (within rounding of their planes).
        for c in &found.first {
            assert!(c.triangles.iter().any(|&t| mesh.triangles[t as usize].contains(&0)));
            for &t in &c.triangles {
                let [a, b, d] = mesh.triangles[t as usize].map(|v| mesh.positions[v as usize].map(f64::from));
                let n = crate::geom::cross(crate::geom::sub(b, a), crate::geom::sub(d, a));
                let off = crate::geom::dot(n, crate::geom::sub(c.point, a)) / crate::geom::dot(n, n).sqrt();
                assert!(off.abs() < 1e-5, "{off} from triangle {t}");
            }
        }
        // Only the first few when asked for few; the counts stay whole.
        let few = self_intersections(&mesh.positions, &mesh.triangles, 3);
        assert_eq!((few.pairs, few.triangles, few.first.len()), (found.pairs, found.triangles, 3));
        assert_eq!(few.first[..], found.first[..3]);
    }

    #[test]
    fn crossings_with_a_few_triangles_are_those_of_the_whole_check_that_touch_them() {
        let mut mesh = sphere(12);
        mesh.positions[0] = [0.05, 0.02, -1.5];
        let all = crossing_pairs_by_brute_force(&mesh);
        let fan: Vec<u32> =
            (0..mesh.triangles.len() as u32).filter(|&t| mesh.triangles[t as usize].contains(&0)).collect();
        // A few (the pole's fan, one far triangle, repeats and an index out of range), and
        // more than the direct test takes (every other triangle).
        let far = all.iter().find(|p| !fan.contains(&p[1])).expect("a far partner")[1];
        let few: Vec<u32> = fan.iter().copied().chain([far, far, u32::MAX]).collect();
        let many: Vec<u32> = (0..mesh.triangles.len() as u32).step_by(2).collect();
        assert!(many.len() > 256);
        for these in [&few[..], &many[..], &[][..]] {
            let expected: Vec<[u32; 2]> =
                all.iter().copied().filter(|p| p.iter().any(|t| these.contains(t))).collect();
            assert_eq!(crossings_with(&mesh.positions, &mesh.triangles, these), expected);
        }
        assert!(!crossings_with(&mesh.positions, &mesh.triangles, &few).is_empty());
    }

    #[test]
    fn a_triangle_piercing_one_face_is_one_pair_and_a_touching_corner_counts() {
        // A tetrahedron on z = 0 and a triangle poking up through its base only.
        let mut mesh = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [4.0, 0.0, 0.0],
                [0.0, 4.0, 0.0],
                [0.0, 0.0, 4.0],
                [1.0, 1.0, -1.0],
                [1.2, 1.0, 0.2],
                [1.0, 1.2, 0.2],
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3], [4, 5, 6]],
        };
        let found = self_intersections(&mesh.positions, &mesh.triangles, 10);
        assert_eq!((found.pairs, found.triangles), (1, 2));
        assert_eq!(found.first[0].triangles, [0, 4]);
        let p = found.first[0].point;
        assert!(p[2].abs() < 1e-12 && (1.0..=1.2).contains(&p[0]) && (1.0..=1.2).contains(&p[1]), "{p:?}");
        // Lowered until its top corners lie on the base: touching is an intersection.
        for v in [5, 6] {
            mesh.positions[v][2] = 0.0;
        }
        assert_eq!(self_intersections(&mesh.positions, &mesh.triangles, 10).pairs, 1);
        // Lowered below the base: apart.
        for v in [5, 6] {
            mesh.positions[v][2] = -0.5;
        }
        assert_eq!(self_intersections(&mesh.positions, &mesh.triangles, 10).pairs, 0);
    }

    #[test]
    fn triangles_left_out_of_the_grid_do_not_count() {
        let mesh = Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [f32::NAN, 0.0, 0.0]],
            triangles: vec![[0, 1, 2], [0, 1, 3], [0, 1, 9]],
        };
        assert_eq!(self_intersections(&mesh.positions, &mesh.triangles, 10), Intersections::default());
        assert_eq!(self_intersections(&[], &[], 10), Intersections::default());
    }
}
