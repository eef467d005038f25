//! Decimation of a mesh that arrives in chunks (`Chunk`, in the order a streamed extraction
//! makes them) and is never whole, to a triangle count or within an error budget: a band of
//! the mesh in memory, decimated as chunks arrive, its older part written out once
//! decimated (after Isenburg, Lindstrom, Gumhold and Snoeyink, "Large mesh simplification
//! using processing sequences", IEEE Visualization 2003).
//!
//! The band holds what is not written yet: the triangles, and their vertices, some of them
//! written already. When it has grown by `band_vertices`, it is decimated by the same
//! collapses as a whole mesh (`decimate.rs`: the link condition, the flip test, the error
//! budget against the surface decimation started from), with two kinds of vertices locked
//! besides the border and non-manifold ones: those already written, and those the next chunk
//! shares (the vertices its triangles name from before it, not every vertex it could
//! name: their triangles are not all here). Every collapse is therefore one the whole mesh
//! could make: both endpoints have all their triangles in the band, so the surface stays
//! closed, manifold and oriented and each component keeps its genus. Then all but the newest
//! chunk's vertices are written, with the triangles they complete; a triangle that still
//! reaches back to vertices written before the last cut is written too, with its vertices,
//! so a chunk's vertices have all their triangles by the next chunk (what the streamed
//! checker and writers rely on).
//!
//! A region is decimated until no collapse passes, with the chunk after it in the band;
//! what is lost against the whole mesh is the collapses across a written cut that later
//! collapses beyond it would have allowed, and the quadrics' memory of earlier collapses
//! (each band starts them from its triangles). So the result is close to the whole mesh's,
//! not equal to it. The budget's surface is the input chunks of the band and the one before
//! it: a nearest triangle further away makes a collapse be refused, never accepted.
//!
//! A target count is met in proportion: a band is decimated until what is written and
//! held comes to the target's share of the input received so far (the target times the
//! fraction of the input's triangles the band has reached), so a band that could not reach
//! its share leaves the rest to the bands after it, and the last band aims at the target
//! itself. Where the whole mesh would take its cheapest collapses anywhere on the surface, a
//! band takes its own share: a mesh whose detail is uneven along the slices is decimated
//! more evenly than the whole mesh would be.
//!
//! The deviation is sampled on every `stride`-th written vertex and triangle centroid, the
//! stride doubled (and the samples thinned to it) whenever they would be more than
//! `MAX_SAMPLES`, measured against the input chunks held (and against the surface before
//! smoothing, when its positions are given with each chunk).

use super::decimate::{decimate_band, DecimateOptions, DecimateStats, Stop};
use super::distance::{Deviation, SurfaceIndex, MAX_SAMPLES};
use super::{Chunk, Mesh};
use std::collections::VecDeque;

/// An input chunk, kept for the surface the budget and the deviation measure against.
struct Input {
    new_from: u32,
    end: u32,
    /// Its new vertices, as decimation gets them and before smoothing (when given).
    positions: Vec<[f32; 3]>,
    before: Option<Vec<[f32; 3]>>,
    triangles: Vec<[u32; 3]>,
}

/// The deviation's samples: each one's vertex or triangle number, and its distances from
/// the input and from the surface before smoothing.
struct Samples {
    stride: u64,
    taken: Vec<(u64, f64, f64)>,
}

impl Samples {
    /// Keeps within `MAX_SAMPLES`, doubling the stride as often as it takes.
    fn thin(&mut self) {
        while self.taken.len() > MAX_SAMPLES {
            self.stride *= 2;
            let stride = self.stride;
            self.taken.retain(|s| s.0 % stride == 0);
        }
    }
}

/// What a streamed decimation gives at the end.
pub struct DecimatedStream {
    /// What it did.
    pub stats: DecimateStats,
    /// The deviation of the result from the surface before smoothing (from the input when
    /// no earlier positions were given).
    pub deviation: Deviation,
    /// The deviation from the input.
    pub from_input: Deviation,
    /// Vertices and triangles written.
    pub counts: (usize, usize),
}

/// A triangle count for a streamed decimation: `triangles` of the `of` the input has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamedTarget {
    /// The count to reach.
    pub triangles: usize,
    /// The input's triangle count.
    pub of: usize,
}

