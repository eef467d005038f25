//! The pull-back that keeps smoothing from breaking a mesh: after the filter, the vertices of
//! every triangle it flipped (turned more than 90 degrees from its normal at the start) or
//! left with zero area, and then of every group of vertices at one exact position, are
//! pulled back halfway to where smoothing started, until none is left that the filter made
//! (`smooth.rs` says why and what the report counts). A vertex pulled back `HALVINGS` times
//! goes all the way the next time, so it ends. `smooth_apart.rs` pulls vertices of crossing
//! triangles back the same way (`pull_vertex`).
//!
//! Not done: near-coincident vertices are not looked for.

use super::check;
use crate::geom::{dot, triangle_cross};
use rayon::prelude::*;

/// Whether `t` faces away (more than 90 degrees) from its normal in `origin`.
fn flipped(origin: &[[f32; 3]], p: &[[f32; 3]], t: &[u32; 3]) -> bool {
    dot(triangle_cross(origin, t), triangle_cross(p, t)) < 0.0
}

/// Whether `t` is flipped (more than 90 degrees from its normal in `origin`) or of zero
/// area (the checker's exact test).
fn damaged(origin: &[[f32; 3]], p: &[[f32; 3]], t: &[u32; 3]) -> bool {
    flipped(origin, p, t) || check::zero_area(p, t)
}

/// Which vertices the pull-back may look at and move. The whole mesh: all of them; a band
/// of a streamed mesh (`smooth_stream.rs`): those whose filtered positions are exact, less
/// those already written.
#[derive(Clone, Copy, Default)]
pub(super) struct Scope<'a> {
    /// Vertices whose positions are known; `None`: all. Only triangles of known vertices
    /// are looked at, and only known vertices in coincident groups.
    pub(super) known: Option<&'a [bool]>,
    /// Vertices that may not move; `None`: none.
    pub(super) fixed: Option<&'a [bool]>,
}

impl Scope<'_> {
    fn known(&self, v: u32) -> bool {
        self.known.is_none_or(|k| k[v as usize])
    }

    fn fixed(&self, v: u32) -> bool {
        self.fixed.is_some_and(|f| f[v as usize])
    }
}

/// What the filter made: flipped triangles, and zero-area ones that are not flipped, among
/// `triangles` with a moved vertex and `counted`.
pub(super) fn filter_damage(
    triangles: &[[u32; 3]],
    origin: &[[f32; 3]],
    p: &[[f32; 3]],
    counted: &(dyn Fn(&[u32; 3]) -> bool + Sync),
) -> (usize, usize) {
    let moved = |v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    triangles
        .par_iter()
        .filter(|t| counted(t) && t.iter().any(|&v| moved(v)))
        .map(|t| if flipped(origin, p, t) { (1, 0) } else { (0, usize::from(check::zero_area(p, t))) })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// What the pull-back did besides moving vertices.
#[derive(Default)]
pub(super) struct Repairs {
    /// Vertices at the exact position of an earlier one (among those `counted`) with a
    /// moved vertex in their group, when first looked for.
    pub(super) coincident: usize,
    /// Defects left because every moved vertex of theirs is fixed (none for a whole mesh).
    pub(super) stuck: usize,
}

/// Pulls back towards `origin` the vertices of every flipped or zero-area triangle of
/// `triangles` (of those `scope` knows), and then of every group of vertices at one exact position, halfway per pull
/// (after `HALVINGS` pulls of a vertex, all the way), until none is left that the filter
/// made; counts each vertex's pulls in `pulls`. A defect counts only if one of its vertices
/// has moved: one already in `origin` (the gate reports it after the stage before) is left
/// as it is. Only vertices `scope` lets move are pulled. It ends: every round pulls a vertex
/// that has moved and may move, and a vertex goes back to its start for good after at most
/// `HALVINGS + 1` pulls. Since each vertex counts its own pulls, what happens at a vertex
/// depends only on the defects around it, not on how long others elsewhere take: a band of
/// a streamed mesh repairs what the whole mesh would.
pub(super) fn pull_back(
    triangles: &[[u32; 3]],
    origin: &[[f32; 3]],
    p: &mut [[f32; 3]],
    pulls: &mut [u8],
    scope: Scope<'_>,
    counted: &(dyn Fn(u32) -> bool + Sync),
) -> Repairs {
    let moved =
        |p: &[[f32; 3]], v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    let free = |p: &[[f32; 3]], v: u32| moved(p, v) && !scope.fixed(v);
    let seen = |t: &[u32; 3]| t.iter().all(|&v| scope.known(v));
    let pull = |p: &mut [[f32; 3]], pulls: &mut [u8], v: u32| {
        if free(p, v) {
            pull_vertex(origin, p, pulls, v);
        }
    };
    let mut repairs = Repairs::default();
    let mut vertices_counted = false;
    loop {
        let bad: Vec<[u32; 3]> = triangles
            .par_iter()
            .filter(|t| seen(t) && damaged(origin, p, t) && t.iter().any(|&v| free(p, v)))
            .copied()
            .collect();
        if !bad.is_empty() {
            for t in bad {
                for v in t {
                    pull(p, pulls, v);
                }
            }
            continue;
        }
        // The triangles are sound; vertices sharing a position are the last defect (a file
        // without shared vertices, such as STL, would merge them into a non-manifold mesh).
        let same = check::coincident(p);
        let groups: Vec<Vec<u32>> = same
            .chunk_by(|a, b| a.0 == b.0)
            .map(|g| g.iter().map(|&(_, v)| v).filter(|&v| scope.known(v)).collect::<Vec<u32>>())
            .filter(|g| g.len() > 1 && g.iter().any(|&v| moved(p, v)))
            .collect();
        if !vertices_counted {
            repairs.coincident = groups
                .iter()
                .filter(|g| g.iter().max().is_some_and(|&v| counted(v)))
                .map(|g| g.len() - 1)
                .sum::<usize>();
            vertices_counted = true;
        }
        let (open, stuck): (Vec<Vec<u32>>, Vec<Vec<u32>>) =
            groups.into_iter().partition(|g| g.iter().any(|&v| free(p, v)));
        if open.is_empty() {
            let stuck_triangles = triangles
                .par_iter()
                .filter(|t| seen(t) && damaged(origin, p, t) && t.iter().any(|&v| moved(p, v)))
                .count();
            repairs.stuck = stuck_triangles + stuck.len();
            break;
        }
        for v in open.into_iter().flatten() {
            pull(p, pulls, v);
        }
    }
    repairs
}

/// Pulls after which a vertex goes all the way back to its start.
const HALVINGS: u8 = 30;

/// Pulls vertex `v` of `p` halfway back to `origin` (all the way once it has been pulled
/// `HALVINGS` times) and counts the pull in `pulls`.
pub(super) fn pull_vertex(origin: &[[f32; 3]], p: &mut [[f32; 3]], pulls: &mut [u8], v: u32) {
    let v = v as usize;
    p[v] = if pulls[v] >= HALVINGS {
        origin[v]
    } else {
        [0, 1, 2].map(|k| ((f64::from(p[v][k]) + f64::from(origin[v][k])) * 0.5) as f32)
    };
    pulls[v] = pulls[v].saturating_add(1);
}
