//! The sequential sweep over one slab of cell layers: classify samples, make one vertex per
//! crossed edge, look each active cell up in the generated tables and emit its triangles.
//!
//! A slab never sees another slab's data structures. Vertices are numbered in one global
//! order that does not depend on where slabs start (see `parallel.rs`): for each layer of
//! cells between sample planes `z` and `z + 1`, first the crossings on plane `z + 1` (x-edges
//! and y-edges, raster order), then the crossings on the z-edges of the layer, then the
//! interior vertices of its cells; plane 0 comes first of all. A slab that does not start at
//! plane 0 refers to its bottom plane's crossings by their raster rank, tagged with
//! `BOTTOM`, and `parallel.rs` resolves them against the slab below.
//!
//! Work is skipped where nothing can cross: each sample row records where its inside flags
//! change, so runs of rows and cells that are all inside or all outside cost one comparison.
//!
//! Capping: with `cap`, the grid is padded by one plane of "outside" samples on every side
//! (conceptually; nothing is copied), so objects touching the border close. A crossing
//! towards a pad sample lies at `PAD_OFFSET` of the way from the border sample, just outside
//! the volume.

use super::ambiguity::{face_bits, interior_bits};
use super::cube;
use super::tables::{CASES, INTERIOR, MAX_TRIANGLES, SUBCASES, TRIANGLES, VARIANTS};
use super::untangle::{place, table_weights, untangle, CELL_VERTICES};
use crate::volume::{linear_index, Geometry, Rescale, Sample};

/// Tag on a vertex id that refers to the slab's bottom plane by raster rank.
pub(super) const BOTTOM: u32 = 1 << 31;

/// Crossings are kept at least this fraction of an edge away from its corners, so that no
/// two vertices coincide and no triangle has zero area when samples equal the iso value
/// (see docs/mc33.md, "Clean by default").
pub const MIN_EDGE_FRACTION: f64 = 1.0 / 256.0;

/// Fraction of the edge from a border sample to a pad sample where the cap lies.
const PAD_OFFSET: f64 = MIN_EDGE_FRACTION;

/// Value given to pad samples: any negative value works (pads are outside, and no face
/// with pad corners is ambiguous); pad cells skip the interior test.
const PAD_VALUE: f64 = -1.0;

/// Where output positions go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Space {
    /// LPS patient coordinates in mm, through the volume's geometry.
    Patient,
    /// Sample index units: x, y, z as fractional indices.
    Index,
}

/// Everything a slab needs to read the volume.
pub(super) struct Grid<'a, T> {
    /// The samples of volume planes `first_plane..`, at least those of the layers swept.
    pub data: &'a [T],
    /// The volume plane that `data` starts with: 0 for a whole volume, the window's first
    /// plane for one streamed in parts.
    pub first_plane: usize,
    pub dims: [usize; 3],
    /// 1 when capping (a pad plane on each side), else 0.
    pub pad: usize,
    /// Grid samples per axis, pads included.
    pub size: [usize; 3],
    pub rescale: Rescale,
    pub iso: f64,
    pub geometry: &'a Geometry,
    pub space: Space,
    pub flip: bool,
}

/// One grid row of samples: the volume's row, or nothing for a pad row.
#[derive(Clone, Copy)]
struct Row<'a, T> {
    samples: Option<&'a [T]>,
}