/// A streamed mesh being decimated (see the module comment).
pub struct StreamedDecimation {
    max_error: Option<f64>,
    target: Option<StreamedTarget>,
    /// Input triangles received.
    received: u64,
    band_vertices: usize,
    inputs: VecDeque<Input>,
    /// The band: each vertex's input id (ascending), position and output id
    /// (`u32::MAX`: not written yet), and the triangles as band indices.
    ids: Vec<u32>,
    positions: Vec<[f32; 3]>,
    out_ids: Vec<u32>,
    triangles: Vec<[u32; 3]>,
    /// Input ids below this are written.
    done: u32,
    /// Band vertices not written at which the band is decimated next.
    due: usize,
    /// Output: the positions from output id `tail_base` (the last chunk's first new vertex)
    /// on, the ids and triangles given.
    tail_base: u32,
    tail: Vec<[f32; 3]>,
    written_vertices: u32,
    written_triangles: u64,
    stats: DecimateStats,
    samples: Samples,
}

impl StreamedDecimation {
    /// Decimation to `target` and within `max_error` (units of the positions), as far as
    /// the checks allow when neither is given, in bands of about `band_vertices` vertices.
    pub fn new(
        max_error: Option<f64>,
        target: Option<StreamedTarget>,
        band_vertices: usize,
    ) -> StreamedDecimation {
        StreamedDecimation {
            max_error,
            target,
            received: 0,
            band_vertices: band_vertices.max(1),
            inputs: VecDeque::new(),
            ids: Vec::new(),
            positions: Vec::new(),
            out_ids: Vec::new(),
            triangles: Vec::new(),
            done: 0,
            due: band_vertices.max(1),
            tail_base: 0,
            tail: Vec::new(),
            written_vertices: 0,
            written_triangles: 0,
            stats: DecimateStats {
                collapses: 0,
                refused_topology: 0,
                refused_flip: 0,
                refused_error: 0,
                refused_crossing: 0,
                locked_vertices: 0,
                stop: Stop::NoCollapse,
            },
            samples: Samples { stride: 1, taken: Vec::new() },
        }
    }

    /// Takes `chunk` (with its vertices' positions before smoothing, `before`, laid out as
    /// `chunk.positions`, when the deviation is to be measured from them), first writing to
    /// `out` what the band before it has decimated.
    ///
    /// # Errors
    /// What `out` returns.
    pub fn add<E>(
        &mut self,
        chunk: Chunk<'_>,
        before: Option<&[[f32; 3]]>,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let waiting = self.ids.iter().filter(|&&v| v >= self.done).count();
        if waiting >= self.due {
            self.band(Some(chunk), out)?;
            let left = self.ids.iter().filter(|&&v| v >= self.done).count();
            self.due = self.band_vertices.max(left * 3 / 2);
        }
        let fresh = chunk.new_positions();
        let skip = (chunk.new_from - chunk.base) as usize;
        self.inputs.push_back(Input {
            new_from: chunk.new_from,
            end: chunk.end(),
            positions: fresh.to_vec(),
            before: before.map(|b| b[skip..].to_vec()),
            triangles: chunk.triangles.to_vec(),
        });
        self.received += chunk.triangles.len() as u64;
        let first_new = self.ids.len();
        self.ids.extend(chunk.new_from..chunk.end());
        self.positions.extend_from_slice(fresh);
        self.out_ids.resize(self.ids.len(), u32::MAX);
        // The shared vertices were locked in every band since they came: still here.
        let ids = &self.ids[..first_new];
        let index = |v: u32| -> u32 {
            if v >= chunk.new_from {
                (first_new + (v - chunk.new_from) as usize) as u32
            } else {
                ids.binary_search(&v).expect("a shared vertex stays in the band") as u32
            }
        };
        self.triangles.extend(chunk.triangles.iter().map(|t| t.map(index)));
        Ok(())
    }

