//! Volumes read in windows of z-planes instead of whole, for volumes larger than memory:
//! `PlaneSource` says what the volume is (dimensions, sample type, geometry, rescale) and
//! reads any range of its planes on request.
//!
//! Sources so far: raw files (a fixed header, then the samples, any byte order) and
//! uncompressed NIfTI-1/2 files (`nifti.rs` opens them), read with positioned reads in
//! parallel parts; folders of raw, PNG or TIFF slices (`stack.rs`), each window's slices
//! decoded in parallel. A window's samples are exactly those the whole-volume reader would
//! hold for its planes, so a mesh made window by window is the mesh made in memory. Not
//! streamed yet: NRRD, MetaImage, compressed data, multi-page TIFF and DICOM series.

use super::raw::{open_checked, RawOptions};
use super::samples::{read_into, read_samples};
use super::slice_image::ImageSlices;
use super::slices::{select_slices, Candidates, StackInfo};
use super::stack::{open_raw_stack, RawSlices, StackOptions};
use super::{Endian, ReadError};
use crate::volume::{Geometry, Rescale, SampleType, Samples, Volume};
use std::io::{Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Opens a slice stack to be read in windows of slices (`PlaneSource`), with the checks of
/// `read_stack` but the memory limit; `None` for a multi-page TIFF file, whose pages are
/// read in order only.
///
/// # Errors
/// As `read_stack` for what it reads first (the slice list, the first image, the
/// spacing); a later slice's error comes when its window is read.
pub fn open_stack_planes(
    input: &Path,
    options: &StackOptions,
) -> Result<Option<(PlaneSource, StackInfo)>, ReadError> {
    if let Some(layout) = &options.raw {
        let spacing = options.spacing_mm.ok_or_else(|| ReadError::MissingSpacing {
            path: input.to_path_buf(),
            reason: "a raw slice stack has no header",
        })?;
        let (slices, dims, info) = open_raw_stack(input, layout, spacing, false)?;
        let geometry = Geometry::scaled(spacing);
        let planes = PlaneSource::of_raw_slices(input, slices, dims, layout.sample_type, geometry);
        return Ok(Some((planes, info)));
    }
    if input.is_file() {
        return Ok(None);
    }
    let slices = select_slices(input, Candidates::Images)?;
    let (slices, dims, spacing, info) =
        super::slice_image::open_image_stack(input, slices, options.spacing_mm, false)?;
    Ok(Some((PlaneSource::of_images(input, slices, dims, Geometry::scaled(spacing)), info)))
}

/// A volume whose planes are read on request.
#[derive(Debug)]
pub struct PlaneSource {
    path: PathBuf,
    dims: [usize; 3],
    sample_type: SampleType,
    geometry: Geometry,
    rescale: Rescale,
    kind: Kind,
}

/// Where the planes come from.
enum Kind {
    /// One file, the samples from `offset` on.
    File { file: std::fs::File, endian: Endian, offset: u64 },
    /// One raw file per plane.
    RawSlices(RawSlices),
    /// One PNG or TIFF image per plane.
    Images(ImageSlices),
}

impl std::fmt::Debug for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kind::File { .. } => "file",
            Kind::RawSlices(_) => "raw slices",
            Kind::Images(_) => "images",
        })
    }
}

/// Opens a raw file to be read in windows of planes: the same checks as `read_raw` (the
/// size must match the layout exactly), and no sample read yet.
///
/// # Errors
/// `OpenFile`/`ReadFile`, `RawSize`, `InvalidVolume`.
pub fn open_raw_planes(path: &Path, options: &RawOptions) -> Result<PlaneSource, ReadError> {
    let (file, geometry) = open_checked(path, options)?;
    let (dims, sample_type, endian, offset) =
        (options.dims, options.sample_type, options.endian, options.header_bytes);
    Ok(PlaneSource::new(path, file, dims, sample_type, endian, offset, geometry, Rescale::IDENTITY))
}

