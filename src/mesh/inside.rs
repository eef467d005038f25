//! Which points lie inside a closed surface: ray parity with consistent tie-breaking.
//!
//! A ray leaves each point along +x; a point is inside when the ray crosses the surface an
//! odd number of times (Jordan-Brouwer). Crossings are found in the projection onto the y-z
//! plane: the ray crosses a triangle when the projected point is on the inner side of all
//! three projected edges and the crossing lies beyond the point in x. The side of a point
//! against an edge is computed from the edge's endpoints in a canonical order (lower vertex
//! index first) and negated for the other direction, so the two triangles sharing an edge
//! always disagree about it exactly; a point on the edge's line is moved off it by a fixed
//! infinitesimal offset (simulation of simplicity, Edelsbrunner and Muecke 1990). A ray
//! through an edge or a vertex is therefore counted once, never zero times or twice, and the
//! parity is right for any closed surface, oriented or not.
//!
//! It does not answer for points on the surface itself (they may come out either way), and
//! it means nothing for an open surface. Points are binned in a y-z grid, so the cost is one
//! pass over the triangles plus the point-triangle pairs whose boxes overlap; the grid
//! (`RayParity`) takes the triangles in any order and any number of calls, so a surface
//! that is never whole (a streamed mesh) is tested as it passes.

/// The side of `p` against the projected edge `a -> b` (`a`, `b` as vertex indices and
/// projected positions): true for the left side, with ties broken as if `p` moved by
/// (eps^2, eps) for an infinitesimal eps > 0.
fn left_of(ia: u32, a: [f64; 2], ib: u32, b: [f64; 2], p: [f64; 2]) -> bool {
    let (lo, hi, reversed) = if ia < ib { (a, b, false) } else { (b, a, true) };
    let o = (hi[0] - lo[0]) * (p[1] - lo[1]) - (hi[1] - lo[1]) * (p[0] - lo[0]);
    let left = if o != 0.0 {
        o > 0.0
    } else if hi[0] != lo[0] {
        // The offset's z part decides: d(o)/d(eps) = hi.y - lo.y.
        hi[0] > lo[0]
    } else {
        // Then its y part: -(hi.z - lo.z) eps^2.
        hi[1] < lo[1]
    };
    left != reversed
}

