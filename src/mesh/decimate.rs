//! Topology-safe decimation: quadric-error edge collapse (Garland and Heckbert, "Surface
//! simplification using quadric error metrics", SIGGRAPH 1997) that refuses every collapse
//! that would change the surface's topology, flip a triangle or move the surface further than
//! an error budget.
//!
//! Each vertex starts with the sum of the area-weighted plane quadrics of its triangles. An
//! edge's cost is the quadric error at the best position for the merged vertex (the
//! quadric's minimiser when it is well conditioned and near the edge, else the best point on
//! the edge), rounded to f32 where it will be written. The work goes in passes, as in
//! meshoptimizer's simplifier: each pass costs the edges and orders them by cost bucket (an
//! eighth of an octave; edge order within a bucket, which keeps nearby edges together in
//! memory), and takes only those up to about 1.6 times the cost of the cheapest one the
//! pass would need to reach the target. A pass then runs rounds: each round chooses, in
//! that order, collapses whose closed neighbourhoods (both endpoints and all their
//! neighbours) do not overlap and whose endpoints have not moved in this pass (so their
//! costs are still exact), checks the chosen ones in parallel (none can see another's
//! change) and applies those that pass; what a round's choice blocked waits for the next
//! round. The choice itself runs in parallel over four fixed ranges of vertex indices
//! (marching cubes output keeps neighbours close in index order): a candidate whose closed
//! neighbourhood lies in one range is chosen there, the others afterwards in sequence. A
//! collapse is refused when:
//! - an endpoint is locked: on the border of an open mesh or non-manifold (its triangles do
//!   not form one closed fan); such vertices never move;
//! - the link condition fails (Dey, Edelsbrunner et al., "Topology preserving edge
//!   contraction", 1999): the endpoints share a neighbour other than the two opposite the
//!   edge (collapsing would pinch a tunnel or merge two sheets), or the merged vertex would
//!   have fewer than three neighbours (a tetrahedron would go flat);
//! - a triangle that stays turns by more than about 72 degrees (`MIN_NORMAL_COS`), which
//!   includes flipping, or comes out with (almost) no area;
//! - with an error budget, the merged vertex or the centroid of a triangle around it lies
//!   further than the budget from the input surface (an exact nearest-triangle search in a
//!   grid, `distance.rs`).
//!
//! A refused edge is not tried again until an endpoint changes. It stops at the target
//! triangle count, or when a pass that tried every candidate collapsed nothing.
//!
//! Limiting each pass to the cheap end matters: without it the first pass takes every
//! unblocked collapse down to the most expensive (on the CT phantom at 10 %, a build without
//! the limit: max deviation 0.90 mm against 0.36 mm with it).
//!
//! On a closed manifold every collapse keeps the surface closed, manifold and consistently
//! oriented, removes two triangles and keeps each component's genus. The ranges are fixed,
//! each range's choice is sequential and every tie is broken by index, so the result does
//! not depend on the thread count. It does not preserve sharp features beyond what the
//! quadrics give, does not prevent self-intersection between distant parts of the surface,
//! and bounds the distance from the output to the input at the merged vertices and
//! centroids it checks, not everywhere, and not from the input to the output.

use super::distance::SurfaceIndex;
use super::Mesh;
use rayon::prelude::*;

/// A triangle that stays must keep its normal within acos(0.3), about 72 degrees, of where
/// it was before a collapse.
pub const MIN_NORMAL_COS: f64 = 0.3;

/// How far to decimate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DecimateOptions {
    /// Stop at or below this many triangles (0: as far as the other limits allow).
    pub target_triangles: usize,
    /// Largest distance from the input surface that a merged vertex or the centroid of a
    /// changed triangle may have (units of the positions).
    pub max_error: Option<f64>,
}

/// Why decimation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The target triangle count was reached.
    Target,
    /// No remaining collapse passes the checks (topology, orientation, error budget).
    NoCollapse,
}

/// What decimation did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecimateStats {
    /// Edges collapsed.
    pub collapses: usize,
    /// Collapses refused by the link condition or the valence rule.
    pub refused_topology: usize,
    /// Collapses refused because a triangle would flip or turn too far.
    pub refused_flip: usize,
    /// Collapses refused by the error budget.
    pub refused_error: usize,
    /// Vertices that were locked (border or non-manifold).
    pub locked_vertices: usize,
    /// Why it stopped.
    pub stop: Stop,
}

use crate::geom::{cross, dot, sub, V3};

/// A symmetric quadric `x^T A x + 2 b.x + c`: A as (xx, xy, xz, yy, yz, zz), then b, then c.
#[derive(Clone, Copy, Debug, Default)]
struct Quadric([f64; 10]);

impl Quadric {
    /// `weight` times the squared distance to the plane through `p` with unit normal `n`.
    fn plane(n: V3, p: V3, weight: f64) -> Quadric {
        let d = -dot(n, p);
        let w = weight;
        Quadric([
            w * n[0] * n[0],
            w * n[0] * n[1],
            w * n[0] * n[2],
            w * n[1] * n[1],
            w * n[1] * n[2],
            w * n[2] * n[2],
            w * d * n[0],
            w * d * n[1],
            w * d * n[2],
            w * d * d,
        ])
    }

