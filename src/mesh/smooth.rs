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
//! non-manifold mesh). After 30 rounds such vertices go all the way back, and it ends: only
//! a defect with a moved vertex counts (one the input already had is left to the gate), so
//! each round returns a vertex to its start for good. `held_vertices` counts the
//! vertices pulled back. The filter itself stays linear and stable; the pull-back only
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
            let ring = adjacency.neighbours(v);
            if ring.is_empty() {
                *out = p[v];
                continue;
            }
            let here = p[v].map(f64::from);
            let mut sum = [0.0f32; 3];
            for &w in ring {
                let q = p[w as usize];
                sum = [sum[0] + q[0], sum[1] + q[1], sum[2] + q[2]];
            }
            let inv = 1.0 / ring.len() as f64;
            let mut moved = [0usize, 1, 2].map(|k| here[k] + f * (f64::from(sum[k]) * inv - here[k]));
            if let Some((origin, limit)) = clamp {
                let o = origin[v].map(f64::from);
                let d = crate::geom::sub(moved, o);
                let len = crate::geom::norm(d);
                if len > limit {
                    // Just inside the limit, so rounding to f32 cannot take it beyond.
                    let s = limit * (1.0 - 1e-6) / len;
                    moved = [o[0] + d[0] * s, o[1] + d[1] * s, o[2] + d[2] * s];
                }
            }
            *out = moved.map(|c| c as f32);
        }
    });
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

/// What the pull-back found.
#[derive(Default)]
struct Repairs {
    /// Triangles flipped before the first pull-back.
    flips: usize,
    /// Zero-area triangles and coincident vertices the filter made, when each was first
    /// looked for.
    degenerate: usize,
}

/// Pulls back towards `origin` the vertices of every flipped or zero-area triangle, and then
/// of every group of vertices at one exact position, halfway per round (after `HALVINGS`
/// rounds all the way), until none is left that the filter made; marks them in `held`. A
/// defect counts only if one of its vertices has moved: one already in `origin` (the gate
/// reports it after the stage before) is left as it is. It ends: every counted defect has a
/// vertex not yet back at its start, and once vertices go all the way back, each round
/// returns at least one more for good.
fn pull_back(triangles: &[[u32; 3]], origin: &[[f32; 3]], p: &mut [[f32; 3]], held: &mut [bool]) -> Repairs {
    const HALVINGS: usize = 30;
    let moved =
        |p: &[[f32; 3]], v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    let mut repairs = Repairs::default();
    let (mut triangles_counted, mut vertices_counted) = (false, false);
    for round in 0.. {
        let pull = |p: &mut [[f32; 3]], held: &mut [bool], v: u32| {
            if !moved(p, v) {
                return;
            }
            let v = v as usize;
            p[v] = if round >= HALVINGS {
                origin[v]
            } else {
                [0, 1, 2].map(|k| ((f64::from(p[v][k]) + f64::from(origin[v][k])) * 0.5) as f32)
            };
            held[v] = true;
        };
        let bad: Vec<[u32; 3]> = triangles
            .par_iter()
            .filter(|t| damaged(origin, p, t) && t.iter().any(|&v| moved(p, v)))
            .copied()
            .collect();
        if !triangles_counted {
            repairs.flips = bad.iter().filter(|t| flipped(origin, p, t)).count();
            repairs.degenerate += bad.len() - repairs.flips;
            triangles_counted = true;
        }
        if !bad.is_empty() {
            for t in bad {
                for v in t {
                    pull(p, held, v);
                }
            }
            continue;
        }
        // The triangles are sound; vertices sharing a position are the last defect (a file
        // without shared vertices, such as STL, would merge them into a non-manifold mesh).
        let same = check::coincident(p);
        let groups: Vec<&[([u32; 3], u32)]> =
            same.chunk_by(|a, b| a.0 == b.0).filter(|g| g.iter().any(|&(_, v)| moved(p, v))).collect();
        if !vertices_counted {
            repairs.degenerate += groups.iter().map(|g| g.len() - 1).sum::<usize>();
            vertices_counted = true;
        }
        if groups.is_empty() {
            break;
        }
        let pulled: Vec<u32> = groups.iter().flat_map(|g| g.iter().map(|&(_, v)| v)).collect();
        for v in pulled {
            pull(p, held, v);
        }
    }
    repairs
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
    let clamp = options.max_displacement.map(|d| (origin.as_slice(), d));
    let n = origin.len();
    let triangles: Vec<[u32; 3]> =
        mesh.triangles.iter().copied().filter(|t| t.iter().all(|&i| (i as usize) < n)).collect();
    let mut held = vec![false; n];
    let factors: &[f64] = if options.mu != 0.0 { &[options.lambda, options.mu] } else { &[options.lambda] };
    let iterations = options.iterations as usize;
    for i in 0..iterations {
        for &f in factors {
            step(&adjacency, &p, &mut next, f, clamp);
            std::mem::swap(&mut p, &mut next);
        }
        progress(i + 1, iterations);
    }
    drop(next);
    // Returns only once its last passes found no triangle flipped or of zero area and no
    // coincident vertices.
    let repairs = pull_back(&triangles, &origin, &mut p, &mut held);
    let held_vertices = held.iter().filter(|&&h| h).count();
    let limit = options.max_displacement.map_or(f64::INFINITY, |d| d * (1.0 - 1e-5));
    let (max_moved, clamped_vertices) = p
        .par_iter()
        .zip(&origin)
        .with_min_len(1 << 14)
        .map(|(q, o)| {
            let m = (0..3).map(|k| (f64::from(q[k]) - f64::from(o[k])).powi(2)).sum::<f64>().sqrt();
            (m, usize::from(m >= limit))
        })
        .reduce(|| (0.0, 0), |a, b| (a.0.max(b.0), a.1 + b.1));
    mesh.positions = p;
    SmoothStats {
        iterations: options.iterations,
        flips_repaired: repairs.flips,
        degenerate_repaired: repairs.degenerate,
        held_vertices,
        clamped_vertices,
        max_moved,
    }
}
