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
//! Capping: with `cap`, the grid is padded by one plane of "outside" samples on every side
//! (conceptually; nothing is copied), so objects touching the border close. A crossing
//! towards a pad sample lies at `PAD_OFFSET` of the way from the border sample, just outside
//! the volume.

use super::ambiguity::{face_bits, interior_bits};
use super::cube::corner_offset;
use super::tables::{CASES, INTERIOR, MAX_INTERIOR, MAX_TRIANGLES, SUBCASES, TRIANGLES, VARIANTS};
use crate::volume::{Geometry, Rescale, Sample};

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
    pub data: &'a [T],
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

impl<T: Sample> Grid<'_, T> {
    #[inline(always)]
    fn is_pad(&self, g: [usize; 3]) -> bool {
        self.pad == 1 && (0..3).any(|a| g[a] == 0 || g[a] == self.size[a] - 1)
    }

    /// `value - iso` at grid point `g`.
    #[inline(always)]
    fn value(&self, g: [usize; 3]) -> f64 {
        if self.is_pad(g) {
            return PAD_VALUE;
        }
        let [x, y, z] = [g[0] - self.pad, g[1] - self.pad, g[2] - self.pad];
        let s = self.data[(z * self.dims[1] + y) * self.dims[0] + x];
        self.rescale.apply(s.to_f64()) - self.iso
    }

    /// Marks which samples of grid plane `gz` are inside (1) or not (0).
    fn classify_plane(&self, gz: usize, inside: &mut [u8]) {
        let [sx, sy, _] = self.size;
        if self.pad == 1 && (gz == 0 || gz == self.size[2] - 1) {
            inside.fill(0);
            return;
        }
        let z = gz - self.pad;
        let nx = self.dims[0];
        let (slope, intercept, iso) = (self.rescale.slope, self.rescale.intercept, self.iso);
        for gy in 0..sy {
            let row = &mut inside[gy * sx..(gy + 1) * sx];
            if self.pad == 1 && (gy == 0 || gy == sy - 1) {
                row.fill(0);
                continue;
            }
            let y = gy - self.pad;
            let start = (z * self.dims[1] + y) * nx;
            let samples = &self.data[start..start + nx];
            let body = &mut row[self.pad..self.pad + nx];
            for (out, &s) in body.iter_mut().zip(samples) {
                *out = (s.to_f64() * slope + intercept - iso > 0.0) as u8;
            }
            if self.pad == 1 {
                row[0] = 0;
                row[sx - 1] = 0;
            }
        }
    }

    /// Position of the crossing on the edge from grid point `a` to its neighbour along
    /// `axis`, in the output space.
    fn crossing(&self, a: [usize; 3], axis: usize) -> [f32; 3] {
        let mut b = a;
        b[axis] += 1;
        let (fa, fb) = (self.value(a), self.value(b));
        let t = if self.is_pad(b) {
            PAD_OFFSET
        } else if self.is_pad(a) {
            1.0 - PAD_OFFSET
        } else {
            crossing_fraction(fa, fb)
        };
        let mut p =
            [a[0] as f64 - self.pad as f64, a[1] as f64 - self.pad as f64, a[2] as f64 - self.pad as f64];
        p[axis] += t;
        self.place(p)
    }

    fn place(&self, index: [f64; 3]) -> [f32; 3] {
        match self.space {
            Space::Index => index.map(|c| c as f32),
            Space::Patient => self.geometry.index_to_patient(index).map(|c| c as f32),
        }
    }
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

/// Per-plane scratch: which samples are inside and the vertex id on each x- and y-edge.
struct Plane {
    inside: Vec<u8>,
    x_edges: Vec<u32>,
    y_edges: Vec<u32>,
}

