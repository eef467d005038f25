//! Taubin's lambda|mu smoothing: a low-pass filter on the mesh signal that removes the
//! staircase of a voxel surface without shrinking it (Taubin, "A signal processing approach
//! to fair surface design", SIGGRAPH 1995; "Geometric signal processing on polygonal
//! meshes", Eurographics STAR 2000).
//!
//! Each iteration is two Jacobi steps of the umbrella operator with uniform weights,
//! `p += f * (mean of the neighbours - p)`: first `f = lambda > 0` (shrinks), then
//! `f = mu < -lambda` (inflates). Their product `(1 - lambda k)(1 - mu k)` passes the
//! frequencies `k` below the pass band `k_pb = 1/lambda + 1/mu` almost unchanged and damps
//! those above; a plain Laplacian (`mu = 0`) damps every frequency, the sphere's shape too,
//! and shrinks. Neighbours come from a CSR adjacency built once; every step reads the old
//! positions and writes new ones in parallel, so the result does not depend on the thread
//! count. Positions stay f32 between steps: each step sums the neighbours in f32, then
//! takes the mean and the step in f64 and rounds once.
//!
//! Optionally no vertex may end further than `max_displacement` from where it started: after
//! each step a vertex beyond it is pulled back onto that sphere. Connectivity never changes.
//! No triangle may flip or degenerate, and no two vertices may meet: after filtering, the
//! vertices of any triangle whose normal points more than 90 degrees away from its original
//! normal, or whose area is exactly zero (the checker's test), are pulled back halfway to
//! where they started, and the check repeats; once the triangles are sound, so are the
//! vertices at the exact position of another (heavy smoothing collapses thin parts onto
//! themselves; a format without shared vertices, such as STL, would merge them into a
//! non-manifold mesh). A vertex pulled back 30 times goes all the way back the next time,
//! and it ends: only a defect with a moved vertex counts (one the input already had is left
//! to the gate), and each round pulls a moved vertex. Each vertex counts its own pulls, so
//! what happens at one depends only on the defects around it (which lets a streamed mesh
//! be smoothed in bands, `smooth_stream.rs`). `held_vertices` counts the vertices pulled
//! back. The filter itself stays linear and stable; the pull-back only
//! touches the folds. `flips_repaired` and `degenerate_repaired` count what the filter had
//! made before the pull-back (none is left). Boundary vertices of an open mesh are smoothed
//! like the others. Near-coincident vertices and triangles of one part crossing another
//! (self-intersection) are not looked for.

use super::adjacency::Adjacency;
use super::{check, Mesh};
use crate::geom::{dot, triangle_cross};
use rayon::prelude::*;

/// The default pass band `k_pb`: frequencies below it (wavelengths of more than about
/// ten edges) pass.
pub const DEFAULT_PASS_BAND: f64 = 0.1;

/// The default shrinking step.
pub const DEFAULT_LAMBDA: f64 = 0.5;

/// How to smooth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothOptions {
    /// Iterations (each one lambda step and one mu step); 0 does nothing.
    pub iterations: u32,
    /// The shrinking step factor, in (0, 1].
    pub lambda: f64,
    /// The inflating step factor: negative for Taubin, 0 for a plain Laplacian.
    pub mu: f64,
    /// Largest distance any vertex may move from its starting position.
    pub max_displacement: Option<f64>,
}

impl SmoothOptions {
    /// Taubin smoothing with `lambda = 0.5` and the given pass band:
    /// `mu = 1 / (pass_band - 1 / lambda)`.
    pub fn taubin(iterations: u32, pass_band: f64) -> SmoothOptions {
        let lambda = DEFAULT_LAMBDA;
        SmoothOptions { iterations, lambda, mu: 1.0 / (pass_band - 1.0 / lambda), max_displacement: None }
    }

