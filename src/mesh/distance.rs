//! Distance from points to a triangle mesh, through a uniform grid of its triangles, and the
//! deviation of one surface from another measured with it.
//!
//! The grid's cells are cubes of about 1.5 times the mean edge length (larger when that would
//! exceed 2^24 cells); each triangle is listed in every cell its bounding box overlaps. The
//! nearest triangle is searched in rings of cells around the point's cell, stopping when the
//! best distance found is no more than the distance to the next ring, so the answer is exact
//! (up to rounding), not approximate. Within a cell, a triangle whose bounding box is
//! already further than the best distance (plus a margin far above rounding) is skipped
//! without measuring it. The point-triangle distance is the closest point by
//! Voronoi regions of the triangle (vertex, edge or face), as in Ericson, "Real-Time
//! Collision Detection" (2005), section 5.1.5.
//!
//! `deviation` samples the measured surface at every vertex and every triangle's centroid
//! (at most `MAX_SAMPLES`, evenly strided, when there are more) and reports the mean and the
//! largest distance to the reference. It is one-sided: how far the measured surface is from
//! the reference, not the reverse.

use super::Mesh;
use rayon::prelude::*;

/// Most sample points `deviation` takes.
pub const MAX_SAMPLES: usize = 1 << 21;

const MAX_CELLS: f64 = (1u64 << 24) as f64;

use crate::geom::{dot, sub, V3};
fn along(a: V3, d: V3, t: f64) -> V3 {
    [a[0] + d[0] * t, a[1] + d[1] * t, a[2] + d[2] * t]
}

/// Squared distance from `p` to the triangle with corners `c`.
#[inline]
fn squared_distance(c: [V3; 3], p: V3) -> f64 {
    let d = sub(p, closest_on_triangle(p, c[0], c[1], c[2]));
    dot(d, d)
}

/// Squared distance from `p` to the bounding box of corners `c` (no more than to their
/// triangle, up to rounding: the box's faces are corner coordinates, exact).
#[inline]
fn box_squared_distance(c: &[V3; 3], p: V3) -> f64 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let lo = c[0][k].min(c[1][k]).min(c[2][k]);
        let hi = c[0][k].max(c[1][k]).max(c[2][k]);
        let d = (lo - p[k]).max(p[k] - hi).max(0.0);
        d2 += d * d;
    }
    d2
}

/// The point of triangle `abc` closest to `p`.
pub(crate) fn closest_on_triangle(p: V3, a: V3, b: V3, c: V3) -> V3 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return along(a, ab, d1 / (d1 - d3));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return along(a, ac, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return along(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w, a[2] + ab[2] * v + ac[2] * w]
}

/// A mesh's triangles in a uniform grid, for distance queries.
///
/// It keeps its own copy of the positions (f32, as the mesh holds them) and of the valid
/// triangles, so the mesh can change after it is built; a triangle's corners are widened
/// to f64 (exactly) when it is measured.
pub struct SurfaceIndex {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    origin: V3,
    cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    listed: Vec<u32>,
}

