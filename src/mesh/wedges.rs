//! Parts that meet along an edge: whether one part's wedge there (the angle its two faces at
//! the edge enclose, inside the part) overlaps another's. Two parts that share the edge's
//! corners can interpenetrate there with no triangle crossing another: one part's face
//! folded into the other's wedge, each face meeting the other part's only along the edge
//! (joint decimation's curve thinning, `decimate_curves.rs`, refuses what would do that).
//!
//! Around the edge from `p` to `q`, every face is a half-plane, and half-planes are ordered
//! by their angle about `q - p` (right-handed) from a reference: the same half-plane, less
//! than half a turn (`orient3d(q, x, y, p) > 0` from `x` to `y`), the opposite half-plane,
//! more than half a turn; within a half turn, by `orient3d` between the two; coplanar ones
//! are told apart by `orient2d` in a coordinate plane where they keep their area. So the
//! order is exact. For a closed, outward-wound part, the inside runs from its face wound
//! `q, p` by a positive turn to its face wound `p, q`. Two wedges are apart when the second
//! starts at or after the end of the first and ends at or before the first's start.
//!
//! A face with its corners on a line, or two faces of one part on one half-plane, is taken
//! to overlap: the test is for guards, which may refuse too much but never too little.
//!
//! Not done: triangles that cross away from a shared edge; parts that touch at a vertex only
//! (their cones there); edges with more than two faces of one part.

use crate::geom::{orient2d, orient3d};
use std::cmp::Ordering;

type Point = [f32; 3];

/// A part's two faces at an edge from `p` to `q`, by their third corners: `from` of the face
/// wound `q, p` (where the inside starts), `to` of the face wound `p, q`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wedge {
    /// The third corner of the face wound `q`, `p`.
    pub from: Point,
    /// The third corner of the face wound `p`, `q`.
    pub to: Point,
}

/// Which of the four classes of angle `y` is at from `r` about the edge: 0 the same
/// half-plane, 1 less than half a turn, 2 the opposite one, 3 more than half a turn; `None`
/// when `r` or `y` lies on the edge's line.
fn class(p: Point, q: Point, r: Point, y: Point) -> Option<u8> {
    match orient3d(q, r, y, p) {
        1 => Some(1),
        -1 => Some(3),
        _ => {
            let t = [p, q, r];
            let (i, j) =
                [(1, 2), (2, 0), (0, 1)].into_iter().find(|&(i, j)| orient2d(t[0], t[1], t[2], i, j) != 0)?;
            match orient2d(p, q, y, i, j) * orient2d(p, q, r, i, j) {
                1 => Some(0),
                -1 => Some(2),
                _ => None,
            }
        }
    }
}

/// The order of the angles of `y` and `z` from `r` about the edge `p`-`q`; `None` when a
/// point lies on the edge's line.
fn compare(p: Point, q: Point, r: Point, y: Point, z: Point) -> Option<Ordering> {
    let (cy, cz) = (class(p, q, r, y)?, class(p, q, r, z)?);
    if cy != cz {
        return Some(cy.cmp(&cz));
    }
    if cy == 0 || cy == 2 {
        return Some(Ordering::Equal);
    }
    Some(match orient3d(q, y, z, p) {
        1 => Ordering::Less,
        -1 => Ordering::Greater,
        _ => Ordering::Equal,
    })
}

/// Whether the insides of wedges `a` and `b` at the edge from `p` to `q` overlap.
pub fn wedges_overlap(p: Point, q: Point, a: Wedge, b: Wedge) -> bool {
    let at = |y: Point| class(p, q, a.from, y);
    let cmp = |y: Point, z: Point| compare(p, q, a.from, y, z);
    let apart = || -> Option<bool> {
        // a's wedge has an inside (its faces on two half-planes).
        if at(a.to)? == 0 {
            return None;
        }
        let start_after_end = cmp(a.to, b.from)? != Ordering::Greater;
        let ends_in_time = at(b.to)? == 0 || cmp(b.from, b.to)? == Ordering::Less;
        Some(start_after_end && ends_in_time)
    };
    !apart().unwrap_or(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    // The edge along +z from the origin; half-planes by their direction in the x-y plane.
    const P: Point = [0.0, 0.0, 0.0];
    const Q: Point = [0.0, 0.0, 1.0];
    fn at(degrees: f64) -> Point {
        let r = degrees.to_radians();
        [(4.0 * r.cos()) as f32, (4.0 * r.sin()) as f32, 0.5]
    }

    #[test]
    fn wedges_side_by_side_are_apart_and_folded_ones_overlap() {
        // Turning about +z from +x toward +y is positive.
        let a = Wedge { from: at(0.0), to: at(90.0) };
        assert!(!wedges_overlap(P, Q, a, Wedge { from: at(90.0), to: at(180.0) }));
        assert!(!wedges_overlap(P, Q, a, Wedge { from: at(200.0), to: at(0.0) }));
        assert!(!wedges_overlap(P, Q, a, Wedge { from: at(100.0), to: at(350.0) }));
        assert!(wedges_overlap(P, Q, a, Wedge { from: at(80.0), to: at(180.0) }));
        assert!(wedges_overlap(P, Q, a, Wedge { from: at(200.0), to: at(10.0) }));
        // One inside the other, and the other way round.
        assert!(wedges_overlap(P, Q, a, Wedge { from: at(30.0), to: at(60.0) }));
        assert!(wedges_overlap(P, Q, a, Wedge { from: at(300.0), to: at(120.0) }));
        // Across the half turn: apart beyond it, overlapping across it.
        let wide = Wedge { from: at(0.0), to: at(200.0) };
        assert!(!wedges_overlap(P, Q, wide, Wedge { from: at(200.0), to: at(359.0) }));
        assert!(wedges_overlap(P, Q, wide, Wedge { from: at(190.0), to: at(300.0) }));
        // A wedge of no angle is taken to overlap.
        assert!(wedges_overlap(
            P,
            Q,
            Wedge { from: at(0.0), to: at(0.0) },
            Wedge { from: at(90.0), to: at(180.0) }
        ));
    }
}