impl<T: Sample> Grid<'_, T> {
    /// The samples of grid row `gy` of grid plane `gz`.
    #[inline]
    fn row(&self, gy: usize, gz: usize) -> Row<'_, T> {
        let p = self.pad;
        if (p == 1 && (gy == 0 || gy == self.size[1] - 1 || gz == 0 || gz == self.size[2] - 1))
            || gy < p
            || gz < p
        {
            return Row { samples: None };
        }
        let start = linear_index(self.dims, [0, gy - p, gz - p - self.first_plane]);
        Row { samples: Some(&self.data[start..start + self.dims[0]]) }
    }

    /// `value - iso` at column `gx` of a row.
    #[inline(always)]
    fn value(&self, row: Row<'_, T>, gx: usize) -> f64 {
        match row.samples {
            Some(s) if gx >= self.pad && gx - self.pad < s.len() => {
                self.rescale.apply(s[gx - self.pad].to_f64()) - self.iso
            }
            _ => PAD_VALUE,
        }
    }

    /// Whether grid point `g` is a pad sample.
    fn is_pad_point(&self, g: [usize; 3]) -> bool {
        self.pad == 1 && (0..3).any(|k| g[k] == 0 || g[k] == self.size[k] - 1)
    }

    #[inline(always)]
    fn is_pad_column(&self, gx: usize) -> bool {
        self.pad == 1 && (gx == 0 || gx == self.size[0] - 1)
    }

    /// Marks which samples of grid plane `gz` are inside (1) or not (0) and records, per
    /// row, where the flags change.
    fn classify_plane(&self, gz: usize, plane: &mut Plane) {
        let [sx, sy, _] = self.size;
        for gy in 0..sy {
            let out = &mut plane.inside[gy * sx..(gy + 1) * sx];
            match self.row(gy, gz).samples {
                None => out.fill(0),
                Some(samples) => {
                    let body = &mut out[self.pad..self.pad + samples.len()];
                    classify_row(samples, body, self.rescale, self.iso);
                    if self.pad == 1 {
                        out[0] = 0;
                        out[sx - 1] = 0;
                    }
                }
            }
            plane.spans[gy] = RowSpan::of(out);
        }
    }

    /// Position of the crossing on the edge from grid point `a` to its neighbour along
    /// `axis`; `fa`, `fb` are the values at both ends and `pad_a`, `pad_b` whether they are
    /// pad samples.
    #[inline]
    fn crossing(&self, a: [usize; 3], axis: usize, fa: f64, fb: f64, pad_a: bool, pad_b: bool) -> [f32; 3] {
        let t = edge_fraction(fa, fb, pad_a, pad_b);
        let pad = self.pad as f64;
        let mut p = [a[0] as f64 - pad, a[1] as f64 - pad, a[2] as f64 - pad];
        p[axis] += t;
        self.place(p)
    }

    #[inline]
    fn place(&self, index: [f64; 3]) -> [f32; 3] {
        match (self.space, self.geometry) {
            (Space::Index, _) => index.map(|c| c as f32),
            (Space::Patient, Geometry::Affine { origin, axes }) => [0, 1, 2].map(|k| {
                (origin[k] + index[0] * axes[0][k] + index[1] * axes[1][k] + index[2] * axes[2][k]) as f32
            }),
            (Space::Patient, geometry) => geometry.index_to_patient(index).map(|c| c as f32),
        }
    }
}

/// Where the crossing lies on an edge from a sample of value `fa` to one of `fb` (minus the
/// iso value), as a fraction of the edge; `pad_a`, `pad_b`: whether they are pad samples.
#[inline]
fn edge_fraction(fa: f64, fb: f64, pad_a: bool, pad_b: bool) -> f64 {
    if pad_b {
        PAD_OFFSET
    } else if pad_a {
        1.0 - PAD_OFFSET
    } else {
        crossing_fraction(fa, fb)
    }
}

/// Inside flags for one row of samples: `value - iso > 0`, compared in the native type
/// when the rescale is the identity (the same predicate, exactly; see `Sample::threshold`).
fn classify_row<T: Sample>(samples: &[T], out: &mut [u8], rescale: Rescale, iso: f64) {
    if rescale == Rescale::IDENTITY {
        if let Some(t) = T::threshold(iso) {
            for (o, &s) in out.iter_mut().zip(samples) {
                *o = (s > t) as u8;
            }
            return;
        }
        for (o, &s) in out.iter_mut().zip(samples) {
            *o = (s.to_f64() > iso) as u8;
        }
        return;
    }
    for (o, &s) in out.iter_mut().zip(samples) {
        *o = (rescale.apply(s.to_f64()) - iso > 0.0) as u8;
    }
}

/// Where the inside flags of a row change: the row equals `first` on `0..lo` and `last` on
/// `hi + 1..`; a row that never changes has `lo = len` and `hi = 0`.
#[derive(Clone, Copy, Default)]
struct RowSpan {
    lo: usize,
    hi: usize,
    first: u8,
    last: u8,
}

