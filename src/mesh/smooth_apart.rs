//! The smoothing guard against crossings: after the filter and the pull-back of flipped and
//! degenerate triangles (`smooth_pull::pull_back`), the vertices of every pair of triangles
//! that cross (`mesh::intersect`, decided exactly on the f32 positions the mesh is written
//! with) are pulled back towards where smoothing started, until no pair with a moved
//! vertex crosses. So smoothing makes no self-intersection; a crossing the input already
//! has (all six corners where they started) stays, for the gate to report.
//!
//! The whole mesh is checked once (`self_intersections`); after that, each round pulls the
//! moved vertices of the crossing pairs halfway back (all the way after `HALVINGS` pulls
//! of a vertex, as `pull_back` does), repairs what that flipped (`pull_back` again), and
//! tests only the triangles around the vertices that moved in the round
//! (`crossings_with`). It ends: every round pulls a moved vertex, and a vertex is back at
//! its start, for good, after at most `HALVINGS + 1` pulls. Every step reads the positions
//! in a fixed order, so the result does not depend on the thread count.
//!
//! Not done: a band of a mesh smoothed in windows (`smooth_stream.rs`) is not guarded (a
//! mesh checked for crossings is held whole, so it is never smoothed that way); pulling
//! back is the only repair (a crossing made by smoothing costs the smoothing of the
//! vertices of both triangles, not of a wider region).

use super::intersect::{crossings_with, self_intersections};
use super::smooth_pull::{pull_back, pull_vertex, Scope};
use rayon::prelude::*;

