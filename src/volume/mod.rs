//! `Volume`: samples in their native type, their dimensions, the map from sample value to
//! physical value (rescale), and the geometry from a fractional index to patient space.
//!
//! This module validates what it is given and never touches a file; loaders in `io`
//! build volumes, and `mc33` reads them. It does not resample, reorient or convert samples.

mod geometry;
pub mod labels;

pub use geometry::Geometry;
/// Errors from building a volume.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An axis has fewer than two samples.
    #[error("dimensions {dims:?} have fewer than 2 samples on an axis; marching cubes needs at least 2x2x2")]
    TooFewSamples {
        /// The dimensions found.
        dims: [usize; 3],
    },
    /// The sample count does not match the dimensions.
    #[error("{found} samples do not fill dimensions {dims:?} (expected {expected})")]
    SampleCount {
        /// The dimensions.
        dims: [usize; 3],
        /// Samples the dimensions call for.
        expected: usize,
        /// Samples given.
        found: usize,
    },
    /// The geometry is degenerate or not finite.
    #[error("invalid geometry: {reason}")]
    InvalidGeometry {
        /// What is wrong, with the values found.
        reason: String,
    },
    /// A label map holds a sample that is not a whole number.
    #[error("a label map holds whole numbers, and this volume holds {value}")]
    NotALabelMap {
        /// The sample found.
        value: f64,
    },
    /// The rescale slope or intercept is not usable.
    #[error("rescale slope {slope} and intercept {intercept} must be finite and the slope non-zero")]
    InvalidRescale {
        /// Slope found.
        slope: f64,
        /// Intercept found.
        intercept: f64,
    },
}

/// A sample type a volume can hold natively.
pub trait Sample: Copy + PartialOrd + Send + Sync + 'static {
    /// The sample as f64 (exact for every type we hold).
    fn to_f64(self) -> f64;

    /// For integer types, the sample `t` such that `s > t` exactly when `s as f64 > iso`
    /// (so classification can compare in the native type); `None` for floats, or when no
    /// sample value can serve (`iso` below the type's range).
    fn threshold(iso: f64) -> Option<Self>;

    /// The value no sample is below (the type's minimum, or -inf): the start of a max.
    const LOWEST: Self;
    /// The value no sample is above (the type's maximum, or +inf): the start of a min.
    const HIGHEST: Self;
}

macro_rules! impl_integer_sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn threshold(iso: f64) -> Option<Self> {
                // For an integer s: s > iso exactly when s > floor(iso).
                let t = iso.floor();
                if t.is_nan() || t < <$t>::MIN as f64 {
                    None
                } else if t >= <$t>::MAX as f64 {
                    Some(<$t>::MAX)
                } else {
                    Some(t as $t)
                }
            }
            const LOWEST: Self = <$t>::MIN;
            const HIGHEST: Self = <$t>::MAX;
        }
    )*};
}
impl_integer_sample!(u8, i8, u16, i16, u32, i32);

macro_rules! impl_float_sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn threshold(_iso: f64) -> Option<Self> {
                None
            }
            const LOWEST: Self = <$t>::NEG_INFINITY;
            const HIGHEST: Self = <$t>::INFINITY;
        }
    )*};
}
impl_float_sample!(f32, f64);

/// The position of sample `[x, y, z]` in a buffer of `dims` samples, x fastest, then y,
/// then z (the order of `Samples`).
#[inline(always)]
pub fn linear_index(dims: [usize; 3], [x, y, z]: [usize; 3]) -> usize {
    (z * dims[1] + y) * dims[0] + x
}

/// The type of the stored samples: one per `Samples` variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SampleType {
    /// Unsigned 8-bit.
    U8,
    /// Signed 8-bit.
    I8,
    /// Unsigned 16-bit.
    U16,
    /// Signed 16-bit (most CT).
    I16,
    /// Unsigned 32-bit.
    U32,
    /// Signed 32-bit.
    I32,
    /// 32-bit float.
    F32,
    /// 64-bit float.
    F64,
}