impl PlaneSource {
    /// A source of `dims` samples of `sample_type` in `endian` order from `offset` on in
    /// `file`, whose length the caller has checked.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        path: &Path,
        file: std::fs::File,
        dims: [usize; 3],
        sample_type: SampleType,
        endian: Endian,
        offset: u64,
        geometry: Geometry,
        rescale: Rescale,
    ) -> PlaneSource {
        let kind = Kind::File { file, endian, offset };
        PlaneSource { path: path.to_path_buf(), dims, sample_type, geometry, rescale, kind }
    }

    /// A source of one raw file per plane.
    pub(super) fn of_raw_slices(
        path: &Path,
        slices: RawSlices,
        dims: [usize; 3],
        sample_type: SampleType,
        geometry: Geometry,
    ) -> PlaneSource {
        let kind = Kind::RawSlices(slices);
        PlaneSource {
            path: path.to_path_buf(),
            dims,
            sample_type,
            geometry,
            rescale: Rescale::IDENTITY,
            kind,
        }
    }

    /// A source of one image per plane.
    pub(super) fn of_images(
        path: &Path,
        slices: ImageSlices,
        dims: [usize; 3],
        geometry: Geometry,
    ) -> PlaneSource {
        let sample_type = slices.sample_type();
        let kind = Kind::Images(slices);
        PlaneSource {
            path: path.to_path_buf(),
            dims,
            sample_type,
            geometry,
            rescale: Rescale::IDENTITY,
            kind,
        }
    }

    /// Samples per axis, `[x, y, z]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The stored sample type.
    pub fn sample_type(&self) -> SampleType {
        self.sample_type
    }

    /// Map from a fractional index to LPS patient coordinates in mm.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Map from stored samples to physical values.
    pub fn rescale(&self) -> Rescale {
        self.rescale
    }

    /// Bytes one plane of samples takes.
    pub fn plane_bytes(&self) -> u64 {
        let [x, y, _] = self.dims;
        (x * y * self.sample_type.width()) as u64
    }

    /// Bytes the whole volume's samples take.
    pub fn volume_bytes(&self) -> u64 {
        self.plane_bytes() * self.dims[2] as u64
    }

    /// The samples of planes `planes` (x fastest), with their stored range (as
    /// `Samples::stored_range` gives it; `None` when there is no number among them).
    ///
    /// # Errors
    /// `OutOfMemory` when the window's buffer cannot be had; `ReadFile` when a read fails
    /// or finds the file shorter than it was when opened.
    ///
    /// # Panics
    /// When `planes` is not within the volume's planes.
    pub fn read(&self, planes: Range<usize>) -> Result<(Samples, Option<(f64, f64)>), ReadError> {
        self.read_reusing(planes, None)
    }

    /// `read`, into the memory of `spare` (samples already used) where it fits.
    ///
    /// # Errors
    /// As `read`.
    pub fn read_reusing(
        &self,
        planes: Range<usize>,
        spare: Option<Samples>,
    ) -> Result<(Samples, Option<(f64, f64)>), ReadError> {
        assert!(planes.start <= planes.end && planes.end <= self.dims[2], "planes out of range");
        let [x, y, _] = self.dims;
        let count = x * y * planes.len();
        let (file, endian, offset) = match &self.kind {
            Kind::File { file, endian, offset } => (file, *endian, *offset),
            Kind::RawSlices(slices) => return slices.read(planes).map(ranged),
            Kind::Images(slices) => return slices.read(planes).map(ranged),
        };
        let offset = offset + planes.start as u64 * self.plane_bytes();
        let sample_type = self.sample_type;
        if let Some(read) = read_into(&self.path, file, (offset, count), sample_type, endian, spare)? {
            return Ok(read);
        }
        let read_error = |source| ReadError::ReadFile { path: self.path.clone(), source };
        let mut file = file;
        file.seek(SeekFrom::Start(offset)).map_err(read_error)?;
        let samples = read_samples(&mut file, count, sample_type, endian).map_err(read_error)?;
        if samples.len() < count {
            let found = (samples.len() * sample_type.width()) as u64;
            let expected = (count * sample_type.width()) as u64;
            return Err(ReadError::Truncated { path: self.path.clone(), expected, found });
        }
        Ok(ranged(samples))
    }

    /// Every plane read into one `Volume`: what the format's whole-volume reader gives.
    ///
    /// # Errors
    /// As `read`; `InvalidVolume` when the samples do not make a volume.
    pub fn into_volume(self) -> Result<Volume, ReadError> {
        let (samples, range) = self.read(0..self.dims[2])?;
        Volume::new(self.dims, samples, self.geometry, self.rescale)
            .map(|v| v.with_stored_range(range))
            .map_err(|source| ReadError::InvalidVolume { path: self.path, source })
    }
}

/// Samples with their stored range.
fn ranged(samples: Samples) -> (Samples, Option<(f64, f64)>) {
    let range = samples.stored_range();
    (samples, range)
}