    fn add(&self, o: &Quadric) -> Quadric {
        let mut q = self.0;
        for (a, b) in q.iter_mut().zip(o.0) {
            *a += b;
        }
        Quadric(q)
    }

    fn times(&self, x: V3) -> V3 {
        let q = &self.0;
        [
            q[0] * x[0] + q[1] * x[1] + q[2] * x[2],
            q[1] * x[0] + q[3] * x[1] + q[4] * x[2],
            q[2] * x[0] + q[4] * x[1] + q[5] * x[2],
        ]
    }

    fn error(&self, x: V3) -> f64 {
        let q = &self.0;
        (dot(x, self.times(x)) + 2.0 * (q[6] * x[0] + q[7] * x[1] + q[8] * x[2]) + q[9]).max(0.0)
    }

    /// The position minimising the error for merging `a` and `b`, and its error.
    fn best(&self, a: V3, b: V3) -> (V3, f64) {
        let q = &self.0;
        let (xx, xy, xz, yy, yz, zz) = (q[0], q[1], q[2], q[3], q[4], q[5]);
        let c0 = yy * zz - yz * yz;
        let c1 = xz * yz - xy * zz;
        let c2 = xy * yz - xz * yy;
        let det = xx * c0 + xy * c1 + xz * c2;
        let trace = xx + yy + zz;
        let edge = sub(b, a);
        let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])];
        if det.abs() > 1e-9 * trace * trace * trace && trace > 0.0 {
            // x = -A^-1 b by the adjugate.
            let r = [-q[6], -q[7], -q[8]];
            let c3 = xx * zz - xz * xz;
            let c4 = xy * xz - xx * yz;
            let c5 = xx * yy - xy * xy;
            let x = [
                (c0 * r[0] + c1 * r[1] + c2 * r[2]) / det,
                (c1 * r[0] + c3 * r[1] + c4 * r[2]) / det,
                (c2 * r[0] + c4 * r[1] + c5 * r[2]) / det,
            ];
            let off = sub(x, mid);
            if dot(off, off) <= dot(edge, edge) {
                return (x, self.error(x));
            }
        }
        // The best point on the edge: the error is quadratic in t along a + t (b - a).
        let slope = dot(edge, self.times(a)) + q[6] * edge[0] + q[7] * edge[1] + q[8] * edge[2];
        let curve = dot(edge, self.times(edge));
        let t = if curve > 0.0 { (-slope / curve).clamp(0.0, 1.0) } else { 0.5 };
        let x = [a[0] + edge[0] * t, a[1] + edge[1] * t, a[2] + edge[2] * t];
        (x, self.error(x))
    }
}

/// Collapse state: positions (relative to `centre`), triangles, incidence, quadrics.
struct State<'a> {
    positions: Vec<V3>,
    triangles: Vec<[u32; 3]>,
    triangle_alive: Vec<bool>,
    incident: Incidence,
    quadrics: Vec<Quadric>,
    vertex_alive: Vec<bool>,
    locked: Vec<bool>,
    /// Per vertex, a surface triangle (of the budget's index) found near it.
    hint: Vec<u32>,
    centre: V3,
    surface: Option<(&'a SurfaceIndex, f64)>,
}

fn triangle_normal(p: &[V3], t: [u32; 3]) -> V3 {
    let [a, b, c] = t.map(|i| p[i as usize]);
    cross(sub(b, a), sub(c, a))
}

/// Each vertex's triangles, as runs in one array (no allocation per vertex). A list that
/// outgrows its run moves to a new, larger run at the end; the old run is abandoned, so the
/// array grows by a bounded amount per collapse.
struct Incidence {
    runs: Vec<Run>,
    data: Vec<u32>,
}

/// Where a vertex's list is: one 16-byte record, so one cache line holds it.
#[derive(Clone, Copy)]
struct Run {
    start: usize,
    len: u32,
    cap: u32,
}

impl Run {
    fn range(self) -> std::ops::Range<usize> {
        self.start..self.start + self.len as usize
    }
}

impl Incidence {
    /// Slack per run, so that most merges fit where they are.
    const SLACK: u32 = 2;

    fn new(n: usize, triangles: &[[u32; 3]]) -> Incidence {
        let mut runs = vec![Run { start: 0, len: 0, cap: 0 }; n];
        for t in triangles {
            for &i in t {
                runs[i as usize].cap += 1;
            }
        }
        let mut at = 0;
        for run in &mut runs {
            run.cap += Self::SLACK;
            run.start = at;
            at += run.cap as usize;
        }
        let mut data = vec![u32::MAX; at];
        for (ti, t) in triangles.iter().enumerate() {
            for &i in t {
                let run = &mut runs[i as usize];
                data[run.start + run.len as usize] = ti as u32;
                run.len += 1;
            }
        }
        Incidence { runs, data }
    }

    fn of(&self, v: u32) -> &[u32] {
        &self.data[self.runs[v as usize].range()]
    }