impl RowSpan {
    fn of(row: &[u8]) -> RowSpan {
        let n = row.len();
        let (first, last) = (row[0], row[n - 1]);
        // Skip whole words of equal flags from each end, then finish byte by byte.
        let broadcast = |v: u8| u64::from_le_bytes([v; 8]);
        let mut lo = 0;
        while lo + 8 <= n && word(row, lo) == broadcast(first) {
            lo += 8;
        }
        let Some(lo) = row[lo..].iter().position(|&v| v != first).map(|p| p + lo) else {
            return RowSpan { lo: n, hi: 0, first, last };
        };
        let mut hi = n;
        while hi >= lo + 8 && word(row, hi - 8) == broadcast(last) {
            hi -= 8;
        }
        let hi = row[..hi].iter().rposition(|&v| v != last).unwrap_or(0);
        RowSpan { lo, hi, first, last }
    }
}

/// The columns where a group of rows can differ from each other or change along x: cells
/// (or edges) outside `start..=end` see constant, equal flags. `None` when nothing changes.
fn span_of(rows: &[RowSpan], last_index: usize) -> Option<(usize, usize)> {
    let same_first = rows.iter().all(|r| r.first == rows[0].first);
    let same_last = rows.iter().all(|r| r.last == rows[0].last);
    let start = if same_first { rows.iter().map(|r| r.lo).min().unwrap().saturating_sub(1) } else { 0 };
    let end = if same_last { rows.iter().map(|r| r.hi).max().unwrap() } else { last_index };
    (start <= end && start <= last_index).then_some((start, end.min(last_index)))
}

/// Eight inside flags starting at `i`, as one word (for skipping runs of equal flags).
#[inline(always)]
fn word(flags: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(flags[i..i + 8].try_into().unwrap())
}

/// Packs the bits of `bits` selected by `mask` into the low bits, in order.
#[inline]
fn pack_bits(bits: u8, mask: u8) -> usize {
    let mut out = 0;
    let mut k = 0;
    let mut m = mask;
    while m != 0 {
        let bit = m.trailing_zeros();
        if bits & (1 << bit) != 0 {
            out |= 1 << k;
        }
        k += 1;
        m &= m - 1;
    }
    out
}

/// Where along an edge `f` crosses zero, from the end with value `fa` (one end is inside,
/// the other not), kept within `[MIN_EDGE_FRACTION, 1 - MIN_EDGE_FRACTION]`. Non-finite
/// values (NaN counts as outside) put the crossing next to the finite end.
#[inline]
pub fn crossing_fraction(fa: f64, fb: f64) -> f64 {
    let t = if fa.is_finite() && fb.is_finite() {
        fa / (fa - fb)
    } else if fa.is_finite() {
        0.0
    } else if fb.is_finite() {
        1.0
    } else {
        0.5
    };
    t.clamp(MIN_EDGE_FRACTION, 1.0 - MIN_EDGE_FRACTION)
}

/// Per-plane scratch: inside flags, their row spans, and the vertex id on each x- and
/// y-edge (meaningful only on crossed edges).
struct Plane {
    inside: Vec<u8>,
    spans: Vec<RowSpan>,
    x_edges: Vec<u32>,
    y_edges: Vec<u32>,
}

impl Plane {
    fn new(size: [usize; 3]) -> Self {
        let n = size[0] * size[1];
        Plane {
            inside: vec![0; n],
            spans: vec![RowSpan::default(); size[1]],
            x_edges: vec![0; n],
            y_edges: vec![0; n],
        }
    }
}

/// Per-worker scratch reused from slab to slab: two planes and the z-edge ids.
pub(super) struct Scratch {
    lo: Plane,
    hi: Plane,
    z_edges: Vec<u32>,
}

impl Scratch {
    pub(super) fn new(size: [usize; 3]) -> Self {
        Scratch { lo: Plane::new(size), hi: Plane::new(size), z_edges: vec![0; size[0] * size[1]] }
    }
}

