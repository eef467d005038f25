//! The checks a collapse must pass before it is applied: the link condition and the
//! valence rule (topology), no triangle turning by more than `MIN_NORMAL_COS` allows or
//! losing its area (orientation), and, with a budget, the merged vertex and the centroids
//! of the changed triangles near the input surface (error). A check changes nothing, so
//! the chosen collapses of a round are checked in parallel.

use super::cost::Quadric;
use super::state::{triangle_normal, State};
use super::MIN_NORMAL_COS;
use crate::geom::{cross, dot, sub, V3};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// Why a collapse was refused.
pub(super) enum Refusal {
    Topology,
    Flip,
    Error,
    Crossing,
}

/// A checked collapse: `b` merges into `a` at `x` (in the input's frame, as written).
pub(super) struct Plan {
    pub(super) a: u32,
    pub(super) b: u32,
    pub(super) x: [f32; 3],
    pub(super) quadric: Quadric,
    pub(super) shared: [u32; 2],
    pub(super) opposite: [u32; 2],
    pub(super) hint: Option<u32>,
    /// The triangles it changes, the merged corner marked `u32::MAX` (kept for the guard
    /// against crossings, `apart.rs`; empty without it).
    pub(super) changed: Vec<(u32, [u32; 3])>,
}

#[derive(Default)]
pub(super) struct Scratch {
    pub(super) ring_a: Vec<u32>,
    pub(super) ring_b: Vec<u32>,
    pub(super) changed: Vec<(u32, [u32; 3])>,
}

impl State<'_> {
    /// Checks collapsing the edge (a, b) into `a` without changing anything: the plan, or
    /// the check that refused it.
    pub(super) fn plan(&self, a: u32, b: u32, scratch: &mut Scratch) -> Result<Plan, Refusal> {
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
        let (x, _) = q.best(self.at(a), self.at(b));
        // Checked where it will be written: rounded to f32 in the input's frame.
        let written = [0, 1, 2].map(|k| (x[k] + self.centre[k]) as f32);
        let x = [0, 1, 2].map(|k| f64::from(written[k]) - self.centre[k]);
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
        let mut changed = Vec::new();
        if let Some(apart) = &self.apart {
            if apart.crosses(self.now(), &scratch.changed, shared, written, false) {
                return Err(Refusal::Crossing);
            }
            changed = scratch.changed.clone();
        }
        Ok(Plan { a, b, x: written, quadric: q, shared, opposite: opp, hint, changed })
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
        let at = |i: u32| if i == u32::MAX { x } else { self.at(i) };
        for &(t, tri) in changed {
            let before = triangle_normal(|i| self.at(i), self.triangles[t as usize]);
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
