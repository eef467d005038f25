//! Carrying out a checked collapse and recording every outcome: the merged vertex moves,
//! the two triangles on the edge die, the incidence lists merge, and the marks say which
//! vertices changed (so their edges are costed again) or which edge was refused (so it is
//! not tried again until an endpoint changes).

use super::check::{Plan, Refusal};
use super::choose::{Edge, Marks};
use super::state::{Pass, State};
use super::DecimateStats;

impl State<'_> {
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
}

/// Applies or records the outcome of one planned collapse; whether it collapsed.
pub(super) fn record(
    state: &mut State,
    stats: &mut DecimateStats,
    marks: &mut Marks,
    pass: Pass,
    (a, b, slot): Edge,
    plan: Result<Plan, Refusal>,
) -> bool {
    // A plan is checked against the mesh before its round; the guard against crossings
    // also looks at what the round has changed since.
    let plan = plan.and_then(|plan| match &state.apart {
        Some(apart) if apart.crosses(state.now(), &plan.changed, plan.shared, plan.x, true) => {
            Err(Refusal::Crossing)
        }
        _ => Ok(plan),
    });
    match plan {
        Ok(plan) => {
            state.apply(&plan);
            if let Some(mut apart) = state.apart.take() {
                apart.list(state.now(), &plan.changed);
                state.apart = Some(apart);
            }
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
                Refusal::Crossing => stats.refused_crossing += 1,
            }
            false
        }
    }
}