    /// Removes `dead` from `v`'s list, keeping the order of the rest.
    fn remove(&mut self, v: u32, dead: [u32; 2]) {
        let run = &mut self.runs[v as usize];
        let list = &mut self.data[run.start..run.start + run.len as usize];
        let mut kept = 0;
        for i in 0..list.len() {
            if !dead.contains(&list[i]) {
                list[kept] = list[i];
                kept += 1;
            }
        }
        run.len = kept as u32;
    }

    /// `keep`'s list becomes its own then `gone`'s, without `dead`; `gone`'s is emptied.
    fn merge(&mut self, keep: u32, gone: u32, dead: [u32; 2]) {
        self.remove(keep, dead);
        let from = self.runs[gone as usize].range();
        let extra = from.clone().filter(|&i| !dead.contains(&self.data[i])).count() as u32;
        let mut run = self.runs[keep as usize];
        let total = run.len + extra;
        if total > run.cap {
            let at = self.data.len();
            let cap = total + Self::SLACK;
            self.data.extend_from_within(run.range());
            self.data.resize(at + cap as usize, u32::MAX);
            run.start = at;
            run.cap = cap;
        }
        let mut end = run.start + run.len as usize;
        for i in from {
            let t = self.data[i];
            if !dead.contains(&t) {
                self.data[end] = t;
                end += 1;
            }
        }
        run.len = total;
        self.runs[keep as usize] = run;
        self.runs[gone as usize].len = 0;
    }
}

/// Whether vertex `v`'s triangles form one closed fan (an interior manifold vertex).
fn closed_fan(
    v: u32,
    triangles: &[[u32; 3]],
    incident: &[u32],
    (link, ends): &mut (Vec<(u32, u32)>, Vec<u32>),
) -> bool {
    // The link: for each triangle (v, x, y) in winding order, the directed edge x -> y.
    link.clear();
    link.extend(incident.iter().map(|&t| {
        let t = triangles[t as usize];
        let k = t.iter().position(|&i| i == v).unwrap_or(0);
        (t[(k + 1) % 3], t[(k + 2) % 3])
    }));
    if link.len() < 3 {
        return false;
    }
    link.sort_unstable();
    // Each link vertex starts exactly one edge and ends exactly one; then walk the cycle.
    if link.windows(2).any(|w| w[0].0 == w[1].0) {
        return false;
    }
    ends.clear();
    ends.extend(link.iter().map(|e| e.1));
    ends.sort_unstable();
    if ends.windows(2).any(|w| w[0] == w[1]) || link.iter().map(|e| e.0).ne(ends.iter().copied()) {
        return false;
    }
    let next = |x: u32| link.binary_search_by(|e| e.0.cmp(&x)).ok().map(|i| link[i].1);
    let first = link[0].0;
    let mut at = first;
    for step in 1..=link.len() {
        match next(at) {
            Some(n) if n == first => return step == link.len(),
            Some(n) => at = n,
            None => return false,
        }
    }
    false
}

