//! Slice stacks: a folder (or a wildcard pattern such as `scan/slice_*.png`) of 2-D slices
//! that make one volume, either images (PNG, TIFF; decoded by `slice_image.rs`) or
//! headerless raw slices laid out as the caller says. Which files are slices and in which
//! order is `slices.rs`'s rule.
//!
//! Geometry: axis-aligned LPS, slice 0 at z = 0 and z growing with the number, the first
//! row of an image at y = 0; the spacing comes from the caller or, for TIFF, from the
//! resolution tags (see `slice_image.rs`). It does not read DICOM folders (`dicom/`), does
//! not sort by any header position, and does not resample.

use super::samples::read_samples;
use super::slices::{fill_slices, select_slices, Candidates, StackInfo};
use super::{open, Endian, ReadError, SampleType};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::path::{Path, PathBuf};

/// Layout of each file of a raw slice stack.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSliceLayout {
    /// Samples per slice, `[x, y]`.
    pub dims: [usize; 2],
    /// Sample type.
    pub sample_type: SampleType,
    /// Byte order.
    pub endian: Endian,
    /// Bytes to skip at the start of every slice file.
    pub header_bytes: u64,
}

/// Options for `read_stack`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StackOptions {
    /// Sample distance per axis in mm. Required for raw slices and PNG; for TIFF, when
    /// absent, taken from the resolution tags.
    pub spacing_mm: Option<[f64; 3]>,
    /// The files are headerless raw slices with this layout (else PNG or TIFF images).
    pub raw: Option<RawSliceLayout>,
}

/// Reads one raw slice file: exactly `header_bytes` plus one plane of samples.
fn read_raw_slice(path: &Path, layout: &RawSliceLayout) -> Result<Samples, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let mut file = open(path)?;
    let plane = layout.dims[0] * layout.dims[1];
    let expected = layout.header_bytes + (plane * layout.sample_type.width()) as u64;
    let found = file.metadata().map_err(read_error)?.len();
    if found != expected {
        return Err(ReadError::SliceSize {
            path: path.to_path_buf(),
            found: format!("{found} bytes"),
            expected: format!(
                "{expected} bytes ({}x{} {} samples after {} header bytes, as the given layout says)",
                layout.dims[0], layout.dims[1], layout.sample_type, layout.header_bytes
            ),
        });
    }
    std::io::copy(&mut std::io::Read::take(&mut file, layout.header_bytes), &mut std::io::sink())
        .map_err(read_error)?;
    let samples = read_samples(&mut file, plane, layout.sample_type, layout.endian).map_err(read_error)?;
    if samples.len() < plane {
        return Err(ReadError::Truncated {
            path: path.to_path_buf(),
            expected: expected - layout.header_bytes,
            found: (samples.len() * layout.sample_type.width()) as u64,
        });
    }
    Ok(samples)
}

/// The slices of a raw slice stack, to be read in any range (`RawSlices::read`).
pub(super) struct RawSlices {
    files: Vec<PathBuf>,
    layout: RawSliceLayout,
}

impl RawSlices {
    /// The samples of slices `planes`, read in parallel.
    pub(super) fn read(&self, planes: std::ops::Range<usize>) -> Result<Samples, ReadError> {
        let (start, files) = (planes.start, &self.files[planes]);
        let first = read_raw_slice(&files[0], &self.layout)?;
        fill_slices(first, files, &|k| read_raw_slice(&self.files[start + k], &self.layout))
    }
}

/// Opens a raw slice stack: the slices chosen and the layout checked, the memory limit too
/// when it is to be read `whole`; the slices, the volume's dimensions and what it is.
pub(super) fn open_raw_stack(
    input: &Path,
    layout: &RawSliceLayout,
    spacing_mm: [f64; 3],
    whole: bool,
) -> Result<(RawSlices, [usize; 3], StackInfo), ReadError> {
    let slices = select_slices(input, Candidates::Any)?;
    let dims = [layout.dims[0], layout.dims[1], slices.files.len()];
    Volume::check_layout(dims, &Geometry::scaled(spacing_mm))
        .map_err(|source| ReadError::InvalidVolume { path: input.to_path_buf(), source })?;
    if whole {
        super::samples::sample_bytes(input, &dims, layout.sample_type.width())?;
    }
    let info = StackInfo {
        kind: "raw",
        pattern: slices.pattern,
        slices: slices.files.len(),
        skipped: slices.skipped,
        spacing_source: "given".into(),
    };
    Ok((RawSlices { files: slices.files, layout: layout.clone() }, dims, info))
}

/// Reads a raw slice stack.
fn read_raw_stack(
    input: &Path,
    layout: &RawSliceLayout,
    spacing_mm: [f64; 3],
) -> Result<(Volume, StackInfo), ReadError> {
    let (slices, dims, info) = open_raw_stack(input, layout, spacing_mm, true)?;
    let samples = slices.read(0..dims[2])?;
    let volume = Volume::new(dims, samples, Geometry::scaled(spacing_mm), Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: input.to_path_buf(), source })?;
    Ok((volume, info))
}

/// Reads a slice stack: raw slices when `options.raw` is set, else PNG or TIFF images;
/// `input` may also be one multi-page TIFF file.
///
/// # Errors
/// `OpenFile`/`ReadFile`; `StackEmpty`; `StackAmbiguousOrder`; `SliceSize` naming the
/// first slice whose size or type differs from the first slice's; `MissingSpacing` when
/// neither the options nor the TIFF tags give it; `PngDecode`/`TiffDecode`/`UnsupportedImage` for an
/// image mcube cannot read; `InvalidVolume` for fewer than 2 slices.
///
/// # Cost
/// One pass over the files, decoded in parallel straight into the volume's buffer.
pub fn read_stack(input: &Path, options: &StackOptions) -> Result<(Volume, StackInfo), ReadError> {
    if let Some(layout) = &options.raw {
        let spacing = options.spacing_mm.ok_or_else(|| ReadError::MissingSpacing {
            path: input.to_path_buf(),
            reason: "a raw slice stack has no header",
        })?;
        return read_raw_stack(input, layout, spacing);
    }
    if input.is_file() {
        return super::slice_image::read_multipage_tiff(input, options.spacing_mm);
    }
    let slices = select_slices(input, Candidates::Images)?;
    super::slice_image::read_image_stack(input, slices, options.spacing_mm)
}