/// What one slab produced.
pub(super) struct SlabMesh {
    pub positions: Vec<[f32; 3]>,
    /// Local vertex ids, or `BOTTOM | rank` for the bottom plane's crossings.
    pub triangles: Vec<[u32; 3]>,
    /// Local id of the first crossing on the slab's top plane (they are consecutive, in
    /// raster order).
    pub top_first: u32,
}

/// Sweeps cell layers `layers.start..layers.end` (grid coordinates: layer `z` lies between
/// grid planes `z` and `z + 1`). `capacity` guesses (vertices, triangles), to spare the
/// output vectors most of their regrowth; it does not change the result.
pub(super) fn sweep<T: Sample>(
    grid: &Grid<'_, T>,
    layers: std::ops::Range<usize>,
    scratch: &mut Scratch,
    capacity: (usize, usize),
) -> SlabMesh {
    let mut out = SlabMesh {
        positions: Vec::with_capacity(capacity.0),
        triangles: Vec::with_capacity(capacity.1),
        top_first: 0,
    };
    let mut bottom_positions: Vec<[f32; 3]> = Vec::new();
    let Scratch { lo, hi, z_edges } = scratch;
    let (lo, hi, z_edges) = (&mut *lo, &mut *hi, &mut z_edges[..]);

    grid.classify_plane(layers.start, lo);
    if layers.start == 0 {
        emit_plane(grid, 0, lo, &mut out.positions, 0);
    } else {
        emit_plane(grid, layers.start, lo, &mut bottom_positions, BOTTOM);
    }
    for gz in layers {
        grid.classify_plane(gz + 1, hi);
        out.top_first = out.positions.len() as u32;
        emit_plane(grid, gz + 1, hi, &mut out.positions, 0);
        emit_z_edges(grid, gz, lo, hi, z_edges, &mut out.positions);
        emit_cells(grid, gz, lo, hi, z_edges, &mut out, &bottom_positions);
        std::mem::swap(lo, hi);
    }
    out
}

/// Makes the crossings on the x- and y-edges of grid plane `gz`, raster order, x-edge
/// before y-edge at each sample. Ids are `tag | position in positions`.
fn emit_plane<T: Sample>(
    grid: &Grid<'_, T>,
    gz: usize,
    plane: &mut Plane,
    positions: &mut Vec<[f32; 3]>,
    tag: u32,
) {
    let [sx, sy, _] = grid.size;
    let pad_plane = grid.pad == 1 && (gz == 0 || gz == grid.size[2] - 1);
    for gy in 0..sy {
        let span = plane.spans[gy];
        let along_x = (span.lo < sx).then(|| (span.lo - 1, span.hi));
        let towards_next = if gy + 1 < sy { span_of(&[span, plane.spans[gy + 1]], sx - 1) } else { None };
        let (start, end) = match (along_x, towards_next) {
            (None, None) => continue,
            (Some(a), None) | (None, Some(a)) => a,
            (Some(a), Some(b)) => (a.0.min(b.0), a.1.max(b.1)),
        };
        let row = grid.row(gy, gz);
        let next = if gy + 1 < sy { grid.row(gy + 1, gz) } else { row };
        let pad_row = pad_plane || (grid.pad == 1 && (gy == 0 || gy + 1 == sy));
        let pad_next = pad_plane || (grid.pad == 1 && gy + 2 == sy);
        let i0 = gy * sx;
        let has_next = gy + 1 < sy;
        let mut gx = start;
        while gx <= end {
            let i = i0 + gx;
            let inside = &plane.inside;
            // Eight samples equal to their right and lower neighbours: no crossing.
            if gx + 9 <= sx && has_next {
                let w = word(inside, i);
                if w == word(inside, i + 1) && w == word(inside, i + sx) {
                    gx += 8;
                    continue;
                }
            }
            if gx + 1 < sx && inside[i] != inside[i + 1] {
                plane.x_edges[i] = tag | positions.len() as u32;
                let pad_here = pad_row || grid.is_pad_column(gx);
                let pad_there = pad_row || grid.is_pad_column(gx + 1);
                let (fa, fb) = (grid.value(row, gx), grid.value(row, gx + 1));
                positions.push(grid.crossing([gx, gy, gz], 0, fa, fb, pad_here, pad_there));
            }
            if gy + 1 < sy && inside[i] != inside[i + sx] {
                plane.y_edges[i] = tag | positions.len() as u32;
                let pad_column = grid.is_pad_column(gx);
                let (fa, fb) = (grid.value(row, gx), grid.value(next, gx));
                positions.push(grid.crossing(
                    [gx, gy, gz],
                    1,
                    fa,
                    fb,
                    pad_column || pad_row,
                    pad_column || pad_next,
                ));
            }
            gx += 1;
        }
    }
}

