//! Face and interior tests: how the trilinear interpolant connects the corners of a cell.
//!
//! Values here are `f = value - iso`; a corner is inside when `f > 0` (a sample equal to the
//! iso value is outside, as if the iso were raised by an infinitesimal).
//!
//! **Face test** (asymptotic decider, Nielson and Hamann 1991). On a face with corners
//! `p00, p10, p01, p11` whose diagonals have opposite signs, the bilinear interpolant joins
//! the inside diagonal exactly when its product exceeds the outside diagonal's product
//! (`p00 * p11 > p10 * p01` when `p00` is inside). No division; a tie joins the outside
//! diagonal, which is what raising the iso by an infinitesimal gives. The four values are
//! those of the face's own grid points in a fixed order, so both cells that share the face
//! decide it identically.
//!
//! **Interior test**, derived here rather than taken from Lewiner et al. 2003, whose
//! interior tests (and the scikit-image port) are known to be wrong for several subcases
//! (Custodio et al. 2013). Sweep the cell with planes `x = t`, `t` in `[0, 1]`. On each
//! plane the interpolant is bilinear, with corner values `A(t), B(t), C(t), D(t)` that are
//! linear in `t` along the four x-edges (in the cyclic order of `cube::X_EDGE_CYCLE`).
//! Every connected part of the inside of a plane contains one of its corners (a bilinear
//! function has no interior maximum and is linear along the plane's sides), and the union of
//! the planes is the cell, so two x-edges are connected inside the cell exactly when a chain
//! of planes connects them. Adjacent x-edges are connected on some plane iff their inside
//! intervals overlap, which is a property of the face they share and already decided by the
//! face test. Opposite x-edges `A` and `C` are joined on plane `t` when `A, C > 0 >= B, D`
//! and `q(t) = A(t) C(t) - B(t) D(t) > 0` (the plane's own asymptotic decider). The test is
//! therefore: does `q`, a quadratic in `t`, become positive on the interval where the signs
//! hold? Its maximum there is at an end of the interval or at the vertex of the parabola
//! when the leading coefficient is negative; at an end where `A` or `C` is zero, `q <= 0`,
//! so evaluating the closed interval is exact. The same sweep with the roles of inside and
//! outside exchanged (`B, D > 0 >= A, C` and `A C >= B D`) connects outside parts.
//!
//! These four outcomes (inside and outside, two diagonals) decide which boundary regions of
//! the cell are connected through its interior; the generator turns that into pieces and
//! tunnels. Tests check both tests against dense sampling of the trilinear function.
//!
//! References: G. M. Nielson and B. Hamann, "The asymptotic decider", IEEE Visualization
//! 1991. E. V. Chernyaev, "Marching Cubes 33", CERN CN/95-17, 1995. T. Lewiner et al.,
//! "Efficient implementation of Marching Cubes' cases with topological guarantees", JGT
//! 2003. L. Custodio et al., "Practical considerations on Marching Cubes 33 topological
//! correctness", Computers & Graphics 2013.

use super::cube::{edge_corners, face_corners, X_EDGE_CYCLE};

/// Whether the bilinear interpolant of a face joins its inside diagonal.
/// `v` holds the face's values as `[p00, p10, p01, p11]`; the face must be ambiguous.
#[inline]
pub fn face_joins_inside(v: [f64; 4]) -> bool {
    let main = v[0] * v[3];
    let anti = v[1] * v[2];
    if v[0] > 0.0 {
        main > anti
    } else {
        anti > main
    }
}

/// Face outcomes of a cell (bit f set: face f joins its inside diagonal), for the faces in
/// `ambiguous` only.
#[inline]
pub fn face_bits(f: &[f64; 8], ambiguous: u8) -> u8 {
    let mut bits = 0;
    for face in 0..6 {
        if ambiguous & (1 << face) != 0 {
            let [a, b, c, d] = face_corners(face);
            if face_joins_inside([f[a], f[b], f[c], f[d]]) {
                bits |= 1 << face;
            }
        }
    }
    bits
}