impl State<'_> {
    /// The quadric error of collapsing (a, b).
    fn cost(&self, a: u32, b: u32) -> f64 {
        let q = self.quadrics[a as usize].add(&self.quadrics[b as usize]);
        q.best(self.positions[a as usize], self.positions[b as usize]).1
    }

    /// Every live edge between unlocked vertices once (as its lower-to-higher directed
    /// half, with its slot: triangle * 3 + corner), in triangle order, without those refused
    /// (`refused[slot]`, the pass) since their endpoints last changed.
    fn live_edges(&self, changed: &[u32], refused: &[u32]) -> Vec<(u32, u32, u32)> {
        let usable = |&(a, b, slot): &(u32, u32, u32)| {
            let p = refused[slot as usize];
            a < b
                && !self.locked[a as usize]
                && !self.locked[b as usize]
                && (p == 0 || changed[a as usize] >= p || changed[b as usize] >= p)
        };
        self.triangles
            .par_iter()
            .zip(&self.triangle_alive)
            .enumerate()
            .filter(|(_, (_, &alive))| alive)
            .flat_map_iter(|(i, (t, _))| {
                let s = 3 * i as u32;
                [(t[0], t[1], s), (t[1], t[2], s + 1), (t[2], t[0], s + 2)]
            })
            .filter(usable)
            .collect()
    }

    /// The index distance between the corners of a live triangle that 99 % of them keep
    /// within (over every 16th triangle): how far apart neighbours usually are in index
    /// order. A few long triangles do not matter, since `Split` checks every choice.
    fn bandwidth(&self) -> usize {
        let mut spans: Vec<u32> = self
            .triangles
            .par_iter()
            .zip(&self.triangle_alive)
            .step_by(16)
            .filter(|(_, &alive)| alive)
            .map(|(t, _)| t.iter().max().unwrap_or(&0) - t.iter().min().unwrap_or(&0))
            .collect();
        if spans.is_empty() {
            return 0;
        }
        let k = spans.len() * 99 / 100;
        *spans.select_nth_unstable(k).1 as usize
    }

    /// The triangles around `v` (only live ones: a collapse prunes every list it kills a
    /// triangle of).
    fn around(&self, v: u32) -> impl Iterator<Item = u32> + '_ {
        self.incident.of(v).iter().copied()
    }

    /// The neighbours of an unlocked vertex `v`, each once: the corner after `v` in each of
    /// its triangles, since they form one closed fan (which every collapse keeps). False if
    /// a neighbour repeats, which would mean the fan is not closed.
    fn ring(&self, v: u32, out: &mut Vec<u32>) -> bool {
        out.clear();
        for t in self.around(v) {
            let [p, q, r] = self.triangles[t as usize];
            let next = if p == v {
                q
            } else if q == v {
                r
            } else {
                p
            };
            if out.contains(&next) {
                return false;
            }
            out.push(next);
        }
        true
    }

    /// Checks collapsing the edge (a, b) into `a` without changing anything: the plan, or
    /// the check that refused it.
    fn plan(&self, a: u32, b: u32, scratch: &mut Scratch) -> Result<Plan, Refusal> {
        if !self.vertex_alive[a as usize] || !self.vertex_alive[b as usize] {
            return Err(Refusal::Topology);
        }
        // The two triangles on the edge, and the vertices opposite it.
        let mut shared = [u32::MAX; 2];
        let mut count = 0;
        for t in self.around(a) {
            if self.triangles[t as usize].contains(&b) {
                if count < 2 {
                    shared[count] = t;
                }
                count += 1;
            }
        }
        if count != 2 {
            return Err(Refusal::Topology);
        }
        let opposite = |t: u32| {
            let tri = self.triangles[t as usize];
            tri.into_iter().find(|&i| i != a && i != b).unwrap_or(a)
        };
        let opp = [opposite(shared[0]), opposite(shared[1])];
        if opp[0] == opp[1] {
            return Err(Refusal::Topology);
        }
        // Link condition: the common neighbours are exactly the two opposite vertices.
        if !self.ring(a, &mut scratch.ring_a) || !self.ring(b, &mut scratch.ring_b) {
            return Err(Refusal::Topology);
        }
        let common = scratch.ring_a.iter().filter(|v| scratch.ring_b.contains(v)).count();
        // Neighbours of the merged vertex: |A u B| minus a and b.
        let merged_valence = scratch.ring_a.len() + scratch.ring_b.len() - common - 2;
        if common != 2 || merged_valence < 3 {
            return Err(Refusal::Topology);
        }
        let q = self.quadrics[a as usize].add(&self.quadrics[b as usize]);
        let (x, _) = q.best(self.positions[a as usize], self.positions[b as usize]);
        // Checked where it will be written: rounded to f32 in the input's frame.
        let x = [0, 1, 2].map(|k| f64::from((x[k] + self.centre[k]) as f32) - self.centre[k]);
        // Every remaining triangle around a or b (only the shared ones have both), with the
        // merged corner marked.
        scratch.changed.clear();
        for v in [a, b] {
            for t in self.around(v) {
                if !shared.contains(&t) {
                    let tri = self.triangles[t as usize];
                    scratch.changed.push((t, tri.map(|i| if i == a || i == b { u32::MAX } else { i })));
                }
            }
        }
        let hint = self.check_changed(a, b, &scratch.changed, x)?;
        Ok(Plan { a, b, x, quadric: q, shared, opposite: opp, hint })
    }

    /// Carries out a plan: `b` merges into `a` at the planned position.
    fn apply(&mut self, plan: &Plan) {
        let (keep, gone) = (plan.a, plan.b);
        self.positions[keep as usize] = plan.x;
        self.quadrics[keep as usize] = plan.quadric;
        if let Some(h) = plan.hint {
            self.hint[keep as usize] = h;
        }
        for &t in &plan.shared {
            self.triangle_alive[t as usize] = false;
        }
        for v in plan.opposite {
            self.incident.remove(v, plan.shared);
        }
        for &t in self.incident.of(gone) {
            for i in &mut self.triangles[t as usize] {
                if *i == gone {
                    *i = keep;
                }
            }
        }
        self.incident.merge(keep, gone, plan.shared);
        self.vertex_alive[gone as usize] = false;
    }

    /// Orientation and error checks for merging `a` and `b` at `x`, over the triangles that
    /// keep a corner at the merged vertex (that corner marked `u32::MAX`). With a budget,
    /// the surface triangle found near `x`.
    fn check_changed(
        &self,
        a: u32,
        b: u32,
        changed: &[(u32, [u32; 3])],
        x: V3,
    ) -> Result<Option<u32>, Refusal> {
        let at = |i: u32| if i == u32::MAX { x } else { self.positions[i as usize] };
        for &(t, tri) in changed {
            let before = triangle_normal(&self.positions, self.triangles[t as usize]);
            let [p, q, r] = tri.map(at);
            let after = cross(sub(q, p), sub(r, p));
            // Squared: |after| <= 1e-9 scale, or cos(turn) = d / (|before| |after|) < MIN_NORMAL_COS.
            let (lb2, la2) = (dot(before, before), dot(after, after));
            let scale = dot(sub(q, p), sub(q, p)) + dot(sub(r, p), sub(r, p)) + dot(sub(r, q), sub(r, q));
            let d = dot(before, after);
            if la2 <= 1e-18 * scale * scale || d < 0.0 || d * d < MIN_NORMAL_COS * MIN_NORMAL_COS * lb2 * la2
            {
                return Err(Refusal::Flip);
            }
        }
        if let Some((surface, budget)) = self.surface {
            let world = |p: V3| [p[0] + self.centre[0], p[1] + self.centre[1], p[2] + self.centre[2]];
            // The triangles found near the endpoints before are tried first.
            let (ha, hb) = (self.hint[a as usize], self.hint[b as usize]);
            let near = |p: V3, hints: [u32; 3]| -> Option<u32> {
                let p = world(p);
                hints
                    .into_iter()
                    .find(|&h| surface.triangle_within(h, p, budget))
                    .or_else(|| surface.find_within(p, budget))
            };
            let found = near(x, [ha, hb, u32::MAX]).ok_or(Refusal::Error)?;
            for &(_, tri) in changed {
                let [p, q, r] = tri.map(at);
                let centroid = [0, 1, 2].map(|k| (p[k] + q[k] + r[k]) / 3.0);
                let hints = tri.map(|i| if i == u32::MAX { found } else { self.hint[i as usize] });
                near(centroid, hints).ok_or(Refusal::Error)?;
            }
            return Ok(Some(found));
        }
        Ok(None)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Refusal {
    Topology,
    Flip,
    Error,
}

/// A checked collapse: `b` merges into `a` at `x`.
struct Plan {
    a: u32,
    b: u32,
    x: V3,
    quadric: Quadric,
    shared: [u32; 2],
    opposite: [u32; 2],
    hint: Option<u32>,
}

#[derive(Default)]
struct Scratch {
    ring_a: Vec<u32>,
    ring_b: Vec<u32>,
    changed: Vec<(u32, [u32; 3])>,
}

/// Decimates `mesh`. With `options.max_error`, `surface` is what the budget is measured
/// against (normally `mesh` itself; without it there is no budget); it is unused otherwise.
///
/// Triangles with out-of-range indices are dropped; vertices of triangles that repeat an
/// index are locked like border vertices.
///
/// # Cost
/// One costing and counting sort of the live edges per pass (eight passes to reach 10 % of
/// the CT phantom's surface), checks in parallel; about 300 bytes per vertex at peak.
/// With a budget, one bounded grid search per changed triangle of each collapse tried.
pub fn decimate(
    mesh: &Mesh,
    options: &DecimateOptions,
    surface: Option<&SurfaceIndex>,
) -> (Mesh, DecimateStats) {
    let n = mesh.positions.len();
    let triangles: Vec<[u32; 3]> =
        mesh.triangles.iter().copied().filter(|t| t.iter().all(|&i| (i as usize) < n)).collect();
    let centre = {
        let mut s = [0.0f64; 3];
        for p in &mesh.positions {
            for k in 0..3 {
                s[k] += f64::from(p[k]);
            }
        }
        s.map(|v| if n > 0 { v / n as f64 } else { 0.0 })
    };
    let positions: Vec<V3> =
        mesh.positions.iter().map(|p| [0, 1, 2].map(|k| f64::from(p[k]) - centre[k])).collect();
    let incident = Incidence::new(n, &triangles);
    let mut locked = vec![false; n];
    for t in &triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            t.iter().for_each(|&i| locked[i as usize] = true);
        }
    }
    // Each vertex's quadric: its triangles' area-weighted planes, summed in list order.
    let plane = |t: &[u32; 3]| {
        let nrm = triangle_normal(&positions, *t);
        let len = dot(nrm, nrm).sqrt();
        (len > 0.0).then(|| Quadric::plane(nrm.map(|c| c / len), positions[t[0] as usize], 0.5 * len))
    };
    let quadrics: Vec<Quadric> = (0..n)
        .into_par_iter()
        .map(|v| {
            incident
                .of(v as u32)
                .iter()
                .filter_map(|&t| plane(&triangles[t as usize]))
                .fold(Quadric::default(), |sum, q| sum.add(&q))
        })
        .collect();
    let fans: Vec<bool> = (0..n)
        .into_par_iter()
        .map_init(Default::default, |buf, v| closed_fan(v as u32, &triangles, incident.of(v as u32), buf))
        .collect();
    let mut locked_vertices = 0;
    for v in 0..n {
        let used = !incident.of(v as u32).is_empty();
        if !fans[v] && used {
            locked[v] = true;
        }
        locked_vertices += usize::from(locked[v] && used);
    }
    let budget = options.max_error.and_then(|e| surface.map(|s| (s, e)));
    // A vertex of the mesh the budget's index was built from lies on its own triangles.
    let hint: Vec<u32> = (0..n).map(|v| incident.of(v as u32).first().copied().unwrap_or(u32::MAX)).collect();
    let mut state = State {
        positions,
        triangle_alive: vec![true; triangles.len()],
        triangles,
        incident,
        quadrics,
        vertex_alive: vec![true; n],
        locked,
        hint,
        centre,
        surface: budget,
    };
    let mut alive = state.triangles.len();
    let mut stats = DecimateStats {
        collapses: 0,
        refused_topology: 0,
        refused_flip: 0,
        refused_error: 0,
        locked_vertices,
        stop: Stop::NoCollapse,
    };
    let mut marks = Marks {
        changed: vec![0; n],
        refused: vec![0; 3 * state.triangles.len()],
        stamp: vec![0; n],
        base: 0,
    };
    let mut pass = 0u32;
    while alive > options.target_triangles {
        pass += 1;
        marks.next_pass();
        let needed = if options.target_triangles > 0 {
            (alive - options.target_triangles).div_ceil(2)
        } else {
            usize::MAX
        };
        // The candidates, cheapest (bucket) first.
        let edges = state.live_edges(&marks.changed, &marks.refused);
        let buckets: Vec<u16> = edges.par_iter().map(|&(a, b, _)| cost_bucket(state.cost(a, b))).collect();
        let mut order = bucket_order(&buckets);
        // As in meshoptimizer's passes: only costs up to about 1.6 times that of the
        // `needed`-th cheapest (or the sixteenth of the candidates, if more), so that a pass
        // does not reach for expensive collapses that a later, re-costed pass would not
        // choose.
        let mut held_back = 0;
        let rank = needed.max(order.len() / 16);
        if rank < order.len() {
            let limit = buckets[order[rank] as usize].saturating_add(LIMIT_BUCKETS);
            let keep = order.partition_point(|&i| buckets[i as usize] <= limit);
            held_back = order.len() - keep;
            order.truncate(keep);
        }
        let pending: Vec<Edge> = order.par_iter().map(|&i| edges[i as usize]).collect();
        drop(edges);
        let mut split = Split::new(pending, n, state.bandwidth());
        // Rounds: choose, cheapest first, collapses whose closed neighbourhoods do not overlap
        // and whose endpoints have not moved in this pass (so their costs are still exact);
        // check them in parallel (none can see another's change), then apply those that
        // pass. The candidates a round's choice blocked wait for the next round.
        let mut done = 0;
        let mut round = 0;
        while done < needed && !split.is_empty() && round < Marks::ROUNDS {
            let mut chosen = split.choose(&state, &mut marks, round, needed - done);
            round += 1;
            // In vertex order from here on: nearby in memory, and any fixed order gives the
            // same result since the chosen collapses are independent.
            chosen.par_sort_unstable();
            let plans: Vec<Result<Plan, Refusal>> = chosen
                .par_iter()
                .with_min_len(256)
                .map_init(Scratch::default, |scratch, &(a, b, _)| state.plan(a, b, scratch))
                .collect();
            for (&edge, plan) in chosen.iter().zip(plans) {
                done += usize::from(record(&mut state, &mut stats, &mut marks, pass, edge, plan));
            }
        }
        alive -= 2 * done;
        // Nothing passed although every candidate was tried: nothing will.
        if done == 0 && split.is_empty() && held_back == 0 {
            break;
        }
    }
    if alive <= options.target_triangles {
        stats.stop = Stop::Target;
    }
    (state.into_mesh(), stats)
}