/// Makes the crossings on the z-edges between grid planes `gz` and `gz + 1`, raster order.
fn emit_z_edges<T: Sample>(
    grid: &Grid<'_, T>,
    gz: usize,
    lo: &Plane,
    hi: &Plane,
    ids: &mut [u32],
    positions: &mut Vec<[f32; 3]>,
) {
    let [sx, sy, sz] = grid.size;
    let (pad_lo, pad_hi) = (grid.pad == 1 && gz == 0, grid.pad == 1 && gz + 2 == sz);
    for gy in 0..sy {
        let Some((start, end)) = span_of(&[lo.spans[gy], hi.spans[gy]], sx - 1) else {
            continue;
        };
        let (row_lo, row_hi) = (grid.row(gy, gz), grid.row(gy, gz + 1));
        let pad_row = grid.pad == 1 && (gy == 0 || gy + 1 == sy);
        let i0 = gy * sx;
        let mut gx = start;
        while gx <= end {
            let i = i0 + gx;
            if gx + 8 <= sx && word(&lo.inside, i) == word(&hi.inside, i) {
                gx += 8;
                continue;
            }
            if lo.inside[i] != hi.inside[i] {
                ids[i] = positions.len() as u32;
                let pad = pad_row || grid.is_pad_column(gx);
                let (fa, fb) = (grid.value(row_lo, gx), grid.value(row_hi, gx));
                positions.push(grid.crossing([gx, gy, gz], 2, fa, fb, pad || pad_lo, pad || pad_hi));
            }
            gx += 1;
        }
    }
}

/// The triangles of the cells between grid planes `gz` and `gz + 1`, row by row, in
/// phases: skip runs of eight cells on one side of the surface, read each other cell's
/// corner configuration, resolve it to an MC33 variant (`resolve_variant`), collect the
/// vertex ids it uses (`cell_vertex_ids`, which also adds its interior vertices), move
/// those when the cell's triangles would cross (`untangle_cell`) and emit its triangles.
fn emit_cells<T: Sample>(
    grid: &Grid<'_, T>,
    gz: usize,
    lo: &Plane,
    hi: &Plane,
    z_edges: &[u32],
    out: &mut SlabMesh,
    bottom_positions: &[[f32; 3]],
) {
    let [sx, sy, _] = grid.size;
    for gy in 0..sy - 1 {
        let rows = [lo.spans[gy], lo.spans[gy + 1], hi.spans[gy], hi.spans[gy + 1]];
        let Some((start, end)) = span_of(&rows, sx - 2) else {
            continue;
        };
        let i0 = gy * sx;
        let (a, b) = (&lo.inside[i0..i0 + 2 * sx], &hi.inside[i0..i0 + 2 * sx]);
        // Corner flags of the x = gx side of the cell, in corner-bit positions 0, 2, 4, 6.
        let side = |x: usize| a[x] | a[x + sx] << 2 | b[x] << 4 | b[x + sx] << 6;
        let value_rows =
            [grid.row(gy, gz), grid.row(gy + 1, gz), grid.row(gy, gz + 1), grid.row(gy + 1, gz + 1)];
        let mut gx = start;
        let mut left = side(start);
        while gx <= end {
            if gx + 9 <= sx && uniform_eight(a, b, gx, sx) {
                gx += 8;
                if gx <= end {
                    left = side(gx);
                }
                continue;
            }
            let right = side(gx + 1);
            let config = (left | right << 1) as usize;
            left = right;
            gx += 1;
            if config == 0 || config == 255 {
                continue;
            }
            let cell = [gx - 1, gy, gz];
            let variant = resolve_variant(grid, &value_rows, cell, config);
            let (first, count, first_interior, interior_count) = VARIANTS[variant];
            debug_assert!(count as usize <= MAX_TRIANGLES);
            let edges = Edges { lo, hi, z_edges, i: i0 + cell[0], sx };
            let mut ids = [0u32; CELL_VERTICES];
            let interior = first_interior as usize..first_interior as usize + interior_count as usize;
            cell_vertex_ids(&edges, interior, &mut ids, out, bottom_positions);
            let triangles = &TRIANGLES[first as usize..first as usize + count as usize];
            if interior_count > 0 {
                let masks =
                    &INTERIOR[first_interior as usize..first_interior as usize + interior_count as usize];
                let cell = CellAt { grid, value_rows: &value_rows, cell };
                untangle_cell(&cell, &ids, masks, triangles, out, bottom_positions);
            }
            for t in triangles {
                let [a, b, c] = [ids[t[0] as usize], ids[t[1] as usize], ids[t[2] as usize]];
                out.triangles.push(if grid.flip { [a, c, b] } else { [a, b, c] });
            }
        }
    }
}

