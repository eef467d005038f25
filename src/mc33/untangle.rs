//! Untangling: moves the interior vertices of one cell's surface until no two of the cell's
//! triangles cross.
//!
//! The tables triangulate each piece once per table entry, and place interior vertices by
//! a rule on the crossings (halfway between the mean of a subset and the mean of all, see
//! docs/mc33.md). For a tube whose waist is a ring of three interior vertices, a strongly
//! non-planar pair of loops can fold the strips between the loops and the ring through each
//! other: about 0.6 % of random cells of those cases do, and 20 cells of the GE head CT at
//! 300 HU. Cells without interior vertices have not been seen to fold (none of 508 000
//! random cells; tests/cells.rs checks 101 600 in every run).
//!
//! For a cell with interior vertices, the cell's triangles are tested pair by pair with the
//! exact predicates of `mesh::triangles_cross`, on f32 positions in the cell's own
//! coordinates (the caller's choice: `slab.rs` gives corners at 0 and 1, so the choice is
//! the same in every output frame). Interior vertices are weighted means of the crossings
//! (`Weights`), and the weights found place them in the output frame.
//! When a pair crosses, the interior vertices are moved, in this order, to:
//! 1. the harmonic placement: each interior vertex at the mean of its neighbours in the
//!    cell's triangulation (Tutte's barycentric embedding, "How to draw a graph", 1963; the
//!    small linear system is solved directly), which resolves most folds;
//! 2. failing that, the best placement of a deterministic local search: each interior vertex
//!    is a weighted mean of the piece's crossings with positive weights (so it stays
//!    strictly inside the cell whatever the frame), and the weights are perturbed by a fixed
//!    pseudo-random sequence, keeping a perturbation when the number of crossing pairs does
//!    not grow, with steps that shrink when nothing improves and restarts from random
//!    weights. A round costs about 6 us; the search stops at the first placement without
//!    crossings, or after `SEARCH_ROUNDS` (about 50 ms).
//!
//! A placement is taken only when every triangle keeps a non-zero area. The result depends
//! on the cell's positions alone (not on where slabs start or on threads), so the mesh
//! stays the same bytes whatever the thread count. Topology is never touched: the vertex
//! ids and triangles are the table's. docs/mc33.md ("Untangling") has the measurements.
//!
//! Not done: a proof that a fold-free placement exists for every cell, or that the search
//! finds one (it did for every folded cell seen); changing a cell's triangulation; moving
//! edge crossings.

use super::tables::MAX_INTERIOR;
use crate::mesh::triangles_cross;

/// Vertices of one cell: 12 edge crossings, then the interior vertices.
pub(super) const CELL_VERTICES: usize = 12 + MAX_INTERIOR;

/// Perturbation rounds of the local search (each tests every pair of the cell's triangles).
const SEARCH_ROUNDS: usize = 8000;

/// The search starts again from random weights after this many rounds.
const RESTART_ROUNDS: usize = 1000;

/// Bound on the logarithm of the factor a weight is perturbed by: weights stay within a
/// ratio of e^12 of the harmonic ones.
const LOG_WEIGHT_RANGE: f64 = 6.0;

/// Per interior vertex, the weight of each edge crossing in its position (see `place`).
pub(super) type Weights = [[f64; 12]; MAX_INTERIOR];

/// The weights of the tables' placement: per interior vertex, halfway between the mean of
/// its own crossings and the mean of its piece's (`INTERIOR`'s two edge masks).
pub(super) fn table_weights(masks: &[(u16, u16)]) -> Weights {
    let mut weights = [[0.0; 12]; MAX_INTERIOR];
    for (w, &(own, piece)) in weights.iter_mut().zip(masks) {
        for (e, x) in w.iter_mut().enumerate() {
            let share = |mask: u16| f64::from((mask >> e) & 1) / f64::from(mask.count_ones());
            *x = 0.5 * (share(own) + share(piece));
        }
    }
    weights
}

/// Puts each of the `interior` vertices of `positions` at its weighted mean of the edge
/// crossings (in f64, rounded once).
pub(super) fn place(weights: &Weights, interior: usize, positions: &mut [[f32; 3]; CELL_VERTICES]) {
    for v in 0..interior {
        let (mut sum, mut total) = ([0.0f64; 3], 0.0);
        for (e, &w) in weights[v].iter().enumerate() {
            if w > 0.0 {
                for a in 0..3 {
                    sum[a] += w * f64::from(positions[e][a]);
                }
                total += w;
            }
        }
        positions[12 + v] = sum.map(|s| (s / total) as f32);
    }
}