/// Pulls back the moved vertices of crossing triangles of `triangles` as the module comment
/// describes; `origin` is where smoothing started, `p` where it ended, `pulls` each
/// vertex's count of pulls so far. Returns the pairs with a moved vertex that crossed when
/// first checked (the filter's crossings), sorted.
pub(super) fn keep_apart(
    triangles: &[[u32; 3]],
    origin: &[[f32; 3]],
    p: &mut [[f32; 3]],
    pulls: &mut [u8],
) -> Vec<[u32; 2]> {
    let moved =
        |p: &[[f32; 3]], v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    let with_moved = |p: &[[f32; 3]], pairs: Vec<[u32; 2]>| -> Vec<[u32; 2]> {
        pairs
            .into_iter()
            .filter(|pair| pair.iter().any(|&t| triangles[t as usize].iter().any(|&v| moved(p, v))))
            .collect()
    };
    let all: Vec<[u32; 2]> =
        self_intersections(p, triangles, usize::MAX).first.into_iter().map(|c| c.triangles).collect();
    let made = with_moved(p, all);
    let mut pairs = made.clone();
    let mut before = pulls.to_vec();
    while !pairs.is_empty() {
        before.copy_from_slice(pulls);
        let mut vertices: Vec<u32> = pairs.iter().flatten().flat_map(|&t| triangles[t as usize]).collect();
        vertices.sort_unstable();
        vertices.dedup();
        for v in vertices {
            if moved(p, v) {
                pull_vertex(origin, p, pulls, v);
            }
        }
        pull_back(triangles, origin, p, pulls, Scope::default(), &|_| true);
        // The triangles around every vertex pulled in this round.
        let these: Vec<u32> = triangles
            .par_iter()
            .enumerate()
            .filter(|(_, t)| t.iter().any(|&v| pulls[v as usize] != before[v as usize]))
            .map(|(i, _)| i as u32)
            .collect();
        pairs = with_moved(p, crossings_with(p, triangles, &these));
    }
    made
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{self_intersections, smooth, Mesh, SmoothOptions};

    /// Positions at the start, after a move, and triangles.
    type Scene = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[u32; 3]>);

    /// A triangle on z = 0, one above it that a move pushed through it (vertex 3), and a
    /// pair that crossed from the start (6..12, not moved).
    fn scene() -> Scene {
        let origin = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.2, 0.2, 0.5],
            [0.4, 0.2, 0.5],
            [0.2, 0.4, 1.5],
            [5.0, 0.0, 0.0],
            [6.0, 0.0, 0.0],
            [5.0, 1.0, 0.0],
            [5.2, 0.2, -1.0],
            [5.4, 0.2, 1.0],
            [5.2, 0.4, 1.0],
        ];
        let mut moved = origin.clone();
        moved[3] = [0.2, 0.2, -0.5];
        (origin, moved, vec![[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]])
    }

    #[test]
    fn a_moved_vertex_through_a_triangle_is_pulled_back_and_a_crossing_from_the_start_stays() {
        let (origin, mut p, triangles) = scene();
        assert_eq!(self_intersections(&p, &triangles, 0).pairs, 2);
        let mut pulls = vec![0u8; p.len()];
        let made = keep_apart(&triangles, &origin, &mut p, &mut pulls);
        assert_eq!(made, vec![[0, 1]]);
        let left = self_intersections(&p, &triangles, 10);
        assert_eq!(left.first.iter().map(|c| c.triangles).collect::<Vec<_>>(), vec![[2, 3]]);
        // Pulled back halfway until it cleared the triangle: above z = 0, below where it
        // was moved to; nothing else moved.
        assert!(p[3][2] > 0.0 && p[3][2] < 0.5, "{:?}", p[3]);
        assert!(pulls[3] > 0);
        assert!((0..p.len()).filter(|&v| v != 3).all(|v| p[v] == origin[v] && pulls[v] == 0));
    }

    #[test]
    fn nothing_moves_when_nothing_crosses() {
        let (origin, _, triangles) = scene();
        let mut p = origin.clone();
        p[5] = [0.2, 0.4, 2.0];
        let before = p.clone();
        let mut pulls = vec![0u8; p.len()];
        assert!(keep_apart(&triangles, &origin, &mut p, &mut pulls).is_empty());
        assert_eq!(p, before);
    }

    /// A coarse sphere around a fine one just inside it: a plain Laplacian shrinks the
    /// coarse one much faster (its edges are longer), so, unchecked, through the fine one;
    /// kept apart, none crosses.
    #[test]
    fn smoothing_kept_apart_makes_no_crossing_where_unchecked_smoothing_does() {
        let outer = crate::mesh::intersect::tests::sphere(5);
        let inner = crate::mesh::intersect::tests::sphere(30);
        let n = outer.positions.len() as u32;
        let mesh = Mesh {
            positions: outer
                .positions
                .iter()
                .copied()
                .chain(inner.positions.iter().map(|q| q.map(|c| c * 0.8)))
                .collect(),
            triangles: outer
                .triangles
                .iter()
                .copied()
                .chain(inner.triangles.iter().map(|t| [t[0] + n, t[2] + n, t[1] + n]))
                .collect(),
        };
        assert_eq!(self_intersections(&mesh.positions, &mesh.triangles, 0).pairs, 0);
        let options = SmoothOptions::laplacian(2);
        let mut unchecked = mesh.clone();
        let stats = smooth(&mut unchecked, &options);
        assert_eq!(stats.crossings_repaired, 0);
        let crossed = self_intersections(&unchecked.positions, &unchecked.triangles, 0).pairs;
        assert!(crossed > 0, "the scene should make smoothing cross");
        let mut kept = mesh.clone();
        let stats = smooth(&mut kept, &SmoothOptions { keep_apart: true, ..options });
        assert_eq!(stats.crossings_repaired, crossed);
        assert_eq!(self_intersections(&kept.positions, &kept.triangles, 0).pairs, 0);
        assert!(crate::mesh::check::validate(&kept).is_watertight());
        // Only what had to be is held: most of the fine sphere smooths as it would alone.
        let same = (n as usize..mesh.positions.len())
            .filter(|&v| kept.positions[v] == unchecked.positions[v])
            .count();
        assert!(same * 2 > inner.positions.len(), "{same} of {}", inner.positions.len());
    }
}