    /// A plain Laplacian with the same lambda steps and no inflating step (it shrinks; for
    /// comparison).
    pub fn laplacian(iterations: u32) -> SmoothOptions {
        SmoothOptions { iterations, lambda: DEFAULT_LAMBDA, mu: 0.0, max_displacement: None }
    }

    /// The pass band `1/lambda + 1/mu` (infinite for a plain Laplacian).
    pub fn pass_band(&self) -> f64 {
        if self.mu == 0.0 {
            f64::INFINITY
        } else {
            1.0 / self.lambda + 1.0 / self.mu
        }
    }
}

/// What smoothing did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SmoothStats {
    /// Iterations run.
    pub iterations: u32,
    /// Triangles the filter turned by more than 90 degrees (after rounding to f32), before
    /// the pull-back repaired them; none is flipped in the result.
    pub flips_repaired: usize,
    /// Zero-area triangles and vertices at the exact position of another (thin parts
    /// collapsing onto themselves) the filter made, before the pull-back repaired them;
    /// none is left in the result.
    pub degenerate_repaired: usize,
    /// Vertices pulled back towards their start to keep a triangle from flipping or
    /// degenerating, or two vertices from meeting.
    pub held_vertices: usize,
    /// Vertices held at `max_displacement`.
    pub clamped_vertices: usize,
    /// Largest distance a vertex moved.
    pub max_moved: f64,
}

/// One Jacobi step `next = p + f * (mean of neighbours - p)`, clamped around `origin`.
fn step(
    adjacency: &Adjacency,
    p: &[[f32; 3]],
    next: &mut [[f32; 3]],
    f: f64,
    clamp: Option<(&[[f32; 3]], f64)>,
) {
    const CHUNK: usize = 8192;
    next.par_chunks_mut(CHUNK).enumerate().for_each(|(c, outs)| {
        for (i, out) in outs.iter_mut().enumerate() {
            let v = c * CHUNK + i;
            let limit = clamp.map(|(origin, limit)| (origin[v], limit));
            *out = umbrella(p[v], adjacency.neighbours(v), |w| p[w as usize], f, limit);
        }
    });
}

/// A vertex at `here` after one step `here + f * (mean of the ring - here)`, the ring's
/// positions read by `at`, kept within `limit` of its start (`(origin, distance)`): the
/// neighbours summed in f32 in the ring's order, the rest in f64, rounded once.
#[inline]
pub(super) fn umbrella(
    here: [f32; 3],
    ring: &[u32],
    at: impl Fn(u32) -> [f32; 3],
    f: f64,
    limit: Option<([f32; 3], f64)>,
) -> [f32; 3] {
    if ring.is_empty() {
        return here;
    }
    let here = here.map(f64::from);
    let mut sum = [0.0f32; 3];
    for &w in ring {
        let q = at(w);
        sum = [sum[0] + q[0], sum[1] + q[1], sum[2] + q[2]];
    }
    let inv = 1.0 / ring.len() as f64;
    let mut moved = [0usize, 1, 2].map(|k| here[k] + f * (f64::from(sum[k]) * inv - here[k]));
    if let Some((origin, limit)) = limit {
        let o = origin.map(f64::from);
        let d = crate::geom::sub(moved, o);
        let len = crate::geom::norm(d);
        if len > limit {
            // Just inside the limit, so rounding to f32 cannot take it beyond.
            let s = limit * (1.0 - 1e-6) / len;
            moved = [o[0] + d[0] * s, o[1] + d[1] * s, o[2] + d[2] * s];
        }
    }
    moved.map(|c| c as f32)
}

