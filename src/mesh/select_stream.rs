//! Component selection (`select.rs`) for a mesh that arrives in chunks (`Chunk`, from a
//! streamed extraction) and is never whole: the same verdicts and the same kept mesh, to
//! the byte, from passes over the chunks.
//!
//! 1. `StreamedSelection` gathers, as the chunks come, what the rules need: the components
//!    by label with their bounding boxes and probes (`components::Streamed`), and the
//!    edges that do not have exactly two triangles, judged at their smaller endpoint once
//!    its vertex has all its triangles (the next chunk's arrival, as in `check_stream.rs`),
//!    which mark their components open. `finish` gives each vertex its label, the
//!    components, and the containers to test.
//! 2. When some closed component may contain others (`select::container_queries`), the
//!    chunks are given again to `Containers`, whose ray tests (`inside.rs`, `RayParity`)
//!    take the triangles of each candidate container as they pass; `judge` then applies
//!    the rules as `select_components` does.
//! 3. `Keep` passes a third time: each chunk's triangles of kept components, with their
//!    vertices renumbered in order (the kept vertices of the whole mesh in their order, as
//!    `Mesh::with_used_vertices` numbers them), as a chunk of the kept mesh.
//!
//! What it does not do: hold the chunks between passes (the caller keeps them, on disk).

use super::components::{Labelled, Streamed as StreamedComponents};
use super::inside::RayParity;
use super::select::{container_queries, judge, resolve_inside, SelectOptions, Selected, Verdict};
use super::Chunk;
use crate::mesh::components::Component;

/// Pass 1: the components and their open edges, gathered chunk by chunk.
#[derive(Default)]
pub struct StreamedSelection {
    components: StreamedComponents,
    /// The last chunk's valid triangles, and its new vertices (not judged yet).
    last: Vec<[u32; 3]>,
    pending: std::ops::Range<u32>,
    /// A vertex of each edge with other than two triangles.
    open: Vec<u32>,
    /// Scratch: the edges of the triangles around the pending vertices.
    edges: Vec<u64>,
}

/// What pass 1 found: the components by label, and what pass 2 must test.
pub struct Gathered {
    labelled: Labelled,
    closed: Vec<bool>,
    queries: Vec<(usize, Vec<usize>)>,
}

impl StreamedSelection {
    /// Nothing yet.
    pub fn new() -> StreamedSelection {
        StreamedSelection::default()
    }

    /// Takes `chunk`.
    ///
    /// # Cost
    /// As `components::Streamed::add`, plus a sort of the edges of this chunk's and the
    /// last chunk's triangles at the last chunk's new vertices.
    pub fn add(&mut self, chunk: Chunk<'_>) {
        self.components.add(chunk);
        let (base, end) = (chunk.base, chunk.end());
        let valid = |t: &[u32; 3]| {
            t.iter().all(|&i| (base..end).contains(&i)) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
        };
        // The last chunk's new vertices have all their triangles: in it, and in this one's
        // triangles that touch them.
        let new_from = chunk.new_from;
        let mut around = std::mem::take(&mut self.last);
        around.extend(chunk.triangles.iter().filter(|t| valid(t) && t.iter().any(|&v| v < new_from)));
        self.judge(&around, self.pending.clone());
        around.clear();
        around.extend(chunk.triangles.iter().filter(|t| valid(t)));
        self.last = around;
        self.pending = new_from..end;
    }

    /// Marks the vertices in `range` that are the smaller endpoint of an edge of `around`
    /// with other than two triangles.
    fn judge(&mut self, around: &[[u32; 3]], range: std::ops::Range<u32>) {
        self.edges.clear();
        for t in around {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if range.contains(&a.min(b)) {
                    self.edges.push((u64::from(a.min(b)) << 32) | u64::from(a.max(b)));
                }
            }
        }
        rayon::slice::ParallelSliceMut::par_sort_unstable(self.edges.as_mut_slice());
        for run in self.edges.chunk_by(|a, b| a == b) {
            if run.len() != 2 {
                self.open.push((run[0] >> 32) as u32);
            }
        }
    }

    /// The components by label, which are closed, and the containers to test.
    pub fn finish(mut self) -> Gathered {
        let last = std::mem::take(&mut self.last);
        self.judge(&last, self.pending.clone());
        let labelled = self.components.finish_labelled();
        let mut closed = vec![true; labelled.components.len()];
        for &v in &self.open {
            if let Some(&label) = labelled.of_vertex.get(v as usize) {
                if label != u32::MAX {
                    closed[label as usize] = false;
                }
            }
        }
        let queries = container_queries(&labelled.components, &closed, &labelled.boxes);
        Gathered { labelled, closed, queries }
    }
}

impl Gathered {
    /// Whether some component may lie inside another, so pass 2 (`containers`) is needed.
    pub fn needs_containers(&self) -> bool {
        !self.queries.is_empty()
    }

