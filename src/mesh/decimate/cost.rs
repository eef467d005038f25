//! What a collapse costs (Garland and Heckbert 1997): each vertex's quadric, the sum of
//! its triangles' area-weighted plane quadrics; an edge's cost, the error of the summed
//! quadric at the best position for the merged vertex (the minimiser when it is well
//! conditioned and near the edge, else the best point on the edge); and the order a pass
//! takes candidates in (cost buckets of an eighth of an octave, index order within one).

use crate::geom::{dot, sub, V3};

/// A symmetric quadric `x^T A x + 2 b.x + c`: A as (xx, xy, xz, yy, yz, zz), then b, then c.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Quadric([f64; 10]);

impl Quadric {
    /// `weight` times the squared distance to the plane through `p` with unit normal `n`.
    pub(super) fn plane(n: V3, p: V3, weight: f64) -> Quadric {
        let d = -dot(n, p);
        let w = weight;
        Quadric([
            w * n[0] * n[0],
            w * n[0] * n[1],
            w * n[0] * n[2],
            w * n[1] * n[1],
            w * n[1] * n[2],
            w * n[2] * n[2],
            w * d * n[0],
            w * d * n[1],
            w * d * n[2],
            w * d * d,
        ])
    }

    pub(super) fn add(&self, o: &Quadric) -> Quadric {
        let mut q = self.0;
        for (a, b) in q.iter_mut().zip(o.0) {
            *a += b;
        }
        Quadric(q)
    }

    fn times(&self, x: V3) -> V3 {
        let q = &self.0;
        [
            q[0] * x[0] + q[1] * x[1] + q[2] * x[2],
            q[1] * x[0] + q[3] * x[1] + q[4] * x[2],
            q[2] * x[0] + q[4] * x[1] + q[5] * x[2],
        ]
    }

    pub(super) fn error(&self, x: V3) -> f64 {
        let q = &self.0;
        (dot(x, self.times(x)) + 2.0 * (q[6] * x[0] + q[7] * x[1] + q[8] * x[2]) + q[9]).max(0.0)
    }

    /// The position minimising the error for merging `a` and `b`, and its error.
    pub(super) fn best(&self, a: V3, b: V3) -> (V3, f64) {
        let q = &self.0;
        let (xx, xy, xz, yy, yz, zz) = (q[0], q[1], q[2], q[3], q[4], q[5]);
        let c0 = yy * zz - yz * yz;
        let c1 = xz * yz - xy * zz;
        let c2 = xy * yz - xz * yy;
        let det = xx * c0 + xy * c1 + xz * c2;
        let trace = xx + yy + zz;
        let edge = sub(b, a);
        let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])];
        if det.abs() > 1e-9 * trace * trace * trace && trace > 0.0 {
            // x = -A^-1 b by the adjugate.
            let r = [-q[6], -q[7], -q[8]];
            let c3 = xx * zz - xz * xz;
            let c4 = xy * xz - xx * yz;
            let c5 = xx * yy - xy * xy;
            let x = [
                (c0 * r[0] + c1 * r[1] + c2 * r[2]) / det,
                (c1 * r[0] + c3 * r[1] + c4 * r[2]) / det,
                (c2 * r[0] + c4 * r[1] + c5 * r[2]) / det,
            ];
            let off = sub(x, mid);
            if dot(off, off) <= dot(edge, edge) {
                return (x, self.error(x));
            }
        }
        // The best point on the edge: the error is quadratic in t along a + t (b - a).
        let slope = dot(edge, self.times(a)) + q[6] * edge[0] + q[7] * edge[1] + q[8] * edge[2];
        let curve = dot(edge, self.times(edge));
        let t = if curve > 0.0 { (-slope / curve).clamp(0.0, 1.0) } else { 0.5 };
        let x = [a[0] + edge[0] * t, a[1] + edge[1] * t, a[2] + edge[2] * t];
        (x, self.error(x))
    }
}

/// Buckets above the `needed`-th cheapest candidate's that a pass still takes: a factor
/// of (1 + 1/8)^4, about 1.6.
pub(super) const LIMIT_BUCKETS: u16 = 4;

