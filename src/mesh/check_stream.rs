//! The invariant checker for a mesh that arrives in chunks (`Chunk`, from a streamed
//! extraction) and is never whole: the same `Findings` as `check::validate` of the whole
//! mesh, with two chunks of it in memory.
//!
//! Every count of the checker but two is judged at a vertex, from the triangles around it
//! (its link): edges at their smaller endpoint, duplicate triangles at their smallest
//! corner, fans and unused vertices at the vertex. A chunk's contract is that no later
//! triangle refers to a vertex older than the chunk's new ones, so the vertices that came
//! new with one chunk have all their triangles once the next has arrived: they are judged
//! then, exactly as `validate` judges them. Invalid and zero-area triangles are judged one
//! by one, and components come from the caller's union-find (`components::Streamed`).
//!
//! Coincident vertices are looked for among the vertices of two consecutive chunks: a
//! vertex counts when an older one of those shares its position. This equals the count
//! over the whole mesh when vertices at one position never lie more than a chunk apart,
//! which holds for a streamed extraction whose slices stay apart in f32: a window's
//! vertices lie on the cell edges of its planes, and vertices two windows apart are at
//! least a slice gap apart (the pipeline streams a mesh only when that gap is several
//! units in the last place of its coordinates). It is not a check for meshes in general.

use super::check::{suspects, vertex_counts, zero_area, Findings, Links, LocalCounts, Valid};
use super::Chunk;

/// The findings so far, and the triangles the pending vertices still need.
#[derive(Default)]
pub struct StreamedCheck {
    findings: Findings,
    counts: LocalCounts,
    /// The last chunk's valid triangles.
    last: Vec<[u32; 3]>,
    /// The last chunk's new vertices, not judged yet.
    pending: std::ops::Range<u32>,
    vertices: usize,
    triangles: usize,
    /// Scratch: the triangles around the vertices being judged.
    around: Vec<[u32; 3]>,
}

impl StreamedCheck {
    /// Nothing yet.
    pub fn new() -> StreamedCheck {
        StreamedCheck::default()
    }

    /// Checks what `chunk` completes.
    ///
    /// # Cost
    /// O(triangles of this chunk and the last), parallel; scratch of about 20 bytes per
    /// triangle of both.
    pub fn add(&mut self, chunk: Chunk<'_>) {
        use rayon::prelude::*;
        debug_assert_eq!(chunk.base..chunk.new_from, self.pending, "chunks come in order");
        let (base, end) = (chunk.base, chunk.end());
        let valid = |t: &[u32; 3]| {
            t.iter().all(|&i| (base..end).contains(&i)) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
        };
        let local = |t: &[u32; 3]| t.map(|v| v - base);
        let (invalid, zero) = chunk
            .triangles
            .par_chunks(1 << 14)
            .map(|part| {
                part.iter().fold((0, 0), |(bad, zero), t| {
                    if valid(t) {
                        (bad, zero + zero_area(chunk.positions, &local(t)) as usize)
                    } else {
                        (bad + 1, zero)
                    }
                })
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        let fresh = chunk.new_positions();
        self.findings.invalid_triangles += invalid;
        self.findings.zero_area_triangles += zero;
        self.findings.non_finite_positions +=
            fresh.par_iter().filter(|p| !p.iter().all(|c| c.is_finite())).count();
        // A new vertex counts when an older one of the two chunks has its position
        // (`suspects` sorts each position's vertices by id).
        let twins = suspects(chunk.positions);
        let fresh_from = chunk.new_from - base;
        self.findings.coincident_vertices +=
            twins.windows(2).filter(|w| w[0].0 == w[1].0 && w[1].1 >= fresh_from).count();
        // The last chunk's new vertices: all their triangles are in it and in this one.
        self.around.clear();
        self.around.append(&mut self.last);
        // Of this chunk's, only those at the last chunk's vertices (its first layer).
        let new_from = chunk.new_from;
        self.around.extend(chunk.triangles.iter().filter(|t| valid(t) && t.iter().any(|&v| v < new_from)));
        self.judge(base, chunk.new_from);
        self.last.extend(chunk.triangles.iter().filter(|t| valid(t)));
        self.pending = chunk.new_from..end;
        self.vertices = end as usize;
        self.triangles += chunk.triangles.len();
    }

    /// Judges vertices `lo..hi` from the triangles in `around`.
    fn judge(&mut self, lo: u32, hi: u32) {
        let n = (hi - lo) as usize;
        if n == 0 {
            return;
        }
        let counts = if 3 * self.around.len() <= u32::MAX as usize {
            vertex_counts(&Links::<u32>::new(lo, n, &self.around, Valid(None)), &self.around)
        } else {
            vertex_counts(&Links::<u64>::new(lo, n, &self.around, Valid(None)), &self.around)
        };
        self.counts = std::mem::take(&mut self.counts).add(counts);
    }

    /// The findings of the whole mesh, given its number of connected components (sets of
    /// vertices joined by valid triangles, unused vertices not counted).
    pub fn finish(mut self, components: usize) -> Findings {
        self.around = std::mem::take(&mut self.last);
        self.judge(self.pending.start, self.pending.end);
        self.findings.add_counts(&self.counts, components, self.vertices, self.triangles);
        self.findings
    }
}