impl SampleType {
    /// Every sample type, narrowest first.
    pub const ALL: [SampleType; 8] = [
        SampleType::U8,
        SampleType::I8,
        SampleType::U16,
        SampleType::I16,
        SampleType::U32,
        SampleType::I32,
        SampleType::F32,
        SampleType::F64,
    ];

    /// Bytes per sample.
    pub fn width(self) -> usize {
        match self {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::F64 => 8,
        }
    }

    /// The short name: "u8", "i16", "f32".
    pub fn name(self) -> &'static str {
        match self {
            SampleType::U8 => "u8",
            SampleType::I8 => "i8",
            SampleType::U16 => "u16",
            SampleType::I16 => "i16",
            SampleType::U32 => "u32",
            SampleType::I32 => "i32",
            SampleType::F32 => "f32",
            SampleType::F64 => "f64",
        }
    }

    /// What it is, in words ("signed 16-bit integer").
    pub fn describe(self) -> &'static str {
        match self {
            SampleType::U8 => "unsigned 8-bit integer",
            SampleType::I8 => "signed 8-bit integer",
            SampleType::U16 => "unsigned 16-bit integer",
            SampleType::I16 => "signed 16-bit integer (most CT)",
            SampleType::U32 => "unsigned 32-bit integer",
            SampleType::I32 => "signed 32-bit integer",
            SampleType::F32 => "32-bit float",
            SampleType::F64 => "64-bit float",
        }
    }
}

impl std::fmt::Display for SampleType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SampleType {
    type Err = String;

    /// Reads the short name (`name`), in any case.
    fn from_str(s: &str) -> Result<SampleType, String> {
        SampleType::ALL.into_iter().find(|t| t.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
            let names: Vec<&str> = SampleType::ALL.iter().map(|t| t.name()).collect();
            format!("expected one of {}, found {s:?}", names.join(", "))
        })
    }
}