/// New weights for the `interior` vertices of a cell whose `triangles` (indices into the
/// cell's vertices) cross when its vertices are placed with `table` weights, as the module
/// comment describes; `None` when nothing crosses, or when nothing found crosses less.
/// `crossings` holds the edge crossings (those of edges no triangle uses are ignored), in
/// any affine frame of the cell: the caller gives the cell's own coordinates, so that the
/// choice is the same in every output frame.
pub(super) fn untangle(
    crossings: &[[f32; 3]; 12],
    table: &Weights,
    interior: usize,
    triangles: &[[u8; 3]],
) -> Option<Weights> {
    if interior == 0 {
        return None;
    }
    let mut positions = [[0.0f32; 3]; CELL_VERTICES];
    positions[..12].copy_from_slice(crossings);
    place(table, interior, &mut positions);
    let start = crossing_pairs(&positions, triangles, usize::MAX);
    if start == 0 {
        return None;
    }
    let harmonic = harmonic_weights(interior, triangles);
    let evaluate = |weights: &Weights, trial: &mut [[f32; 3]; CELL_VERTICES], limit| {
        place(weights, interior, trial);
        if areas_nonzero(trial, triangles) {
            crossing_pairs(trial, triangles, limit)
        } else {
            usize::MAX
        }
    };
    let mut trial = positions;
    let mut best = harmonic;
    let mut best_count = evaluate(&best, &mut trial, usize::MAX);
    let mut rng = SplitMix(0x6d63_7562_6533_3333);
    let (mut logs, mut count) = ([[0.0f64; 12]; MAX_INTERIOR], best_count);
    let mut step = 1.0f64;
    let mut since_better = 0;
    let mut round = 0;
    while best_count > 0 && round < SEARCH_ROUNDS {
        round += 1;
        let mut next = logs;
        let restart = round % RESTART_ROUNDS == 0;
        for (v, row) in next.iter_mut().enumerate().take(interior) {
            for (e, g) in row.iter_mut().enumerate() {
                if harmonic[v][e] > 0.0 {
                    let u = 2.0 * rng.unit() - 1.0;
                    *g = if restart {
                        LOG_WEIGHT_RANGE * u
                    } else {
                        (*g + step * u).clamp(-LOG_WEIGHT_RANGE, LOG_WEIGHT_RANGE)
                    };
                }
            }
        }
        if restart {
            (step, since_better) = (1.0, 0);
        }
        let mut weights = harmonic;
        for v in 0..interior {
            for e in 0..12 {
                weights[v][e] *= next[v][e].exp();
            }
        }
        let found = evaluate(&weights, &mut trial, if restart { usize::MAX } else { count });
        if restart || found <= count {
            if found < count {
                since_better = 0;
            }
            (logs, count) = (next, found);
            if found < best_count {
                (best, best_count) = (weights, found);
            }
        }
        since_better += 1;
        if since_better == 200 {
            step = (step * 0.5).max(1.0 / 64.0);
            since_better = 0;
        }
    }
    (best_count < start).then_some(best)
}

/// The number of pairs of `triangles` that cross, counted up to `limit` (more is not
/// needed by a caller that only keeps fewer).
fn crossing_pairs(positions: &[[f32; 3]; CELL_VERTICES], triangles: &[[u8; 3]], limit: usize) -> usize {
    let corners = |t: &[u8; 3]| t.map(|v| positions[v as usize]);
    let mut count = 0;
    for (i, t) in triangles.iter().enumerate() {
        let t = corners(t);
        for u in &triangles[i + 1..] {
            if triangles_cross(&t, &corners(u)) {
                count += 1;
                if count > limit {
                    return count;
                }
            }
        }
    }
    count
}

/// Whether no triangle's corners are collinear (the cross product of its edges, exact in
/// f64 for f32 corners up to rounding far below any cell's size, is not zero).
fn areas_nonzero(positions: &[[f32; 3]; CELL_VERTICES], triangles: &[[u8; 3]]) -> bool {
    triangles.iter().all(|t| {
        let [a, b, c] = t.map(|v| positions[v as usize].map(f64::from));
        let (u, w) = ([0, 1, 2].map(|k| b[k] - a[k]), [0, 1, 2].map(|k| c[k] - a[k]));
        let n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
        n != [0.0; 3]
    })
}