    /// Decimates and writes the rest.
    ///
    /// # Errors
    /// What `out` returns.
    pub fn finish<E>(
        mut self,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<DecimatedStream, E> {
        if !self.ids.is_empty() {
            self.band(None, out)?;
        }
        if self.target.is_some_and(|t| self.written_triangles <= t.triangles as u64) {
            self.stats.stop = Stop::Target;
        }
        let deviation = |d: &[f64]| {
            if d.is_empty() {
                return Deviation::default();
            }
            let max = d.iter().copied().fold(0.0, f64::max);
            Deviation { mean: d.iter().sum::<f64>() / d.len() as f64, max, samples: d.len() }
        };
        let taken = &self.samples.taken;
        let from_input = deviation(&taken.iter().map(|s| s.1).collect::<Vec<_>>());
        let has_reference = self.inputs.iter().any(|i| i.before.is_some());
        let reference = if has_reference {
            deviation(&taken.iter().map(|s| s.2).collect::<Vec<_>>())
        } else {
            from_input
        };
        Ok(DecimatedStream {
            stats: self.stats,
            deviation: reference,
            from_input,
            counts: (self.written_vertices as usize, self.written_triangles as usize),
        })
    }

    /// The input chunks held as a mesh: their positions (before smoothing with `before`)
    /// from the first one's new vertices on, and the triangles among those.
    fn surface(&self, before: bool) -> Mesh {
        let Some(first) = self.inputs.front() else {
            return Mesh::default();
        };
        let lo = first.new_from;
        let mut mesh = Mesh::default();
        for input in &self.inputs {
            let positions =
                if before { input.before.as_ref().unwrap_or(&input.positions) } else { &input.positions };
            mesh.positions.extend_from_slice(positions);
            mesh.triangles.extend(
                input.triangles.iter().filter(|t| t.iter().all(|&v| v >= lo)).map(|t| t.map(|v| v - lo)),
            );
        }
        mesh
    }

    /// Decimates the band and writes what is final. `next` is the chunk that comes next
    /// (`None`: there is none).
    fn band<E>(
        &mut self,
        next: Option<Chunk<'_>>,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        // The vertices the next chunk shares: its triangles' vertices from before it.
        let mut shared: Vec<u32> = next
            .map(|c| c.triangles.iter().flatten().copied().filter(|&v| v < c.new_from).collect())
            .unwrap_or_default();
        shared.sort_unstable();
        shared.dedup();
        let is_shared = |v: u32| shared.binary_search(&v).is_ok();
        let front = next.map_or(u32::MAX, |c| c.base);
        let fixed: Vec<bool> = self.ids.iter().map(|&v| v < self.done || is_shared(v)).collect();
        let input_index = SurfaceIndex::new(&self.surface(false));
        let mesh = Mesh {
            positions: std::mem::take(&mut self.positions),
            triangles: std::mem::take(&mut self.triangles),
        };
        let options =
            // A streamed mesh is never checked for crossings (it is held whole for that).
            DecimateOptions {
                target_triangles: self.band_target(next.is_none()),
                max_error: self.max_error,
                keep_apart: false,
            };
        let band = decimate_band(&mesh, &options, Some(&input_index), &fixed);
        let s = &mut self.stats;
        s.collapses += band.stats.collapses;
        s.refused_topology += band.stats.refused_topology;
        s.refused_flip += band.stats.refused_flip;
        s.refused_error += band.stats.refused_error;
        // The vertices the next chunk shares stay, used or not.
        let n = band.ids.len();
        let mut ids = Vec::with_capacity(n);
        let mut positions = Vec::with_capacity(n);
        let mut out_ids = Vec::with_capacity(n);
        let mut locked = Vec::with_capacity(n);
        let mut of_result = vec![0u32; n];
        let mut kept = 0;
        for (v, &id) in self.ids.iter().enumerate() {
            let used = band.ids.get(kept) == Some(&(v as u32));
            if used || is_shared(id) {
                if used {
                    of_result[kept] = ids.len() as u32;
                }
                ids.push(id);
                positions.push(if used { band.mesh.positions[kept] } else { mesh.positions[v] });
                out_ids.push(self.out_ids[v]);
                locked.push(used && band.locked[kept]);
            }
            kept += usize::from(used);
        }
        self.triangles = band.mesh.triangles.iter().map(|t| t.map(|k| of_result[k as usize])).collect();
        (self.ids, self.positions, self.out_ids) = (ids, positions, out_ids);
        // What to write: all but the newest chunk's vertices, and far enough that no
        // triangle left reaches back before the last cut.
        let safe = match next {
            None => u32::MAX,
            Some(_) => self.inputs.back().map_or(self.done, |i| i.new_from),
        };
        let ids = &self.ids;
        let reach = self
            .triangles
            .iter()
            .filter(|t| t.iter().any(|&k| ids[k as usize] < self.done))
            .map(|t| t.iter().map(|&k| ids[k as usize]).max().unwrap_or(0) + 1)
            .max()
            .unwrap_or(0);
        // Never the vertices the next chunk shares: it refers to them.
        let to = safe.max(reach).max(self.done).min(front);
        self.write(to, &locked, &input_index, out)?;
        self.drop_behind();
        Ok(())
    }

    /// The triangle count the band is decimated to (0: no target): the target's share of
    /// the input received, less what is written (the whole target for the `last` band), at
    /// least one.
    fn band_target(&self, last: bool) -> usize {
        let Some(target) = self.target else {
            return 0;
        };
        let share = if last {
            target.triangles as u64
        } else {
            let of = (target.of as u64).max(self.received).max(1);
            (u128::from(target.triangles as u64) * u128::from(self.received)).div_ceil(u128::from(of)) as u64
        };
        share.saturating_sub(self.written_triangles).max(1) as usize
    }

    /// Writes the band's vertices below input id `to` not written yet, and the triangles
    /// all of whose vertices are then written; drops what no triangle left needs.
    fn write<E>(
        &mut self,
        to: u32,
        locked: &[bool],
        input: &SurfaceIndex,
        out: &mut dyn FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let new_from = self.written_vertices;
        let first = self.ids.partition_point(|&v| v < self.done);
        let last = self.ids.partition_point(|&v| v < to);
        for (k, &own) in locked.iter().enumerate().take(last).skip(first) {
            self.out_ids[k] = self.written_vertices;
            self.written_vertices += 1;
            self.tail.push(self.positions[k]);
            self.stats.locked_vertices += usize::from(own);
        }
        let ids = &self.ids;
        let (now, later): (Vec<[u32; 3]>, Vec<[u32; 3]>) =
            self.triangles.iter().partition(|t| t.iter().all(|&k| ids[k as usize] < to));
        let written: Vec<[u32; 3]> = now.iter().map(|t| t.map(|k| self.out_ids[k as usize])).collect();
        // The last chunk's new vertices come again: the streamed checker judges them now.
        let base = self.tail_base;
        debug_assert!(written.iter().flatten().all(|&v| v >= base), "the last cut holds");
        // The deviation's samples among what is written.
        let stride = self.samples.stride;
        let points: Vec<(u64, [f64; 3])> = (new_from..self.written_vertices)
            .filter(|&v| u64::from(v) % stride == 0)
            .map(|v| (u64::from(v), self.tail[(v - self.tail_base) as usize].map(f64::from)))
            .chain(written.iter().enumerate().filter_map(|(i, t)| {
                let number = self.written_triangles + i as u64;
                let [a, b, c] = t.map(|v| self.tail[(v - self.tail_base) as usize].map(f64::from));
                (number % stride == 0).then(|| (number, [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0)))
            }))
            .collect();
        if !points.is_empty() {
            use rayon::prelude::*;
            let reference = self
                .inputs
                .iter()
                .any(|i| i.before.is_some())
                .then(|| SurfaceIndex::new(&self.surface(true)));
            self.samples.taken.par_extend(points.par_iter().map(|&(number, p)| {
                let from_input = input.distance(p);
                (number, from_input, reference.as_ref().map_or(from_input, |r| r.distance(p)))
            }));
            self.samples.thin();
        }
        let positions = &self.tail[(base - self.tail_base) as usize..];
        out(Chunk { base, positions, new_from, triangles: &written })?;
        self.written_triangles += written.len() as u64;
        self.done = self.done.max(to);
        self.triangles = later;
        // Keep the vertices of the triangles left, and those not written.
        let mut needed = vec![false; self.ids.len()];
        for t in &self.triangles {
            for &k in t {
                needed[k as usize] = true;
            }
        }
        let mut remap = vec![u32::MAX; self.ids.len()];
        let mut n = 0;
        for k in 0..self.ids.len() {
            if needed[k] || self.ids[k] >= self.done {
                remap[k] = n;
                self.ids[n as usize] = self.ids[k];
                self.positions[n as usize] = self.positions[k];
                self.out_ids[n as usize] = self.out_ids[k];
                n += 1;
            }
        }
        self.ids.truncate(n as usize);
        self.positions.truncate(n as usize);
        self.out_ids.truncate(n as usize);
        for t in &mut self.triangles {
            *t = t.map(|k| remap[k as usize]);
        }
        // A later chunk refers to this one's new vertices at most.
        debug_assert!(self.out_ids.iter().all(|&o| o == u32::MAX || o >= new_from), "the cut holds");
        self.tail.drain(..(new_from - self.tail_base) as usize);
        self.tail_base = new_from;
        Ok(())
    }

    /// Drops the input chunks wholly before the band but one.
    fn drop_behind(&mut self) {
        let lowest = self.ids.first().copied().unwrap_or(u32::MAX);
        while self.inputs.len() > 2 && self.inputs[1].end <= lowest {
            self.inputs.pop_front();
        }
    }
}
