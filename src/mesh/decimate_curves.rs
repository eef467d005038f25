//! The first step of joint decimation (`decimate_joint.rs`): thinning the junction curves,
//! where three surfaces or more of touching parts meet (two labels and the outside, or three
//! labels), which the other steps hold fixed.
//!
//! A curve vertex (`joined::shared_rings`: exactly two curve edges) is removed by merging it
//! into one of its two curve neighbours, which stays where it is (a half-edge collapse), in
//! every part that has it at once. Candidates go cheapest first by the distance of the vertex
//! from the segment between its curve neighbours (how far the curve moves), the shorter edge
//! tried first. A collapse is refused unless every part with the vertex allows it, by the
//! rules of `decimate/`: the edge has exactly two triangles in the part and distinct opposite
//! vertices, the link condition holds in the part (the endpoints' only common neighbours are
//! those two), the merged vertex keeps three neighbours, no triangle that stays turns by
//! more than `MIN_NORMAL_COS` allows or loses its area, and with an error budget every changed
//! triangle's centroid lies within it of the part's input surface. Nor may a part fold into
//! another: at every edge of a changed triangle whose two ends are shared, the parts with
//! exactly two faces there must keep their wedges apart (`wedges.rs`, exact on the f32
//! positions; a curve vertex merged away can otherwise turn one part's face over another
//! part's vertex whose neighbours all lie on the curve). A curve never closes into
//! fewer than four vertices. It stops once the curves have lost the share of their vertices
//! the parts' targets ask for (the largest share kept of any part), or when nothing more
//! passes. Sequential, in a fixed order: the result does not depend on the thread count.
//!
//! Not done: the remaining curve vertices do not move to better places (the curve keeps its
//! input's vertices), and vertices where curves meet are never removed.

use super::decimate::MIN_NORMAL_COS;
use super::distance::SurfaceIndex;
use super::joined::{shared_rings, Joined};
use super::wedges::{wedges_overlap, Wedge};
use crate::geom::{cross, dot, sub, V3};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// Each part's triangles in joined ids, with whether each is still there.
pub(crate) struct Triangles {
    pub(crate) of_part: Vec<Vec<[u32; 3]>>,
    pub(crate) alive: Vec<Vec<bool>>,
}

/// What thinning the curves did, for each part it touched.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CurveStats {
    pub(crate) collapses: usize,
    pub(crate) refused_topology: usize,
    pub(crate) refused_flip: usize,
    pub(crate) refused_error: usize,
    pub(crate) refused_crossing: usize,
}

/// Why a collapse was refused.
enum Refusal {
    Topology,
    Flip,
    Error,
    Crossing,
}

/// A part's budget: the surface and distance.
pub(crate) type Budget<'a> = Option<(&'a SurfaceIndex, f64)>;

fn at(joined: &Joined, v: u32) -> V3 {
    joined.positions[v as usize].map(f64::from)
}

/// Distance from `p` to the segment `a b`.
fn segment_distance(p: V3, a: V3, b: V3) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    let t = if len2 > 0.0 { (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]];
    let d = sub(p, q);
    dot(d, d).sqrt()
}

/// The curves' state while they are thinned.
struct Curves<'a> {
    joined: &'a Joined,
    tris: &'a mut Triangles,
    budgets: &'a [Budget<'a>],
    /// Each curve vertex's two curve neighbours.
    curve: HashMap<u32, [u32; 2]>,
    /// Each shared vertex's triangles: (part, triangle).
    incident: HashMap<u32, Vec<(u32, u32)>>,
}

