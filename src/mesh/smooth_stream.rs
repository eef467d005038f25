//! Smoothing a mesh that arrives in chunks (`Chunk`, in the order a streamed extraction
//! makes them) and is never whole: the positions `smooth` gives the whole mesh, computed in
//! bands of consecutive chunks, each band's chunks handed on as soon as they are final.
//!
//! The filter is local: a Jacobi step moves a vertex from its own and its neighbours'
//! positions after the step before. The band holds every triangle of its vertices but
//! those at the cut ahead, the vertices it shares with the chunk after (not here yet: the
//! band is worked on when the next chunk arrives, whose first shared vertex says where the
//! cut is). A vertex `d` edges (breadth-first) from that cut can take `d` steps exactly as
//! the whole mesh takes them, to the bit (the same neighbours in the same order, the same
//! arithmetic). Each vertex keeps its position after the steps it has taken and after the
//! one before, and the band takes every vertex as far as it can, level by level, so each
//! step is taken once (a wavefront, as in time-skewed stencil codes), and a vertex with
//! all its steps behind it is exact.
//!
//! The pull-back that keeps triangles from flipping or degenerating and vertices from
//! meeting (`smooth.rs`) runs in the band on the exact vertices, with each vertex counting
//! its own pulls, so what it does at a vertex depends only on the defects around it. The
//! vertices already handed on are fixed at their final positions. A band hands on the
//! chunks whose new vertices are all `MARGIN` edges inside the exact part, with at least
//! a few chunks after them in the band (`LOOK_AHEAD`; the last band hands on the rest);
//! the chunks it no longer needs (more than `MARGIN + 2` edges from every vertex not
//! handed on, and more than twice as many chunks back) are dropped. A repair that would need a fixed vertex to move
//! cannot be made: the band stops with `BandError::Stuck` rather than leave the defect.
//! Such a repair, one spreading across the margin, is the one case where the result could
//! differ from the whole mesh's; the guarantees hold either way.
//!
//! Vertices at one position and the deviation's nearest triangles are looked for in the
//! band. That finds all of them when no vertex moves further than the band reaches around
//! it: half a chunk's thickness (the window's cell layers times the smallest slice gap)
//! per chunk held behind, one per chunk ahead. A vertex moved further stops the band
//! with `BandError::TooFar` rather than leave them unlooked-for.
//!
//! The statistics (`SmoothStats`) and the deviation (`Deviation`, the same strided samples
//! summed in the same order) are those of the whole mesh. Memory: about 200 bytes per
//! vertex of the band (the chunks, the adjacency, four copies of the positions, a grid of
//! the band's surface for the deviation); the band is sized by `band_vertices`, and holds
//! besides the vertices within `s + MARGIN` edges of the cut ahead.

use super::adjacency::Adjacency;
use super::distance::{Deviation, SurfaceIndex, MAX_SAMPLES};
use super::smooth::{moved_distance, SmoothOptions, SmoothStats};
use super::smooth_pull::{filter_damage, pull_back, Scope};
use super::{Chunk, Mesh};
use std::collections::VecDeque;

/// Edges between the exact part of a band and the vertices it hands on.
const MARGIN: u32 = 8;

/// How far, in chunks one slice thick, a band looks beyond the chunks it hands on: it
/// keeps `LOOK_AHEAD` slices of chunks after them (at least one chunk), and twice as many
/// handed-on ones before (vertex pairs can meet from both sides).
const LOOK_AHEAD: f64 = 2.0;

/// Why a streamed mesh cannot be smoothed as the whole mesh would be.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum BandError {
    /// Defects left by the filter next to vertices already handed on.
    #[error(
        "{defects} triangles or vertex pairs folded by the filter next to vertices already written could not be repaired"
    )]
    Stuck {
        /// How many.
        defects: usize,
    },
    /// A vertex moved further than the band looks around it.
    #[error("a vertex moved {moved:.3} mm, more than the {allowed:.3} mm the bands of a streamed mesh look around it")]
    TooFar {
        /// How far it moved.
        moved: f64,
        /// How far the bands look.
        allowed: f64,
    },
}

/// A chunk held in the band.
struct Held {
    base: u32,
    new_from: u32,
    end: u32,
    triangles: Vec<[u32; 3]>,
    /// Global index of its first triangle.
    first_triangle: u64,
}

/// The deviation's samples, as `deviation` takes them from the whole mesh.
struct Samples {
    stride: u64,
    vertices: u64,
    at_vertices: Vec<f64>,
    at_centroids: Vec<f64>,
}