/// The cost's bucket: its f32 exponent and top three mantissa bits (costs are not negative),
/// so a bucket spans 12.5 % or less of its lower bound.
pub(super) fn cost_bucket(cost: f64) -> u16 {
    ((cost as f32).to_bits() >> 20) as u16
}

/// How many buckets `cost_bucket` gives (12 bits).
pub(super) const BUCKETS: usize = 1 << 12;

/// An edge slot that is not a candidate.
pub(super) const NO_BUCKET: u16 = u16::MAX;

/// How many of the slots of `buckets` (per triangle, one per corner; `NO_BUCKET` left out)
/// lie in the buckets below `k`, for each `k` in `0..=BUCKETS`.
pub(super) fn bucket_starts(buckets: &[[u16; 3]]) -> Vec<usize> {
    let mut start = vec![0usize; BUCKETS + 1];
    for &k in buckets.iter().flatten() {
        if k != NO_BUCKET {
            start[usize::from(k) + 1] += 1;
        }
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    start
}

/// `item(slot)` for the slots (triangle * 3 + corner) of `buckets` in buckets up to `limit`,
/// by increasing bucket and in slot order within a bucket (a stable counting sort, with
/// `start` from `bucket_starts`): near-greedy order whose runs stay nearby in memory. No
/// list of the slots is made first: each is placed as the slots are read.
pub(super) fn by_bucket<T: Copy + Default>(
    buckets: &[[u16; 3]],
    start: &[usize],
    limit: u16,
    item: impl Fn(u32) -> T,
) -> Vec<T> {
    let end = start[(usize::from(limit) + 1).min(BUCKETS)];
    let mut out = vec![T::default(); end];
    let mut at = start[..BUCKETS].to_vec();
    for (t, corners) in buckets.iter().enumerate() {
        for (c, &k) in corners.iter().enumerate() {
            if k != NO_BUCKET && k <= limit {
                let next = &mut at[usize::from(k)];
                out[*next] = item((3 * t + c) as u32);
                *next += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn by_bucket_is_a_stable_sort_by_bucket_up_to_the_limit() {
        // A fixed pseudo-random sequence with many ties and some slots that are not
        // candidates, cut at several limits (none, some, all).
        let buckets: Vec<[u16; 3]> = (0u32..2000)
            .map(|t| {
                [0, 1, 2].map(|c| {
                    let h = (3 * t + c).wrapping_mul(2_654_435_761) >> 7;
                    if h % 11 == 0 {
                        NO_BUCKET
                    } else {
                        (h % 97) as u16
                    }
                })
            })
            .collect();
        let start = bucket_starts(&buckets);
        let slots: Vec<u32> = (0..3 * buckets.len() as u32).collect();
        let bucket = |s: u32| buckets[s as usize / 3][s as usize % 3];
        for limit in [0, 40, 96, NO_BUCKET] {
            let mut expected: Vec<u32> =
                slots.iter().copied().filter(|&s| bucket(s) != NO_BUCKET && bucket(s) <= limit).collect();
            expected.sort_by_key(|&s| bucket(s));
            assert_eq!(by_bucket(&buckets, &start, limit, |s| s), expected, "limit {limit}");
        }
        assert_eq!(start[BUCKETS], slots.iter().filter(|&&s| bucket(s) != NO_BUCKET).count());
    }

    #[test]
    fn a_cost_bucket_spans_at_most_an_eighth_of_its_lower_bound() {
        let costs: Vec<f64> = (0..4000).map(|i| 1e-9 * 1.01f64.powi(i)).collect();
        for w in costs.windows(2) {
            assert!(cost_bucket(w[0]) <= cost_bucket(w[1]), "not monotone at {}", w[0]);
        }
        for (i, &c) in costs.iter().enumerate() {
            for &d in &costs[i..] {
                if cost_bucket(d) != cost_bucket(c) {
                    break;
                }
                assert!(d < c * 1.125, "{c} and {d} share a bucket");
            }
        }
        assert_eq!(cost_bucket(0.0), 0);
    }
}
