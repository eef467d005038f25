//! Exact orientation predicates for points with f32 coordinates: the sign of the 3x3
//! determinant that says on which side of the plane through `a`, `b`, `c` the point `d`
//! lies (`orient3d`), and of the 2x2 one for a line in a coordinate plane (`orient2d`).
//!
//! A floating-point filter answers when the f64 determinant is farther from zero than its
//! error bound (the bound of Shewchuk's first stage, "Adaptive precision floating-point
//! arithmetic and fast robust geometric predicates", Discrete & Computational Geometry 18,
//! 1997: (7 + 56 eps) eps times the permanent, eps = 2^-53, taken a little larger here);
//! otherwise the determinant is evaluated exactly: in 128-bit integers when the
//! coordinates are multiples of one power of two small enough for that (the usual case for
//! one mesh's coordinates), else as a sum of non-overlapping f64 components (the
//! expansions of the same paper: Knuth's two-sum, the fused multiply-add for an exact
//! product, grow-expansion), whose sign is that of its largest component. Every f32 input
//! is exact: the differences of f32 values, and the products of three of them, neither
//! overflow nor underflow f64.
//!
//! Not done: Shewchuk's intermediate stages (the filter fails on coplanar and nearly
//! coplanar points, which the flat faces of label meshes give often; the integer path
//! then answers); f64 inputs (their products can underflow, where the expansions are no
//! longer exact).

/// The sign of `(a - d) . ((b - d) x (c - d))`, exactly: negative when `d` lies on the side
/// of the plane through `a`, `b`, `c` that their normal `(b - a) x (c - a)` points to,
/// positive on the other side, zero when the four points are coplanar.
#[inline]
pub fn orient3d(a: [f32; 3], b: [f32; 3], c: [f32; 3], d: [f32; 3]) -> i8 {
    let [a, b, c, d] = [a, b, c, d].map(|p| p.map(f64::from));
    let u = [a[0] - d[0], a[1] - d[1], a[2] - d[2]];
    let v = [b[0] - d[0], b[1] - d[1], b[2] - d[2]];
    let w = [c[0] - d[0], c[1] - d[1], c[2] - d[2]];
    let (m0, m1, m2) = (v[1] * w[2] - v[2] * w[1], v[2] * w[0] - v[0] * w[2], v[0] * w[1] - v[1] * w[0]);
    let det = u[0] * m0 + u[1] * m1 + u[2] * m2;
    let permanent = u[0].abs() * ((v[1] * w[2]).abs() + (v[2] * w[1]).abs())
        + u[1].abs() * ((v[2] * w[0]).abs() + (v[0] * w[2]).abs())
        + u[2].abs() * ((v[0] * w[1]).abs() + (v[1] * w[0]).abs());
    // (7 + 56 eps) eps is about 7.8e-16; above the smallest normal products the bound holds.
    let bound = 1e-15 * permanent;
    if det.abs() > bound && permanent > 1e-250 {
        return sign(det);
    }
    if permanent == 0.0 {
        return 0;
    }
    orient3d_beyond_the_filter(a, b, c, d)
}

/// `orient3d(a, b, c, p)` for many points `p` against one plane: the plane's part of the
/// filter (the cross product of its edges and the absolute terms of the bound) is
/// computed once. The filter is `orient3d`'s with the differences taken from `a` instead of
/// from `p` (the same determinant, and the same bound holds for it); where it cannot tell,
/// `orient3d` answers.
#[derive(Clone, Copy, Debug)]
pub struct OrientPlane {
    corners: [[f32; 3]; 3],
    a: [f64; 3],
    /// `(b - a) x (c - a)`.
    normal: [f64; 3],
    /// Per axis, the absolute values of the two products in `normal`, added.
    bound: [f64; 3],
}