/// A streamed mesh being smoothed (see the module comment).
pub struct StreamedSmoothing {
    options: SmoothOptions,
    steps: u32,
    chunk_reach: f64,
    /// Chunks kept after those handed on, and handed-on ones before them.
    ahead: usize,
    behind: usize,
    band_vertices: usize,
    chunks: VecDeque<Held>,
    /// Global id of the band's first vertex.
    lo: u32,
    /// The input positions from `lo`.
    origin: Vec<[f32; 3]>,
    /// Each vertex's position after the steps it has taken, and after the step before.
    now: Vec<[f32; 3]>,
    before: Vec<[f32; 3]>,
    /// The steps each vertex has taken.
    taken: Vec<u32>,
    /// The final positions of the vertices handed on, from `lo` to `done`.
    finals: Vec<[f32; 3]>,
    done: u32,
    /// Chunks at the front of `chunks` already handed on.
    handed: usize,
    /// Whether a chunk was dropped.
    dropped: bool,
    triangles: u64,
    /// Band size (vertices not handed on) at which the next band is smoothed.
    due: usize,
    stats: SmoothStats,
    samples: Samples,
}

impl StreamedSmoothing {
    /// Smoothing with `options` of a mesh of `counts` (vertices, triangles) whose chunks
    /// are windows of `layers` cell layers, slices at least `gap` apart (units of the
    /// positions), in bands of about `band_vertices` vertices.
    pub fn new(
        options: SmoothOptions,
        counts: (usize, usize),
        (layers, gap): (usize, f64),
        band_vertices: usize,
    ) -> Self {
        let layers = layers.max(1);
        let ahead = (LOOK_AHEAD / layers as f64).ceil().max(1.0) as usize;
        let steps = options.iterations * if options.mu != 0.0 { 2 } else { 1 };
        let total = (counts.0 + counts.1) as u64;
        let stride = total.div_ceil(MAX_SAMPLES as u64).max(1);
        StreamedSmoothing {
            options,
            steps,
            chunk_reach: layers as f64 * gap,
            ahead,
            behind: 2 * ahead,
            band_vertices: band_vertices.max(1),
            chunks: VecDeque::new(),
            lo: 0,
            origin: Vec::new(),
            now: Vec::new(),
            before: Vec::new(),
            taken: Vec::new(),
            finals: Vec::new(),
            done: 0,
            handed: 0,
            dropped: false,
            triangles: 0,
            due: band_vertices.max(1),
            stats: SmoothStats { iterations: options.iterations, ..SmoothStats::default() },
            samples: Samples {
                stride,
                vertices: counts.0 as u64,
                at_vertices: Vec::new(),
                at_centroids: Vec::new(),
            },
        }
    }

    /// Takes `chunk`, first handing on to `out` what the band before it makes final.
    ///
    /// # Errors
    /// What `out` returns; `BandError` (as `E`) when the band cannot go on.
    pub fn add<E: From<BandError>>(
        &mut self,
        chunk: Chunk<'_>,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let end = self.lo + self.origin.len() as u32;
        if self.options.iterations == 0 {
            return out(chunk);
        }
        if (end - self.done) as usize >= self.due {
            self.band(Some(chunk.base), out)?;
            // What is left grows by half at least before the next band, so a band that
            // hands on little is not smoothed again for each chunk.
            self.due = self.band_vertices.max((end - self.done) as usize * 3 / 2);
        }
        if self.chunks.is_empty() {
            self.lo = chunk.base;
        }
        debug_assert_eq!(self.lo + self.origin.len() as u32, chunk.new_from, "chunks come in order");
        self.origin.extend_from_slice(chunk.new_positions());
        self.now.extend_from_slice(chunk.new_positions());
        self.before.extend_from_slice(chunk.new_positions());
        self.taken.resize(self.origin.len(), 0);
        let first_triangle = self.triangles;
        self.triangles += chunk.triangles.len() as u64;
        self.chunks.push_back(Held {
            base: chunk.base,
            new_from: chunk.new_from,
            end: chunk.end(),
            triangles: chunk.triangles.to_vec(),
            first_triangle,
        });
        Ok(())
    }