/// The samples of a volume in the type the file stores, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Samples {
    /// Unsigned 8-bit.
    U8(Vec<u8>),
    /// Signed 8-bit.
    I8(Vec<i8>),
    /// Unsigned 16-bit.
    U16(Vec<u16>),
    /// Signed 16-bit (most CT).
    I16(Vec<i16>),
    /// Unsigned 32-bit.
    U32(Vec<u32>),
    /// Signed 32-bit.
    I32(Vec<i32>),
    /// 32-bit float.
    F32(Vec<f32>),
    /// 64-bit float.
    F64(Vec<f64>),
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            Samples::U8(v) => v.len(),
            Samples::I8(v) => v.len(),
            Samples::U16(v) => v.len(),
            Samples::I16(v) => v.len(),
            Samples::U32(v) => v.len(),
            Samples::I32(v) => v.len(),
            Samples::F32(v) => v.len(),
            Samples::F64(v) => v.len(),
        }
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The type of the samples.
    pub fn sample_type(&self) -> SampleType {
        match self {
            Samples::U8(_) => SampleType::U8,
            Samples::I8(_) => SampleType::I8,
            Samples::U16(_) => SampleType::U16,
            Samples::I16(_) => SampleType::I16,
            Samples::U32(_) => SampleType::U32,
            Samples::I32(_) => SampleType::I32,
            Samples::F32(_) => SampleType::F32,
            Samples::F64(_) => SampleType::F64,
        }
    }

    /// Bytes per sample.
    pub fn width(&self) -> usize {
        self.sample_type().width()
    }

    /// No samples, of `sample_type`.
    pub fn empty(sample_type: SampleType) -> Samples {
        match sample_type {
            SampleType::U8 => Samples::U8(Vec::new()),
            SampleType::I8 => Samples::I8(Vec::new()),
            SampleType::U16 => Samples::U16(Vec::new()),
            SampleType::I16 => Samples::I16(Vec::new()),
            SampleType::U32 => Samples::U32(Vec::new()),
            SampleType::I32 => Samples::I32(Vec::new()),
            SampleType::F32 => Samples::F32(Vec::new()),
            SampleType::F64 => Samples::F64(Vec::new()),
        }
    }

    /// Removes every sample, keeping the memory.
    pub fn clear(&mut self) {
        match self {
            Samples::U8(v) => v.clear(),
            Samples::I8(v) => v.clear(),
            Samples::U16(v) => v.clear(),
            Samples::I16(v) => v.clear(),
            Samples::U32(v) => v.clear(),
            Samples::I32(v) => v.clear(),
            Samples::F32(v) => v.clear(),
            Samples::F64(v) => v.clear(),
        }
    }

    /// Appends a copy of samples `range` of `other` when it holds the same sample type;
    /// returns whether it did.
    ///
    /// # Panics
    /// When `range` is not within `other`.
    pub fn extend_from(&mut self, other: &Samples, range: std::ops::Range<usize>) -> bool {
        match (self, other) {
            (Samples::U8(a), Samples::U8(b)) => a.extend_from_slice(&b[range]),
            (Samples::I8(a), Samples::I8(b)) => a.extend_from_slice(&b[range]),
            (Samples::U16(a), Samples::U16(b)) => a.extend_from_slice(&b[range]),
            (Samples::I16(a), Samples::I16(b)) => a.extend_from_slice(&b[range]),
            (Samples::U32(a), Samples::U32(b)) => a.extend_from_slice(&b[range]),
            (Samples::I32(a), Samples::I32(b)) => a.extend_from_slice(&b[range]),
            (Samples::F32(a), Samples::F32(b)) => a.extend_from_slice(&b[range]),
            (Samples::F64(a), Samples::F64(b)) => a.extend_from_slice(&b[range]),
            _ => return false,
        }
        true
    }

    /// The samples as a slice of `T`, when they are of that type.
    pub fn as_slice_of<T: Sample>(&self) -> Option<&[T]> {
        let any: &dyn std::any::Any = match self {
            Samples::U8(v) => v,
            Samples::I8(v) => v,
            Samples::U16(v) => v,
            Samples::I16(v) => v,
            Samples::U32(v) => v,
            Samples::I32(v) => v,
            Samples::F32(v) => v,
            Samples::F64(v) => v,
        };
        any.downcast_ref::<Vec<T>>().map(Vec::as_slice)
    }

    /// Appends `more` when it holds the same sample type; returns whether it did.
    pub fn append(&mut self, more: Samples) -> bool {
        match (self, more) {
            (Samples::U8(a), Samples::U8(b)) => a.extend(b),
            (Samples::I8(a), Samples::I8(b)) => a.extend(b),
            (Samples::U16(a), Samples::U16(b)) => a.extend(b),
            (Samples::I16(a), Samples::I16(b)) => a.extend(b),
            (Samples::U32(a), Samples::U32(b)) => a.extend(b),
            (Samples::I32(a), Samples::I32(b)) => a.extend(b),
            (Samples::F32(a), Samples::F32(b)) => a.extend(b),
            (Samples::F64(a), Samples::F64(b)) => a.extend(b),
            _ => return false,
        }
        true
    }
}

/// Linear map from a stored sample to its physical value: `value = stored * slope + intercept`
/// (DICOM RescaleSlope/Intercept, NIfTI scl_slope/scl_inter). The iso value is given in
/// physical units (Hounsfield units for CT).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    /// Multiplier; never zero.
    pub slope: f64,
    /// Offset added after the multiplication.
    pub intercept: f64,
}

impl Rescale {
    /// The identity map.
    pub const IDENTITY: Rescale = Rescale { slope: 1.0, intercept: 0.0 };

    /// Applies the map to a stored sample.
    #[inline(always)]
    pub fn apply(&self, stored: f64) -> f64 {
        stored * self.slope + self.intercept
    }
}

/// A scalar volume on a regular grid (or a stack of slices with their own origins).
#[derive(Clone, Debug)]
pub struct Volume {
    dims: [usize; 3],
    samples: Samples,
    geometry: Geometry,
    rescale: Rescale,
    /// `samples.stored_range()`, when the reader found it as it read the samples.
    known_range: Option<Option<(f64, f64)>>,
}