/// The harmonic placement's weights (every interior vertex at the mean of its neighbours):
/// solves `degree(v) x_v - sum of interior neighbours x_u = sum of edge neighbours p_e`
/// for the weights of the `p_e`. Every interior vertex has an edge neighbour, so the
/// system is strictly diagonally dominant, and its solution has positive weights on the
/// crossings its piece reaches, summing to 1.
fn harmonic_weights(interior: usize, triangles: &[[u8; 3]]) -> Weights {
    let mut adjacent = [[false; CELL_VERTICES]; MAX_INTERIOR];
    for t in triangles {
        for i in 0..3 {
            let (a, b) = (t[i] as usize, t[(i + 1) % 3] as usize);
            for (v, w) in [(a, b), (b, a)] {
                if v >= 12 {
                    adjacent[v - 12][w] = true;
                }
            }
        }
    }
    // [matrix | right-hand sides], one right-hand side per edge crossing.
    let mut rows = [[0.0f64; MAX_INTERIOR + 12]; MAX_INTERIOR];
    for v in 0..interior {
        let row = &mut rows[v];
        for w in 0..CELL_VERTICES {
            if adjacent[v][w] {
                row[v] += 1.0;
                if w >= 12 {
                    row[w - 12] -= 1.0;
                } else {
                    row[MAX_INTERIOR + w] += 1.0;
                }
            }
        }
    }
    // Gauss-Jordan elimination; the pivots of a diagonally dominant matrix stay on the
    // diagonal and positive.
    for p in 0..interior {
        let pivot = rows[p][p];
        for value in rows[p].iter_mut() {
            *value /= pivot;
        }
        for r in 0..interior {
            if r != p {
                let factor = rows[r][p];
                let source = rows[p];
                for (value, s) in rows[r].iter_mut().zip(source) {
                    *value -= factor * s;
                }
            }
        }
    }
    let mut weights = [[0.0; 12]; MAX_INTERIOR];
    for v in 0..interior {
        weights[v].copy_from_slice(&rows[v][MAX_INTERIOR..]);
    }
    weights
}

/// Steele, Lea and Flood's SplitMix64 ("Fast splittable pseudorandom number generators",
/// 2014): a fixed sequence, so the search is deterministic.
struct SplitMix(u64);

impl SplitMix {
    /// A uniform number in [0, 1).
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two cells of the GE head CT at 300 HU (../shared/testdata/dcm_qa_ct/In/GE) as the
    /// tables place them, in mm: tubes whose ring of three interior vertices (12, 13, 14)
    /// folds the strips to the loops (unused edges at the origin).
    const RING_TRIANGLES: [[[u8; 3]; 14]; 2] = [
        [
            [0, 1, 13],
            [1, 11, 13],
            [11, 12, 13],
            [11, 9, 12],
            [9, 14, 12],
            [9, 0, 14],
            [0, 13, 14],
            [14, 13, 10],
            [13, 3, 10],
            [13, 12, 3],
            [12, 2, 3],
            [12, 14, 2],
            [14, 8, 2],
            [14, 10, 8],
        ],
        [
            [5, 14, 12],
            [5, 1, 14],
            [1, 13, 14],
            [1, 10, 13],
            [10, 8, 13],
            [8, 9, 13],
            [9, 5, 13],
            [5, 12, 13],
            [13, 11, 7],
            [13, 12, 11],
            [12, 14, 11],
            [14, 3, 11],
            [14, 7, 3],
            [14, 13, 7],
        ],
    ];
    const O: [f32; 3] = [0.0; 3];
    const RING_POSITIONS: [[[f32; 3]; CELL_VERTICES]; 2] = [
        [
            [-90.9668, 67.23557, 12.763288],
            [-90.82222, 67.698616, 12.608354],
            [-90.99935, 67.23557, 20.143288],
            [-90.83775, 67.698616, 19.988354],
            O,
            O,
            O,
            O,
            [-91.30859, 67.23557, 14.750211],
            [-90.82031, 67.23557, 14.344716],
            [-91.30859, 67.698616, 13.233777],
            [-90.82031, 67.698616, 12.637181],
            [-91.04352, 67.467094, 14.198776],
            [-90.907265, 67.582855, 15.685707],
            [-90.94766, 67.35133, 16.151323],
        ],
        [
            O,
            [47.05718, 35.748264, -26.361206],
            O,
            [47.10909, 35.748264, -22.141207],
            O,
            [47.363262, 35.306263, -26.213316],
            O,
            [47.363262, 35.32427, -21.99934],
            [46.87498, 35.285217, -23.72226],
            [47.363262, 35.285217, -24.671728],
            [46.87498, 35.748264, -24.602873],
            [47.363262, 35.748264, -24.145706],
            [47.092453, 35.636257, -24.300316],
            [47.18583, 35.411243, -23.848324],
            [47.267212, 35.525757, -24.705858],
        ],
    ];