impl Plane {
    fn new(size: [usize; 3]) -> Self {
        let n = size[0] * size[1];
        Plane { inside: vec![0; n], x_edges: vec![0; n], y_edges: vec![0; n] }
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
/// grid planes `z` and `z + 1`).
pub(super) fn sweep<T: Sample>(grid: &Grid<'_, T>, layers: std::ops::Range<usize>) -> SlabMesh {
    let [sx, sy, _] = grid.size;
    let mut out = SlabMesh { positions: Vec::new(), triangles: Vec::new(), top_first: 0 };
    let mut bottom_positions: Vec<[f32; 3]> = Vec::new();
    let mut lo = Plane::new(grid.size);
    let mut hi = Plane::new(grid.size);
    let mut z_edges = vec![0u32; sx * sy];

    grid.classify_plane(layers.start, &mut lo.inside);
    if layers.start == 0 {
        emit_plane(grid, 0, &mut lo, &mut out.positions, 0);
    } else {
        emit_plane(grid, layers.start, &mut lo, &mut bottom_positions, BOTTOM);
    }
    for gz in layers {
        grid.classify_plane(gz + 1, &mut hi.inside);
        out.top_first = out.positions.len() as u32;
        emit_plane(grid, gz + 1, &mut hi, &mut out.positions, 0);
        emit_z_edges(grid, gz, &lo, &hi, &mut z_edges, &mut out.positions);
        emit_cells(grid, gz, &lo, &hi, &z_edges, &mut out, &bottom_positions);
        std::mem::swap(&mut lo, &mut hi);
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
    for gy in 0..sy {
        let row = gy * sx;
        let inside = &plane.inside;
        // Skip rows with no change along x and none towards the next row.
        let next_differs = gy + 1 < sy && inside[row..row + sx] != inside[row + sx..row + 2 * sx];
        let first = inside[row];
        if !next_differs && inside[row..row + sx].iter().all(|&v| v == first) {
            continue;
        }
        for gx in 0..sx {
            let i = row + gx;
            if gx + 1 < sx && inside[i] != inside[i + 1] {
                plane.x_edges[i] = tag | positions.len() as u32;
                positions.push(grid.crossing([gx, gy, gz], 0));
            }
            if gy + 1 < sy && inside[i] != inside[i + sx] {
                plane.y_edges[i] = tag | positions.len() as u32;
                positions.push(grid.crossing([gx, gy, gz], 1));
            }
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
    let [sx, sy, _] = grid.size;
    for gy in 0..sy {
        let row = gy * sx;
        if lo.inside[row..row + sx] == hi.inside[row..row + sx] {
            continue;
        }
        for gx in 0..sx {
            let i = row + gx;
            if lo.inside[i] != hi.inside[i] {
                ids[i] = positions.len() as u32;
                positions.push(grid.crossing([gx, gy, gz], 2));
            }
        }
    }
}

/// The x range of cells in row `gy` that can be active: outside it all four sample rows
/// are constant and equal.
fn active_span(lo: &[u8], hi: &[u8], row: usize, sx: usize) -> Option<(usize, usize)> {
    let rows =
        [&lo[row..row + sx], &lo[row + sx..row + 2 * sx], &hi[row..row + sx], &hi[row + sx..row + 2 * sx]];
    let first = rows[0][0];
    let mut start = sx;
    let mut end = 0;
    for r in rows {
        if let Some(p) = r.iter().position(|&v| v != first) {
            start = start.min(p.saturating_sub(1));
            let q = r.iter().rposition(|&v| v != first).unwrap();
            end = end.max(q);
        }
    }
    (start < sx).then_some((start, end.min(sx - 2)))
}

fn emit_cells<T: Sample>(
    grid: &Grid<'_, T>,
    gz: usize,
    lo: &Plane,
    hi: &Plane,
    z_edges: &[u32],
    out: &mut SlabMesh,
    bottom_positions: &[[f32; 3]],
) {
    let [sx, sy, sz] = grid.size;
    for gy in 0..sy - 1 {
        let row = gy * sx;
        let Some((start, end)) = active_span(&lo.inside, &hi.inside, row, sx) else {
            continue;
        };
        for gx in start..=end {
            let i = row + gx;
            let config = (lo.inside[i]
                | lo.inside[i + 1] << 1
                | lo.inside[i + sx] << 2
                | lo.inside[i + sx + 1] << 3
                | hi.inside[i] << 4
                | hi.inside[i + 1] << 5
                | hi.inside[i + sx] << 6
                | hi.inside[i + sx + 1] << 7) as usize;
            if config == 0 || config == 255 {
                continue;
            }
            let (ambiguous, first_subcase) = CASES[config];
            let needs_values = ambiguous != 0 || SUBCASES[first_subcase as usize].0 != 0;
            let mut f = [0.0f64; 8];
            if needs_values {
                for (c, v) in f.iter_mut().enumerate() {
                    let [ox, oy, oz] = corner_offset(c);
                    *v = grid.value([gx + ox, gy + oy, gz + oz]);
                }
            }
            let subcase = first_subcase as usize
                + if ambiguous != 0 { pack_bits(face_bits(&f, ambiguous), ambiguous) } else { 0 };
            let (mask, first_variant) = SUBCASES[subcase];
            let pad_cell = grid.pad == 1
                && (gx == 0 || gy == 0 || gz == 0 || gx + 2 == sx || gy + 2 == sy || gz + 2 == sz);
            let variant = first_variant as usize
                + if mask != 0 && !pad_cell { pack_bits(interior_bits(&f, mask), mask) } else { 0 };
            let (first_triangle, triangle_count, first_interior, interior_count) = VARIANTS[variant];

            let edge_vertex = |e: u8| -> u32 {
                let e = e as usize;
                let k = e % 4;
                let (a, b) = (k & 1, k >> 1);
                match e / 4 {
                    0 => (if b == 0 { lo } else { hi }).x_edges[i + a * sx],
                    1 => (if b == 0 { lo } else { hi }).y_edges[i + a],
                    _ => z_edges[i + a + b * sx],
                }
            };
            debug_assert!(triangle_count as usize <= MAX_TRIANGLES);
            let mut interior = [0u32; MAX_INTERIOR];
            for k in 0..interior_count as usize {
                let (own, piece) = INTERIOR[first_interior as usize + k];
                let mean = |mask: u16| {
                    let mut sum = [0.0f64; 3];
                    for e in 0..12u8 {
                        if mask & (1 << e) != 0 {
                            let id = edge_vertex(e);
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
                interior[k] = out.positions.len() as u32;
                out.positions.push([0, 1, 2].map(|a| (0.5 * (p[a] + q[a])) as f32));
            }
            let vertex = |v: u8| if v < 12 { edge_vertex(v) } else { interior[(v - 12) as usize] };
            for t in &TRIANGLES[first_triangle as usize..first_triangle as usize + triangle_count as usize] {
                let [a, b, c] = t.map(vertex);
                out.triangles.push(if grid.flip { [a, c, b] } else { [a, b, c] });
            }
        }
    }
}