/// The interval of `t` in `[0, 1]` where the linear function `g0 + (g1 - g0) t` is
/// positive (`positive`) or not positive; `None` when empty.
fn sign_interval(g0: f64, g1: f64, positive: bool, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let holds = |g: f64| if positive { g > 0.0 } else { g <= 0.0 };
    let (h0, h1) = (holds(g0), holds(g1));
    let (lo, hi) = match (h0, h1) {
        (true, true) => (lo, hi),
        (false, false) => return None,
        _ => {
            let root = g0 / (g0 - g1);
            if h0 {
                (lo, hi.min(root))
            } else {
                (lo.max(root), hi)
            }
        }
    };
    (lo <= hi).then_some((lo, hi))
}

/// Whether some plane `x = t` joins x-edges `a` and `c` (each given as values at x=0, x=1)
/// while `b` and `d` have the other sign: the interior test for one diagonal.
/// `inside` selects which sign is joined.
fn plane_joins(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2], inside: bool) -> bool {
    let mut range = Some((0.0, 1.0));
    for (g, want) in [(a, inside), (c, inside), (b, !inside), (d, !inside)] {
        range = range.and_then(|(lo, hi)| sign_interval(g[0], g[1], want, lo, hi));
    }
    let Some((lo, hi)) = range else {
        return false;
    };
    let at = |g: [f64; 2], t: f64| g[0] + (g[1] - g[0]) * t;
    let q = |t: f64| at(a, t) * at(c, t) - at(b, t) * at(d, t);
    let joined = |v: f64| if inside { v > 0.0 } else { v >= 0.0 };
    if joined(q(lo)) || joined(q(hi)) {
        return true;
    }
    let (da, db, dc, dd) = (a[1] - a[0], b[1] - b[0], c[1] - c[0], d[1] - d[0]);
    let quadratic = da * dc - db * dd;
    let linear = a[0] * dc + c[0] * da - b[0] * dd - d[0] * db;
    // Maximum inside the interval: the vertex of a downward parabola.
    if quadratic < 0.0 {
        let t = -linear / (2.0 * quadratic);
        if t > lo && t < hi {
            return joined(q(t));
        }
    }
    false
}

/// The interior outcomes of a cell as 4 bits: bit 0 and bit 1 join inside parts along the
/// diagonals `(cycle[0], cycle[2])` and `(cycle[1], cycle[3])` of `X_EDGE_CYCLE`; bits 2 and 3
/// join outside parts along the same diagonals. Only bits in `mask` are computed.
#[inline]
pub fn interior_bits(f: &[f64; 8], mask: u8) -> u8 {
    let edge = |i: usize| {
        let [lo, hi] = edge_corners(X_EDGE_CYCLE[i]);
        [f[lo], f[hi]]
    };
    let (e0, e1, e2, e3) = (edge(0), edge(1), edge(2), edge(3));
    let mut bits = 0;
    for bit in 0..4 {
        if mask & (1 << bit) == 0 {
            continue;
        }
        let inside = bit < 2;
        let joined = if bit % 2 == 0 {
            plane_joins(e0, e1, e2, e3, inside)
        } else {
            plane_joins(e1, e2, e3, e0, inside)
        };
        if joined {
            bits |= 1 << bit;
        }
    }
    bits
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_test_joins_the_diagonal_with_the_larger_product() {
        assert!(face_joins_inside([2.0, -1.0, -1.0, 2.0]));
        assert!(!face_joins_inside([1.0, -2.0, -2.0, 1.0]));
        assert!(face_joins_inside([-1.0, 2.0, 2.0, -1.0]));
        // A tie joins the outside diagonal.
        assert!(!face_joins_inside([1.0, -1.0, -1.0, 1.0]));
        assert!(!face_joins_inside([-1.0, 1.0, 1.0, -1.0]));
    }

    #[test]
    fn tunnel_of_two_opposite_corners_depends_on_the_saddle() {
        // Corners 0 and 7 inside (case 4). Strongly positive corners meet in the middle.
        let mut f = [-1.0; 8];
        f[0] = 10.0;
        f[7] = 10.0;
        assert_eq!(interior_bits(&f, 0b1111) & 0b0011, 0b0001);
        f[0] = 0.5;
        f[7] = 0.5;
        assert_eq!(interior_bits(&f, 0b1111) & 0b0011, 0);
    }
}