    /// The triangles, table weights and interior vertex count of `variant`, from the tables.
    fn variant(variant: usize) -> (Vec<[u8; 3]>, Weights, usize) {
        use crate::mc33::tables::{INTERIOR, TRIANGLES, VARIANTS};
        let (first, count, first_interior, interior) = VARIANTS[variant];
        let triangles = TRIANGLES[first as usize..first as usize + count as usize].to_vec();
        let masks = &INTERIOR[first_interior as usize..first_interior as usize + interior as usize];
        (triangles, table_weights(masks), interior as usize)
    }

    fn crossings(k: usize) -> [[f32; 3]; 12] {
        RING_POSITIONS[k][..12].try_into().unwrap()
    }

    fn placed(weights: &Weights, k: usize) -> [[f32; 3]; CELL_VERTICES] {
        let mut p = RING_POSITIONS[k];
        place(weights, 3, &mut p);
        p
    }

    /// The two cells are variants 814 and 539 (patterns 165 and 135), placed by the tables.
    fn ge_cell(k: usize) -> (Vec<[u8; 3]>, Weights) {
        let (triangles, table, interior) = variant([814, 539][k]);
        assert_eq!((&triangles[..], interior), (&RING_TRIANGLES[k][..], 3));
        let p = placed(&table, k);
        for v in 12..15 {
            for a in 0..3 {
                assert!(
                    (p[v][a] - RING_POSITIONS[k][v][a]).abs() < 1e-4,
                    "{:?} {:?}",
                    p[v],
                    RING_POSITIONS[k][v]
                );
            }
        }
        (triangles, table)
    }

    #[test]
    fn the_harmonic_placement_untangles_the_first_ge_cell() {
        let (t, table) = ge_cell(0);
        assert_eq!(crossing_pairs(&placed(&table, 0), &t, usize::MAX), 8);
        let weights = untangle(&crossings(0), &table, 3, &t).expect("moved");
        assert_eq!(weights, harmonic_weights(3, &t));
        assert_eq!(crossing_pairs(&placed(&weights, 0), &t, usize::MAX), 0);
        // Once untangled, nothing moves.
        assert_eq!(untangle(&crossings(0), &weights, 3, &t), None);
    }

    #[test]
    fn the_search_untangles_the_second_ge_cell_in_any_frame() {
        let (t, table) = ge_cell(1);
        assert_eq!(crossing_pairs(&placed(&table, 1), &t, usize::MAX), 5);
        assert!(crossing_pairs(&placed(&harmonic_weights(3, &t), 1), &t, usize::MAX) > 0);
        let weights = untangle(&crossings(1), &table, 3, &t).expect("moved");
        let p = placed(&weights, 1);
        assert_eq!(crossing_pairs(&p, &t, usize::MAX), 0);
        assert!(areas_nonzero(&p, &t));
        // Interior vertices stay within the crossings' box.
        let used: Vec<[f32; 3]> = [1, 3, 5, 7, 8, 9, 10, 11].iter().map(|&e| p[e]).collect();
        for q in &p[12..] {
            for a in 0..3 {
                let (lo, hi) = used.iter().fold((f32::MAX, f32::MIN), |(l, h), u| (l.min(u[a]), h.max(u[a])));
                assert!(q[a] > lo && q[a] < hi, "{q:?}");
            }
        }
        // The same result every time, and the weights untangle the cell in another frame
        // too (sheared and scaled, as the index frame is to this one).
        assert_eq!(untangle(&crossings(1), &table, 3, &t), Some(weights));
        let mut other = RING_POSITIONS[1].map(|q| [2.0 * q[0] + 0.3 * q[2], 0.5 * q[1], 0.1 * q[2] - q[0]]);
        place(&weights, 3, &mut other);
        assert_eq!(crossing_pairs(&other, &t, usize::MAX), 0);
    }

    #[test]
    fn the_harmonic_weights_are_positive_and_sum_to_one() {
        for t in &RING_TRIANGLES {
            let h = harmonic_weights(3, t);
            for w in &h[..3] {
                let total: f64 = w.iter().sum();
                assert!((total - 1.0).abs() < 1e-12 && w.iter().all(|&x| x >= 0.0), "{w:?}");
                for e in 0..12 {
                    let used = t.iter().any(|tri| tri.contains(&(e as u8)));
                    assert_eq!(w[e] > 0.0, used, "edge {e}: {w:?}");
                }
            }
        }
    }

    #[test]
    fn a_cell_without_interior_vertices_is_untouched() {
        let (t, table) = ge_cell(0);
        assert_eq!(untangle(&crossings(0), &table, 0, &t[..1]), None);
    }
}