/// The signed doubled area of the projected triangle (a, b, p), used as a barycentric weight.
fn orient(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Whether the ray from `p` along +x crosses the triangle with vertex indices `t` at
/// positions `v`.
fn crosses(t: &[u32; 3], v: [[f32; 3]; 3], p: [f64; 3]) -> bool {
    let v = v.map(|c| c.map(f64::from));
    let q = [p[1], p[2]];
    let yz = v.map(|c| [c[1], c[2]]);
    let sides = [
        left_of(t[0], yz[0], t[1], yz[1], q),
        left_of(t[1], yz[1], t[2], yz[2], q),
        left_of(t[2], yz[2], t[0], yz[0], q),
    ];
    if !(sides[0] == sides[1] && sides[1] == sides[2]) {
        return false;
    }
    // Barycentric weights of the projected point; the crossing's x interpolates them.
    let w = [orient(yz[1], yz[2], q), orient(yz[2], yz[0], q), orient(yz[0], yz[1], q)];
    let sum = w[0] + w[1] + w[2];
    let x = if sum != 0.0 {
        (w[0] * v[0][0] + w[1] * v[1][0] + w[2] * v[2][0]) / sum
    } else {
        (v[0][0] + v[1][0] + v[2][0]) / 3.0
    };
    x > p[0]
}

/// The crossings of the rays from a set of points with the triangles given so far: the
/// points binned in a y-z grid of about one point per cell, each triangle tested against
/// the points whose cells its projected box covers. Triangles may come in any order and
/// in any number of calls, so a surface that is never whole (a streamed mesh) can be
/// tested as it passes.
pub(crate) struct RayParity {
    points: Vec<[f64; 3]>,
    crossings: Vec<u32>,
    lo: [f64; 2],
    hi: [f64; 2],
    side: usize,
    size: [f64; 2],
    /// The points of each cell: `binned[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    binned: Vec<u32>,
}

impl RayParity {
    /// No crossings yet for `points`.
    pub(crate) fn new(points: Vec<[f64; 3]>) -> RayParity {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k + 1]);
                hi[k] = hi[k].max(p[k + 1]);
            }
        }
        // About one point per cell.
        let side = ((points.len() as f64).sqrt().ceil() as usize).clamp(1, 1024);
        let size = [0, 1].map(|k| ((hi[k] - lo[k]) / side as f64).max(f64::MIN_POSITIVE));
        let mut grid = RayParity {
            crossings: vec![0; points.len()],
            lo,
            hi,
            side,
            size,
            start: vec![0; side * side + 1],
            binned: vec![0; points.len()],
            points,
        };
        for i in 0..grid.points.len() {
            let c = grid.cell(grid.points[i]);
            grid.start[c + 1] += 1;
        }
        for i in 0..side * side {
            grid.start[i + 1] += grid.start[i];
        }
        let mut fill = grid.start.clone();
        for i in 0..grid.points.len() {
            let c = grid.cell(grid.points[i]);
            grid.binned[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    fn cell_of(&self, c: f64, k: usize) -> usize {
        (((c - self.lo[k]) / self.size[k]).floor().max(0.0) as usize).min(self.side - 1)
    }

    fn cell(&self, p: [f64; 3]) -> usize {
        self.cell_of(p[2], 1) * self.side + self.cell_of(p[1], 0)
    }

    /// Counts the crossings of the triangle with vertex indices `t` (which break ties:
    /// the same indices as every other triangle of the surface uses) at positions `v`.
    pub(crate) fn add(&mut self, t: &[u32; 3], v: [[f32; 3]; 3]) {
        if self.points.is_empty() {
            return;
        }
        let yz = v.map(|c| [f64::from(c[1]), f64::from(c[2])]);
        let tlo = [0, 1].map(|k| yz[0][k].min(yz[1][k]).min(yz[2][k]));
        let thi = [0, 1].map(|k| yz[0][k].max(yz[1][k]).max(yz[2][k]));
        let (lo, hi) = (self.lo, self.hi);
        if thi[0] < lo[0] || tlo[0] > hi[0] || thi[1] < lo[1] || tlo[1] > hi[1] {
            return;
        }
        let (y0, y1) = (self.cell_of(tlo[0], 0), self.cell_of(thi[0], 0));
        let (z0, z1) = (self.cell_of(tlo[1], 1), self.cell_of(thi[1], 1));
        for cz in z0..=z1 {
            for cy in y0..=y1 {
                let c = cz * self.side + cy;
                for &i in &self.binned[self.start[c] as usize..self.start[c + 1] as usize] {
                    let p = self.points[i as usize];
                    if p[1] >= tlo[0]
                        && p[1] <= thi[0]
                        && p[2] >= tlo[1]
                        && p[2] <= thi[1]
                        && crosses(t, v, p)
                    {
                        self.crossings[i as usize] += 1;
                    }
                }
            }
        }
    }

    /// For each point, whether its ray crossed the triangles an odd number of times: inside
    /// the surface they form, when it is closed.
    pub(crate) fn inside(&self) -> Vec<bool> {
        self.crossings.iter().map(|&c| c % 2 == 1).collect()
    }
}

/// For each point, whether it is inside the closed surface formed by `triangles`
/// (indices into `positions`).
///
/// # Cost
/// O(triangles + points + overlapping pairs); 8 bytes per point of scratch.
pub(crate) fn points_inside(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    points: &[[f64; 3]],
) -> Vec<bool> {
    if points.is_empty() {
        return Vec::new();
    }
    let mut parity = RayParity::new(points.to_vec());
    for t in triangles {
        parity.add(t, t.map(|i| positions[i as usize]));
    }
    parity.inside()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_through_edges_and_vertices_count_once() {
        let cube = crate::mesh::measure::tests::unit_cube();
        let (p, t) = (cube.positions, cube.triangles);
        // Rays through the face diagonals (shared edges), through vertices' lines, and in
        // general position; inside and outside.
        let points = [
            [0.5, 0.5, 0.5],
            [0.25, 0.25, 0.25],
            [-1.0, 0.5, 0.5],
            [-1.0, 0.0, 0.0],
            [-1.0, 1.0, 1.0],
            [0.5, 0.0, 0.0],
            [0.5, 0.3, 0.3],
            [2.0, 0.5, 0.5],
            [0.5, 1.5, 0.5],
            [0.1, 0.9, 0.1],
            [-0.5, 0.0, 0.5],
            [0.999, 0.999, 0.001],
        ];
        let inside = points_inside(&p, &t, &points);
        // On the surface (0.5, 0, 0) may go either way; every other answer is fixed.
        let expected = [true, true, false, false, false, inside[5], true, false, false, true, false, true];
        assert_eq!(inside, expected);
    }
}