impl SurfaceIndex {
    /// Indexes `mesh`'s triangles (those with valid indices).
    ///
    /// # Cost
    /// O(triangles + cells), the copies in parallel; 12 bytes per triangle, 12 per vertex,
    /// 4 per cell and 4 per listing.
    pub fn new(mesh: &Mesh) -> SurfaceIndex {
        let n = mesh.positions.len();
        let positions = mesh.positions.clone();
        let triangles: Vec<[u32; 3]> =
            mesh.triangles.par_iter().filter(|t| t.iter().all(|&i| (i as usize) < n)).copied().collect();
        let corners = |t: &[u32; 3]| t.map(|i| positions[i as usize].map(f64::from));
        let (lo, hi) = triangles
            .par_iter()
            .fold(
                || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
                |(mut lo, mut hi), t| {
                    for p in corners(t) {
                        for k in 0..3 {
                            lo[k] = lo[k].min(p[k]);
                            hi[k] = hi[k].max(p[k]);
                        }
                    }
                    (lo, hi)
                },
            )
            .reduce(
                || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
                |a, b| ([0, 1, 2].map(|k| a.0[k].min(b.0[k])), [0, 1, 2].map(|k| a.1[k].max(b.1[k]))),
            );
        // In triangle order, so the cell size does not depend on the thread count.
        let mut edge_sum = 0.0;
        for t in &triangles {
            let c = corners(t);
            edge_sum += dot(sub(c[1], c[0]), sub(c[1], c[0])).sqrt();
        }
        if triangles.is_empty() || !(lo.iter().chain(&hi).all(|v| v.is_finite())) {
            return SurfaceIndex {
                positions: Vec::new(),
                triangles: Vec::new(),
                origin: [0.0; 3],
                cell: 1.0,
                dims: [1; 3],
                start: vec![0, 0],
                listed: Vec::new(),
            };
        }
        let extent = sub(hi, lo).map(|e| e.max(1e-9));
        let mean_edge = (edge_sum / triangles.len() as f64).max(1e-9);
        let by_volume = (extent[0] * extent[1] * extent[2] / MAX_CELLS).cbrt();
        let cell = (1.5 * mean_edge).max(by_volume) * (1.0 + 1e-9);
        let dims = extent.map(|e| ((e / cell).floor() as usize + 1).max(1));
        let mut index = SurfaceIndex {
            positions,
            triangles,
            origin: lo,
            cell,
            dims,
            start: Vec::new(),
            listed: Vec::new(),
        };
        let cells = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; cells + 1];
        for t in 0..index.triangles.len() {
            index.for_cells_of(t, |c| count[c + 1] += 1);
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut listed = vec![0u32; count[cells] as usize];
        for t in 0..index.triangles.len() {
            index.for_cells_of(t, |c| {
                listed[fill[c] as usize] = t as u32;
                fill[c] += 1;
            });
        }
        index.start = count;
        index.listed = listed;
        index
    }

    fn cell_coord(&self, p: V3) -> [usize; 3] {
        [0, 1, 2]
            .map(|k| (((p[k] - self.origin[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1))
    }

    /// Triangle `t`'s corners, widened to f64.
    #[inline]
    fn corners(&self, t: usize) -> [V3; 3] {
        self.triangles[t].map(|i| self.positions[i as usize].map(f64::from))
    }

    fn for_cells_of(&self, t: usize, mut f: impl FnMut(usize)) {
        let c = &self.corners(t);
        let lo = self.cell_coord([0, 1, 2].map(|k| c[0][k].min(c[1][k]).min(c[2][k])));
        let hi = self.cell_coord([0, 1, 2].map(|k| c[0][k].max(c[1][k]).max(c[2][k])));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    f((z * self.dims[1] + y) * self.dims[0] + x);
                }
            }
        }
    }

    fn cell_triangles(&self, x: usize, y: usize, z: usize) -> &[u32] {
        let c = (z * self.dims[1] + y) * self.dims[0] + x;
        &self.listed[self.start[c] as usize..self.start[c + 1] as usize]
    }

    fn squared_distance_to(&self, t: u32, p: V3) -> f64 {
        squared_distance(self.corners(t as usize), p)
    }

    /// Distance from `p` to the nearest triangle; infinite for an empty mesh.
    pub fn distance(&self, p: V3) -> f64 {
        if self.triangles.is_empty() || !p.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        let home = self.cell_coord(p);
        // Distance from p to the outside of its own cell's box, per side: the ring k cells
        // away is at least (k - 1) cells plus that away.
        let mut best = f64::INFINITY;
        // A triangle whose box lies further than the best distance so far plus `slack` (far
        // above the rounding of either distance) cannot be nearer: it is not measured.
        let slack = 1e-9 * p.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let mut skip_beyond = f64::INFINITY;
        let rings = self.dims.iter().copied().max().unwrap_or(1);
        for k in 0..=rings {
            let reach = self.ring_reach(p, home, k);
            if best.sqrt() <= reach {
                break;
            }
            let radius = best.sqrt() + slack;
            let visit = |x: usize, y: usize, z: usize| {
                // Skip a cell whose box is already further than the best triangle.
                if self.cell_squared_distance(p, [x, y, z]) < best {
                    for &t in self.cell_triangles(x, y, z) {
                        let corners = self.corners(t as usize);
                        if box_squared_distance(&corners, p) > skip_beyond {
                            continue;
                        }
                        let d = squared_distance(corners, p);
                        if d < best {
                            best = d;
                            skip_beyond = (d.sqrt() + slack) * (d.sqrt() + slack);
                        }
                    }
                }
            };
            if k == 1 {
                // Most searches end here: only the neighbours across the faces, edges and
                // corners of the home cell that p is within the best distance of.
                self.visit_neighbours(p, home, radius, visit);
            } else {
                self.visit_ring(home, k, visit);
            }
        }
        best.sqrt()
    }

