//! The mesh being decimated: positions (f32 as they will be written, read relative to their
//! centre in f64), triangles and which are alive, each vertex's triangles (`Incidence`),
//! quadrics, and which vertices are locked (on a border or non-manifold: their triangles do
//! not form one closed fan). Built once from the input; read by the checks, changed only by
//! `apply.rs`.

use super::cost::{cost_bucket, Quadric, NO_BUCKET};
use crate::geom::{cross, dot, sub, V3};
use crate::mesh::distance::SurfaceIndex;
use crate::mesh::Mesh;
use rayon::prelude::*;

/// A pass number: 16 bits, so the refusal marks (one per edge slot) take 6 bytes per
/// triangle; passes stop at `Pass::MAX` (the CT phantom to 10 % takes eight).
pub(super) type Pass = u16;

/// Collapse state: positions, triangles, incidence, quadrics.
pub(super) struct State<'a> {
    /// In the input's frame, as they will be written (a merged vertex is placed at an f32
    /// position); `at` reads them relative to `centre`.
    pub(super) positions: Vec<[f32; 3]>,
    pub(super) triangles: Vec<[u32; 3]>,
    pub(super) triangle_alive: Vec<bool>,
    pub(super) incident: Incidence,
    pub(super) quadrics: Vec<Quadric>,
    pub(super) vertex_alive: Vec<bool>,
    pub(super) locked: Vec<bool>,
    /// Per vertex, a surface triangle (of the budget's index) found near it; empty without
    /// a budget.
    pub(super) hint: Vec<u32>,
    pub(super) centre: V3,
    pub(super) surface: Option<(&'a SurfaceIndex, f64)>,
    /// The guard against crossings (`apart.rs`).
    pub(super) apart: Option<super::apart::Apart>,
}

pub(super) fn triangle_normal(at: impl Fn(u32) -> V3, t: [u32; 3]) -> V3 {
    let [a, b, c] = t.map(at);
    cross(sub(b, a), sub(c, a))
}

/// Each vertex's triangles, as runs in one array (no allocation per vertex). A list that
/// outgrows its run moves to a new, larger run at the end; the old run is abandoned, so the
/// array grows by a bounded amount per collapse.
pub(super) struct Incidence {
    pub(super) runs: Vec<Run>,
    data: Vec<u32>,
}

/// Where a vertex's list is: one 16-byte record, so one cache line holds it.
#[derive(Clone, Copy)]
pub(super) struct Run {
    pub(super) start: usize,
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