impl Volume {
    /// Builds a volume after checking that it can be meshed.
    ///
    /// # Errors
    /// Fewer than 2 samples on an axis, a sample count that does not match `dims`, a
    /// geometry that is not finite or is degenerate, or a slope that is zero or not finite.
    ///
    /// # Example
    /// ```
    /// use mcube::volume::{Geometry, Rescale, Samples, Volume};
    /// let v = Volume::new([2, 2, 2], Samples::U8(vec![0; 8]), Geometry::scaled([1.0, 1.0, 2.0]), Rescale::IDENTITY)?;
    /// assert_eq!(v.spacing_mm(), [1.0, 1.0, 2.0]);
    /// # Ok::<(), mcube::volume::Error>(())
    /// ```
    pub fn new(
        dims: [usize; 3],
        samples: Samples,
        geometry: Geometry,
        rescale: Rescale,
    ) -> Result<Volume, Error> {
        Volume::check_layout(dims, &geometry)?;
        let expected =
            dims[0].checked_mul(dims[1]).and_then(|p| p.checked_mul(dims[2])).unwrap_or(usize::MAX);
        if samples.len() != expected {
            return Err(Error::SampleCount { dims, expected, found: samples.len() });
        }
        if !(rescale.slope.is_finite() && rescale.intercept.is_finite()) || rescale.slope == 0.0 {
            return Err(Error::InvalidRescale { slope: rescale.slope, intercept: rescale.intercept });
        }
        Ok(Volume { dims, samples, geometry, rescale, known_range: None })
    }

    /// The volume with the stored range of its samples already known: a reader that
    /// folded the samples' parts as it read them (`part_range`, `joined_range`) hands on
    /// what `Samples::stored_range` would find, so `value_range` does not read the samples
    /// again.
    pub(crate) fn with_stored_range(mut self, range: Option<(f64, f64)>) -> Volume {
        debug_assert_eq!(range, self.samples.stored_range());
        self.known_range = Some(range);
        self
    }

    /// Checks dimensions and geometry alone, so a reader can reject a file before it
    /// allocates its samples.
    ///
    /// # Errors
    /// As `new`, for the dimensions and the geometry.
    pub fn check_layout(dims: [usize; 3], geometry: &Geometry) -> Result<(), Error> {
        if dims.iter().any(|&d| d < 2) {
            return Err(Error::TooFewSamples { dims });
        }
        geometry.validate(dims)
    }

    /// Samples per axis, `[x, y, z]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The stored samples, x fastest.
    pub fn samples(&self) -> &Samples {
        &self.samples
    }

    /// Map from stored samples to physical values.
    pub fn rescale(&self) -> Rescale {
        self.rescale
    }

    /// Map from a fractional index to LPS patient coordinates in mm.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Distance between neighbouring samples along x, y and z in mm (z: the mean step).
    pub fn spacing_mm(&self) -> [f64; 3] {
        self.geometry.spacing_mm()
    }

    /// Linear index of sample `[x, y, z]`.
    #[inline(always)]
    pub fn index(&self, p: [usize; 3]) -> usize {
        linear_index(self.dims, p)
    }

    /// Smallest and largest physical value (NaN samples ignored); `None` when all are NaN.
    ///
    /// # Cost
    /// One pass over the samples, in parallel, unless the reader found the range as it
    /// read them.
    pub fn value_range(&self) -> Option<(f64, f64)> {
        let (lo, hi) = self.known_range.unwrap_or_else(|| self.samples.stored_range())?;
        let (a, b) = (self.rescale.apply(lo), self.rescale.apply(hi));
        Some((a.min(b), a.max(b)))
    }
}

impl Samples {
    /// How many samples are NaN (none for integer samples).
    ///
    /// # Cost
    /// One parallel pass over float samples; nothing for integers.
    pub fn nan_count(&self) -> usize {
        use rayon::prelude::*;
        match self {
            Samples::F32(v) => v.par_chunks(1 << 16).map(|c| c.iter().filter(|x| x.is_nan()).count()).sum(),
            Samples::F64(v) => v.par_chunks(1 << 16).map(|c| c.iter().filter(|x| x.is_nan()).count()).sum(),
            _ => 0,
        }
    }