    /// Hands on the rest, and gives what smoothing did and how far it moved the surface.
    ///
    /// # Errors
    /// As `add`.
    pub fn finish<E: From<BandError>>(
        mut self,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(SmoothStats, Deviation), E> {
        if !self.chunks.is_empty() {
            self.band(None, out)?;
        }
        debug_assert_eq!(self.handed, self.chunks.len(), "the last band hands on every chunk");
        let Samples { at_vertices, at_centroids, .. } = self.samples;
        let count = at_vertices.len() + at_centroids.len();
        let deviation = if count == 0 {
            Deviation::default()
        } else {
            let all = || at_vertices.iter().chain(&at_centroids);
            Deviation {
                mean: all().sum::<f64>() / count as f64,
                max: all().copied().fold(0.0, f64::max),
                samples: count,
            }
        };
        Ok((self.stats, deviation))
    }

    /// Smooths the band, hands on what is final and drops what is no longer needed. `cut`
    /// is the first vertex the next chunk shares (`None`: there is none).
    fn band<E: From<BandError>>(
        &mut self,
        cut: Option<u32>,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let lo = self.lo;
        let n = self.origin.len();
        let local = |v: u32| v - lo;
        let triangles: Vec<[u32; 3]> =
            self.chunks.iter().flat_map(|c| c.triangles.iter().map(|t| t.map(local))).collect();
        let mesh = Mesh { positions: std::mem::take(&mut self.origin), triangles };
        let adjacency = Adjacency::of(&mesh);
        // Edges from the cut ahead: a vertex this far or further can take every step.
        let front = cut.map_or(n as u32, local);
        let limit = self.steps + MARGIN;
        let from_cut = distances(&adjacency, front..n as u32, limit + 1);
        self.advance(&adjacency, &mesh.positions, &from_cut);
        let exact: Vec<bool> = self.taken.iter().map(|&t| t == self.steps).collect();
        // The chunks this band hands on.
        let last = cut.is_none();
        let mut take = self.handed;
        while take < self.chunks.len()
            && (last || take + self.ahead < self.chunks.len())
            && (local(self.chunks[take].new_from)..local(self.chunks[take].end))
                .all(|v| from_cut[v as usize] >= limit)
        {
            take += 1;
        }
        let new_done = self.chunks.get(take).map_or(lo + n as u32, |c| c.new_from);
        let (origin, done) = (&mesh.positions, local(self.done) as usize);
        let mut p = self.now.clone();
        // The filter's own defects, counted in the chunks handed on.
        let owned = |k: usize| -> std::ops::Range<usize> {
            let start = |i: usize| {
                self.chunks.get(i).map_or(self.triangles, |c| c.first_triangle)
                    - self.chunks[0].first_triangle
            };
            start(k) as usize..start(take) as usize
        };

        let (flips, zero) = filter_damage(&mesh.triangles[owned(self.handed)], origin, &p, &|_| true);
        p[..done].copy_from_slice(&self.finals);
        // Vertices handed on are final: known and fixed.
        let known: Vec<bool> = (0..n).map(|v| v < done || exact[v]).collect();
        let fixed: Vec<bool> = known.iter().enumerate().map(|(v, &k)| v < done || !k).collect();
        let mut pulls = vec![0u8; n];
        let (owned_lo, owned_hi) = (done as u32, local(new_done));
        let counted = |v: u32| (owned_lo..owned_hi).contains(&v);
        let scope = Scope { known: Some(&known), fixed: Some(&fixed) };
        let repairs = pull_back(&mesh.triangles, origin, &mut p, &mut pulls, scope, &counted);
        if repairs.stuck > 0 {
            return Err(BandError::Stuck { defects: repairs.stuck }.into());
        }
        // How far the band looks around the chunks it hands on: all the chunks before
        // them until one is dropped, all after them in the last band.
        let behind = if self.dropped { self.handed as f64 } else { f64::INFINITY };
        let ahead = if last { f64::INFINITY } else { (self.chunks.len() - take) as f64 };
        let allowed = self.chunk_reach * (behind * 0.5).min(ahead);
        let limit_mm = self.options.max_displacement.map_or(f64::INFINITY, |d| d * (1.0 - 1e-5));
        let mut moved_most = 0.0f64;
        for v in done..owned_hi as usize {
            let m = moved_distance(p[v], origin[v]);
            moved_most = moved_most.max(m);
            self.stats.clamped_vertices += usize::from(m >= limit_mm);
            self.stats.held_vertices += usize::from(pulls[v] > 0);
        }
        if moved_most >= allowed {
            return Err(BandError::TooFar { moved: moved_most, allowed }.into());
        }
        self.stats.max_moved = self.stats.max_moved.max(moved_most);
        self.stats.flips_repaired += flips;
        self.stats.degenerate_repaired += zero + repairs.coincident;
        // The deviation's samples among what is handed on.
        let stride = self.samples.stride;
        let sampled_vertices: Vec<usize> =
            (done..owned_hi as usize).filter(|&v| (u64::from(lo) + v as u64) % stride == 0).collect();
        let first = self.chunks[self.handed].first_triangle;
        let count = owned(self.handed).len() as u64;
        let sampled_triangles: Vec<u64> =
            (first..first + count).filter(|&t| (self.samples.vertices + t) % stride == 0).collect();
        if !sampled_vertices.is_empty() || !sampled_triangles.is_empty() {
            use rayon::prelude::*;
            let index = SurfaceIndex::new(&mesh);
            let base = self.chunks[0].first_triangle;
            let centroid = |t: u64| {
                let [a, b, c] = mesh.triangles[(t - base) as usize].map(|v| p[v as usize].map(f64::from));
                [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0)
            };
            let at = |q: [f32; 3]| index.distance(q.map(f64::from));
            self.samples.at_vertices.par_extend(sampled_vertices.par_iter().map(|&v| at(p[v])));
            self.samples
                .at_centroids
                .par_extend(sampled_triangles.par_iter().map(|&t| index.distance(centroid(t))));
        }
        // Hand on the final chunks.
        let mut positions = Vec::new();
        for c in &self.chunks.make_contiguous()[self.handed..take] {
            positions.clear();
            positions.extend_from_slice(&p[local(c.base) as usize..local(c.end) as usize]);
            out(Chunk {
                base: c.base,
                positions: &positions,
                new_from: c.new_from,
                triangles: &c.triangles,
            })?;
        }
        self.finals.extend_from_slice(&p[done..owned_hi as usize]);
        self.done = new_done;
        self.handed = take;
        // Drop the chunks no band needs again.
        let unfinished = owned_hi..n as u32;
        let from_unfinished = distances(&adjacency, unfinished, MARGIN + 3);
        let mut drop_count = 0;
        while drop_count + self.behind < self.handed
            && (local(self.chunks[drop_count].new_from)..local(self.chunks[drop_count].end))
                .all(|v| from_unfinished[v as usize] > MARGIN + 2)
        {
            drop_count += 1;
        }
        self.origin = mesh.positions;
        if drop_count > 0 {
            self.chunks.drain(..drop_count);
            self.handed -= drop_count;
            self.dropped = true;
            let new_lo = self.chunks.front().map_or(lo + n as u32, |c| c.base);
            let cut = (new_lo - lo) as usize;
            self.origin.drain(..cut);
            self.now.drain(..cut);
            self.before.drain(..cut);
            self.taken.drain(..cut);
            self.finals.drain(..cut.min(self.finals.len()));
            self.lo = new_lo;
        }
        Ok(())
    }
}

impl StreamedSmoothing {
    /// Takes every vertex as many steps as the band allows: to `from_cut` steps, at most
    /// all of them (a vertex that many edges from the cut ahead has every neighbour it
    /// needs for each). Level by level, so that a vertex's neighbours have taken its steps
    /// or one more (whose position before it is kept): every vertex's steps are those of
    /// the whole mesh's filter, each taken once.
    fn advance(&mut self, adjacency: &Adjacency, origin: &[[f32; 3]], from_cut: &[u32]) {
        use rayon::prelude::*;
        let (options, steps) = (self.options, self.steps);
        let target = |v: usize| from_cut[v].min(steps);
        // The vertices before `first` have taken every step.
        let first = self.taken.iter().position(|&t| t < steps).unwrap_or(self.taken.len());
        let mut next = vec![[0.0f32; 3]; self.taken.len() - first];
        const CHUNK: usize = 4096;
        for s in 0..steps {
            let f = if options.mu != 0.0 && s % 2 == 1 { options.mu } else { options.lambda };
            let (now, before, taken) = (&self.now, &self.before, &self.taken);
            let at = |w: u32| {
                let w = w as usize;
                if taken[w] == s {
                    now[w]
                } else {
                    debug_assert_eq!(taken[w], s + 1, "neighbours are at most a step apart");
                    before[w]
                }
            };
            let active = |v: usize| taken[v] == s && target(v) > s;
            next.par_chunks_mut(CHUNK).enumerate().for_each(|(c, outs)| {
                for (i, out) in outs.iter_mut().enumerate() {
                    let v = first + c * CHUNK + i;
                    if active(v) {
                        let limit = options.max_displacement.map(|d| (origin[v], d));
                        *out = super::smooth::umbrella(now[v], adjacency.neighbours(v), at, f, limit);
                    }
                }
            });
            let targets = &from_cut[first..];
            self.now[first..]
                .par_iter_mut()
                .zip(&mut self.before[first..])
                .zip(&mut self.taken[first..])
                .zip(&next)
                .zip(targets)
                .with_min_len(CHUNK)
                .for_each(|((((now, before), taken), q), &d)| {
                    if *taken == s && d.min(steps) > s {
                        *before = *now;
                        *now = *q;
                        *taken = s + 1;
                    }
                });
        }
    }
}

/// Breadth-first edge counts from `sources`, up to `cap` (vertices further get `cap`).
fn distances(adjacency: &Adjacency, sources: impl Iterator<Item = u32>, cap: u32) -> Vec<u32> {
    let n = adjacency.vertex_count();
    let mut d = vec![cap; n];
    let mut queue: VecDeque<u32> = VecDeque::new();
    for s in sources {
        d[s as usize] = 0;
        queue.push_back(s);
    }
    while let Some(v) = queue.pop_front() {
        let next = d[v as usize] + 1;
        if next >= cap {
            continue;
        }
        for &w in adjacency.neighbours(v as usize) {
            if d[w as usize] > next {
                d[w as usize] = next;
                queue.push_back(w);
            }
        }
    }
    d
}