/// Buckets above the `needed`-th cheapest candidate's that a pass still takes: a factor
/// of (1 + 1/8)^4, about 1.6.
const LIMIT_BUCKETS: u16 = 4;

/// The cost's bucket: its f32 exponent and top three mantissa bits (costs are not negative),
/// so a bucket spans 12.5 % or less of its lower bound.
fn cost_bucket(cost: f64) -> u16 {
    ((cost as f32).to_bits() >> 20) as u16
}

/// The indices of `buckets` by increasing bucket, in index order within a bucket (a stable
/// counting sort): near-greedy order whose runs stay nearby in memory.
fn bucket_order(buckets: &[u16]) -> Vec<u32> {
    let mut start = vec![0u32; (1 << 12) + 1];
    for &k in buckets {
        start[usize::from(k) + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut order = vec![0u32; buckets.len()];
    for (i, &k) in buckets.iter().enumerate() {
        let at = &mut start[usize::from(k)];
        order[*at as usize] = i as u32;
        *at += 1;
    }
    order
}

/// What the passes remember.
struct Marks {
    /// Per vertex, the pass in which it last changed (moved, or had its ring changed).
    changed: Vec<u32>,
    /// Per edge slot, the pass in which it was refused: it is not tried again until an
    /// endpoint changes.
    refused: Vec<u32>,
    /// Per vertex, a stamp: round `r` of a pass marks the closed neighbourhoods it chose with
    /// `base + r`, and a collapse marks its endpoints with `base + ROUNDS`, which holds for
    /// the rest of the pass.
    stamp: Vec<u32>,
    base: u32,
}

impl Marks {
    /// Rounds per pass at most; the candidates left wait for the next pass.
    const ROUNDS: u32 = 1023;

    /// Stamps for a new pass, above every earlier one.
    fn next_pass(&mut self) {
        if self.base > u32::MAX - 2 * (Self::ROUNDS + 1) {
            self.stamp.fill(0);
            self.base = 0;
        }
        self.base += Self::ROUNDS + 1;
    }

    fn merged(&self) -> u32 {
        self.base + Self::ROUNDS
    }
}

/// A candidate collapse: the endpoints (a < b) and the edge's slot.
type Edge = (u32, u32, u32);

/// One list of candidates chosen from: `stamp` holds the stamps of vertices
/// `first..first + stamp.len()`.
struct Chooser<'s> {
    stamp: &'s mut [u32],
    first: usize,
    mark: u32,
    merged: u32,
}

/// What one list gave in a round: the chosen, the rest in order (those they blocked and
/// those after the limit), and those whose closed neighbourhood left the stamps' range.
#[derive(Default)]
struct Choice {
    chosen: Vec<Edge>,
    rest: Vec<Edge>,
    spilled: Vec<Edge>,
}

impl Chooser<'_> {
    /// Where `v`'s stamp is, if it is in range.
    fn index(&self, v: u32) -> Option<usize> {
        let i = (v as usize).wrapping_sub(self.first);
        (i < self.stamp.len()).then_some(i)
    }

    /// Whether the stamps cover the closed neighbourhood of `ends`.
    fn covers(&self, state: &State, ends: [u32; 2]) -> bool {
        for v in ends {
            for &t in state.incident.of(v) {
                for w in state.triangles[t as usize] {
                    if self.index(w).is_none() {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// In order, up to `limit` candidates whose closed neighbourhoods do not overlap those
    /// chosen before in this round, marking them. Those with an endpoint that collapsed in
    /// this pass are dropped.
    fn choose(&mut self, state: &State, pending: &[Edge], limit: usize) -> Choice {
        let mut out = Choice::default();
        if limit == 0 {
            out.rest = pending.to_vec();
            return out;
        }
        out.rest.reserve(pending.len());
        for (k, &(a, b, slot)) in pending.iter().enumerate() {
            let (Some(ia), Some(ib)) = (self.index(a), self.index(b)) else {
                out.spilled.push((a, b, slot));
                continue;
            };
            let (sa, sb) = (self.stamp[ia], self.stamp[ib]);
            if sa == self.merged || sb == self.merged {
                continue;
            }
            if sa >= self.mark || sb >= self.mark {
                out.rest.push((a, b, slot));
                continue;
            }
            if !self.covers(state, [a, b]) {
                out.spilled.push((a, b, slot));
                continue;
            }
            for v in [a, b] {
                for &t in state.incident.of(v) {
                    for w in state.triangles[t as usize] {
                        let s = &mut self.stamp[w as usize - self.first];
                        *s = (*s).max(self.mark);
                    }
                }
            }
            out.chosen.push((a, b, slot));
            if out.chosen.len() >= limit {
                out.rest.extend_from_slice(&pending[k + 1..]);
                break;
            }
        }
        out
    }
}

/// The candidates of a pass split by vertex range, so that rounds can choose from the
/// parts in parallel. A candidate goes to a part when both endpoints are inside it by a
/// margin (the usual index distance between neighbours, at most an eighth of a part), so
/// its closed neighbourhood normally is too; one whose neighbourhood is not is spilled to
/// the boundary list when chosen, before anything is marked. Parts never share a vertex, so
/// their choices are independent of each other; the boundary list is chosen from after
/// them, in sequence. The split does not depend on the thread count.
struct Split {
    part: usize,
    parts: Vec<Vec<Edge>>,
    boundary: Vec<Edge>,
}

/// Parts of the vertex range (fixed, so that the result does not depend on the threads).
const PARTS: usize = 4;

impl Split {
    fn new(pending: Vec<Edge>, n: usize, bandwidth: usize) -> Split {
        let part = n.div_ceil(PARTS).max(1);
        let bandwidth = bandwidth.min(part / 8);
        let mut parts = vec![Vec::new(); n.div_ceil(part)];
        let mut boundary = Vec::new();
        for e in pending {
            let k = e.0 as usize / part;
            let inside = (e.0 as usize).checked_sub(bandwidth).is_some_and(|lo| lo >= k * part)
                && (e.1 as usize) + bandwidth < (k + 1) * part;
            if inside {
                parts[k].push(e);
            } else {
                boundary.push(e);
            }
        }
        Split { part, parts, boundary }
    }

    fn is_empty(&self) -> bool {
        self.boundary.is_empty() && self.parts.iter().all(Vec::is_empty)
    }

    /// One round: each part chooses (in parallel when `limit` leaves each a share), then the
    /// boundary and what the parts spilled, in sequence; the chosen collapses.
    fn choose(&mut self, state: &State, marks: &mut Marks, round: u32, limit: usize) -> Vec<Edge> {
        let (mark, merged) = (marks.base + round, marks.merged());
        let share = limit / self.parts.len().max(1);
        let parts = std::mem::take(&mut self.parts);
        let choices: Vec<Choice> = if share > 0 {
            marks
                .stamp
                .par_chunks_mut(self.part)
                .enumerate()
                .zip(parts.par_iter())
                .map(|((k, stamp), list)| {
                    Chooser { stamp, first: k * self.part, mark, merged }.choose(state, list, share)
                })
                .collect()
        } else {
            let mut left = limit;
            marks
                .stamp
                .chunks_mut(self.part)
                .enumerate()
                .zip(&parts)
                .map(|((k, stamp), list)| {
                    let c = Chooser { stamp, first: k * self.part, mark, merged }.choose(state, list, left);
                    left -= c.chosen.len();
                    c
                })
                .collect()
        };
        let mut chosen = Vec::new();
        let mut spilled = Vec::new();
        for c in choices {
            chosen.extend(c.chosen);
            self.parts.push(c.rest);
            spilled.extend(c.spilled);
        }
        let boundary = std::mem::take(&mut self.boundary);
        let mut all = Chooser { stamp: &mut marks.stamp, first: 0, mark, merged };
        for list in [boundary, spilled] {
            let c = all.choose(state, &list, limit - chosen.len());
            chosen.extend(c.chosen);
            self.boundary.extend(c.rest);
        }
        chosen
    }
}

/// Applies or records the outcome of one planned collapse; whether it collapsed.
fn record(
    state: &mut State,
    stats: &mut DecimateStats,
    marks: &mut Marks,
    pass: u32,
    (a, b, slot): (u32, u32, u32),
    plan: Result<Plan, Refusal>,
) -> bool {
    match plan {
        Ok(plan) => {
            state.apply(&plan);
            stats.collapses += 1;
            let merged = marks.merged();
            marks.stamp[a as usize] = merged;
            marks.stamp[b as usize] = merged;
            for t in state.around(a) {
                for &w in &state.triangles[t as usize] {
                    marks.changed[w as usize] = pass;
                }
            }
            true
        }
        Err(why) => {
            marks.refused[slot as usize] = pass;
            match why {
                Refusal::Topology => stats.refused_topology += 1,
                Refusal::Flip => stats.refused_flip += 1,
                Refusal::Error => stats.refused_error += 1,
            }
            false
        }
    }
}

impl State<'_> {
    /// The live triangles (in order) and the vertices they use (in order), back in the
    /// input's frame.
    fn into_mesh(self) -> Mesh {
        let triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .zip(&self.triangle_alive)
            .filter(|(_, &alive)| alive)
            .map(|(t, _)| *t)
            .collect();
        let positions: Vec<[f32; 3]> =
            self.positions.iter().map(|p| [0, 1, 2].map(|k| (p[k] + self.centre[k]) as f32)).collect();
        Mesh::with_used_vertices(&positions, triangles)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_order_is_a_stable_sort_by_bucket() {
        // A fixed pseudo-random sequence with many ties.
        let buckets: Vec<u16> =
            (0u32..5000).map(|i| ((i.wrapping_mul(2_654_435_761) >> 7) % 97) as u16).collect();
        let mut expected: Vec<u32> = (0..buckets.len() as u32).collect();
        expected.sort_by_key(|&i| buckets[i as usize]);
        assert_eq!(bucket_order(&buckets), expected);
    }

    #[test]
    fn a_cost_bucket_spans_at_most_an_eighth_of_its_lower_bound() {
        let costs: Vec<f64> = (0..4000).map(|i| 1e-9 * 1.01f64.powi(i)).collect();
        for w in costs.windows(2) {
            assert!(cost_bucket(w[0]) <= cost_bucket(w[1]), "not monotone at {}", w[0]);
        }
        for (i, &c) in costs.iter().enumerate() {
            for &d in &costs[i..] {
                if cost_bucket(d) != cost_bucket(c) {
                    break;
                }
                assert!(d < c * 1.125, "{c} and {d} share a bucket");
            }
        }
        assert_eq!(cost_bucket(0.0), 0);
    }

    #[test]
    fn incidence_merges_and_removes_like_plain_lists() {
        // Random triangles over 40 vertices, then merges and removals checked against
        // plain per-vertex lists: runs that outgrow their space move, and nothing is lost.
        let mut x = 12345u32;
        let mut next = |m: u32| {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (x >> 8) % m
        };
        let triangles: Vec<[u32; 3]> = (0..120).map(|_| [next(40), next(40), next(40)]).collect();
        let mut inc = Incidence::new(40, &triangles);
        let mut model: Vec<Vec<u32>> = vec![Vec::new(); 40];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                model[v as usize].push(t as u32);
            }
        }
        let mut moved = 0;
        for _ in 0..200 {
            let (keep, gone) = (next(40), next(40));
            let dead = [next(120), next(120)];
            if keep == gone {
                inc.remove(keep, dead);
                model[keep as usize].retain(|t| !dead.contains(t));
            } else {
                let before = inc.runs[keep as usize].start;
                inc.merge(keep, gone, dead);
                moved += usize::from(inc.runs[keep as usize].start != before);
                let taken = std::mem::take(&mut model[gone as usize]);
                let list = &mut model[keep as usize];
                list.retain(|t| !dead.contains(t));
                list.extend(taken.into_iter().filter(|t| !dead.contains(t)));
            }
            for v in 0..40 {
                assert_eq!(inc.of(v), model[v as usize].as_slice(), "vertex {v}");
            }
        }
        assert!(moved > 10, "only {moved} runs moved");
    }
}
