//! The ground floor: 3-vectors of f64 as `[x, y, z]` arrays, the cross product of a
//! triangle's edges, unit vectors rounded to f32 (as meshes store them), and exact
//! orientation predicates (`exact.rs`). Every module may use it; it uses nothing in the
//! crate. It holds no geometry policy (frames, units): those belong to `volume` and `io`.

mod exact;

pub use exact::{orient2d, orient3d, OrientPlane};

/// A 3-vector, `[x, y, z]`.
pub type V3 = [f64; 3];

/// `a + b`.
#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a * s`.
#[inline]
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a . b`.
#[inline]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a x b`.
#[inline]
pub fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// The length of `a`.
#[inline]
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// `a` scaled to unit length (unchanged when it has none).
#[inline]
pub fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

/// `a` scaled to unit length by division and rounded to f32; zero when it has no finite,
/// positive length.
#[inline]
pub fn unit_f32(a: V3) -> [f32; 3] {
    let n = norm(a);
    if n > 0.0 && n.is_finite() {
        a.map(|c| (c / n) as f32)
    } else {
        [0.0; 3]
    }
}

/// The unit normal of the triangle `a b c` on its winding's side, computed in f32 (the
/// precision STL stores); zero for a degenerate triangle.
#[inline]
pub fn unit_normal_f32(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 {
        let inv = 1.0 / len;
        n.map(|c| c * inv)
    } else {
        [0.0; 3]
    }
}

/// `(b - a) x (c - a)` for the triangle `t` of `positions` (in f64): twice the area along
/// the normal of the winding's side. `t`'s indices must be in range.
#[inline]
pub fn triangle_cross(positions: &[[f32; 3]], t: &[u32; 3]) -> V3 {
    let [a, b, c] = t.map(|i| positions[i as usize].map(f64::from));
    cross(sub(b, a), sub(c, a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_right_hand_rule_and_lengths() {
        assert_eq!(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(norm([3.0, 4.0, 12.0]), 13.0);
        assert_eq!(normalize([0.0; 3]), [0.0; 3]);
        assert_eq!(unit_f32([0.0, 3.0, 4.0]), [0.0, 0.6, 0.8]);
        assert_eq!(unit_f32([f64::INFINITY, 0.0, 0.0]), [0.0; 3]);
        assert_eq!(unit_normal_f32([0.0; 3], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(unit_normal_f32([0.0; 3], [1.0; 3], [2.0; 3]), [0.0; 3]);
        let positions = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]];
        assert_eq!(triangle_cross(&positions, &[0, 1, 2]), [0.0, 0.0, 6.0]);
        assert_eq!(add(sub([1.0, 2.0, 3.0], [1.0, 1.0, 1.0]), scale([1.0; 3], 2.0)), [2.0, 3.0, 4.0]);
    }
}
