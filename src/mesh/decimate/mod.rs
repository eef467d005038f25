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
//!   grid, `distance.rs`);
//! - with `keep_apart`, a changed triangle would cross another triangle beyond the corners
//!   they share (`apart.rs`, exact).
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

mod apart;
mod apply;
mod check;
mod choose;
mod cost;
mod state;

use self::check::{Plan, Refusal, Scratch};
use self::choose::{Edge, Marks, Split};
use self::cost::{bucket_starts, by_bucket, BUCKETS, LIMIT_BUCKETS, NO_BUCKET};
use self::state::{Pass, State};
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
    /// Refuse a collapse that would make a triangle cross another (`apart.rs`), so that
    /// decimation adds no self-intersection; several times slower.
    pub keep_apart: bool,
}

/// Why decimation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The target triangle count was reached.
    Target,
    /// No remaining collapse passes the checks (topology, orientation, error budget), or
    /// 65 535 passes ran (each takes every cheap candidate there is; the CT phantom to 10 %
    /// takes eight).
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
    /// Collapses refused because one part would fold into another where they meet (joint
    /// decimation's curve thinning only).
    pub refused_crossing: usize,
    /// Vertices that were locked (border or non-manifold).
    pub locked_vertices: usize,
    /// Why it stopped.
    pub stop: Stop,
}

/// Decimates `mesh`. With `options.max_error`, `surface` is what the budget is measured
/// against (normally `mesh` itself; without it there is no budget); it is unused otherwise.
///
/// Triangles with out-of-range indices are dropped; vertices of triangles that repeat an
/// index are locked like border vertices.
///
/// # Cost
/// One costing and counting sort of the live edges per pass (eight passes to reach 10 % of
/// the CT phantom's surface), checks in parallel; about 220 bytes per vertex at peak
/// (quadrics 80, incidence lists 48, the pass's candidates about 40, triangles 24,
/// positions 12, refusal marks 12).
/// With a budget, one bounded grid search per changed triangle of each collapse tried.
pub fn decimate(
    mesh: &Mesh,
    options: &DecimateOptions,
    surface: Option<&SurfaceIndex>,
) -> (Mesh, DecimateStats) {
    decimate_with_progress(mesh, options, surface, &|_, _| {})
}

