//! Volumes read in windows of z-planes instead of whole, for volumes larger than memory:
//! `PlaneSource` says what the volume is (dimensions, sample type, geometry, rescale) and
//! reads any range of its planes on request.
//!
//! Sources so far: raw files (a fixed header, then the samples, any byte order), read
//! with positioned reads in parallel parts. A window's samples are exactly those the
//! whole-volume reader would hold for its planes, so a mesh made window by window is the
//! mesh made in memory. Not streamed yet: the formats with headers (NIfTI, NRRD,
//! MetaImage), compressed data, slice stacks and DICOM series.

use super::raw::{open_checked, RawOptions};
use super::samples::{read_at, read_samples};
use super::ReadError;
use crate::volume::{Geometry, Rescale, SampleType, Samples};
use std::io::{Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A volume whose planes are read on request.
#[derive(Debug)]
pub struct PlaneSource {
    path: PathBuf,
    file: std::fs::File,
    layout: RawOptions,
    geometry: Geometry,
}

/// Opens a raw file to be read in windows of planes: the same checks as `read_raw` (the
/// size must match the layout exactly), and no sample read yet.
///
/// # Errors
/// `OpenFile`/`ReadFile`, `RawSize`, `InvalidVolume`.
pub fn open_raw_planes(path: &Path, options: &RawOptions) -> Result<PlaneSource, ReadError> {
    let (file, geometry) = open_checked(path, options)?;
    Ok(PlaneSource { path: path.to_path_buf(), file, layout: options.clone(), geometry })
}

impl PlaneSource {
    /// Samples per axis, `[x, y, z]`.
    pub fn dims(&self) -> [usize; 3] {
        self.layout.dims
    }

    /// The stored sample type.
    pub fn sample_type(&self) -> SampleType {
        self.layout.sample_type
    }

    /// Map from a fractional index to LPS patient coordinates in mm.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Map from stored samples to physical values.
    pub fn rescale(&self) -> Rescale {
        Rescale::IDENTITY
    }

    /// Bytes one plane of samples takes.
    pub fn plane_bytes(&self) -> u64 {
        let [x, y, _] = self.layout.dims;
        (x * y * self.layout.sample_type.width()) as u64
    }

    /// Bytes the whole volume's samples take.
    pub fn volume_bytes(&self) -> u64 {
        self.plane_bytes() * self.layout.dims[2] as u64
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
        assert!(planes.start <= planes.end && planes.end <= self.layout.dims[2], "planes out of range");
        let [x, y, _] = self.layout.dims;
        let count = x * y * planes.len();
        let offset = self.layout.header_bytes + planes.start as u64 * self.plane_bytes();
        let (sample_type, endian) = (self.layout.sample_type, self.layout.endian);
        if let Some(read) = read_at(&self.path, &self.file, offset, count, sample_type, endian)? {
            return Ok(read);
        }
        let read_error = |source| ReadError::ReadFile { path: self.path.clone(), source };
        let mut file = &self.file;
        file.seek(SeekFrom::Start(offset)).map_err(read_error)?;
        let samples = read_samples(&mut file, count, sample_type, endian).map_err(read_error)?;
        if samples.len() < count {
            let found = (samples.len() * sample_type.width()) as u64;
            let expected = (count * sample_type.width()) as u64;
            return Err(ReadError::Truncated { path: self.path.clone(), expected, found });
        }
        let range = samples.stored_range();
        Ok((samples, range))
    }
}