/// A cell of the grid and the rows of samples around it.
struct CellAt<'a, T> {
    grid: &'a Grid<'a, T>,
    value_rows: &'a [Row<'a, T>; 4],
    /// Its lowest grid point.
    cell: [usize; 3],
}

impl<T: Sample> CellAt<'_, T> {
    /// The crossings on the edges of the cell in its own coordinates (corners at 0 and 1),
    /// at the fractions the crossings were made at (`Grid::crossing`); the edges not
    /// crossed get their first corner.
    fn local_crossings(&self) -> [[f32; 3]; 12] {
        let [gx, gy, gz] = self.cell;
        let corner = |c: usize| {
            let o = cube::corner_offset(c);
            let value = self.grid.value(self.value_rows[(c >> 1) & 3], gx + (c & 1));
            (o, value, self.grid.is_pad_point([gx + o[0], gy + o[1], gz + o[2]]))
        };
        std::array::from_fn(|e| {
            let [a, b] = cube::edge_corners(e);
            let ((o, fa, pad_a), (_, fb, pad_b)) = (corner(a), corner(b));
            let mut p = o.map(|x| x as f32);
            if (fa > 0.0) != (fb > 0.0) {
                p[cube::edge_axis(e)] = edge_fraction(fa, fb, pad_a, pad_b) as f32;
            }
            p
        })
    }
}

/// Moves the interior vertices of one cell (`ids[12..]`, one per entry of `masks`, just
/// added to `out`) when its `triangles` would cross (`untangle.rs`). The choice is made in
/// the cell's own coordinates, so that it is the same whatever the output frame.
#[cold]
fn untangle_cell<T: Sample>(
    cell: &CellAt<'_, T>,
    ids: &[u32; CELL_VERTICES],
    masks: &[(u16, u16)],
    triangles: &[[u8; 3]],
    out: &mut SlabMesh,
    bottom_positions: &[[f32; 3]],
) {
    let interior = masks.len();
    let Some(weights) = untangle(&cell.local_crossings(), &table_weights(masks), interior, triangles) else {
        return;
    };
    let mut at = [[0.0f32; 3]; CELL_VERTICES];
    for t in triangles {
        for &v in t.iter().filter(|&&v| v < 12) {
            let id = ids[v as usize];
            at[v as usize] = if id & BOTTOM != 0 {
                bottom_positions[(id & !BOTTOM) as usize]
            } else {
                out.positions[id as usize]
            };
        }
    }
    place(&weights, interior, &mut at);
    for k in 12..12 + interior {
        out.positions[ids[k] as usize] = at[k];
    }
}