/// `decimate`, calling `progress(removed, to_remove)` after each pass: the triangles
/// removed so far, and how many reaching the target would remove (all of them but the
/// target; without a target, all, so the count is only a bound).
pub fn decimate_with_progress(
    mesh: &Mesh,
    options: &DecimateOptions,
    surface: Option<&SurfaceIndex>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> (Mesh, DecimateStats) {
    let budget = options.max_error.and_then(|e| surface.map(|s| (s, e)));
    let (state, locked_vertices) = State::new(mesh, budget, options.keep_apart);
    let (state, stats) = run(state, locked_vertices, options, progress);
    (state.into_mesh(), stats)
}

/// A decimated band of a mesh that is never whole (`decimate_stream.rs`).
pub(crate) struct Band {
    /// The result.
    pub(crate) mesh: Mesh,
    /// The index in the input of each vertex of the result.
    pub(crate) ids: Vec<u32>,
    /// Whether each vertex of the result was locked for a reason of its own (on a border or
    /// non-manifold in the band), not because it was `fixed`.
    pub(crate) locked: Vec<bool>,
    pub(crate) stats: DecimateStats,
}

/// `decimate` of a band of a larger mesh: the vertices `fixed` never move either (those
/// the caller has written, or that have neighbours outside the band).
pub(crate) fn decimate_band(
    mesh: &Mesh,
    options: &DecimateOptions,
    surface: Option<&SurfaceIndex>,
    fixed: &[bool],
) -> Band {
    let budget = options.max_error.and_then(|e| surface.map(|s| (s, e)));
    let (mut state, locked_vertices) = State::new(mesh, budget, options.keep_apart);
    let own = state.locked.clone();
    for (locked, &f) in state.locked.iter_mut().zip(fixed) {
        *locked |= f;
    }
    let (state, stats) = run(state, locked_vertices, options, &|_, _| {});
    let (mesh, ids) = state.into_mesh_with_ids();
    let locked = ids.iter().map(|&v| own[v as usize]).collect();
    Band { mesh, ids, locked, stats }
}

/// The passes of a decimation from `state`.
fn run<'a>(
    mut state: State<'a>,
    locked_vertices: usize,
    options: &DecimateOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> (State<'a>, DecimateStats) {
    let n = state.positions.len();
    let mut alive = state.triangles.len();
    let mut stats = DecimateStats {
        collapses: 0,
        refused_topology: 0,
        refused_flip: 0,
        refused_error: 0,
        refused_crossing: 0,
        locked_vertices,
        stop: Stop::NoCollapse,
    };
    let mut marks = Marks {
        changed: vec![0; n],
        refused: vec![0; 3 * state.triangles.len()],
        stamp: vec![0; n],
        base: 0,
    };
    let mut pass: Pass = 0;
    let start = alive;
    let to_remove = start.saturating_sub(options.target_triangles);
    while alive > options.target_triangles && pass < Pass::MAX {
        pass += 1;
        marks.next_pass();
        // Cells sized to the triangles as they are now.
        if let Some(mut apart) = state.apart.take() {
            apart.rebuild(&state.positions, &state.triangles, &state.triangle_alive);
            state.apart = Some(apart);
        }
        let needed = if options.target_triangles > 0 {
            (alive - options.target_triangles).div_ceil(2)
        } else {
            usize::MAX
        };
        let (pending, held_back) = candidates(&state, &marks, needed);
        let mut split = Split::new(pending, n, state.bandwidth());
        let done = rounds(&mut state, &mut stats, &mut marks, &mut split, pass, needed);
        alive -= 2 * done;
        progress(start - alive, to_remove);
        // Nothing passed although every candidate was tried: nothing will.
        if done == 0 && split.is_empty() && held_back == 0 {
            break;
        }
    }
    if alive <= options.target_triangles {
        stats.stop = Stop::Target;
    }
    (state, stats)
}

/// A pass's candidates, cheapest (bucket) first, and how many were held back as too
/// expensive for this pass.
///
/// As in meshoptimizer's passes: only costs up to about 1.6 times that of the `needed`-th
/// cheapest (or the sixteenth of the candidates, if more), so that a pass does not reach
/// for expensive collapses that a later, re-costed pass would not choose.
fn candidates(state: &State, marks: &Marks, needed: usize) -> (Vec<Edge>, usize) {
    let buckets = state.edge_buckets(&marks.changed, &marks.refused);
    let start = bucket_starts(&buckets);
    let total = start[BUCKETS];
    let rank = needed.max(total / 16);
    let limit = if rank < total {
        // The bucket of the rank-th cheapest: the first whose end passes the rank.
        let k = start[1..].partition_point(|&end| end <= rank) as u16;
        k.saturating_add(LIMIT_BUCKETS)
    } else {
        NO_BUCKET
    };
    let pending = by_bucket(&buckets, &start, limit, |slot| {
        let t = state.triangles[slot as usize / 3];
        let c = slot as usize % 3;
        (t[c], t[(c + 1) % 3], slot)
    });
    let held_back = total - pending.len();
    (pending, held_back)
}

/// A pass's rounds: choose, cheapest first, collapses whose closed neighbourhoods do not
/// overlap and whose endpoints have not moved in this pass (so their costs are still
/// exact); check them in parallel (none can see another's change), then apply those that
/// pass. The candidates a round's choice blocked wait for the next round. Returns the
/// collapses made.
fn rounds(
    state: &mut State,
    stats: &mut DecimateStats,
    marks: &mut Marks,
    split: &mut Split,
    pass: Pass,
    needed: usize,
) -> usize {
    let mut done = 0;
    let mut round = 0;
    while done < needed && !split.is_empty() && round < Marks::ROUNDS {
        let mut chosen = split.choose(state, marks, round, needed - done);
        round += 1;
        if let Some(mut apart) = state.apart.take() {
            if apart.is_stale() {
                apart.rebuild(&state.positions, &state.triangles, &state.triangle_alive);
            }
            apart.next_round();
            state.apart = Some(apart);
        }
        // In vertex order from here on: nearby in memory, and any fixed order gives the
        // same result since the chosen collapses are independent.
        chosen.par_sort_unstable();
        let plans: Vec<Result<Plan, Refusal>> = chosen
            .par_iter()
            .with_min_len(256)
            .map_init(Scratch::default, |scratch, &(a, b, _)| state.plan(a, b, scratch))
            .collect();
        for (&edge, plan) in chosen.iter().zip(plans) {
            done += usize::from(apply::record(state, stats, marks, pass, edge, plan));
        }
    }
    done
}