    /// Whether some triangle lies within `radius` of `p`.
    pub fn within(&self, p: V3, radius: f64) -> bool {
        self.find_within(p, radius).is_some()
    }

    /// Number of triangles indexed (triangle numbers run below it).
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Whether triangle number `t` lies within `radius` of `p` (false for a number out of
    /// range).
    pub fn triangle_within(&self, t: u32, p: V3, radius: f64) -> bool {
        (t as usize) < self.triangles.len() && self.squared_distance_to(t, p) <= radius * radius
    }

    /// A triangle within `radius` of `p`, if there is one (the first found, not the
    /// nearest).
    pub fn find_within(&self, p: V3, radius: f64) -> Option<u32> {
        if self.triangles.is_empty() || !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let lo = self.cell_coord(p.map(|v| v - radius));
        let hi = self.cell_coord(p.map(|v| v + radius));
        let r2 = radius * radius;
        let near = |t: u32| {
            let c = self.corners(t as usize);
            (0..3).all(|k| {
                p[k] >= c[0][k].min(c[1][k]).min(c[2][k]) - radius
                    && p[k] <= c[0][k].max(c[1][k]).max(c[2][k]) + radius
            }) && squared_distance(c, p) <= r2
        };
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    if let Some(&t) = self.cell_triangles(x, y, z).iter().find(|&&t| near(t)) {
                        return Some(t);
                    }
                }
            }
        }
        None
    }

    /// A lower bound on the distance from `p` to any cell of ring `k` around `home` (cells
    /// at Chebyshev distance exactly `k`): zero for the home cell.
    fn ring_reach(&self, p: V3, home: [usize; 3], k: usize) -> f64 {
        if k == 0 {
            return 0.0;
        }
        // p lies within its home cell, so a cell k rings out is at least the gap to the home
        // cell's nearest face plus k - 1 cells away.
        let mut gap = f64::INFINITY;
        for a in 0..3 {
            let cell_lo = self.origin[a] + home[a] as f64 * self.cell;
            let below = (p[a] - cell_lo).max(0.0);
            let above = (cell_lo + self.cell - p[a]).max(0.0);
            gap = gap.min(below.min(above));
        }
        gap + (k - 1) as f64 * self.cell
    }

    fn cell_squared_distance(&self, p: V3, cell: [usize; 3]) -> f64 {
        let mut d2 = 0.0;
        for a in 0..3 {
            let lo = self.origin[a] + cell[a] as f64 * self.cell;
            let d = (lo - p[a]).max(p[a] - lo - self.cell).max(0.0);
            d2 += d * d;
        }
        d2
    }

    /// The cells of ring 1 around `home` that may hold a point within `radius` of `p` (a
    /// point in the home cell): on each axis the neighbour below only when p is within
    /// `radius` of the home cell's lower face, and likewise above.
    fn visit_neighbours(&self, p: V3, home: [usize; 3], radius: f64, mut f: impl FnMut(usize, usize, usize)) {
        let steps = |a: usize| {
            let lo = self.origin[a] + home[a] as f64 * self.cell;
            let down = home[a] > 0 && p[a] - lo < radius;
            let up = home[a] + 1 < self.dims[a] && lo + self.cell - p[a] < radius;
            [(down, home[a].wrapping_sub(1)), (true, home[a]), (up, home[a] + 1)]
        };
        let (xs, ys, zs) = (steps(0), steps(1), steps(2));
        for &(z_ok, z) in &zs {
            for &(y_ok, y) in &ys {
                for &(x_ok, x) in &xs {
                    if z_ok && y_ok && x_ok && [x, y, z] != home {
                        f(x, y, z);
                    }
                }
            }
        }
    }

    fn visit_ring(&self, home: [usize; 3], k: usize, mut f: impl FnMut(usize, usize, usize)) {
        let k = k as isize;
        let range = |a: usize| {
            let lo = (home[a] as isize - k).max(0);
            let hi = (home[a] as isize + k).min(self.dims[a] as isize - 1);
            (lo, hi)
        };
        let ((x0, x1), (y0, y1), (z0, z1)) = (range(0), range(1), range(2));
        for z in z0..=z1 {
            for y in y0..=y1 {
                let on_shell_yz = (z - home[2] as isize).abs() == k || (y - home[1] as isize).abs() == k;
                if on_shell_yz {
                    for x in x0..=x1 {
                        f(x as usize, y as usize, z as usize);
                    }
                } else {
                    // Only the two x ends of this row are on the shell.
                    for x in [home[0] as isize - k, home[0] as isize + k] {
                        if x >= x0 && x <= x1 {
                            f(x as usize, y as usize, z as usize);
                        }
                    }
                }
            }
        }
    }
}

