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
//! No triangle may flip: after filtering, the vertices of any triangle whose normal points
//! more than 90 degrees away from its original normal are pulled back halfway to where they
//! started, and the check repeats (after 30 rounds such vertices go all the way back, and it
//! ends because at the start nothing was flipped); `held_vertices` counts the vertices
//! pulled back. The filter itself stays linear and stable; the pull-back only touches the
//! folds. `flips_repaired` counts the triangles the filter had flipped before the pull-back
//! (none is left flipped). Boundary vertices of an open mesh are smoothed like the others.

use super::adjacency::Adjacency;
use super::Mesh;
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
    /// Vertices pulled back towards their start to keep a triangle from flipping.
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

/// Pulls the vertices of flipped triangles back towards `origin` (halfway per round; after
/// `HALVINGS` rounds all the way) until no triangle is flipped; marks them in `held`. It
/// ends: once vertices go all the way back, each round returns at least one more vertex to
/// its start (a flipped triangle has one that is not), and at the start nothing is flipped.
/// Returns the number of triangles flipped before the first pull-back.
fn pull_back_flips(
    triangles: &[[u32; 3]],
    origin: &[[f32; 3]],
    p: &mut [[f32; 3]],
    held: &mut [bool],
) -> usize {
    const HALVINGS: usize = 30;
    let mut round = 0;
    let mut first = None;
    loop {
        let bad: Vec<&[u32; 3]> = triangles.par_iter().filter(|t| flipped(origin, p, t)).collect();
        let found = *first.get_or_insert(bad.len());
        if bad.is_empty() {
            return found;
        }
        for t in bad {
            for &v in t {
                let v = v as usize;
                p[v] = if round >= HALVINGS {
                    origin[v]
                } else {
                    [0, 1, 2].map(|k| ((f64::from(p[v][k]) + f64::from(origin[v][k])) * 0.5) as f32)
                };
                held[v] = true;
            }
        }
        round += 1;
    }
}

/// Smooths `mesh` in place.
///
/// # Cost
/// O(iterations x (neighbour entries + triangles)), parallel; 24 bytes per vertex (two
/// working copies of the positions) plus the adjacency (about 24 bytes per vertex) and a
/// copy of the triangles.
pub fn smooth(mesh: &mut Mesh, options: &SmoothOptions) -> SmoothStats {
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
    for _ in 0..options.iterations {
        for &f in factors {
            step(&adjacency, &p, &mut next, f, clamp);
            std::mem::swap(&mut p, &mut next);
        }
    }
    drop(next);
    // Returns only once its last pass over the triangles found none flipped.
    let flips_repaired = pull_back_flips(&triangles, &origin, &mut p, &mut held);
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
    SmoothStats { iterations: options.iterations, flips_repaired, held_vertices, clamped_vertices, max_moved }
}