impl OrientPlane {
    /// The plane through `a`, `b`, `c`.
    #[inline]
    pub fn new(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> OrientPlane {
        let [a64, b64, c64] = [a, b, c].map(|p| p.map(f64::from));
        let v = [b64[0] - a64[0], b64[1] - a64[1], b64[2] - a64[2]];
        let w = [c64[0] - a64[0], c64[1] - a64[1], c64[2] - a64[2]];
        let normal = [v[1] * w[2] - v[2] * w[1], v[2] * w[0] - v[0] * w[2], v[0] * w[1] - v[1] * w[0]];
        let bound = [
            (v[1] * w[2]).abs() + (v[2] * w[1]).abs(),
            (v[2] * w[0]).abs() + (v[0] * w[2]).abs(),
            (v[0] * w[1]).abs() + (v[1] * w[0]).abs(),
        ];
        OrientPlane { corners: [a, b, c], a: a64, normal, bound }
    }

    /// `orient3d(a, b, c, p)`, exactly.
    #[inline]
    pub fn side(&self, p: [f32; 3]) -> i8 {
        let p64 = p.map(f64::from);
        let u = [p64[0] - self.a[0], p64[1] - self.a[1], p64[2] - self.a[2]];
        // (p - a) . ((b - a) x (c - a)) is minus orient3d's determinant.
        let det = u[0] * self.normal[0] + u[1] * self.normal[1] + u[2] * self.normal[2];
        let permanent = u[0].abs() * self.bound[0] + u[1].abs() * self.bound[1] + u[2].abs() * self.bound[2];
        if det.abs() > 1e-15 * permanent && permanent > 1e-250 {
            return -sign(det);
        }
        let [a, b, c] = self.corners;
        orient3d(a, b, c, p)
    }
}

/// `orient3d` where the filter cannot tell: kept out of line, so that the filter (which
/// answers almost every call) stays small enough to inline.
#[cold]
#[inline(never)]
fn orient3d_beyond_the_filter(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> i8 {
    integer_orient3d(a, b, c, d).unwrap_or_else(|| exact_orient3d(a, b, c, d))
}

/// The determinant of `orient3d` in 128-bit integers, when every coordinate is an integer
/// multiple of one power of two below 2^40 of it (f32 coordinates of one mesh almost always
/// are: 24 significant bits, a few magnitudes apart): the differences then stay below 2^41
/// and the six products of three below 2^124 each, so nothing overflows.
fn integer_orient3d(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> Option<i8> {
    // Each nonzero coordinate as an odd integer times 2^e (f64 holds f32 values exactly).
    let split = |x: f64| -> Option<(i64, i32)> {
        if x == 0.0 {
            return None;
        }
        let bits = x.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i32;
        let fraction = bits & ((1u64 << 52) - 1);
        let (m, e) =
            if exponent == 0 { (fraction, -1074) } else { (fraction | (1u64 << 52), exponent - 1075) };
        let tz = m.trailing_zeros();
        let m = (m >> tz) as i64;
        Some((if x < 0.0 { -m } else { m }, e + tz as i32))
    };
    let coordinates = [a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], d[0], d[1], d[2]];
    let parts = coordinates.map(split);
    let low = parts.iter().flatten().map(|&(_, e)| e).min()?;
    let mut ints = [0i128; 12];
    for (slot, part) in ints.iter_mut().zip(&parts) {
        if let Some((m, e)) = *part {
            let shift = (e - low) as u32;
            let width = 64 - m.unsigned_abs().leading_zeros();
            if width + shift > 40 {
                return None;
            }
            *slot = i128::from(m) << shift;
        }
    }
    let at = |p: usize, k: usize| ints[3 * p + k] - ints[9 + k];
    let (u, v, w) = ([0, 1, 2].map(|k| at(0, k)), [0, 1, 2].map(|k| at(1, k)), [0, 1, 2].map(|k| at(2, k)));
    let det = u[0] * (v[1] * w[2] - v[2] * w[1])
        + u[1] * (v[2] * w[0] - v[0] * w[2])
        + u[2] * (v[0] * w[1] - v[1] * w[0]);
    Some(det.signum() as i8)
}

/// The sign of `(b - a) x (c - a)` in the plane of coordinates `i` and `j` (the third left
/// out), exactly: positive when `a`, `b`, `c` run counterclockwise there.
pub fn orient2d(a: [f32; 3], b: [f32; 3], c: [f32; 3], i: usize, j: usize) -> i8 {
    let flat = |p: [f32; 3]| [p[i], p[j], 0.0];
    let lifted = [a[i], a[j], 1.0];
    // (b - a) x (c - a) . e_z, as the determinant of the lifted point over the triangle.
    -orient3d(flat(a), flat(b), flat(c), lifted)
}

fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// The determinant of `orient3d` as an expansion: exact for f32 inputs.
fn exact_orient3d(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> i8 {
    let diff = |p: [f64; 3], k: usize| -> Vec<f64> {
        let (x, y) = two_sum(p[k], -d[k]);
        vec![y, x]
    };
    let u = [0, 1, 2].map(|k| diff(a, k));
    let v = [0, 1, 2].map(|k| diff(b, k));
    let w = [0, 1, 2].map(|k| diff(c, k));
    let minor = |i: usize, j: usize| -> Vec<f64> {
        let mut second = product(&v[j], &w[i]);
        second.iter_mut().for_each(|x| *x = -*x);
        sum(&product(&v[i], &w[j]), &second)
    };
    let terms = [product(&u[0], &minor(1, 2)), product(&u[1], &minor(2, 0)), product(&u[2], &minor(0, 1))];
    let det = sum(&sum(&terms[0], &terms[1]), &terms[2]);
    det.iter().rev().find(|&&x| x != 0.0).map_or(0, |&x| sign(x))
}

/// `a + b` as `(x, y)` with `x` the rounded sum and `x + y` exactly `a + b` (Knuth).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

/// `a * b` as `(x, y)` with `x + y` exactly `a * b` (no underflow assumed).
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let x = a * b;
    (x, a.mul_add(b, -x))
}

/// `e + b` for a non-overlapping expansion `e` in increasing magnitude: the same kind of
/// expansion, one component longer (zeros kept).
fn grow(e: &[f64], b: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(e.len() + 1);
    let mut q = b;
    for &x in e {
        let (s, h) = two_sum(q, x);
        out.push(h);
        q = s;
    }
    out.push(q);
    out
}

/// `e + f`, both expansions.
fn sum(e: &[f64], f: &[f64]) -> Vec<f64> {
    f.iter().fold(e.to_vec(), |acc, &x| grow(&acc, x))
}

/// `e * f`, both expansions.
fn product(e: &[f64], f: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for &y in f {
        for &x in e {
            let (p, q) = two_product(x, y);
            out = grow(&grow(&out, q), p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_of_a_plane() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        // Counterclockwise seen from above: a point above is on the negative side.
        assert_eq!(orient3d(a, b, c, [0.2, 0.2, 1.0]), -1);
        assert_eq!(orient3d(a, b, c, [0.2, 0.2, -1.0]), 1);
        assert_eq!(orient3d(a, b, c, [5.0, -3.0, 0.0]), 0);
        assert_eq!(orient2d(a, b, c, 0, 1), 1);
        assert_eq!(orient2d(a, c, b, 0, 1), -1);
        assert_eq!(orient2d(a, b, [7.0, 0.0, 3.0], 0, 1), 0);
    }

    #[test]
    fn near_degenerate_cases_are_decided_exactly() {
        // The plane z = x far from the origin, where the f64 products round, and points on
        // it or one unit off: the same signs as the same points moved to the origin
        // (exactly: all are integers f32 holds).
        let big = 1.0e7f32;
        let (a, b, c) = ([big, 0.0, big], [big + 1.0, 3.0, big + 1.0], [big - 2.0, big, big - 2.0]);
        let near = ([0.0, 0.0, 0.0], [1.0, 3.0, 1.0], [-2.0, big, -2.0]);
        for dz in [0.0f32, 1.0, -1.0] {
            let got = orient3d(a, b, c, [big + 4.0, 7.0, big + 4.0 + dz]);
            assert_eq!(got, orient3d(near.0, near.1, near.2, [4.0, 7.0, 4.0 + dz]), "dz {dz}");
            assert_eq!(got == 0, dz == 0.0, "dz {dz}");
        }
        // Coordinates of very different magnitude; the last point above the plane z = 0,
        // on the side of the normal.
        let tiny = 1.0e-30f32;
        assert_eq!(orient3d([tiny, 0.0, 0.0], [1.0e30, 0.0, 0.0], [0.0, tiny, 0.0], [3.0, 1.0e20, 0.0]), 0);
        assert_eq!(orient3d([tiny, 0.0, 0.0], [1.0e30, 0.0, 0.0], [0.0, tiny, 0.0], [3.0, 1.0e20, tiny]), -1);
    }

    #[test]
    fn the_exact_path_agrees_with_the_filter_where_both_answer() {
        // A fixed pseudo-random walk of points in a few units.
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 8.0
        };
        for _ in 0..2000 {
            let p: [[f32; 3]; 4] = [(); 4].map(|_| [next(), next(), next()]);
            let [a, b, c, d] = p.map(|q| q.map(f64::from));
            let exact = exact_orient3d(a, b, c, d);
            assert_eq!(orient3d(p[0], p[1], p[2], p[3]), exact, "{p:?}");
            if let Some(integer) = integer_orient3d(a, b, c, d) {
                assert_eq!(integer, exact, "{p:?}");
            }
        }
    }

    #[test]
    fn a_plane_gives_the_sides_orient3d_gives() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 8.0
        };
        let (mut on, mut off) = (0, 0);
        for _ in 0..2000 {
            let [a, b, c, d] = [(); 4].map(|_| [next(), next(), next()]);
            let plane = OrientPlane::new(a, b, c);
            // A point in general position, and points on the plane (a + 2 (b - a) -
            // (c - a), exact in f32 when the sums round to nothing: checked by orient3d).
            let on_plane = [0, 1, 2].map(|k| a[k] + 2.0 * (b[k] - a[k]) - (c[k] - a[k]));
            for p in [d, on_plane, a, [a[0], b[1], c[2]]] {
                let expected = orient3d(a, b, c, p);
                assert_eq!(plane.side(p), expected, "{a:?} {b:?} {c:?} {p:?}");
                if expected == 0 {
                    on += 1;
                } else {
                    off += 1;
                }
            }
        }
        assert!(on > 2000 && off > 2000, "{on} {off}");
        // Far from the origin, one unit off the plane z = x or on it.
        let big = 1.0e7f32;
        let plane =
            OrientPlane::new([big, 0.0, big], [big + 1.0, 3.0, big + 1.0], [big - 2.0, big, big - 2.0]);
        for dz in [0.0f32, 1.0, -1.0] {
            let p = [big + 4.0, 7.0, big + 4.0 + dz];
            assert_eq!(plane.side(p), orient3d(plane.corners[0], plane.corners[1], plane.corners[2], p));
        }
        // A degenerate plane (corners on a line) has every point on it.
        assert_eq!(OrientPlane::new([0.0; 3], [1.0; 3], [2.0; 3]).side([5.0, 0.0, 1.0]), 0);
    }

    #[test]
    fn expansions_sum_exactly() {
        let e = sum(&[1.0e-20], &[1.0]);
        let f = grow(&e, -1.0);
        assert_eq!(f.iter().rev().find(|&&x| x != 0.0), Some(&1.0e-20));
        let p = product(&[1.0 + f64::EPSILON], &[1.0 - f64::EPSILON]);
        // (1 + e)(1 - e) = 1 - e^2: below 1 by e^2.
        let below = grow(&p, -1.0);
        assert!(below.iter().rev().find(|&&x| x != 0.0).is_some_and(|&x| x < 0.0));
    }
}