    /// Pass 2's ray tests, one per candidate container.
    pub fn containers(&self) -> Containers<'_> {
        let mut of_label = vec![u32::MAX; self.labelled.components.len()];
        let tests = self
            .queries
            .iter()
            .enumerate()
            .map(|(k, (outer, queries))| {
                of_label[*outer] = k as u32;
                RayParity::new(queries.iter().map(|&c| self.labelled.probes[c]).collect())
            })
            .collect();
        Containers { of_vertex: &self.labelled.of_vertex, of_label, tests }
    }

    /// Applies `options`, with what pass 2 found (`None` when it was not needed): the
    /// selection's list, and the filter of pass 3.
    pub fn judge(self, hits: Option<Hits>, options: &SelectOptions) -> (Vec<Selected>, Keep) {
        let count = self.labelled.components.len();
        let hits = hits.map_or_else(Vec::new, |h| h.0);
        let inside = resolve_inside(count, &self.queries, &hits);
        let components: Vec<Component> = self.labelled.components;
        let (verdict, list) = judge(components, &self.closed, &inside, options);
        let kept = verdict.iter().map(|&v| v == Verdict::Kept).collect();
        let keep = Keep { kept, of_vertex: self.labelled.of_vertex, ..Keep::default() };
        (list, keep)
    }
}

/// Pass 2: the ray tests of the candidate containers, fed their triangles.
pub struct Containers<'a> {
    of_vertex: &'a [u32],
    /// The test of each label that is a candidate container (`u32::MAX`: none).
    of_label: Vec<u32>,
    tests: Vec<RayParity>,
}

/// What the ray tests of pass 2 found: for each candidate container, which of its
/// queries are inside.
pub struct Hits(Vec<Vec<bool>>);

impl Containers<'_> {
    /// What the tests found.
    pub fn finish(self) -> Hits {
        Hits(self.tests.iter().map(RayParity::inside).collect())
    }

    /// Takes `chunk`'s triangles (those with a repeated index belong to no component).
    pub fn add(&mut self, chunk: Chunk<'_>) {
        for t in chunk.triangles {
            let label = self.of_vertex.get(t[0] as usize).copied().unwrap_or(u32::MAX);
            if label == u32::MAX || t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                continue;
            }
            let test = self.of_label[label as usize];
            if test != u32::MAX {
                self.tests[test as usize].add(t, t.map(|v| chunk.position(v)));
            }
        }
    }
}

/// Pass 3: the kept mesh, chunk by chunk.
#[derive(Default)]
pub struct Keep {
    kept: Vec<bool>,
    of_vertex: Vec<u32>,
    /// The new id of each vertex of the last chunk (`u32::MAX`: dropped), from `map_base`.
    map: Vec<u32>,
    map_base: u32,
    /// Ids given so far.
    next: u32,
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl Keep {
    /// Whether vertex `v` stays.
    fn keeps_vertex(&self, v: u32) -> bool {
        let label = self.of_vertex.get(v as usize).copied().unwrap_or(u32::MAX);
        label != u32::MAX && self.kept[label as usize]
    }

    /// `chunk` with only the kept triangles and vertices, renumbered.
    pub fn chunk<'a>(&'a mut self, chunk: Chunk<'_>) -> Chunk<'a> {
        let (base, new_from, end) = (chunk.base, chunk.new_from, chunk.end());
        let mut map = Vec::with_capacity((end - base) as usize);
        // The vertices the last chunk numbered, then this one's.
        map.extend((base..new_from).map(|v| {
            v.checked_sub(self.map_base).and_then(|k| self.map.get(k as usize)).copied().unwrap_or(u32::MAX)
        }));
        let first_new = self.next;
        for v in new_from..end {
            if self.keeps_vertex(v) {
                map.push(self.next);
                self.next += 1;
            } else {
                map.push(u32::MAX);
            }
        }
        self.positions.clear();
        self.positions
            .extend(map.iter().zip(chunk.positions).filter(|(&id, _)| id != u32::MAX).map(|(_, &p)| p));
        let new_base = map.iter().copied().find(|&id| id != u32::MAX).unwrap_or(first_new);
        self.triangles.clear();
        self.triangles.extend(chunk.triangles.iter().filter_map(|t| {
            let mapped = t.map(|v| v.checked_sub(base).and_then(|k| map.get(k as usize)).copied());
            let distinct = t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
            match mapped {
                // A kept triangle's vertices are all kept: they share its label. A triangle
                // with a repeated index belongs to no component.
                [Some(a), Some(b), Some(c)]
                    if distinct && a != u32::MAX && b != u32::MAX && c != u32::MAX =>
                {
                    Some([a, b, c])
                }
                _ => None,
            }
        }));
        self.map = map;
        self.map_base = base;
        Chunk { base: new_base, positions: &self.positions, new_from: first_new, triangles: &self.triangles }
    }
}
