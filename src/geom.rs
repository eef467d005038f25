//! The ground floor: 3-vectors of f64 as `[x, y, z]` arrays, and the cross product of a
//! triangle's edges. Every module may use it; it uses nothing in the crate. It holds no
//! geometry policy (frames, units): those belong to `volume` and `io`.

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
        let positions = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]];
        assert_eq!(triangle_cross(&positions, &[0, 1, 2]), [0.0, 0.0, 6.0]);
        assert_eq!(add(sub([1.0, 2.0, 3.0], [1.0, 1.0, 1.0]), scale([1.0; 3], 2.0)), [2.0, 3.0, 4.0]);
    }
}