/// How far one surface lies from another.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Deviation {
    /// Mean distance over the samples.
    pub mean: f64,
    /// Largest distance over the samples.
    pub max: f64,
    /// Points sampled.
    pub samples: usize,
}

/// The deviation of `mesh` from the surface in `reference`: distances from `mesh`'s
/// vertices and triangle centroids (strided to at most `MAX_SAMPLES`).
///
/// # Cost
/// One nearest-triangle search per sample, parallel; 8 bytes per sample.
pub fn deviation(mesh: &Mesh, reference: &SurfaceIndex) -> Deviation {
    let n = mesh.positions.len();
    let total = n + mesh.triangles.len();
    if total == 0 {
        return Deviation::default();
    }
    let stride = total.div_ceil(MAX_SAMPLES);
    let point = |i: usize| -> V3 {
        if i < n {
            mesh.positions[i].map(f64::from)
        } else {
            let t = mesh.triangles[i - n];
            if t.iter().any(|&v| v as usize >= n) {
                return [f64::NAN; 3];
            }
            let [a, b, c] = t.map(|v| mesh.positions[v as usize].map(f64::from));
            [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0)
        }
    };
    let d: Vec<f64> =
        (0..total).into_par_iter().step_by(stride).map(|i| reference.distance(point(i))).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    Deviation { mean, max, samples: d.len() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let q = closest_on_triangle([0.2, 0.2, 1.0], a, b, c);
        assert!((q[0] - 0.2).abs() < 1e-12 && (q[1] - 0.2).abs() < 1e-12 && q[2] == 0.0);
        assert_eq!(closest_on_triangle([-1.0, -1.0, 0.0], a, b, c), a);
        assert_eq!(closest_on_triangle([2.0, -0.5, 0.0], a, b, c), b);
        assert_eq!(closest_on_triangle([0.5, -1.0, 3.0], a, b, c), [0.5, 0.0, 0.0]);
        let q = closest_on_triangle([1.0, 1.0, 0.0], a, b, c);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn grid_search_matches_brute_force() {
        // A bumpy open sheet of triangles and points above, below and beside it.
        let side = 30;
        let positions: Vec<[f32; 3]> = (0..side * side)
            .map(|i| {
                let (x, y) = ((i % side) as f32, (i / side) as f32);
                [x, y, (x * 0.7).sin() * 2.0 + (y * 0.3).cos()]
            })
            .collect();
        let mut triangles = Vec::new();
        for y in 0..side - 1 {
            for x in 0..side - 1 {
                let i = (y * side + x) as u32;
                triangles.push([i, i + 1, i + side as u32]);
                triangles.push([i + 1, i + side as u32 + 1, i + side as u32]);
            }
        }
        let mesh = Mesh { positions, triangles };
        let index = SurfaceIndex::new(&mesh);
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            let p = [next() * 40.0 - 5.0, next() * 40.0 - 5.0, next() * 20.0 - 10.0];
            let brute = mesh
                .triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
                    let q = closest_on_triangle(p, a, b, c);
                    dot(sub(p, q), sub(p, q)).sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            let d = index.distance(p);
            assert!((d - brute).abs() < 1e-9, "{p:?}: grid {d}, brute force {brute}");
            assert!(index.within(p, brute * 1.001 + 1e-9));
            assert!(!index.within(p, brute * 0.999 - 1e-9));
        }
    }
}
