//! The guard against crossings: a collapse is refused when a triangle it changes would
//! cross another triangle of the mesh, or another it changes, beyond the corners they
//! share (`mesh::intersect::triangles_cross`, decided exactly on the f32 positions the
//! mesh is written with). So decimation makes no self-intersection; one the input already
//! has stays (a collapse that would keep it, or move it, is refused too).
//!
//! The triangles are listed in a uniform grid (box cells of one mean triangle extent per
//! axis, at most four cells a triangle) by their bounds at the start of each pass, in
//! cells sized to them then, and again when the entries listed since outnumber twice the
//! grid's; a triangle a collapse changes is listed again in the cells of its new bounds,
//! with its version, so that its old entries are passed over.
//!
//! A round's collapses are checked in parallel against the mesh before the round; the
//! collapses applied before one in the same round cannot be seen there, so when a plan is
//! applied its triangles are tested again against the triangles changed earlier in that
//! round (in the round's fixed order, so the result does not depend on the thread count).
//!
//! Not done: a band of a mesh decimated without the rest (`decimate_band`) is guarded
//! within the band only.

use crate::mesh::intersect::triangles_cross;

/// The mesh as decimation has it now: positions, triangles, and which triangles live.
#[derive(Clone, Copy)]
pub(super) struct Now<'a> {
    pub(super) positions: &'a [[f32; 3]],
    pub(super) triangles: &'a [[u32; 3]],
    pub(super) alive: &'a [bool],
}

/// A triangle's bounds, low then high corner.
type Bounds = [[f32; 3]; 2];

/// Most cells the grid has.
const MAX_CELLS: usize = 1 << 24;

/// A cell's side in mean triangle extents along its axis: small cells, since each query
/// is a handful of triangles and cells are cheap to visit.
const CELL_SPAN: f64 = 1.0;

/// The triangles of a mesh being decimated, in a grid, and the round each last changed in.
pub(super) struct Apart {
    lo: [f32; 3],
    cell: [f32; 3],
    dims: [usize; 3],
    /// Cell `c`'s triangles when the grid was made: `items[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
    /// Per cell, the newest of the entries listed since (`NONE` for none), each a
    /// triangle, its version and the round then, and the next older entry of the cell.
    added: Vec<u32>,
    entries: Vec<(u32, u32, u32, u32)>,
    /// Per triangle, how many times it changed since the grid was made (a base entry holds
    /// for version 0, an added one for the version it was listed with).
    version: Vec<u32>,
    /// The round in which a collapse last changed each triangle (0: none did).
    changed_in: Vec<u32>,
    /// Each triangle's bounds now.
    boxes: Vec<Bounds>,
    /// The current round, counted over the whole decimation from 1.
    round: u32,
}

/// No entry.
const NONE: u32 = u32::MAX;

fn bounds(c: &[[f32; 3]; 3]) -> Bounds {
    [
        [0, 1, 2].map(|k| c[0][k].min(c[1][k]).min(c[2][k])),
        [0, 1, 2].map(|k| c[0][k].max(c[1][k]).max(c[2][k])),
    ]
}

fn overlap(a: &Bounds, b: &Bounds) -> bool {
    (0..3).all(|k| a[0][k] <= b[1][k] && b[0][k] <= a[1][k])
}

impl Apart {
    /// An empty grid for `triangles` triangles: `rebuild` lists them.
    pub(super) fn new(triangles: usize) -> Apart {
        Apart {
            lo: [0.0; 3],
            cell: [1.0; 3],
            dims: [1; 3],
            starts: vec![0, 0],
            items: Vec::new(),
            added: vec![NONE],
            entries: Vec::new(),
            version: vec![0; triangles],
            changed_in: vec![0; triangles],
            boxes: vec![[[0.0; 3]; 2]; triangles],
            round: 0,
        }
    }