    pub(super) fn new(n: usize, triangles: &[[u32; 3]]) -> Incidence {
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

    pub(super) fn of(&self, v: u32) -> &[u32] {
        &self.data[self.runs[v as usize].range()]
    }

    /// Removes `dead` from `v`'s list, keeping the order of the rest.
    pub(super) fn remove(&mut self, v: u32, dead: [u32; 2]) {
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
    pub(super) fn merge(&mut self, keep: u32, gone: u32, dead: [u32; 2]) {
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

impl<'a> State<'a> {
    /// The state of `mesh` (triangles with out-of-range indices dropped; vertices of
    /// triangles that repeat an index locked), with the error budget's surface, and the
    /// number of used vertices that are locked.
    pub(super) fn new(
        mesh: &Mesh,
        surface: Option<(&'a SurfaceIndex, f64)>,
        keep_apart: bool,
    ) -> (State<'a>, usize) {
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
        let positions = mesh.positions.clone();
        let incident = Incidence::new(n, &triangles);
        let quadrics = vertex_quadrics(&|v| relative(&positions, centre, v), &triangles, &incident, n);
        let (locked, locked_vertices) = locked_vertices(&triangles, &incident);
        // A vertex of the mesh the budget's index was built from lies on its own triangles.
        let hint: Vec<u32> = if surface.is_some() {
            (0..n).map(|v| incident.of(v as u32).first().copied().unwrap_or(u32::MAX)).collect()
        } else {
            Vec::new()
        };
        let state = State {
            positions,
            triangle_alive: vec![true; triangles.len()],
            triangles,
            incident,
            quadrics,
            vertex_alive: vec![true; n],
            locked,
            hint,
            centre,
            surface,
            apart: None,
        };
        // Listed at the start of the first pass.
        let apart = keep_apart.then(|| super::apart::Apart::new(state.triangles.len()));
        (State { apart, ..state }, locked_vertices)
    }
}

/// Position `v` of `positions`, relative to `centre`, in f64.
#[inline]
fn relative(positions: &[[f32; 3]], centre: V3, v: u32) -> V3 {
    let p = positions[v as usize];
    [0, 1, 2].map(|k| f64::from(p[k]) - centre[k])
}

/// Each vertex's quadric (of `n`, positions read through `at`): its triangles'
/// area-weighted planes, summed in list order.
fn vertex_quadrics(
    at: &(impl Fn(u32) -> V3 + Sync),
    triangles: &[[u32; 3]],
    incident: &Incidence,
    n: usize,
) -> Vec<Quadric> {
    let plane = |t: &[u32; 3]| {
        let nrm = triangle_normal(at, *t);
        let len = dot(nrm, nrm).sqrt();
        (len > 0.0).then(|| Quadric::plane(nrm.map(|c| c / len), at(t[0]), 0.5 * len))
    };
    (0..n)
        .into_par_iter()
        .map(|v| {
            incident
                .of(v as u32)
                .iter()
                .filter_map(|&t| plane(&triangles[t as usize]))
                .fold(Quadric::default(), |sum, q| sum.add(&q))
        })
        .collect()
}

/// Which vertices never move: those of triangles that repeat an index, and used vertices
/// whose triangles are not one closed fan; and how many used vertices that is.
fn locked_vertices(triangles: &[[u32; 3]], incident: &Incidence) -> (Vec<bool>, usize) {
    let n = incident.runs.len();
    let mut locked = vec![false; n];
    for t in triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            t.iter().for_each(|&i| locked[i as usize] = true);
        }
    }
    let fans: Vec<bool> = (0..n)
        .into_par_iter()
        .map_init(Default::default, |buf, v| closed_fan(v as u32, triangles, incident.of(v as u32), buf))
        .collect();
    let mut count = 0;
    for v in 0..n {
        let used = !incident.of(v as u32).is_empty();
        if !fans[v] && used {
            locked[v] = true;
        }
        count += usize::from(locked[v] && used);
    }
    (locked, count)
}

impl State<'_> {
    /// The mesh now, for the guard against crossings.
    pub(super) fn now(&self) -> super::apart::Now<'_> {
        super::apart::Now {
            positions: &self.positions,
            triangles: &self.triangles,
            alive: &self.triangle_alive,
        }
    }

    /// Vertex `v`'s position relative to the centre.
    #[inline]
    pub(super) fn at(&self, v: u32) -> V3 {
        relative(&self.positions, self.centre, v)
    }

    /// The quadric error of collapsing (a, b).
    pub(super) fn cost(&self, a: u32, b: u32) -> f64 {
        let q = self.quadrics[a as usize].add(&self.quadrics[b as usize]);
        q.best(self.at(a), self.at(b)).1
    }

    /// Per triangle, the cost bucket of each corner's edge slot (the directed half from
    /// that corner to the next): `NO_BUCKET` unless the triangle is alive, the half runs
    /// from the lower vertex to the higher (so every live edge counts once), both ends are
    /// unlocked, and the edge was not refused (`refused[slot]`, the pass) since its
    /// endpoints last changed.
    pub(super) fn edge_buckets(&self, changed: &[Pass], refused: &[Pass]) -> Vec<[u16; 3]> {
        self.triangles
            .par_iter()
            .zip(&self.triangle_alive)
            .enumerate()
            .map(|(i, (t, &alive))| {
                [0, 1, 2].map(|c| {
                    let (a, b, slot) = (t[c], t[(c + 1) % 3], 3 * i + c);
                    let p = refused[slot];
                    let usable = alive
                        && a < b
                        && !self.locked[a as usize]
                        && !self.locked[b as usize]
                        && (p == 0 || changed[a as usize] >= p || changed[b as usize] >= p);
                    if usable {
                        cost_bucket(self.cost(a, b))
                    } else {
                        NO_BUCKET
                    }
                })
            })
            .collect()
    }

    /// The index distance between the corners of a live triangle that 99 % of them keep
    /// within (over every 16th triangle): how far apart neighbours usually are in index
    /// order. A few long triangles do not matter, since `Split` checks every choice.
    pub(super) fn bandwidth(&self) -> usize {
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
    pub(super) fn around(&self, v: u32) -> impl Iterator<Item = u32> + '_ {
        self.incident.of(v).iter().copied()
    }

    /// The neighbours of an unlocked vertex `v`, each once: the corner after `v` in each of
    /// its triangles, since they form one closed fan (which every collapse keeps). False if
    /// a neighbour repeats, which would mean the fan is not closed.
    pub(super) fn ring(&self, v: u32, out: &mut Vec<u32>) -> bool {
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
}

impl State<'_> {
    /// The live triangles (in order) and the vertices they use (in order), back in the
    /// input's frame.
    pub(super) fn into_mesh(self) -> Mesh {
        self.into_mesh_with_ids().0
    }

    /// `into_mesh`, and the index in the input of each vertex of the result.
    pub(super) fn into_mesh_with_ids(self) -> (Mesh, Vec<u32>) {
        let triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .zip(&self.triangle_alive)
            .filter(|(_, &alive)| alive)
            .map(|(t, _)| *t)
            .collect();
        let mut used = vec![false; self.positions.len()];
        for t in &triangles {
            for &v in t {
                used[v as usize] = true;
            }
        }
        let ids = (0..self.positions.len() as u32).filter(|&v| used[v as usize]).collect();
        (Mesh::with_used_vertices(&self.positions, triangles), ids)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
