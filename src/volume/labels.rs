//! Label maps: the labels of an integer volume with each label's bounding box and voxel
//! count, and the indicator sub-volume of one label (1 inside the label, 0 elsewhere) over
//! that box grown by one sample.
//!
//! Meshing a label as the 0.5 isosurface of its indicator puts every surface vertex halfway
//! between a voxel of the label and one that is not, so two labels that touch share their
//! faces exactly and no value is ever interpolated across labels. Labels are the stored
//! sample values (integers, or floats that hold whole numbers); 0 is the background. This
//! module only reads samples: extraction is `mc33::extract_label`.

use super::{Error, Geometry, Rescale, Sample, Samples, Volume};
use rayon::prelude::*;
use std::collections::HashMap;
use std::ops::Range;

/// One label: its value, the inclusive index box of its voxels, and their count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LabelBox {
    /// The label value.
    pub label: i64,
    /// Smallest index of a voxel with this label, per axis.
    pub min: [usize; 3],
    /// Largest index of a voxel with this label, per axis.
    pub max: [usize; 3],
    /// Voxels with this label.
    pub voxels: u64,
}

impl LabelBox {
    fn new(label: i64, at: [usize; 3], run: usize) -> LabelBox {
        LabelBox { label, min: at, max: [at[0] + run - 1, at[1], at[2]], voxels: run as u64 }
    }

    fn merge(&mut self, other: &LabelBox) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(other.min[k]);
            self.max[k] = self.max[k].max(other.max[k]);
        }
        self.voxels += other.voxels;
    }
}

/// A sample as a label, or `None` when it is not a whole number.
trait AsLabel: Sample {
    fn as_label(self) -> Option<i64>;
}

macro_rules! integer_label {
    ($($t:ty),*) => {$(
        impl AsLabel for $t {
            #[inline(always)]
            fn as_label(self) -> Option<i64> {
                Some(self as i64)
            }
        }
    )*};
}
integer_label!(u8, i8, u16, i16, u32, i32);

macro_rules! float_label {
    ($($t:ty),*) => {$(
        impl AsLabel for $t {
            #[inline(always)]
            fn as_label(self) -> Option<i64> {
                let v = self as f64;
                (v.fract() == 0.0 && v.abs() < 9.0e15).then_some(v as i64)
            }
        }
    )*};
}
float_label!(f32, f64);

/// The boxes of one z plane, by runs of equal samples along x.
fn plane_boxes<T: AsLabel>(plane: &[T], nx: usize, z: usize) -> Result<HashMap<i64, LabelBox>, Error> {
    let mut boxes: HashMap<i64, LabelBox> = HashMap::new();
    for (y, row) in plane.chunks_exact(nx).enumerate() {
        let mut x = 0;
        while x < nx {
            let value = row[x];
            let start = x;
            x += 1;
            while x < nx && row[x] == value {
                x += 1;
            }
            let label = value.as_label().ok_or(Error::NotALabelMap { value: value.to_f64() })?;
            if label == 0 {
                continue;
            }
            let run = LabelBox::new(label, [start, y, z], x - start);
            boxes.entry(label).and_modify(|b| b.merge(&run)).or_insert(run);
        }
    }
    Ok(boxes)
}

fn boxes_of<T: AsLabel>(samples: &[T], dims: [usize; 3], first_plane: usize) -> Result<Vec<LabelBox>, Error> {
    let plane = dims[0] * dims[1];
    let per_plane: Vec<Result<HashMap<i64, LabelBox>, Error>> = samples
        .par_chunks(plane)
        .enumerate()
        .map(|(z, p)| plane_boxes(p, dims[0], first_plane + z))
        .collect();
    let mut all: HashMap<i64, LabelBox> = HashMap::new();
    for boxes in per_plane {
        for (label, b) in boxes? {
            all.entry(label).and_modify(|a| a.merge(&b)).or_insert(b);
        }
    }
    let mut list: Vec<LabelBox> = all.into_values().collect();
    list.sort_by_key(|b| b.label);
    Ok(list)
}

/// Every label other than 0, in increasing order, with its box and voxel count.
///
/// # Errors
/// `NotALabelMap` when a float sample is not a whole number.
///
/// # Cost
/// One pass over the samples, in parallel over z planes, with one map update per run of
/// equal samples along x.
pub fn label_boxes(volume: &Volume) -> Result<Vec<LabelBox>, Error> {
    window_label_boxes(volume.samples(), volume.dims(), 0)
}

