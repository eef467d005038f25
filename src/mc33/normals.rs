//! Vertex normals from the scalar field: the negative gradient of the physical values,
//! which points from inside (above iso) to outside, like the triangles' winding.
//!
//! The gradient at each grid point is a central difference (one-sided at the border), in
//! physical units (the rescale slope included, so a negative slope flips it), mapped to
//! patient space at that grid point (J^-T g, J the columns x, y and z of the geometry; for
//! a per-slice geometry z is the local stacking direction and the derivative along it the
//! second-order difference for uneven steps). At a vertex the grid points' vectors are
//! interpolated trilinearly over its cell (on a grid edge, where MC33 puts every vertex but
//! the interior ones of tunnel cases, that is linear along the edge), then normalised. It
//! does not smooth or average over triangles.
//!
//! The samples are the whole volume's (`gradient_normals`) or, for a volume read in
//! windows of planes, the few planes around the vertices' window (`window_normals`): the
//! same arithmetic on the same samples, so the same normals to the bit.

use super::Space;
use crate::geom::{cross, dot, norm, unit_f32};
use crate::volume::{linear_index, Geometry, Rescale, Sample, Samples, Volume};
use std::ops::Range;

/// The field normals are taken from: the whole volume's shape and geometry, and its
/// physical value at a linear sample index.
struct Field<'a, F> {
    dims: [usize; 3],
    geometry: &'a Geometry,
    value: F,
}

fn solve_transpose(j: [[f64; 3]; 3], g: [f64; 3]) -> [f64; 3] {
    // Solve J^T x = g, with J's columns j[0], j[1], j[2]: rows of J^T are the columns.
    let [a, b, c] = j;
    // x = g0 (b x c) + g1 (c x a) + g2 (a x b), over det (Cramer's rule for J^T).
    let (bc, ca, ab) = (cross(b, c), cross(c, a), cross(a, b));
    let det = dot(a, bc);
    [0, 1, 2].map(|k| (g[0] * bc[k] + g[1] * ca[k] + g[2] * ab[k]) / det)
}

/// Outward direction (the negative gradient of `f`) at grid point `p`, in patient space
/// (`patient`) or index space. x and y: central differences (one-sided at the border). z on
/// a per-slice geometry: the second-order difference for uneven steps along the local
/// stacking direction, `(h-^2 f+ - h+^2 f- + (h+^2 - h-^2) f0) / (h+ h- (h+ + h-))`.
fn grid_outward<F: Fn(usize) -> f64>(field: &Field<'_, F>, p: [usize; 3], patient: bool) -> [f64; 3] {
    let (dims, f) = (field.dims, &field.value);
    let index = |q: [usize; 3]| linear_index(dims, q);
    let central = |axis: usize| {
        let (lo, hi) = (p[axis].saturating_sub(1), (p[axis] + 1).min(dims[axis] - 1));
        let (mut a, mut b) = (p, p);
        a[axis] = lo;
        b[axis] = hi;
        (f(index(b)) - f(index(a))) / (hi - lo) as f64
    };
    let (gx, gy) = (central(0), central(1));
    if !patient {
        return [-gx, -gy, -central(2)];
    }
    match field.geometry {
        Geometry::Affine { axes, .. } => solve_transpose(*axes, [-gx, -gy, -central(2)]),
        Geometry::Slices { axes, origins } => {
            let k = p[2];
            let at = |z: usize| f(index([p[0], p[1], z]));
            let step = |a: usize, b: usize| [0, 1, 2].map(|c| origins[b][c] - origins[a][c]);
            let (dir, along) = if k == 0 || k + 1 == origins.len() {
                let (a, b) = if k == 0 { (0, 1) } else { (k - 1, k) };
                let d = step(a, b);
                (d, (at(b) - at(a)) / norm(d))
            } else {
                let (dm, dp) = (step(k - 1, k), step(k, k + 1));
                let (hm, hp) = (norm(dm), norm(dp));
                let derivative = (hm * hm * at(k + 1) - hp * hp * at(k - 1) + (hp * hp - hm * hm) * at(k))
                    / (hp * hm * (hp + hm));
                ([0, 1, 2].map(|c| dm[c] / hm + dp[c] / hp), derivative)
            };
            let unit = {
                let l = norm(dir);
                dir.map(|c| c / l)
            };
            solve_transpose([axes[0], axes[1], unit], [-gx, -gy, -along])
        }
    }
}