impl Curves<'_> {
    /// The live triangles of part `k` at `v`.
    fn around(&self, k: u32, v: u32) -> impl Iterator<Item = (u32, [u32; 3])> + '_ {
        self.incident
            .get(&v)
            .into_iter()
            .flatten()
            .filter(move |&&(p, t)| p == k && self.tris.alive[p as usize][t as usize])
            .map(move |&(p, t)| (t, self.tris.of_part[p as usize][t as usize]))
    }

    /// The neighbours of `v` in part `k`, sorted.
    fn ring(&self, k: u32, v: u32) -> Vec<u32> {
        let mut ring: Vec<u32> = self.around(k, v).flat_map(|(_, t)| t).filter(|&w| w != v).collect();
        ring.sort_unstable();
        ring.dedup();
        ring
    }

    /// The parts with a live triangle at `v`.
    fn parts_at(&self, v: u32) -> Vec<u32> {
        let mut parts: Vec<u32> = self
            .incident
            .get(&v)
            .into_iter()
            .flatten()
            .filter(|&&(p, t)| self.tris.alive[p as usize][t as usize])
            .map(|&(p, _)| p)
            .collect();
        parts.sort_unstable();
        parts.dedup();
        parts
    }

    /// Checks merging `v` into `u` in every part: the triangles to remove, or why not.
    fn check(&self, v: u32, u: u32) -> Result<Vec<(u32, u32)>, Refusal> {
        let mut dead = Vec::new();
        let pu = at(self.joined, u);
        for k in self.parts_at(v) {
            let on_edge: Vec<(u32, [u32; 3])> = self.around(k, v).filter(|(_, t)| t.contains(&u)).collect();
            if on_edge.len() != 2 {
                return Err(Refusal::Topology);
            }
            let opposite = |t: &[u32; 3]| t.iter().copied().find(|&w| w != u && w != v);
            let (Some(o1), Some(o2)) = (opposite(&on_edge[0].1), opposite(&on_edge[1].1)) else {
                return Err(Refusal::Topology);
            };
            let (ru, rv) = (self.ring(k, u), self.ring(k, v));
            let common: Vec<u32> = rv.iter().copied().filter(|w| ru.binary_search(w).is_ok()).collect();
            if o1 == o2 || common.len() != 2 || !common.contains(&o1) || !common.contains(&o2) {
                return Err(Refusal::Topology);
            }
            if ru.len() + rv.len() - common.len() - 2 < 3 {
                return Err(Refusal::Topology);
            }
            for (_, t) in self.around(k, v).filter(|(_, t)| !t.contains(&u)) {
                let [a, b, c] = t.map(|w| at(self.joined, w));
                let moved = t.map(|w| if w == v { pu } else { at(self.joined, w) });
                let before = cross(sub(b, a), sub(c, a));
                let [p, q, r] = moved;
                let after = cross(sub(q, p), sub(r, p));
                let (lb2, la2) = (dot(before, before), dot(after, after));
                let scale = dot(sub(q, p), sub(q, p)) + dot(sub(r, p), sub(r, p)) + dot(sub(r, q), sub(r, q));
                let d = dot(before, after);
                if la2 <= 1e-18 * scale * scale
                    || d < 0.0
                    || d * d < MIN_NORMAL_COS * MIN_NORMAL_COS * lb2 * la2
                {
                    return Err(Refusal::Flip);
                }
                if let Some((surface, budget)) = self.budgets[k as usize] {
                    let centroid = [0, 1, 2].map(|i| (p[i] + q[i] + r[i]) / 3.0);
                    if surface.find_within(centroid, budget).is_none() {
                        return Err(Refusal::Error);
                    }
                }
            }
            dead.extend(on_edge.iter().map(|&(t, _)| (k, t)));
        }
        if self.folds(v, u, &dead) {
            return Err(Refusal::Crossing);
        }
        Ok(dead)
    }

    /// Whether merging `v` into `u` (removing `dead`) would fold one part into another at
    /// an edge of a changed triangle both of whose ends are shared (`wedges.rs`).
    fn folds(&self, v: u32, u: u32, dead: &[(u32, u32)]) -> bool {
        let moved = |w: u32| if w == v { u } else { w };
        let mut edges: Vec<(u32, u32)> = Vec::new();
        for k in self.parts_at(v) {
            for (t, tri) in self.around(k, v) {
                if dead.contains(&(k, t)) {
                    continue;
                }
                let tri = tri.map(moved);
                for c in 0..3 {
                    let (a, b) = (tri[c], tri[(c + 1) % 3]);
                    if self.joined.shared[a as usize] && self.joined.shared[b as usize] {
                        edges.push((a.min(b), a.max(b)));
                    }
                }
            }
        }
        edges.sort_unstable();
        edges.dedup();
        let point = |w: u32| self.joined.positions[w as usize];
        edges.into_iter().any(|(a, b)| {
            // Each part's wedge at a -> b after the merge, where it has exactly two faces.
            let mut parts = self.parts_at(a);
            parts.extend(self.parts_at(v));
            parts.sort_unstable();
            parts.dedup();
            let wedges: Vec<Wedge> = parts
                .into_iter()
                .filter_map(|k| {
                    let faces = [v, a]
                        .into_iter()
                        .flat_map(|x| self.around(k, x))
                        .filter(|f| !dead.contains(&(k, f.0)));
                    let mut seen: Vec<u32> = Vec::new();
                    let (mut from, mut to) = (Vec::new(), Vec::new());
                    for (t, tri) in faces {
                        if seen.contains(&t) {
                            continue;
                        }
                        seen.push(t);
                        let tri = tri.map(moved);
                        for c in 0..3 {
                            let (x, y, z) = (tri[c], tri[(c + 1) % 3], tri[(c + 2) % 3]);
                            if (x, y) == (a, b) {
                                to.push(point(z));
                            } else if (x, y) == (b, a) {
                                from.push(point(z));
                            }
                        }
                    }
                    match (from.as_slice(), to.as_slice()) {
                        ([from], [to]) => Some(Wedge { from: *from, to: *to }),
                        _ => None,
                    }
                })
                .collect();
            let (pa, pb) = (point(a), point(b));
            (0..wedges.len())
                .any(|i| (i + 1..wedges.len()).any(|j| wedges_overlap(pa, pb, wedges[i], wedges[j])))
        })
    }

    /// Merges `v` into `u`, removing `dead`.
    fn apply(&mut self, v: u32, u: u32, dead: &[(u32, u32)]) {
        for &(k, t) in dead {
            self.tris.alive[k as usize][t as usize] = false;
        }
        let moved: Vec<(u32, u32)> = self.incident.remove(&v).unwrap_or_default();
        for &(k, t) in &moved {
            if self.tris.alive[k as usize][t as usize] {
                let tri = &mut self.tris.of_part[k as usize][t as usize];
                for w in tri.iter_mut() {
                    if *w == v {
                        *w = u;
                    }
                }
            }
        }
        let list = self.incident.entry(u).or_default();
        list.extend(moved);
        let alive = &self.tris.alive;
        list.retain(|&(k, t)| alive[k as usize][t as usize]);
        // The curve: v's other neighbour now follows u.
        let Some([a, b]) = self.curve.remove(&v) else { return };
        let w = if a == u { b } else { a };
        for (x, from, to) in [(u, v, w), (w, v, u)] {
            if let Some(n) = self.curve.get_mut(&x) {
                for y in n.iter_mut() {
                    if *y == from {
                        *y = to;
                    }
                }
            }
        }
    }

    /// Whether removing `v` (curve neighbours `n`) would close a curve into fewer than four
    /// vertices.
    fn too_short(&self, v: u32, n: [u32; 2]) -> bool {
        let next = |x: u32, from: u32| self.curve.get(&x).map(|m| if m[0] == from { m[1] } else { m[0] });
        n[0] == n[1] || next(n[0], v) == Some(n[1]) || next(n[0], v).and_then(|y| next(y, n[0])) == Some(n[1])
    }
}