/// `label_boxes` of a window of planes of a label map of `dims` samples: `samples` holds
/// whole planes from `first_plane` on (x fastest), and the boxes are in the whole map's
/// indices. `merge_label_boxes` joins the windows' boxes into the map's.
///
/// # Errors
/// As `label_boxes`.
pub fn window_label_boxes(
    samples: &Samples,
    dims: [usize; 3],
    first_plane: usize,
) -> Result<Vec<LabelBox>, Error> {
    match samples {
        Samples::U8(s) => boxes_of(s, dims, first_plane),
        Samples::I8(s) => boxes_of(s, dims, first_plane),
        Samples::U16(s) => boxes_of(s, dims, first_plane),
        Samples::I16(s) => boxes_of(s, dims, first_plane),
        Samples::U32(s) => boxes_of(s, dims, first_plane),
        Samples::I32(s) => boxes_of(s, dims, first_plane),
        Samples::F32(s) => boxes_of(s, dims, first_plane),
        Samples::F64(s) => boxes_of(s, dims, first_plane),
    }
}

/// Joins `more` (in increasing label order) into `boxes` (the same), in label order.
pub fn merge_label_boxes(boxes: &mut Vec<LabelBox>, more: &[LabelBox]) {
    let mut joined = Vec::with_capacity(boxes.len() + more.len());
    let (mut a, mut b) = (boxes.iter().peekable(), more.iter().peekable());
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(x), Some(y)) if x.label == y.label => {
                let mut m = **x;
                m.merge(y);
                a.next();
                b.next();
                m
            }
            (Some(x), Some(y)) if x.label < y.label => *a.next().expect("peeked"),
            (Some(_), Some(_)) | (None, Some(_)) => *b.next().expect("peeked"),
            (Some(_), None) => *a.next().expect("peeked"),
            (None, None) => break,
        };
        joined.push(next);
    }
    *boxes = joined;
}

/// The sub-volume `indicator` covers: the label's box grown by one sample on every side,
/// within the volume. Returns the first index and the dimensions.
pub fn indicator_region(volume: &Volume, label: &LabelBox) -> ([usize; 3], [usize; 3]) {
    region_of(volume.dims(), label)
}

/// `indicator_region` in a label map of `dims` samples.
pub fn region_of(dims: [usize; 3], label: &LabelBox) -> ([usize; 3], [usize; 3]) {
    let start = [0, 1, 2].map(|k| label.min[k].saturating_sub(1));
    let end = [0, 1, 2].map(|k| (label.max[k] + 2).min(dims[k]));
    // At least two samples per axis (the volume has them).
    let start = [0, 1, 2].map(|k| start[k].min(end[k].saturating_sub(2)));
    (start, [0, 1, 2].map(|k| end[k] - start[k]))
}

fn fill_indicator<T: AsLabel>(
    samples: &[T],
    dims: [usize; 3],
    label: i64,
    start: [usize; 3],
    size: [usize; 3],
) -> Vec<u8> {
    let mut out = vec![0u8; size.iter().product()];
    fill_into(samples, dims, label, start, size, &mut out);
    out
}

/// The indicator of `label` over the box of `size` samples from `start` in `samples` (of
/// `dims`) into `out`, in parallel over z planes.
fn fill_into<T: AsLabel>(
    samples: &[T],
    dims: [usize; 3],
    label: i64,
    start: [usize; 3],
    size: [usize; 3],
    out: &mut [u8],
) {
    out.par_chunks_mut(size[0] * size[1]).enumerate().for_each(|(dz, plane)| {
        let z = start[2] + dz;
        for (dy, row) in plane.chunks_exact_mut(size[0]).enumerate() {
            let from = super::linear_index(dims, [start[0], start[1] + dy, z]);
            for (o, &s) in row.iter_mut().zip(&samples[from..from + size[0]]) {
                *o = (s.as_label() == Some(label)) as u8;
            }
        }
    });
}

