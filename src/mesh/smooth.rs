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
//! like the others. With `keep_apart`, the vertices of triangles that cross another are
//! pulled back the same way (`smooth_apart.rs`, `crossings_repaired`); without it,
//! self-intersections are not looked for. Near-coincident vertices are not looked for.

use super::adjacency::Adjacency;
use super::smooth_pull::{filter_damage, pull_back, Scope};
use super::Mesh;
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
    /// Pull back the vertices of triangles that would cross another triangle
    /// (`smooth_apart.rs`), so that smoothing makes no self-intersection. Whole meshes only
    /// (`smooth`, `smooth_parts`): smoothing in bands (`StreamedSmoothing`) ignores it.
    pub keep_apart: bool,
}

impl SmoothOptions {
    /// Taubin smoothing with `lambda = 0.5` and the given pass band:
    /// `mu = 1 / (pass_band - 1 / lambda)`.
    pub fn taubin(iterations: u32, pass_band: f64) -> SmoothOptions {
        let lambda = DEFAULT_LAMBDA;
        SmoothOptions {
            iterations,
            lambda,
            mu: 1.0 / (pass_band - 1.0 / lambda),
            max_displacement: None,
            keep_apart: false,
        }
    }

    /// A plain Laplacian with the same lambda steps and no inflating step (it shrinks; for
    /// comparison).
    pub fn laplacian(iterations: u32) -> SmoothOptions {
        SmoothOptions {
            iterations,
            lambda: DEFAULT_LAMBDA,
            mu: 0.0,
            max_displacement: None,
            keep_apart: false,
        }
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
    /// With `keep_apart`: pairs of crossing triangles the filter made (after the flips were
    /// repaired), before their vertices were pulled back; none is left in the result.
    pub crossings_repaired: usize,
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
    let crossings_repaired = if options.keep_apart {
        super::smooth_apart::keep_apart(&triangles, &origin, &mut p, &mut pulls).len()
    } else {
        0
    };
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
        crossings_repaired,
        max_moved,
    }
}
