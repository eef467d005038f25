//! Corner, edge and face numbering of one grid cell, shared by the extractor and by
//! `tools/gen-tables` (which includes this file), so both speak of the same cube.
//!
//! This module holds only the numbering; it knows nothing about values or iso levels.
//!
//! ```text
//!            6 -------- e3 -------- 7          corner c = x + 2*y + 4*z
//!           /|                     /|
//!         e6 |                   e7 |          x-edges e0..e3: index = y + 2*z
//!         /  e10                 /  e11        y-edges e4..e7: index = 4 + x + 2*z
//!        4 -------- e2 -------- 5   |          z-edges e8..e11: index = 8 + x + 2*y
//!        |   |                  |   |
//!        |   2 -------- e1 -----|-- 3          faces: 0 x=0, 1 x=1, 2 y=0, 3 y=1, 4 z=0, 5 z=1
//!       e8  /                  e9  /
//!        | e4                   | e5           z
//!        |/                     |/             |  y
//!        0 -------- e0 -------- 1              | /
//!                                              |/___ x
//! ```
//!
//! Every face lists its corners as `[p00, p10, p01, p11]` in the face's own (u, v)
//! coordinates, u and v being the two other axes in increasing order (for face x=0: u = y,
//! v = z). The order depends only on the face's position in the grid, so two cells that
//! share a face list the same four grid points in the same order and decide its
//! ambiguity identically.

/// Number of corners of a cell.
pub const CORNER_COUNT: usize = 8;
/// Number of edges of a cell.
pub const EDGE_COUNT: usize = 12;
/// Number of faces of a cell.
pub const FACE_COUNT: usize = 6;

/// Position of corner `c` in the unit cube, `[x, y, z]`.
pub const fn corner_offset(c: usize) -> [usize; 3] {
    [c & 1, (c >> 1) & 1, (c >> 2) & 1]
}

/// Axis (0 = x, 1 = y, 2 = z) along which edge `e` runs.
pub const fn edge_axis(e: usize) -> usize {
    e / 4
}

/// The two corners of edge `e`, lower coordinate first.
pub const fn edge_corners(e: usize) -> [usize; 2] {
    let i = e % 4;
    let (lo, step) = match e / 4 {
        0 => (2 * (i & 1) + 4 * (i >> 1), 1),
        1 => ((i & 1) + 4 * (i >> 1), 2),
        _ => ((i & 1) + 2 * (i >> 1), 4),
    };
    [lo, lo + step]
}

/// Axis normal to face `f` and the side (0 or 1) it lies on.
pub const fn face_axis_side(f: usize) -> (usize, usize) {
    (f / 2, f % 2)
}

/// Corners of face `f` as `[p00, p10, p01, p11]` (see the module comment).
pub const fn face_corners(f: usize) -> [usize; 4] {
    let (axis, side) = face_axis_side(f);
    let (u, v) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let base = side << axis;
    [base, base + (1 << u), base + (1 << v), base + (1 << u) + (1 << v)]
}

/// Whether edge `e` lies in face `f`.
pub const fn edge_in_face(e: usize, f: usize) -> bool {
    let (axis, side) = face_axis_side(f);
    let [a, b] = edge_corners(e);
    ((a >> axis) & 1) == side && ((b >> axis) & 1) == side
}

/// Whether two distinct edges lie in a common face.
pub const fn edges_share_face(a: usize, b: usize) -> bool {
    let mut f = 0;
    while f < FACE_COUNT {
        if edge_in_face(a, f) && edge_in_face(b, f) {
            return true;
        }
        f += 1;
    }
    false
}

/// The x-edges in cyclic order around the x axis: (y, z) = (0,0), (1,0), (1,1), (0,1).
/// The interior test sweeps planes x = t across these four edges; its two diagonals are
/// `(X_EDGE_CYCLE[0], X_EDGE_CYCLE[2])` and `(X_EDGE_CYCLE[1], X_EDGE_CYCLE[3])`.
pub const X_EDGE_CYCLE: [usize; 4] = [0, 1, 3, 2];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_join_corners_one_step_apart_along_their_axis() {
        for e in 0..EDGE_COUNT {
            let [a, b] = edge_corners(e);
            let (pa, pb) = (corner_offset(a), corner_offset(b));
            for axis in 0..3 {
                if axis == edge_axis(e) {
                    assert_eq!((pa[axis], pb[axis]), (0, 1), "edge {e}");
                } else {
                    assert_eq!(pa[axis], pb[axis], "edge {e}");
                }
            }
        }
        let mut seen = std::collections::HashSet::new();
        for e in 0..EDGE_COUNT {
            assert!(seen.insert(edge_corners(e)), "edge {e} repeats");
        }
    }

    #[test]
    fn faces_hold_four_corners_and_four_edges() {
        for f in 0..FACE_COUNT {
            let (axis, side) = face_axis_side(f);
            for c in face_corners(f) {
                assert_eq!(corner_offset(c)[axis], side);
            }
            let edges = (0..EDGE_COUNT).filter(|&e| edge_in_face(e, f)).count();
            assert_eq!(edges, 4, "face {f}");
            let [p00, p10, p01, p11] = face_corners(f);
            assert_eq!(p00 ^ p11, p10 ^ p01, "face {f} diagonals");
        }
        for e in 0..EDGE_COUNT {
            let faces = (0..FACE_COUNT).filter(|&f| edge_in_face(e, f)).count();
            assert_eq!(faces, 2, "edge {e}");
        }
    }

    #[test]
    fn x_edge_cycle_steps_through_neighbours() {
        for i in 0..4 {
            let a = X_EDGE_CYCLE[i];
            let b = X_EDGE_CYCLE[(i + 1) % 4];
            assert_eq!(edge_axis(a), 0);
            assert!(edges_share_face(a, b));
            assert!(!edges_share_face(a, X_EDGE_CYCLE[(i + 2) % 4]));
        }
    }
}
