//! Choosing a round's collapses: in the pass's order, those whose closed neighbourhoods
//! do not overlap and whose endpoints have not moved in this pass. The candidates are split
//! over four fixed ranges of vertex indices chosen from in parallel, then the boundary in
//! sequence, so the choice does not depend on the thread count.

use super::state::{Pass, State};
use rayon::prelude::*;

/// What the passes remember.
pub(super) struct Marks {
    /// Per vertex, the pass in which it last changed (moved, or had its ring changed).
    pub(super) changed: Vec<Pass>,
    /// Per edge slot, the pass in which it was refused: it is not tried again until an
    /// endpoint changes.
    pub(super) refused: Vec<Pass>,
    /// Per vertex, a stamp: round `r` of a pass marks the closed neighbourhoods it chose with
    /// `base + r`, and a collapse marks its endpoints with `base + ROUNDS`, which holds for
    /// the rest of the pass.
    pub(super) stamp: Vec<u32>,
    pub(super) base: u32,
}

impl Marks {
    /// Rounds per pass at most; the candidates left wait for the next pass.
    pub(super) const ROUNDS: u32 = 1023;

    /// Stamps for a new pass, above every earlier one.
    pub(super) fn next_pass(&mut self) {
        if self.base > u32::MAX - 2 * (Self::ROUNDS + 1) {
            self.stamp.fill(0);
            self.base = 0;
        }
        self.base += Self::ROUNDS + 1;
    }

    pub(super) fn merged(&self) -> u32 {
        self.base + Self::ROUNDS
    }
}

/// A candidate collapse: the endpoints (a < b) and the edge's slot.
pub(super) type Edge = (u32, u32, u32);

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
pub(super) struct Split {
    part: usize,
    parts: Vec<Vec<Edge>>,
    boundary: Vec<Edge>,
}

/// Parts of the vertex range (fixed, so that the result does not depend on the threads).
const PARTS: usize = 4;

impl Split {
    pub(super) fn new(pending: Vec<Edge>, n: usize, bandwidth: usize) -> Split {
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

    pub(super) fn is_empty(&self) -> bool {
        self.boundary.is_empty() && self.parts.iter().all(Vec::is_empty)
    }

    /// One round: each part chooses (in parallel when `limit` leaves each a share), then the
    /// boundary and what the parts spilled, in sequence; the chosen collapses.
    pub(super) fn choose(&mut self, state: &State, marks: &mut Marks, round: u32, limit: usize) -> Vec<Edge> {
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
