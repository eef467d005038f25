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
//! pass over the triangles plus the point-triangle pairs whose boxes overlap.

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

/// Whether the ray from `p` along +x crosses the triangle `t`.
fn crosses(positions: &[[f32; 3]], t: &[u32; 3], p: [f64; 3]) -> bool {
    let v = t.map(|i| positions[i as usize].map(f64::from));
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
    let mut crossings = vec![0u32; points.len()];
    if points.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k + 1]);
            hi[k] = hi[k].max(p[k + 1]);
        }
    }
    // About one point per cell.
    let side = ((points.len() as f64).sqrt().ceil() as usize).clamp(1, 1024);
    let size = [0, 1].map(|k| ((hi[k] - lo[k]) / side as f64).max(f64::MIN_POSITIVE));
    let cell_of = |c: f64, k: usize| (((c - lo[k]) / size[k]).floor().max(0.0) as usize).min(side - 1);
    let mut start = vec![0u32; side * side + 1];
    let cell = |p: &[f64; 3]| cell_of(p[2], 1) * side + cell_of(p[1], 0);
    for p in points {
        start[cell(p) + 1] += 1;
    }
    for i in 0..side * side {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut binned = vec![0u32; points.len()];
    for (i, p) in points.iter().enumerate() {
        let c = cell(p);
        binned[fill[c] as usize] = i as u32;
        fill[c] += 1;
    }
    for t in triangles {
        let yz = t.map(|i| {
            let c = positions[i as usize];
            [f64::from(c[1]), f64::from(c[2])]
        });
        let tlo = [0, 1].map(|k| yz[0][k].min(yz[1][k]).min(yz[2][k]));
        let thi = [0, 1].map(|k| yz[0][k].max(yz[1][k]).max(yz[2][k]));
        if thi[0] < lo[0] || tlo[0] > hi[0] || thi[1] < lo[1] || tlo[1] > hi[1] {
            continue;
        }
        let (y0, y1) = (cell_of(tlo[0], 0), cell_of(thi[0], 0));
        let (z0, z1) = (cell_of(tlo[1], 1), cell_of(thi[1], 1));
        for cz in z0..=z1 {
            for cy in y0..=y1 {
                let c = cz * side + cy;
                for &i in &binned[start[c] as usize..start[c + 1] as usize] {
                    let p = points[i as usize];
                    if p[1] >= tlo[0]
                        && p[1] <= thi[0]
                        && p[2] >= tlo[1]
                        && p[2] <= thi[1]
                        && crosses(positions, t, p)
                    {
                        crossings[i as usize] += 1;
                    }
                }
            }
        }
    }
    crossings.iter().map(|&c| c % 2 == 1).collect()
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