/// The filter: `options.iterations` times a lambda step and (for Taubin) a mu step from
/// `origin`, ending in `p` (`next` is scratch of the same length), calling `progress`
/// after each iteration.
pub(super) fn filter(
    adjacency: &Adjacency,
    origin: &[[f32; 3]],
    p: &mut Vec<[f32; 3]>,
    next: &mut Vec<[f32; 3]>,
    options: &SmoothOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) {
    let clamp = options.max_displacement.map(|d| (origin, d));
    let factors: &[f64] = if options.mu != 0.0 { &[options.lambda, options.mu] } else { &[options.lambda] };
    let iterations = options.iterations as usize;
    for i in 0..iterations {
        for &f in factors {
            step(adjacency, p, next, f, clamp);
            std::mem::swap(p, next);
        }
        progress(i + 1, iterations);
    }
}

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
    const HALVINGS: u8 = 30;
    let moved =
        |p: &[[f32; 3]], v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    let free = |p: &[[f32; 3]], v: u32| moved(p, v) && !scope.fixed(v);
    let seen = |t: &[u32; 3]| t.iter().all(|&v| scope.known(v));
    let pull = |p: &mut [[f32; 3]], pulls: &mut [u8], v: u32| {
        if !free(p, v) {
            return;
        }
        let v = v as usize;
        p[v] = if pulls[v] >= HALVINGS {
            origin[v]
        } else {
            [0, 1, 2].map(|k| ((f64::from(p[v][k]) + f64::from(origin[v][k])) * 0.5) as f32)
        };
        pulls[v] = pulls[v].saturating_add(1);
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

/// How far `q` is from `o`.
pub(super) fn moved_distance(q: [f32; 3], o: [f32; 3]) -> f64 {
    (0..3).map(|k| (f64::from(q[k]) - f64::from(o[k])).powi(2)).sum::<f64>().sqrt()
}

/// Smooths `mesh` in place.
///
/// # Cost
/// O(iterations x (neighbour entries + triangles)), parallel; 24 bytes per vertex (two
/// working copies of the positions) plus the adjacency (about 24 bytes per vertex) and a
/// copy of the triangles.
pub fn smooth(mesh: &mut Mesh, options: &SmoothOptions) -> SmoothStats {
    smooth_with_progress(mesh, options, &|_, _| {})
}

/// `smooth`, calling `progress(iterations_done, iterations)` after each iteration.
pub fn smooth_with_progress(
    mesh: &mut Mesh,
    options: &SmoothOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> SmoothStats {
    if options.iterations == 0 || mesh.positions.is_empty() {
        return SmoothStats::default();
    }
    let adjacency = Adjacency::of(mesh);
    let origin = std::mem::take(&mut mesh.positions);
    let mut p = origin.clone();
    let mut next = origin.clone();
    let n = origin.len();
    let triangles: Vec<[u32; 3]> =
        mesh.triangles.iter().copied().filter(|t| t.iter().all(|&i| (i as usize) < n)).collect();
    filter(&adjacency, &origin, &mut p, &mut next, options, progress);
    drop(next);
    let (flips, zero) = filter_damage(&triangles, &origin, &p, &|_| true);
    let mut pulls = vec![0u8; n];
    // Returns only once its last passes found no triangle flipped or of zero area and no
    // coincident vertices.
    let repairs = pull_back(&triangles, &origin, &mut p, &mut pulls, Scope::default(), &|_| true);
    debug_assert_eq!(repairs.stuck, 0, "every vertex of a whole mesh may move");
    let held_vertices = pulls.iter().filter(|&&h| h > 0).count();
    let limit = options.max_displacement.map_or(f64::INFINITY, |d| d * (1.0 - 1e-5));
    let (max_moved, clamped_vertices) = p
        .par_iter()
        .zip(&origin)
        .with_min_len(1 << 14)
        .map(|(&q, &o)| {
            let m = moved_distance(q, o);
            (m, usize::from(m >= limit))
        })
        .reduce(|| (0.0, 0), |a, b| (a.0.max(b.0), a.1 + b.1));
    mesh.positions = p;
    SmoothStats {
        iterations: options.iterations,
        flips_repaired: flips,
        degenerate_repaired: zero + repairs.coincident,
        held_vertices,
        clamped_vertices,
        max_moved,
    }
}