fn normals_of<F: Fn(usize) -> f64 + Sync>(
    field: &Field<'_, F>,
    index_positions: &[[f32; 3]],
    patient: bool,
) -> Vec<[f32; 3]> {
    use rayon::prelude::*;
    let dims = field.dims;
    index_positions
        .par_iter()
        .map(|p| {
            let q = [0, 1, 2].map(|k| f64::from(p[k]).clamp(0.0, (dims[k] - 1) as f64));
            let base = [0, 1, 2].map(|k| (q[k].floor() as usize).min(dims[k].saturating_sub(2)));
            let frac = [0, 1, 2].map(|k| q[k] - base[k] as f64);
            let mut g = [0.0; 3];
            for corner in 0..8 {
                let off = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
                let w: f64 = (0..3).map(|k| if off[k] == 1 { frac[k] } else { 1.0 - frac[k] }).product();
                if w == 0.0 {
                    continue;
                }
                let corner_point = [base[0] + off[0], base[1] + off[1], base[2] + off[2]];
                let gp = grid_outward(field, corner_point, patient);
                for k in 0..3 {
                    g[k] += w * gp[k];
                }
            }
            unit_f32(g)
        })
        .collect()
}

fn normals_with<T: Sample>(
    volume: &Volume,
    samples: &[T],
    index_positions: &[[f32; 3]],
    patient: bool,
) -> Vec<[f32; 3]> {
    let slope = volume.rescale().slope;
    let value = |i: usize| samples[i].to_f64() * slope;
    let field = Field { dims: volume.dims(), geometry: volume.geometry(), value };
    normals_of(&field, index_positions, patient)
}

/// Unit outward normals at vertices given by their index-space positions (the vertices of
/// `extract` with `Space::Index`, in the same order as the patient-space extraction), in
/// `space` (patient mm, or index units).
///
/// # Cost
/// O(vertices), parallel: 8 central differences per vertex.
pub fn gradient_normals(volume: &Volume, index_positions: &[[f32; 3]], space: Space) -> Vec<[f32; 3]> {
    let patient = space == Space::Patient;
    match volume.samples() {
        Samples::U8(v) => normals_with(volume, v, index_positions, patient),
        Samples::I8(v) => normals_with(volume, v, index_positions, patient),
        Samples::U16(v) => normals_with(volume, v, index_positions, patient),
        Samples::I16(v) => normals_with(volume, v, index_positions, patient),
        Samples::U32(v) => normals_with(volume, v, index_positions, patient),
        Samples::I32(v) => normals_with(volume, v, index_positions, patient),
        Samples::F32(v) => normals_with(volume, v, index_positions, patient),
        Samples::F64(v) => normals_with(volume, v, index_positions, patient),
    }
}

/// Some consecutive planes of a volume read in windows: `samples` holds planes `planes`
/// (x fastest, as in a `Volume`).
#[derive(Clone, Copy)]
pub(crate) struct Planes<'a> {
    pub samples: &'a Samples,
    pub planes: &'a Range<usize>,
}

/// `gradient_normals` of vertices of a volume of `dims` samples with `geometry` and
/// `rescale` read in windows of planes: `parts` (of one sample type) hold the planes the
/// vertices need, one plane below and one above the planes their cells span (as far as
/// the volume goes).
///
/// # Panics
/// When the parts are of different sample types, or miss a plane a vertex needs.
pub(crate) fn window_normals(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    parts: &[Planes<'_>],
    index_positions: &[[f32; 3]],
    space: Space,
) -> Vec<[f32; 3]> {
    fn typed<T: Sample>(
        dims: [usize; 3],
        geometry: &Geometry,
        slope: f64,
        parts: &[Planes<'_>],
        index_positions: &[[f32; 3]],
        patient: bool,
    ) -> Vec<[f32; 3]> {
        let plane = dims[0] * dims[1];
        let parts: Vec<(&[T], usize, usize)> = parts
            .iter()
            .map(|p| {
                let samples = p.samples.as_slice_of::<T>().expect("the parts are of one sample type");
                assert_eq!(samples.len(), plane * p.planes.len(), "a part holds its planes");
                (samples, p.planes.start, p.planes.end)
            })
            .collect();
        let value = |i: usize| {
            let z = i / plane;
            let (samples, first, _) = parts
                .iter()
                .find(|&&(_, first, end)| (first..end).contains(&z))
                .expect("the parts hold every plane the vertices need");
            samples[i - first * plane].to_f64() * slope
        };
        normals_of(&Field { dims, geometry, value }, index_positions, patient)
    }
    let patient = space == Space::Patient;
    let slope = rescale.slope;
    let Some(first) = parts.first() else { return Vec::new() };
    match first.samples {
        Samples::U8(_) => typed::<u8>(dims, geometry, slope, parts, index_positions, patient),
        Samples::I8(_) => typed::<i8>(dims, geometry, slope, parts, index_positions, patient),
        Samples::U16(_) => typed::<u16>(dims, geometry, slope, parts, index_positions, patient),
        Samples::I16(_) => typed::<i16>(dims, geometry, slope, parts, index_positions, patient),
        Samples::U32(_) => typed::<u32>(dims, geometry, slope, parts, index_positions, patient),
        Samples::I32(_) => typed::<i32>(dims, geometry, slope, parts, index_positions, patient),
        Samples::F32(_) => typed::<f32>(dims, geometry, slope, parts, index_positions, patient),
        Samples::F64(_) => typed::<f64>(dims, geometry, slope, parts, index_positions, patient),
    }
}
