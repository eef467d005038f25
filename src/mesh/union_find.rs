//! Union-find (disjoint sets) over dense ids, with path halving and the smaller root kept,
//! so that a set's root is its smallest member whatever the order of the unions (Tarjan,
//! "Efficiency of a good but not linear set union algorithm", JACM 1975). The mesh's
//! connected components, the checker's component count and its vertex-fan test use it.

/// Disjoint sets over `0..n`.
#[derive(Clone, Debug, Default)]
pub(crate) struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub(crate) fn new(n: usize) -> UnionFind {
        UnionFind { parent: (0..n as u32).collect() }
    }

    /// Makes the sets `n` singletons again, reusing the allocation.
    pub(crate) fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
    }

    /// The root of `v`'s set (its smallest member).
    pub(crate) fn find(&mut self, mut v: u32) -> u32 {
        while self.parent[v as usize] != v {
            let p = self.parent[self.parent[v as usize] as usize];
            self.parent[v as usize] = p;
            v = p;
        }
        v
    }

    /// Joins the sets of `a` and `b`; the smaller root stays the root.
    pub(crate) fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }

    /// Adds singletons up to `n` ids (none when there are that many already).
    pub(crate) fn grow(&mut self, n: usize) {
        let len = self.parent.len();
        self.parent.extend(len as u32..n.max(len) as u32);
    }

    /// Joins the sets of `a` and `b`: the root kept and the root that joined it, or `None`
    /// when they were one set.
    pub(crate) fn union_roots(&mut self, a: u32, b: u32) -> Option<(u32, u32)> {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return None;
        }
        let (kept, gone) = (ra.min(rb), ra.max(rb));
        self.parent[gone as usize] = kept;
        Some((kept, gone))
    }

    /// Points `v` straight at `root`, which must be the root of its set.
    pub(crate) fn set_parent(&mut self, v: u32, root: u32) {
        self.parent[v as usize] = root;
    }

    /// Each id's parent (its root once `find` or `set_parent` made it so).
    pub(crate) fn parents(&self) -> &[u32] {
        &self.parent
    }

    /// The parent of every element (each its root, once every element was set to it).
    pub(crate) fn into_parents(self) -> Vec<u32> {
        self.parent
    }

    /// How many sets there are.
    pub(crate) fn set_count(&mut self) -> usize {
        (0..self.parent.len() as u32).filter(|&v| self.find(v) == v).count()
    }
}

#[cfg(test)]
mod tests {
    use super::UnionFind;

    #[test]
    fn roots_are_the_smallest_members() {
        let mut sets = UnionFind::new(6);
        sets.union(4, 2);
        sets.union(5, 4);
        sets.union(3, 1);
        assert_eq!([0, 1, 2, 3, 4, 5].map(|v| sets.find(v)), [0, 1, 2, 1, 2, 2]);
        assert_eq!(sets.set_count(), 3);
        sets.reset(2);
        assert_eq!(sets.set_count(), 2);
    }
}