/// Appends to `out` the indicator of `label` (a box of a label map of `dims` samples) over
/// `indicator_region`'s planes `planes` (whole-map z indices, within the region), from
/// `samples`, the map's whole planes from `first_plane` on: one byte per sample of the
/// region's planes, as `indicator` gives them.
///
/// # Panics
/// When `samples` does not hold `planes`.
pub fn append_indicator_planes(
    samples: &Samples,
    dims: [usize; 3],
    first_plane: usize,
    label: &LabelBox,
    planes: Range<usize>,
    out: &mut Vec<u8>,
) {
    let (start, size) = region_of(dims, label);
    let at = out.len();
    let plane = size[0] * size[1];
    out.resize(at + plane * planes.len(), 0);
    let rows = &mut out[at..];
    // The window as a volume of its own planes, and the region's z in it.
    let window = [dims[0], dims[1], samples.len() / (dims[0] * dims[1])];
    let from = [start[0], start[1], planes.start - first_plane];
    let part = [size[0], size[1], planes.len()];
    match samples {
        Samples::U8(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::I8(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::U16(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::I16(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::U32(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::I32(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::F32(s) => fill_into(s, window, label.label, from, part, rows),
        Samples::F64(s) => fill_into(s, window, label.label, from, part, rows),
    }
}

/// The indicator of `label` over `indicator_region`: u8 samples, 1 for the label's voxels
/// and 0 elsewhere, in index units (spacing 1, origin at the region's first sample).
/// Returns it with the region's first index in the whole volume.
///
/// # Cost
/// One pass over the region, in parallel over z planes; one byte per sample of the region.
pub fn indicator(volume: &Volume, label: &LabelBox) -> (Volume, [usize; 3]) {
    let (start, size) = indicator_region(volume, label);
    let dims = volume.dims();
    let values = match volume.samples() {
        Samples::U8(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::I8(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::U16(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::I16(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::U32(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::I32(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::F32(s) => fill_indicator(s, dims, label.label, start, size),
        Samples::F64(s) => fill_indicator(s, dims, label.label, start, size),
    };
    let volume = Volume::new(size, Samples::U8(values), Geometry::scaled([1.0; 3]), Rescale::IDENTITY)
        .expect("a region of at least 2 samples per axis with unit spacing is a valid volume");
    (volume, start)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_and_counts_follow_the_voxels() {
        // 4x3x2: label 5 at (1..=2, 0, 0) and (3, 2, 1); label 7 at (0, 1, 1).
        let mut v = vec![0u16; 24];
        v[1] = 5;
        v[2] = 5;
        v[12 + 2 * 4 + 3] = 5;
        v[12 + 4] = 7;
        let volume =
            Volume::new([4, 3, 2], Samples::U16(v), Geometry::scaled([1.0; 3]), Rescale::IDENTITY).unwrap();
        let boxes = label_boxes(&volume).unwrap();
        assert_eq!(
            boxes,
            [
                LabelBox { label: 5, min: [1, 0, 0], max: [3, 2, 1], voxels: 3 },
                LabelBox { label: 7, min: [0, 1, 1], max: [0, 1, 1], voxels: 1 },
            ]
        );
        let (ind, start) = indicator(&volume, &boxes[1]);
        assert_eq!((start, ind.dims()), ([0, 0, 0], [2, 3, 2]));
        let ones: usize = match ind.samples() {
            Samples::U8(s) => s.iter().map(|&b| b as usize).sum(),
            _ => 0,
        };
        assert_eq!(ones, 1);
    }

    #[test]
    fn fractional_floats_are_not_labels() {
        let volume = Volume::new(
            [2, 2, 2],
            Samples::F32(vec![0.0, 1.0, 2.5, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Geometry::scaled([1.0; 3]),
            Rescale::IDENTITY,
        )
        .unwrap();
        assert!(matches!(label_boxes(&volume), Err(Error::NotALabelMap { value }) if value == 2.5));
    }

    #[test]
    fn boxes_of_windows_merge_into_the_whole_maps() {
        let dims = [7usize, 5, 9];
        let v: Vec<i16> = (0..dims.iter().product::<usize>())
            .map(|i| {
                let (x, y, z) = (i % 7, (i / 7) % 5, i / 35);
                [0, 3, -2, 0, 8][(x * 3 + y * 5 + z * z) % 5] * i16::from(x + z > 2)
            })
            .collect();
        let volume =
            Volume::new(dims, Samples::I16(v.clone()), Geometry::scaled([1.0; 3]), Rescale::IDENTITY)
                .unwrap();
        let whole = label_boxes(&volume).unwrap();
        assert_eq!(whole.iter().map(|b| b.label).collect::<Vec<_>>(), [-2, 3, 8]);
        for step in [1, 2, 4, 9] {
            let mut merged = Vec::new();
            for z in (0..9).step_by(step) {
                let end = (z + step).min(9);
                let window = Samples::I16(v[z * 35..end * 35].to_vec());
                merge_label_boxes(&mut merged, &window_label_boxes(&window, dims, z).unwrap());
            }
            assert_eq!(merged, whole, "windows of {step}");
        }
    }

    #[test]
    fn indicator_planes_appended_are_the_indicators() {
        let dims = [6usize, 4, 8];
        let v: Vec<u8> = (0..dims.iter().product::<usize>()).map(|i| ((i * 7) % 11 == 0) as u8 * 5).collect();
        let volume =
            Volume::new(dims, Samples::U8(v.clone()), Geometry::scaled([1.0; 3]), Rescale::IDENTITY).unwrap();
        let label = label_boxes(&volume).unwrap()[0];
        let (whole, start) = indicator(&volume, &label);
        let (first, size) = indicator_region(&volume, &label);
        assert_eq!(first, start);
        let Samples::U8(expected) = whole.samples() else { unreachable!() };
        let mut out = Vec::new();
        // The map in windows of 3 planes, the region's planes of each appended in turn.
        for z in (0..8).step_by(3) {
            let end = (z + 3).min(8);
            let planes = z.max(start[2])..end.min(start[2] + size[2]);
            if planes.is_empty() {
                continue;
            }
            let window = Samples::U8(v[z * 24..end * 24].to_vec());
            append_indicator_planes(&window, dims, z, &label, planes, &mut out);
        }
        assert_eq!(&out, expected);
    }
}
