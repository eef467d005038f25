//! Vertex adjacency in compressed sparse rows: each vertex's distinct neighbours (the
//! vertices it shares an edge with), sorted, in one array.
//!
//! Built once from the triangles: two entries per triangle corner, each vertex's run sorted
//! and deduplicated (in parallel over blocks of vertices), then compacted. Out-of-range
//! triangles are skipped. It does not track changes: a mesh that changes connectivity builds
//! a new one.

use super::Mesh;
use rayon::prelude::*;

/// Each vertex's sorted, distinct neighbours.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Adjacency {
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
}

impl Adjacency {
    /// The adjacency of `mesh`'s vertices.
    ///
    /// # Cost
    /// O(triangles) plus sorting each vertex's short list; 24 bytes per triangle at peak.
    pub fn of(mesh: &Mesh) -> Adjacency {
        let n = mesh.positions.len();
        let valid = |t: &&[u32; 3]| t.iter().all(|&i| (i as usize) < n);
        let mut offsets = vec![0u32; n + 1];
        for t in mesh.triangles.iter().filter(valid) {
            for &i in t {
                offsets[i as usize + 1] += 2;
            }
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill: Vec<u32> = offsets[..n].to_vec();
        let mut neighbours = vec![0u32; offsets[n] as usize];
        for t in mesh.triangles.iter().filter(valid) {
            for k in 0..3 {
                let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                let f = &mut fill[a as usize];
                neighbours[*f as usize] = b;
                neighbours[*f as usize + 1] = c;
                *f += 2;
            }
        }
        // Sort and deduplicate each vertex's run, in parallel over blocks of vertices (each
        // block's runs are one contiguous slice), then compact.
        const BLOCK: usize = 4096;
        let mut blocks: Vec<(usize, &mut [u32])> = Vec::with_capacity(n.div_ceil(BLOCK));
        let mut rest = neighbours.as_mut_slice();
        for b in 0..n.div_ceil(BLOCK) {
            let (lo, hi) = (offsets[b * BLOCK] as usize, offsets[((b + 1) * BLOCK).min(n)] as usize);
            let (head, tail) = rest.split_at_mut(hi - lo);
            blocks.push((b, head));
            rest = tail;
        }
        let lengths: Vec<u32> = blocks
            .into_par_iter()
            .flat_map_iter(|(b, slice)| {
                let base = offsets[b * BLOCK] as usize;
                let vertices = b * BLOCK..((b + 1) * BLOCK).min(n);
                let mut lengths = Vec::with_capacity(vertices.len());
                for v in vertices {
                    let run = &mut slice[offsets[v] as usize - base..offsets[v + 1] as usize - base];
                    run.sort_unstable();
                    let mut kept = 0;
                    for j in 0..run.len() {
                        let w = run[j];
                        if w as usize != v && (kept == 0 || run[kept - 1] != w) {
                            run[kept] = w;
                            kept += 1;
                        }
                    }
                    lengths.push(kept as u32);
                }
                lengths
            })
            .collect();
        let mut compact = Vec::with_capacity(lengths.iter().map(|&l| l as usize).sum());
        let mut start = vec![0u32; n + 1];
        for v in 0..n {
            let from = offsets[v] as usize;
            compact.extend_from_slice(&neighbours[from..from + lengths[v] as usize]);
            start[v + 1] = compact.len() as u32;
        }
        Adjacency { offsets: start, neighbours: compact }
    }

    /// This adjacency with the neighbours of some vertices replaced: `rings` holds
    /// `(vertex, its new neighbours)`, sorted by vertex, each vertex once.
    pub(crate) fn with_rings(&self, rings: &[(u32, Vec<u32>)]) -> Adjacency {
        let n = self.vertex_count();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(self.neighbours.len());
        offsets.push(0);
        let mut next = rings.iter().peekable();
        for v in 0..n {
            match next.peek() {
                Some((w, ring)) if *w as usize == v => {
                    neighbours.extend_from_slice(ring);
                    next.next();
                }
                _ => neighbours.extend_from_slice(self.neighbours(v)),
            }
            offsets.push(neighbours.len() as u32);
        }
        Adjacency { offsets, neighbours }
    }

    /// The neighbours of vertex `v`, sorted.
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.neighbours[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tetrahedron_vertices_see_the_other_three() {
        let mesh = Mesh {
            positions: vec![[0.0; 3]; 5],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        let a = Adjacency::of(&mesh);
        assert_eq!(a.vertex_count(), 5);
        assert_eq!(a.neighbours(0), &[1, 2, 3]);
        assert_eq!(a.neighbours(3), &[0, 1, 2]);
        assert!(a.neighbours(4).is_empty());
        let b = a.with_rings(&[(1, vec![0]), (3, Vec::new())]);
        assert_eq!(b.neighbours(0), &[1, 2, 3]);
        assert_eq!(b.neighbours(1), &[0]);
        assert_eq!(b.neighbours(2), &[0, 1, 3]);
        assert!(b.neighbours(3).is_empty());
        assert_eq!(b.vertex_count(), 5);
    }
}
