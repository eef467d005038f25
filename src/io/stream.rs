//! Volumes read in windows of z-planes instead of whole, for volumes larger than memory:
//! `PlaneSource` says what the volume is (dimensions, sample type, geometry, rescale) and
//! reads any range of its planes on request.
//!
//! Sources: uncompressed samples in one file (raw files, `.nii`, NRRD and MetaImage data;
//! their readers open them), read with positioned reads in parallel parts; folders of raw,
//! PNG or TIFF slices (`stack.rs`), each window's slices decoded in parallel; and sources
//! read in order only (`Stream`): compressed data (`.nii.gz`, gzip NRRD, zlib MetaImage)
//! and data split over several files (`Part`s, each opened when the reading reaches it and
//! checked at its end), and the pages of a multi-page TIFF file. A source read in order
//! keeps the last plane it read, since consecutive windows share one. A window's samples
//! are exactly those the whole-volume reader would hold for its planes, so a mesh made
//! window by window is the mesh made in memory. A DICOM series reads its own windows
//! (`Planes`, in `dicom`).

use super::raw::{open_checked, RawOptions};
use super::samples::{
    finish_compressed, read_into, read_more, read_samples, split_share, DataFiles, SampleLayout,
};
use super::slice_image::{ImageSlices, TiffPages};
use super::slices::{select_slices, Candidates, StackInfo};
use super::stack::{open_raw_stack, RawSlices, StackOptions};
use super::{Endian, ReadError};
use crate::volume::{Geometry, Rescale, SampleType, Samples, Volume};
use std::collections::VecDeque;
use std::io::{BufRead, Read, Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Opens a slice stack to be read in windows of slices (`PlaneSource`), with the checks of
/// `read_stack` but the memory limit; a multi-page TIFF file's pages are counted first,
/// and read in order.
///
/// # Errors
/// As `read_stack` for what it reads first (the slice list, the first image, the
/// spacing); a later slice's error comes when its window is read.
pub fn open_stack_planes(
    input: &Path,
    options: &StackOptions,
) -> Result<(PlaneSource, StackInfo), ReadError> {
    if let Some(layout) = &options.raw {
        let spacing = options.spacing_mm.ok_or_else(|| ReadError::MissingSpacing {
            path: input.to_path_buf(),
            reason: "a raw slice stack has no header",
        })?;
        let (slices, dims, info) = open_raw_stack(input, layout, spacing, false)?;
        let geometry = Geometry::scaled(spacing);
        let planes = PlaneSource::of_raw_slices(input, slices, dims, layout.sample_type, geometry);
        return Ok((planes, info));
    }
    if input.is_file() {
        let (pages, dims, spacing, info) =
            super::slice_image::open_multipage_tiff(input, options.spacing_mm)?;
        let (sample_type, geometry) = (pages.sample_type(), Geometry::scaled(spacing));
        let planes = PlaneSource::of_stream(
            input,
            Box::new(pages),
            None,
            dims,
            sample_type,
            geometry,
            Rescale::IDENTITY,
        );
        return Ok((planes, info));
    }
    let slices = select_slices(input, Candidates::Images)?;
    let (slices, dims, spacing, info) =
        super::slice_image::open_image_stack(input, slices, options.spacing_mm, false)?;
    Ok((PlaneSource::of_images(input, slices, dims, Geometry::scaled(spacing)), info))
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
    /// Streams that are read in order only (compressed data, several data files, the
    /// pages of a multi-page TIFF).
    InOrder(Mutex<InOrder>),
    /// A source that reads any range of planes itself (a DICOM series).
    Planes(Box<dyn Planes>),
}

/// A source that reads any range of its planes itself.
pub(crate) trait Planes: Send + Sync {
    /// The samples of planes `planes`, x fastest.
    fn read(&self, planes: Range<usize>) -> Result<Samples, ReadError>;
}

/// One stream of a volume's samples that is read in order: opened when the reading
/// reaches it, and checked at its end (a compressed stream's checksum and length).
pub(super) struct Part {
    /// The file the stream is in, for messages.
    pub path: PathBuf,
    /// Samples the stream holds.
    pub samples: usize,
    /// Opens the stream, positioned at its first sample.
    pub open: Box<dyn FnOnce() -> Result<Box<dyn Read + Send>, ReadError> + Send>,
    /// Checks what follows the stream's last sample.
    pub finish: Finish,
}

/// Checks what follows a part's last sample, given its stream there.
pub(super) type Finish = Box<dyn FnOnce(&mut dyn Read) -> Result<(), ReadError> + Send>;

/// Opens one data file's stream at its first sample: (the file, the file opened and
/// buffered, its length in bytes).
pub(super) type OpenPart =
    dyn Fn(&Path, Box<dyn BufRead + Send>, u64) -> Result<Box<dyn Read + Send>, ReadError> + Send + Sync;

impl Part {
    /// A part of `samples` samples of `width` bytes that `open` opens; a `compressed`
    /// stream must end after them (`finish_compressed`: its checksum, nothing more).
    pub(super) fn new(
        path: &Path,
        samples: usize,
        width: usize,
        compressed: bool,
        open: impl FnOnce() -> Result<Box<dyn Read + Send>, ReadError> + Send + 'static,
    ) -> Part {
        let file = path.to_path_buf();
        let bytes = (samples * width) as u64;
        let finish = move |rest: &mut dyn Read| match compressed {
            true => finish_compressed(&file, rest, bytes),
            false => Ok(()),
        };
        Part { path: path.to_path_buf(), samples, open: Box::new(open), finish: Box::new(finish) }
    }

    /// The part of `samples` samples of `width` bytes (`compressed` or not, as `new`)
    /// that follows a header in its own file, where `header` has read to: the file is
    /// opened again there when the reading reaches it, and `open` opens the stream of
    /// samples on it (skips, decompression).
    ///
    /// # Errors
    /// `ReadFile` when the header's position cannot be had.
    pub(super) fn after_header(
        path: &Path,
        header: &mut std::io::BufReader<std::fs::File>,
        samples: usize,
        width: usize,
        compressed: bool,
        open: impl FnOnce(&Path, Box<dyn BufRead + Send>) -> Result<Box<dyn Read + Send>, ReadError>
            + Send
            + 'static,
    ) -> Result<Part, ReadError> {
        let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
        let at = header.stream_position().map_err(read_error)?;
        let file = path.to_path_buf();
        Ok(Part::new(path, samples, width, compressed, move || {
            let mut f = super::open(&file)?;
            f.seek(SeekFrom::Start(at))
                .map_err(|source| ReadError::ReadFile { path: file.clone(), source })?;
            open(&file, Box::new(std::io::BufReader::with_capacity(1 << 20, f)))
        }))
    }

    /// The parts of a volume split evenly over `files` (NRRD's and MetaImage's data-file
    /// lists and patterns), every file checked first as `read_split` checks them; each
    /// file is opened when the reading reaches it, by `open`.
    ///
    /// # Errors
    /// As `split_share`.
    pub(super) fn split(
        header: &Path,
        field: &'static str,
        files: &[PathBuf],
        policy: DataFiles,
        layout: SampleLayout,
        compressed: bool,
        open: Arc<OpenPart>,
    ) -> Result<Vec<Part>, ReadError> {
        let share = split_share(header, field, files, policy, layout)?;
        let width = layout.sample_type.width();
        let parts = files.iter().map(|file| {
            let (path, open) = (file.clone(), open.clone());
            Part::new(file, share.count, width, compressed, move || {
                let f = super::open(&path)?;
                let len =
                    f.metadata().map_err(|source| ReadError::ReadFile { path: path.clone(), source })?.len();
                open(&path, Box::new(std::io::BufReader::with_capacity(1 << 20, f)), len)
            })
        });
        Ok(parts.collect())
    }
}

/// Reads a whole volume with its format's reader (from the header already read).
pub(super) type ReadWhole = Box<dyn FnOnce() -> Result<Volume, ReadError> + Send>;

/// What a source read in order reads from.
pub(super) trait Stream: Send {
    /// Reads the next `count` samples onto the end of `out`, a whole number of planes.
    fn read(&mut self, out: &mut Samples, count: usize) -> Result<(), ReadError>;
}

/// The state of a source read in order.
struct InOrder {
    /// What `into_volume` does instead of reading every plane in order, if anything.
    whole: Option<ReadWhole>,
    stream: Box<dyn Stream>,
    /// Planes read so far.
    planes_read: usize,
    /// The last plane read: consecutive windows share one plane.
    last: Option<Samples>,
}

/// Streams of samples, one after the other.
struct Parts {
    endian: Endian,
    /// The parts not opened yet, in order.
    parts: VecDeque<Part>,
    /// The part being read.
    current: Option<Current>,
}

/// An opened part.
struct Current {
    path: PathBuf,
    samples: usize,
    finish: Finish,
    stream: Box<dyn Read + Send>,
    /// Samples still to read.
    left: usize,
}

impl Stream for Parts {
    fn read(&mut self, out: &mut Samples, mut count: usize) -> Result<(), ReadError> {
        while count > 0 {
            let mut part = match self.current.take() {
                Some(current) => current,
                None => {
                    let Some(Part { path, samples, open, finish }) = self.parts.pop_front() else {
                        unreachable!("the parts hold every sample of the volume")
                    };
                    Current { stream: open()?, path, samples, finish, left: samples }
                }
            };
            let want = count.min(part.left);
            let got = read_more(&mut part.stream, out, want, self.endian)
                .map_err(|source| ReadError::ReadFile { path: part.path.clone(), source })?;
            if got < want {
                let width = out.width() as u64;
                let expected = part.samples as u64 * width;
                let found = (part.samples - part.left + got) as u64 * width;
                return Err(ReadError::Truncated { path: part.path, expected, found });
            }
            count -= want;
            part.left -= want;
            if part.left == 0 {
                (part.finish)(&mut part.stream)?;
            } else {
                self.current = Some(part);
            }
        }
        Ok(())
    }
}

impl Stream for TiffPages {
    fn read(&mut self, out: &mut Samples, count: usize) -> Result<(), ReadError> {
        let mut read = 0;
        while read < count {
            let page = self.next_page()?;
            read += page.len();
            assert!(out.append(page), "every page has the first page's sample type");
        }
        Ok(())
    }
}

impl std::fmt::Debug for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kind::File { .. } => "file",
            Kind::RawSlices(_) => "raw slices",
            Kind::Images(_) => "images",
            Kind::InOrder(_) => "in order",
            Kind::Planes(_) => "planes",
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

    /// A source of `dims` samples of `sample_type` in `endian` order held by `parts` one
    /// after the other, read in order only; `whole` reads the volume
    /// whole instead (`into_volume`), as the format's reader does.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn in_order(
        path: &Path,
        parts: Vec<Part>,
        whole: ReadWhole,
        dims: [usize; 3],
        sample_type: SampleType,
        endian: Endian,
        geometry: Geometry,
        rescale: Rescale,
    ) -> PlaneSource {
        let stream = Box::new(Parts { endian, parts: parts.into(), current: None });
        PlaneSource::of_stream(path, stream, Some(whole), dims, sample_type, geometry, rescale)
    }

    /// A source of `dims` samples of `sample_type` that `stream` reads in order; `whole`
    /// reads the volume whole instead (`into_volume`), when that is faster than reading
    /// every plane in order.
    pub(super) fn of_stream(
        path: &Path,
        stream: Box<dyn Stream>,
        whole: Option<ReadWhole>,
        dims: [usize; 3],
        sample_type: SampleType,
        geometry: Geometry,
        rescale: Rescale,
    ) -> PlaneSource {
        let state = InOrder { whole, stream, planes_read: 0, last: None };
        let kind = Kind::InOrder(Mutex::new(state));
        PlaneSource { path: path.to_path_buf(), dims, sample_type, geometry, rescale, kind }
    }

    /// A source of `dims` samples of `sample_type` that `planes` reads.
    pub(crate) fn of_planes(
        path: &Path,
        planes: Box<dyn Planes>,
        dims: [usize; 3],
        sample_type: SampleType,
        geometry: Geometry,
    ) -> PlaneSource {
        let kind = Kind::Planes(planes);
        let rescale = Rescale::IDENTITY;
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

    /// Whether the planes can only be read once, in order (compressed data, several data
    /// files): reading them again takes a source opened anew.
    pub fn reads_in_order(&self) -> bool {
        matches!(self.kind, Kind::InOrder(_))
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
    /// When `planes` is not within the volume's planes, or, for a source read in order
    /// (compressed data, several data files), when they do not follow the planes read
    /// before: each window starts at the last plane of the one before, or after it.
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
            Kind::Planes(source) => return source.read(planes).map(ranged),
            Kind::InOrder(state) => {
                let mut state = state.lock().unwrap_or_else(|e| e.into_inner());
                return self.read_next(&mut state, planes, spare).map(ranged);
            }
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

    /// The planes `planes` of a source read in order: the last plane read again (kept),
    /// then the planes after it from the streams.
    fn read_next(
        &self,
        state: &mut InOrder,
        planes: Range<usize>,
        spare: Option<Samples>,
    ) -> Result<Samples, ReadError> {
        let plane = self.dims[0] * self.dims[1];
        let kept = planes.start + 1 == state.planes_read && state.last.is_some();
        assert!(
            planes.start == state.planes_read || kept,
            "the planes of a source read in order are asked for in order"
        );
        let mut out = match spare {
            Some(s) if s.sample_type() == self.sample_type => s,
            _ => Samples::empty(self.sample_type),
        };
        out.clear();
        if let (true, Some(last)) = (kept, &state.last) {
            out.extend_from(last, 0..plane);
        }
        state.stream.read(&mut out, (planes.end - state.planes_read) * plane)?;
        state.planes_read = planes.end;
        let mut last = state.last.take().unwrap_or_else(|| Samples::empty(self.sample_type));
        last.clear();
        last.extend_from(&out, out.len() - plane..out.len());
        state.last = Some(last);
        Ok(out)
    }

    /// Every plane read into one `Volume`: what the format's whole-volume reader gives (a
    /// source read in order is read by it, from the header already read: a compressed
    /// stream inflates faster in one piece).
    ///
    /// # Errors
    /// As `read`; `InvalidVolume` when the samples do not make a volume; the format
    /// reader's errors for a source read in order, `OverMemoryLimit` among them.
    pub fn into_volume(mut self) -> Result<Volume, ReadError> {
        if let Kind::InOrder(state) = &mut self.kind {
            let state = state.get_mut().unwrap_or_else(|e| e.into_inner());
            if let Some(whole) = state.whole.take() {
                return whole();
            }
        }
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
