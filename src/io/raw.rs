//! Raw volumes: samples with no header (or a fixed-size header to skip), x fastest, laid
//! out as the caller says (dimensions, sample type, byte order, spacing).
//!
//! The file size must match the layout exactly: a mismatch is an error that says what
//! size was expected, never a silent misread. The geometry is axis-aligned LPS with the
//! origin at the first sample.

use super::{open, RawFit, ReadError, MAX_SAMPLE_BYTES};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Sample types mcube holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SampleType {
    /// Unsigned 8-bit.
    U8,
    /// Signed 8-bit.
    I8,
    /// Unsigned 16-bit.
    U16,
    /// Signed 16-bit.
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
    /// Bytes per sample.
    pub fn width(self) -> usize {
        match self {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::F64 => 8,
        }
    }
}

impl std::fmt::Display for SampleType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self {
            SampleType::U8 => "u8",
            SampleType::I8 => "i8",
            SampleType::U16 => "u16",
            SampleType::I16 => "i16",
            SampleType::U32 => "u32",
            SampleType::I32 => "i32",
            SampleType::F32 => "f32",
            SampleType::F64 => "f64",
        };
        f.write_str(name)
    }
}

/// Byte order of multi-byte samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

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

/// How many samples of which type and byte order a stream holds.
#[derive(Clone, Copy, Debug)]
pub(super) struct SampleLayout {
    /// Samples to read.
    pub count: usize,
    /// Their type.
    pub sample_type: SampleType,
    /// Their byte order.
    pub endian: Endian,
}

impl SampleLayout {
    /// Bytes the samples take.
    pub fn bytes(&self) -> u64 {
        (self.count * self.sample_type.width()) as u64
    }
}

/// Reads one data file's share of the samples: (the file, its opened stream, its length in
/// bytes, the share).
pub(super) type ReadPart<'a> =
    dyn Fn(&Path, Box<dyn std::io::BufRead>, u64, SampleLayout) -> Result<Samples, ReadError> + 'a;

/// Reads the samples of a volume split evenly over `files` (the data-file lists and
/// patterns of NRRD and MetaImage), in order: `read_part` reads one file's share from the
/// opened file, given its length. `field` names the header field in the error for a file
/// count that does not divide the samples.
pub(super) fn read_split(
    header: &Path,
    field: &'static str,
    files: &[std::path::PathBuf],
    layout: SampleLayout,
    read_part: &ReadPart<'_>,
) -> Result<Samples, ReadError> {
    if files.is_empty() || layout.count % files.len() != 0 {
        return Err(ReadError::InvalidHeader {
            path: header.to_path_buf(),
            field,
            found: format!("{} files", files.len()),
            expected: "a number of files that divides the sample count",
        });
    }
    let share = SampleLayout { count: layout.count / files.len(), ..layout };
    let mut all: Option<Samples> = None;
    for file in files {
        let f = open(file)?;
        let len = f.metadata().map_err(|source| ReadError::ReadFile { path: file.clone(), source })?.len();
        let part = read_part(file, Box::new(std::io::BufReader::with_capacity(1 << 20, f)), len, share)?;
        match &mut all {
            None => all = Some(part),
            // Every part is decoded to `layout.sample_type`, so the types match.
            Some(a) => {
                a.append(part);
            }
        }
    }
    Ok(all.unwrap_or(Samples::U8(Vec::new())))
}

/// Reads `count` samples of the given type and byte order from `reader`, decoding block
/// by block into the final buffer (no second copy of the volume). The buffer grows only as
/// data arrives, so a stream shorter than declared never causes a large allocation; the
/// result then holds fewer than `count` samples and the caller reports truncation.
pub(super) fn read_samples(
    reader: &mut dyn Read,
    count: usize,
    sample_type: SampleType,
    endian: Endian,
) -> std::io::Result<Samples> {
    const BLOCK: usize = 1 << 20;
    macro_rules! decode {
        ($t:ty, $variant:ident) => {{
            const W: usize = std::mem::size_of::<$t>();
            let mut out: Vec<$t> = Vec::with_capacity(count.min(256 << 20));
            let mut block = vec![0u8; BLOCK * W];
            while out.len() < count {
                let want = (count - out.len()).min(BLOCK) * W;
                let got = read_full(reader, &mut block[..want])?;
                out.extend(block[..got].chunks_exact(W).map(|c| {
                    let a: [u8; W] = c.try_into().unwrap();
                    match endian {
                        Endian::Little => <$t>::from_le_bytes(a),
                        Endian::Big => <$t>::from_be_bytes(a),
                    }
                }));
                if got < want {
                    break;
                }
            }
            Samples::$variant(out)
        }};
    }
    Ok(match sample_type {
        SampleType::U8 => decode!(u8, U8),
        SampleType::I8 => decode!(i8, I8),
        SampleType::U16 => decode!(u16, U16),
        SampleType::I16 => decode!(i16, I16),
        SampleType::U32 => decode!(u32, U32),
        SampleType::I32 => decode!(i32, I32),
        SampleType::F32 => decode!(f32, F32),
        SampleType::F64 => decode!(f64, F64),
    })
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_full(reader: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Bytes that `dims` samples of `width` bytes take, or `TooLarge`.
pub(super) fn sample_bytes(path: &Path, dims: &[usize], width: usize) -> Result<u64, ReadError> {
    let bytes = dims.iter().try_fold(width as u64, |acc, &d| acc.checked_mul(d as u64)).unwrap_or(u64::MAX);
    if bytes > MAX_SAMPLE_BYTES {
        return Err(ReadError::TooLarge { path: path.to_path_buf(), bytes, limit: MAX_SAMPLE_BYTES });
    }
    Ok(bytes)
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
/// `TooLarge`, and `InvalidVolume` for unusable dimensions or spacing.
pub fn read_raw(path: &Path, options: &RawOptions) -> Result<Volume, ReadError> {
    let expected_samples = sample_bytes(path, &options.dims, options.sample_type.width())?;
    let mut file = open(path)?;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let found = file.metadata().map_err(read_error)?.len();
    let expected = options.header_bytes.saturating_add(expected_samples);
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
    file.seek(SeekFrom::Start(options.header_bytes)).map_err(read_error)?;
    let count = options.dims.iter().product();
    let samples = read_samples(&mut file, count, options.sample_type, options.endian).map_err(read_error)?;
    if samples.len() < count {
        let found = (samples.len() * options.sample_type.width()) as u64;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: expected_samples, found });
    }
    Volume::new(options.dims, samples, geometry, Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })
}