    /// Smallest and largest stored value (NaN samples ignored); `None` when all are NaN
    /// or there are no samples.
    ///
    /// # Cost
    /// One pass over the samples, in parallel.
    pub fn stored_range(&self) -> Option<(f64, f64)> {
        fn range<T: Sample>(v: &[T]) -> Option<(f64, f64)> {
            use rayon::prelude::*;
            let parts: Vec<(T, T)> = v.par_chunks(RANGE_PART).map(part_range).collect();
            joined_range(&parts)
        }
        match self {
            Samples::U8(v) => range(v),
            Samples::I8(v) => range(v),
            Samples::U16(v) => range(v),
            Samples::I16(v) => range(v),
            Samples::U32(v) => range(v),
            Samples::I32(v) => range(v),
            Samples::F32(v) => range(v),
            Samples::F64(v) => range(v),
        }
    }
}

/// Samples in each part of the value-range fold. The fold keeps the first of equal
/// extremes (-0.0 before 0.0) lane by lane, so its answer depends on where the parts
/// start: a reader that folds parts of this size from the first sample, joined in order,
/// finds exactly what `Samples::stored_range` finds.
pub(crate) const RANGE_PART: usize = 1 << 18;

/// The smallest and largest number in one part of the value-range fold (`RANGE_PART`
/// samples, fewer for the last), `(HIGHEST, LOWEST)` when it has none.
pub(crate) fn part_range<T: Sample>(part: &[T]) -> (T, T) {
    chunk_range(part)
}

/// The stored range of all samples from the ranges of their parts, in order; `None` when
/// there was no number.
pub(crate) fn joined_range<T: Sample>(parts: &[(T, T)]) -> Option<(f64, f64)> {
    let (lo, hi) = parts.iter().fold((T::HIGHEST, T::LOWEST), |a, b| (lesser(a.0, b.0), greater(a.1, b.1)));
    // Both bounds start at the other end of the range and NaN never replaces one, so
    // lo > hi exactly when there was no number.
    (lo <= hi).then(|| (lo.to_f64(), hi.to_f64()))
}

/// Lanes of the min/max fold: 64 bytes of i16, so the compiler keeps them in vector
/// registers (two SSE2 registers per bound, one with AVX2).
const LANES: usize = 32;

/// `b` when it is below `a`, else `a`: a NaN `b` never wins, so a fold started from
/// `T::HIGHEST` skips NaN. The select form is what the compiler turns into `pmin`/`minps`.
#[inline(always)]
fn lesser<T: Sample>(a: T, b: T) -> T {
    if b < a {
        b
    } else {
        a
    }
}

/// `b` when it is above `a`, else `a` (NaN never wins).
#[inline(always)]
fn greater<T: Sample>(a: T, b: T) -> T {
    if b > a {
        b
    } else {
        a
    }
}

