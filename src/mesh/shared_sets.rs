//! Union-find that many threads update at once: the roots are linked with compare-and-swap
//! and paths are halved with plain atomic stores, so no lock is taken (the linking rule of
//! Anderson and Woll, "Wait-free parallel algorithms for the union-find problem", STOC
//! 1991, without their ranks). A root is linked only under a smaller root, so every parent
//! is at most its child and no cycle can form whatever the interleaving; the sets at the end
//! (and their count) do not depend on the order of the unions, and each set's root is its
//! smallest member, as in the sequential `union_find`.
//!
//! It gives no ordering guarantee between threads until they are joined: read the sets
//! after the parallel unions are done.

use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Disjoint sets over `0..n`, shared between threads.
pub(crate) struct SharedSets {
    parent: Vec<AtomicU32>,
}

impl SharedSets {
    /// `n` singletons.
    pub(crate) fn new(n: usize) -> SharedSets {
        SharedSets { parent: (0..n as u32).map(AtomicU32::new).collect() }
    }

    /// A root of `v`'s set at some moment during the call.
    fn find(&self, mut v: u32) -> u32 {
        loop {
            let p = self.parent[v as usize].load(Relaxed);
            if p == v {
                return v;
            }
            let g = self.parent[p as usize].load(Relaxed);
            if g != p {
                // Halve the path. Another thread may have moved v's parent further up
                // meanwhile; g is an ancestor of v either way, so the store is safe.
                self.parent[v as usize].store(g, Relaxed);
            }
            v = g;
        }
    }

    /// Joins the sets of a triangle's three corners: three finds, not four.
    pub(crate) fn union3(&self, [a, b, c]: [u32; 3]) {
        let r = self.join_roots(self.find(a), b);
        self.join_roots(r, c);
    }

    /// Joins the set of `b` to that of `ra` (a root a moment ago); returns the root that
    /// held both at the end.
    fn join_roots(&self, ra: u32, b: u32) -> u32 {
        let (mut ra, mut b) = (ra, b);
        loop {
            let rb = self.find(b);
            // `ra` may have been linked by another thread since: go up to its root.
            ra = self.find(ra);
            if ra == rb {
                return ra;
            }
            let (high, low) = (ra.max(rb), ra.min(rb));
            // Link only if `high` is still a root; if another thread linked it first, find
            // the new roots and try again.
            if self.parent[high as usize].compare_exchange(high, low, Relaxed, Relaxed).is_ok() {
                return low;
            }
            b = rb;
        }
    }

    /// How many sets there are (call after the unions are done).
    pub(crate) fn set_count(&self) -> usize {
        use rayon::prelude::*;
        self.parent.par_iter().enumerate().filter(|(v, p)| p.load(Relaxed) == *v as u32).count()
    }
}

#[cfg(test)]
mod tests {
    use super::SharedSets;
    use crate::mesh::union_find::UnionFind;

    #[test]
    fn parallel_unions_give_the_sequential_sets() {
        use rayon::prelude::*;
        // Pairs from a fixed generator, many unions per set, joined from several threads.
        let n = 20_000u32;
        let mut x = 0x9E37_79B9u32;
        let pairs: Vec<(u32, u32)> = (0..30_000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                let a = x % n;
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (a, x % n)
            })
            .collect();
        let shared = SharedSets::new(n as usize);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        pool.install(|| {
            pairs.par_iter().with_max_len(64).for_each(|&(a, b)| shared.union3([a, b, b]));
            pairs
                .par_windows(3)
                .with_max_len(64)
                .step_by(7)
                .for_each(|w| shared.union3([w[0].0, w[1].1, w[2].0]));
        });
        let mut sequential = UnionFind::new(n as usize);
        for &(a, b) in &pairs {
            sequential.union(a, b);
        }
        for w in pairs.windows(3).step_by(7) {
            sequential.union(w[0].0, w[1].1);
            sequential.union(w[1].1, w[2].0);
        }
        assert_eq!(shared.set_count(), sequential.set_count());
        for v in 0..n {
            assert_eq!(shared.find(v), sequential.find(v), "{v}");
        }
    }
}