/// Whether the eight cells from column `gx` of the two planes' rows `a` and `b` (each two
/// rows of `sx` flags) have their 36 corners all inside or all outside. Needs `gx + 9 <= sx`.
#[inline(always)]
fn uniform_eight(a: &[u8], b: &[u8], gx: usize, sx: usize) -> bool {
    const ALL_INSIDE: u64 = 0x0101_0101_0101_0101;
    let w = word(a, gx);
    (w == 0 || w == ALL_INSIDE)
        && w == word(a, gx + 1)
        && w == word(a, gx + sx)
        && w == word(a, gx + sx + 1)
        && w == word(b, gx)
        && w == word(b, gx + 1)
        && w == word(b, gx + sx)
        && w == word(b, gx + sx + 1)
}

/// The MC33 variant of a crossed cell: its case from `config`, the subcase from the face
/// tests and the variant from the interior tests, both on the corner values (read only
/// when the case has a test). Cells of the pad layer skip the interior test.
#[inline(always)]
fn resolve_variant<T: Sample>(
    grid: &Grid<'_, T>,
    value_rows: &[Row<'_, T>; 4],
    cell: [usize; 3],
    config: usize,
) -> usize {
    let [sx, sy, sz] = grid.size;
    let [gx, gy, gz] = cell;
    let (ambiguous, first_subcase) = CASES[config];
    let mut f = [0.0f64; 8];
    if ambiguous != 0 || SUBCASES[first_subcase as usize].0 != 0 {
        for (c, v) in f.iter_mut().enumerate() {
            *v = grid.value(value_rows[(c >> 1) & 3], gx + (c & 1));
        }
    }
    let subcase = first_subcase as usize
        + if ambiguous != 0 { pack_bits(face_bits(&f, ambiguous), ambiguous) } else { 0 };
    let (mask, first_variant) = SUBCASES[subcase];
    let pad_cell =
        grid.pad == 1 && (gx == 0 || gy == 0 || gz == 0 || gx + 2 == sx || gy + 2 == sy || gz + 2 == sz);
    first_variant as usize + if mask != 0 && !pad_cell { pack_bits(interior_bits(&f, mask), mask) } else { 0 }
}

/// Where a cell's edge vertices are: the two planes' x and y edges and the z edges
/// between them, at grid index `i` of a plane `sx` wide.
struct Edges<'a> {
    lo: &'a Plane,
    hi: &'a Plane,
    z_edges: &'a [u32],
    i: usize,
    sx: usize,
}

/// The vertex ids a cell's triangles use, into `ids`: its 12 edges' (meaningful on crossed
/// edges), then one per interior vertex (`interior`, indices into `INTERIOR`), each added
/// to `out` at the mean of the means of its two groups of edge vertices.
#[inline(always)]
fn cell_vertex_ids(
    e: &Edges<'_>,
    interior: std::ops::Range<usize>,
    ids: &mut [u32; CELL_VERTICES],
    out: &mut SlabMesh,
    bottom_positions: &[[f32; 3]],
) {
    let (i, sx, lo, hi, z) = (e.i, e.sx, e.lo, e.hi, e.z_edges);
    ids[..12].copy_from_slice(&[
        lo.x_edges[i],
        lo.x_edges[i + sx],
        hi.x_edges[i],
        hi.x_edges[i + sx],
        lo.y_edges[i],
        lo.y_edges[i + 1],
        hi.y_edges[i],
        hi.y_edges[i + 1],
        z[i],
        z[i + 1],
        z[i + sx],
        z[i + sx + 1],
    ]);
    for (k, j) in interior.enumerate() {
        let (own, piece) = INTERIOR[j];
        let mean = |mask: u16| {
            let mut sum = [0.0f64; 3];
            for (e, &id) in ids[..12].iter().enumerate() {
                if mask & (1 << e) != 0 {
                    let p = if id & BOTTOM != 0 {
                        bottom_positions[(id & !BOTTOM) as usize]
                    } else {
                        out.positions[id as usize]
                    };
                    for a in 0..3 {
                        sum[a] += f64::from(p[a]);
                    }
                }
            }
            sum.map(|s| s / f64::from(mask.count_ones()))
        };
        let (p, q) = (mean(own), mean(piece));
        ids[12 + k] = out.positions.len() as u32;
        out.positions.push([0, 1, 2].map(|a| (0.5 * (p[a] + q[a])) as f32));
    }
}