    /// Lists the live triangles again, by their bounds now, in cells sized to them (so that
    /// cells keep up with triangles that grow); entries listed since are dropped.
    pub(super) fn rebuild(&mut self, positions: &[[f32; 3]], triangles: &[[u32; 3]], alive: &[bool]) {
        let boxes: Vec<(u32, Bounds)> = (0..triangles.len())
            .filter(|&t| alive[t])
            .map(|t| (t as u32, bounds(&triangles[t].map(|v| positions[v as usize]))))
            .collect();
        for &(t, b) in &boxes {
            self.boxes[t as usize] = b;
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        let mut extents = [0.0f64; 3];
        for (_, b) in &boxes {
            for k in 0..3 {
                lo[k] = lo[k].min(b[0][k]);
                hi[k] = hi[k].max(b[1][k]);
                extents[k] += f64::from(b[1][k] - b[0][k]);
            }
        }
        self.entries.clear();
        self.version.iter_mut().for_each(|v| *v = 0);
        if boxes.is_empty() || !lo.iter().chain(&hi).all(|x| x.is_finite()) {
            // Nothing to list (or coordinates the grid cannot hold): every triangle in the
            // one cell.
            (self.lo, self.cell, self.dims) = ([0.0; 3], [1.0; 3], [1; 3]);
            self.items = boxes.iter().map(|&(t, _)| t).collect();
            self.starts = vec![0, self.items.len() as u32];
            self.added = vec![NONE];
            return;
        }
        let extent = [0, 1, 2].map(|k| f64::from(hi[k]) - f64::from(lo[k]));
        let largest = extent.iter().fold(0.0f64, |a, &e| a.max(e));
        let mut cell = extents.map(|e| (CELL_SPAN * e / boxes.len() as f64).max(largest * 1e-6).max(1e-30));
        let count =
            |cell: &[f64; 3]| (0..3).map(|k| (extent[k] / cell[k]).floor() as usize + 1).product::<usize>();
        // No more cells than four per triangle: the arrays are made again at each rebuild.
        while count(&cell) > MAX_CELLS.min(4 * boxes.len()) {
            cell = cell.map(|c| c * 1.25);
        }
        self.lo = lo;
        self.cell = cell.map(|c| c as f32);
        self.dims = [0, 1, 2].map(|k| (extent[k] / f64::from(self.cell[k])).floor() as usize + 1);
        let cells = self.dims.iter().product::<usize>();
        let mut starts = vec![0u32; cells + 1];
        for (_, b) in &boxes {
            self.for_cells(b, |c| starts[c + 1] += 1);
        }
        for c in 1..starts.len() {
            starts[c] += starts[c - 1];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; starts[starts.len() - 1] as usize];
        for (t, b) in &boxes {
            self.for_cells(b, |c| {
                items[fill[c] as usize] = *t;
                fill[c] += 1;
            });
        }
        self.starts = starts;
        self.items = items;
        self.added = vec![NONE; cells];
    }

    /// The cell index along axis `k` of coordinate `x` (clamped to the grid).
    fn index(&self, x: f32, k: usize) -> usize {
        let i = ((x - self.lo[k]) / self.cell[k]).floor();
        if i.is_nan() || i < 0.0 {
            0
        } else {
            (i as usize).min(self.dims[k] - 1)
        }
    }

    /// Calls `f` with every cell the box `b` overlaps (clamped to the grid).
    fn for_cells(&self, b: &Bounds, mut f: impl FnMut(usize)) {
        let (a, z) = ([0, 1, 2].map(|k| self.index(b[0][k], k)), [0, 1, 2].map(|k| self.index(b[1][k], k)));
        for k in a[2]..=z[2] {
            for j in a[1]..=z[1] {
                for i in a[0]..=z[0] {
                    f((k * self.dims[1] + j) * self.dims[0] + i);
                }
            }
        }
    }

    /// Whether twice as many entries were listed since the grid was made as it had then:
    /// it is then rebuilt (between rounds), so a cell's entries stay few.
    pub(super) fn is_stale(&self) -> bool {
        self.entries.len() > 2 * self.items.len()
    }

    /// Starts the next round.
    pub(super) fn next_round(&mut self) {
        self.round += 1;
    }

    /// Whether the triangles `changed` (a collapse's: each with its merged corner marked
    /// `u32::MAX`, which goes to `x`) would cross each other or a live triangle of `state`
    /// other than them and `dead`; with `this_round`, only triangles changed earlier in
    /// the current round are looked at (and the changed ones not against each other).
    pub(super) fn crosses(
        &self,
        state: Now<'_>,
        changed: &[(u32, [u32; 3])],
        dead: [u32; 2],
        x: [f32; 3],
        this_round: bool,
    ) -> bool {
        let at = |i: u32| if i == u32::MAX { x } else { state.positions[i as usize] };
        let new: Vec<([[f32; 3]; 3], Bounds)> = changed
            .iter()
            .map(|&(_, t)| {
                let c = t.map(at);
                (c, bounds(&c))
            })
            .collect();
        if !this_round {
            for i in 0..new.len() {
                for j in i + 1..new.len() {
                    if triangles_cross(&new[i].0, &new[j].0) {
                        return true;
                    }
                }
            }
        }
        let Some(&(_, first)) = new.first() else {
            return false;
        };
        let all = new.iter().fold(first, |u, (_, b)| {
            [[0, 1, 2].map(|k| u[0][k].min(b[0][k])), [0, 1, 2].map(|k| u[1][k].max(b[1][k]))]
        });
        let skip = |w: u32| dead.contains(&w) || changed.iter().any(|&(t, _)| t == w);
        let test = |w: u32| -> bool {
            if !state.alive[w as usize] || skip(w) {
                return false;
            }
            let bw = &self.boxes[w as usize];
            if !overlap(&all, bw) {
                return false;
            }
            let other = state.triangles[w as usize].map(|v| state.positions[v as usize]);
            new.iter().any(|(c, b)| overlap(b, bw) && triangles_cross(c, &other))
        };
        let mut found = false;
        self.for_cells(&all, |c| {
            if found {
                return;
            }
            if !this_round {
                let base = &self.items[self.starts[c] as usize..self.starts[c + 1] as usize];
                found = base.iter().any(|&w| self.version[w as usize] == 0 && test(w));
            }
            // The cell's entries, newest first: with `this_round`, those of this round only.
            let mut e = self.added[c];
            while !found && e != NONE {
                let (w, version, round, next) = self.entries[e as usize];
                if this_round && round != self.round {
                    // Listed in an earlier round: so is every older entry of the cell.
                    break;
                }
                found = version == self.version[w as usize] && test(w);
                e = next;
            }
        });
        found
    }

    /// Lists the triangles `changed` by their bounds in `state` now (after the collapse),
    /// as changed in the current round.
    pub(super) fn list(&mut self, state: Now<'_>, changed: &[(u32, [u32; 3])]) {
        for &(t, _) in changed {
            let b = bounds(&state.triangles[t as usize].map(|v| state.positions[v as usize]));
            self.changed_in[t as usize] = self.round;
            self.boxes[t as usize] = b;
            self.version[t as usize] += 1;
            let version = self.version[t as usize];
            let mut cells = Vec::new();
            self.for_cells(&b, |c| cells.push(c));
            for c in cells {
                self.entries.push((t, version, self.round, self.added[c]));
                self.added[c] = (self.entries.len() - 1) as u32;
            }
        }
    }
}
