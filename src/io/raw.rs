//! Raw volumes: samples with no header (or a fixed-size header to skip), x fastest, laid
//! out as the caller says (dimensions, sample type, byte order, spacing).
//!
//! The file size must match the layout exactly: a mismatch is an error that says what
//! size was expected, never a silent misread. The geometry is axis-aligned LPS with the
//! origin at the first sample.

use super::samples::{read_at, read_samples, sample_bytes, Endian};
use super::{open, RawFit, ReadError};
use crate::volume::{Geometry, Rescale, SampleType, Volume};
use std::io::{Seek, SeekFrom};
use std::path::Path;

/// Layout of a raw volume.
#[derive(Clone, Debug, PartialEq)]
pub struct RawOptions {
    /// Samples per axis, `[x, y, z]`.
    pub dims: [usize; 3],
    /// Sample type.
    pub sample_type: SampleType,
    /// Byte order.
    pub endian: Endian,
    /// Sample distance per axis in mm.
    pub spacing_mm: [f64; 3],
    /// Bytes to skip before the first sample.
    pub header_bytes: u64,
}

/// A plausible layout for a raw file of `found` bytes: more or fewer slices of the same
/// size, or a header before the samples.
fn size_fit(options: &RawOptions, found: u64) -> Option<RawFit> {
    let [x, y, _] = options.dims;
    let plane = (x * y * options.sample_type.width()) as u64;
    let body = found.saturating_sub(options.header_bytes);
    if plane > 0 && body % plane == 0 && body > 0 {
        return Some(RawFit::Dims([x, y, (body / plane) as usize]));
    }
    let extra = found as i64 - (options.header_bytes + plane * options.dims[2] as u64) as i64;
    (extra > 0).then(|| RawFit::HeaderBytes(extra as u64 + options.header_bytes))
}

/// Reads a raw volume.
///
/// # Errors
/// `OpenFile`/`ReadFile`, `RawSize` when the file size does not match the layout exactly,
/// `TooLarge`, `OverMemoryLimit`, and `InvalidVolume` for unusable dimensions or spacing.
pub fn read_raw(path: &Path, options: &RawOptions) -> Result<Volume, ReadError> {
    let expected_samples = sample_bytes(path, &options.dims, options.sample_type.width())?;
    let (mut file, geometry) = open_checked(path, options)?;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let count = options.dims.iter().product();
    let invalid = |source| ReadError::InvalidVolume { path: path.to_path_buf(), source };
    // The size matched, so every sample is in the file: read them in parallel.
    if let Some((samples, range)) =
        read_at(path, &file, options.header_bytes, count, options.sample_type, options.endian)?
    {
        return Ok(Volume::new(options.dims, samples, geometry, Rescale::IDENTITY)
            .map_err(invalid)?
            .with_stored_range(range));
    }
    file.seek(SeekFrom::Start(options.header_bytes)).map_err(read_error)?;
    let samples = read_samples(&mut file, count, options.sample_type, options.endian).map_err(read_error)?;
    if samples.len() < count {
        let found = (samples.len() * options.sample_type.width()) as u64;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: expected_samples, found });
    }
    Volume::new(options.dims, samples, geometry, Rescale::IDENTITY).map_err(invalid)
}

/// Opens a raw file whose size matches `options` exactly and whose layout makes a volume,
/// without reading a sample; the file and the volume's geometry.
///
/// # Errors
/// `OpenFile`/`ReadFile`, `RawSize`, `InvalidVolume`.
pub(super) fn open_checked(
    path: &Path,
    options: &RawOptions,
) -> Result<(std::fs::File, Geometry), ReadError> {
    let file = open(path)?;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let found = file.metadata().map_err(read_error)?.len();
    let samples = options
        .dims
        .iter()
        .try_fold(options.sample_type.width() as u64, |acc, &d| acc.checked_mul(d as u64))
        .unwrap_or(u64::MAX);
    let expected = options.header_bytes.saturating_add(samples);
    if found != expected {
        return Err(ReadError::RawSize {
            path: path.to_path_buf(),
            expected,
            found,
            dims: options.dims,
            dtype: options.sample_type,
            header_bytes: options.header_bytes,
            fits: size_fit(options, found),
        });
    }
    let geometry = Geometry::scaled(options.spacing_mm);
    // Check dimensions and geometry before reading a possibly large file.
    Volume::check_layout(options.dims, &geometry)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })?;
    Ok((file, geometry))
}