/// The cost of removing `v` with curve neighbours `n`, as sortable bits.
fn cost(joined: &Joined, v: u32, n: [u32; 2]) -> u64 {
    segment_distance(at(joined, v), at(joined, n[0]), at(joined, n[1])).to_bits()
}

/// Thins the junction curves of `tris` (the parts' triangles in joined ids; their
/// vertices' positions in `joined`) in place, keeping at least `keep` of their vertices
/// (0: as few as the checks allow), with each part's budget: what it did to each part.
pub(crate) fn thin_curves(
    joined: &Joined,
    tris: &mut Triangles,
    keep: f64,
    budgets: &[Budget<'_>],
) -> Vec<CurveStats> {
    let mut stats = vec![CurveStats::default(); tris.of_part.len()];
    let all: Vec<[u32; 3]> = tris.of_part.iter().flatten().copied().collect();
    let (rings, curve_count, _) = shared_rings(joined, &all);
    drop(all);
    let curve: HashMap<u32, [u32; 2]> =
        rings.into_iter().filter(|r| r.1.len() == 2).map(|(v, r)| (v, [r[0], r[1]])).collect();
    let removable = curve_count - ((keep * curve_count as f64).ceil() as usize).min(curve_count);
    if removable == 0 {
        return stats;
    }
    let mut incident: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
    for (k, part) in tris.of_part.iter().enumerate() {
        for (t, tri) in part.iter().enumerate() {
            for &v in tri {
                if joined.shared[v as usize] {
                    incident.entry(v).or_default().push((k as u32, t as u32));
                }
            }
        }
    }
    let mut heap: BinaryHeap<Reverse<(u64, u32, [u32; 2])>> =
        curve.iter().map(|(&v, &n)| Reverse((cost(joined, v, n), v, n))).collect();
    let mut state = Curves { joined, tris, budgets, curve, incident };
    let mut removed = 0;
    while let Some(Reverse((_, v, n))) = heap.pop() {
        if removed >= removable {
            break;
        }
        // Stale: v is gone or its neighbours changed (a fresh entry was pushed then).
        if state.curve.get(&v) != Some(&n) || state.too_short(v, n) {
            continue;
        }
        let length = |u: u32| {
            let d = sub(at(joined, v), at(joined, u));
            dot(d, d)
        };
        let order = if length(n[1]) < length(n[0]) { [n[1], n[0]] } else { n };
        let mut last = None;
        // Only into a shared vertex (a curve of one part alone is a defect left as it is).
        for u in order.into_iter().filter(|&u| joined.shared[u as usize]) {
            match state.check(v, u) {
                Ok(dead) => {
                    for k in state.parts_at(v) {
                        stats[k as usize].collapses += 1;
                    }
                    state.apply(v, u, &dead);
                    removed += 1;
                    for x in n {
                        if let Some(&m) = state.curve.get(&x) {
                            heap.push(Reverse((cost(joined, x, m), x, m)));
                        }
                    }
                    last = None;
                    break;
                }
                Err(why) => last = Some(why),
            }
        }
        if let Some(why) = last {
            for k in state.parts_at(v) {
                let s = &mut stats[k as usize];
                match why {
                    Refusal::Topology => s.refused_topology += 1,
                    Refusal::Flip => s.refused_flip += 1,
                    Refusal::Error => s.refused_error += 1,
                    Refusal::Crossing => s.refused_crossing += 1,
                }
            }
        }
    }
    stats
}
