//! Vertex adjacency in compressed sparse rows: each vertex's distinct neighbours (the
//! vertices it shares an edge with), sorted, in one array.
//!
//! Built once from the triangles: two entries per triangle corner, each vertex's run sorted
//! and deduplicated, then compacted. Out-of-range triangles are skipped. It does not track
//! changes: a mesh that changes connectivity builds a new one.

use super::Mesh;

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
        // Sort and deduplicate each run, compacting in place.
        let mut write = 0usize;
        let mut start = 0usize;
        for i in 0..n {
            let end = offsets[i + 1] as usize;
            let run = &mut neighbours[start..end];
            run.sort_unstable();
            let mut last = u32::MAX;
            let begin = write;
            for j in start..end {
                let v = neighbours[j];
                if v != last && v as usize != i {
                    neighbours[write] = v;
                    write += 1;
                    last = v;
                }
            }
            offsets[i] = begin as u32;
            start = end;
        }
        offsets[n] = write as u32;
        neighbours.truncate(write);
        neighbours.shrink_to_fit();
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
    }
}