/// Smallest and largest number in `chunk` (`(HIGHEST, LOWEST)` when it has none), folded
/// in `LANES` independent lanes so the loop vectorises: about a tenth of the instructions
/// of a scalar fold on i16.
fn chunk_range<T: Sample>(chunk: &[T]) -> (T, T) {
    let mut lo = [T::HIGHEST; LANES];
    let mut hi = [T::LOWEST; LANES];
    let mut blocks = chunk.chunks_exact(LANES);
    for block in &mut blocks {
        for i in 0..LANES {
            lo[i] = lesser(lo[i], block[i]);
            hi[i] = greater(hi[i], block[i]);
        }
    }
    let (mut l, mut h) = (T::HIGHEST, T::LOWEST);
    for &s in blocks.remainder() {
        l = lesser(l, s);
        h = greater(h, s);
    }
    for i in 0..LANES {
        l = lesser(l, lo[i]);
        h = greater(h, hi[i]);
    }
    (l, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn volume(dims: [usize; 3], n: usize) -> Result<Volume, Error> {
        Volume::new(dims, Samples::I16(vec![0; n]), Geometry::scaled([1.0; 3]), Rescale::IDENTITY)
    }

    #[test]
    fn rejects_thin_and_mismatched_volumes() {
        assert!(matches!(volume([1, 4, 4], 16), Err(Error::TooFewSamples { .. })));
        assert!(matches!(volume([2, 2, 2], 7), Err(Error::SampleCount { expected: 8, found: 7, .. })));
        assert!(volume([2, 2, 2], 8).is_ok());
    }

    #[test]
    fn rejects_unusable_rescale() {
        let r = Volume::new(
            [2; 3],
            Samples::U8(vec![0; 8]),
            Geometry::scaled([1.0; 3]),
            Rescale { slope: 0.0, intercept: 0.0 },
        );
        assert!(matches!(r, Err(Error::InvalidRescale { .. })));
    }

    #[test]
    fn value_range_applies_rescale() {
        let v = Volume::new(
            [2; 3],
            Samples::U16(vec![0, 1, 2, 3, 4, 5, 6, 4000]),
            Geometry::scaled([1.0; 3]),
            Rescale { slope: 1.0, intercept: -1024.0 },
        )
        .unwrap();
        assert_eq!(v.value_range(), Some((-1024.0, 2976.0)));
        let neg = Volume::new(
            [2; 3],
            Samples::U8(vec![0, 1, 2, 3, 4, 5, 6, 10]),
            Geometry::scaled([1.0; 3]),
            Rescale { slope: -2.0, intercept: 0.0 },
        )
        .unwrap();
        assert_eq!(neg.value_range(), Some((-20.0, 0.0)));
    }

    #[test]
    fn stored_range_is_the_fold_over_the_numbers() {
        // Lengths around the lane width and the parallel chunk, extremes in every
        // position, NaN and infinities in float data.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for n in [0, 1, 2, 31, 32, 33, 95, 1000, (1 << 18) + 7] {
            let v: Vec<i16> = (0..n).map(|_| next() as i16).collect();
            let want = v.iter().map(|&s| s as f64).fold(None, |r: Option<(f64, f64)>, s| {
                Some(r.map_or((s, s), |(lo, hi)| (lo.min(s), hi.max(s))))
            });
            assert_eq!(Samples::I16(v.clone()).stored_range(), want, "{n}");
            let u: Vec<u16> = v.iter().map(|&s| s as u16).collect();
            let want = u.iter().map(|&s| s as f64).fold(None, |r: Option<(f64, f64)>, s| {
                Some(r.map_or((s, s), |(lo, hi)| (lo.min(s), hi.max(s))))
            });
            assert_eq!(Samples::U16(u).stored_range(), want, "{n}");
        }
        let mut f = vec![f32::NAN; 70];
        assert_eq!(Samples::F32(f.clone()).stored_range(), None);
        f[33] = 2.5;
        assert_eq!(Samples::F32(f.clone()).stored_range(), Some((2.5, 2.5)));
        f[0] = -1.0;
        f[69] = f32::INFINITY;
        assert_eq!(Samples::F32(f.clone()).stored_range(), Some((-1.0, f64::INFINITY)));
        assert_eq!(
            Samples::F64(vec![f64::NEG_INFINITY; 3]).stored_range(),
            Some((f64::NEG_INFINITY, f64::NEG_INFINITY))
        );
        assert_eq!(Samples::U8(vec![255, 0, 7]).stored_range(), Some((0.0, 255.0)));
        assert_eq!(
            Samples::I32(vec![i32::MIN, i32::MAX]).stored_range(),
            Some((i32::MIN as f64, i32::MAX as f64))
        );
    }

    #[test]
    fn integer_thresholds_agree_with_float_comparison() {
        for iso in [-40000.5, -32768.0, -1.5, -1.0, 0.0, 0.25, 299.999, 300.0, 32767.0, 1e9] {
            for s in [i16::MIN, -2, -1, 0, 1, 299, 300, 301, i16::MAX] {
                let native = i16::threshold(iso).map(|t| s > t);
                if let Some(inside) = native {
                    assert_eq!(inside, f64::from(s) > iso, "{s} > {iso}");
                }
            }
            for s in [0u8, 1, 254, 255] {
                if let Some(t) = u8::threshold(iso) {
                    assert_eq!(s > t, f64::from(s) > iso, "{s} > {iso}");
                }
            }
        }
        assert_eq!(i16::threshold(-40000.0), None);
    }

    #[test]
    fn errors_are_send_sync_static() {
        fn check<T: Send + Sync + 'static>() {}
        check::<Error>();
    }
}
