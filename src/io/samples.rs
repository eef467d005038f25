//! Decoding stored samples, shared by every reader of uncompressed or inflated sample
//! data (raw volumes and slices, NIfTI, NRRD, MetaImage): the byte order, the layout of a
//! stream, block-by-block decoding into the final buffer, the size cap, and the data-file
//! lists and `%d` patterns that NRRD and MetaImage split a volume over.
//!
//! It does not parse any header and sets no geometry.

use super::{invalid, open, ReadError, MAX_SAMPLE_BYTES};
use crate::volume::{joined_range, part_range, Sample, SampleType, Samples, RANGE_PART};
use std::io::Read;
use std::path::Path;

/// Byte order of multi-byte samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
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

/// Where the data files a detached header names may be.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DataFiles {
    /// Inside the header's folder or below it, after following symbolic links (the
    /// default: a header from elsewhere cannot make mcube read `/etc/passwd` or `../x`).
    #[default]
    BesideTheHeader,
    /// Anywhere (for data kept apart from its headers).
    Anywhere,
}

/// Checks a data file against the policy: a regular file (see `open`), and, unless
/// `Anywhere`, inside the header's folder once both are resolved.
///
/// # Errors
/// `OpenFile` when it does not exist; `DataOutsideFolder`.
pub(super) fn check_data_file(header: &Path, file: &Path, policy: DataFiles) -> Result<(), ReadError> {
    if policy == DataFiles::Anywhere {
        return Ok(());
    }
    let open_error = |source| ReadError::OpenFile { path: file.to_path_buf(), source };
    let folder = header.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let folder = std::fs::canonicalize(folder).map_err(open_error)?;
    let resolved = std::fs::canonicalize(file).map_err(open_error)?;
    if !resolved.starts_with(&folder) {
        return Err(ReadError::DataOutsideFolder {
            header: header.to_path_buf(),
            file: file.to_path_buf(),
            folder,
        });
    }
    Ok(())
}

/// Reads one data file's share of the samples: (the file, its opened stream, its length in
/// bytes, the share).
pub(super) type ReadPart<'a> =
    dyn Fn(&Path, Box<dyn std::io::BufRead + Send>, u64, SampleLayout) -> Result<Samples, ReadError> + 'a;

/// Reads the samples of a volume split evenly over `files` (the data-file lists and
/// patterns of NRRD and MetaImage), in order: `read_part` reads one file's share from the
/// opened file, given its length. `field` names the header field in the error for a file
/// count that does not divide the samples. Every file is checked against `policy` first.
pub(super) fn read_split(
    header: &Path,
    field: &'static str,
    files: &[std::path::PathBuf],
    policy: DataFiles,
    layout: SampleLayout,
    read_part: &ReadPart<'_>,
) -> Result<Samples, ReadError> {
    let share = split_share(header, field, files, policy, layout)?;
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

/// The share of the samples that each of `files` holds, once every file is checked
/// against `policy` and their number divides the samples (`read_split`).
///
/// # Errors
/// As `check_data_file`; `InvalidHeader` naming `field` for a file count that does not
/// divide the samples.
pub(super) fn split_share(
    header: &Path,
    field: &'static str,
    files: &[std::path::PathBuf],
    policy: DataFiles,
    layout: SampleLayout,
) -> Result<SampleLayout, ReadError> {
    for file in files {
        check_data_file(header, file, policy)?;
    }
    if files.is_empty() || layout.count % files.len() != 0 {
        let found = format!("{} files", files.len());
        return Err(invalid(header, field, found, "a number of files that divides the sample count"));
    }
    Ok(SampleLayout { count: layout.count / files.len(), ..layout })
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

/// Reads up to `count` more samples of `out`'s type in `endian` order from `reader` onto
/// the end of `out`, straight into its buffer (a window's memory is reused: no block
/// buffer, no second copy). The buffer grows only as data arrives, so a stream shorter
/// than declared never causes a large allocation. Returns how many were read: fewer than
/// `count` when the stream ended.
pub(super) fn read_more(
    reader: &mut dyn Read,
    out: &mut Samples,
    count: usize,
    endian: Endian,
) -> std::io::Result<usize> {
    fn more<T: bytemuck::Pod>(
        reader: &mut dyn Read,
        out: &mut Vec<T>,
        count: usize,
        swap: bool,
    ) -> std::io::Result<usize> {
        const BLOCK: usize = 1 << 20;
        let width = std::mem::size_of::<T>();
        let start = out.len();
        let mut got = 0;
        while got < count {
            let step = (count - got).min(BLOCK);
            out.resize(start + got + step, T::zeroed());
            let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out[start + got..]);
            let n = read_full(reader, bytes)?;
            let whole = n / width;
            if swap {
                bytes[..whole * width].chunks_exact_mut(width).for_each(<[u8]>::reverse);
            }
            got += whole;
            if n < bytes.len() {
                out.truncate(start + got);
                break;
            }
        }
        Ok(got)
    }
    let swap = endian != native_endian();
    match out {
        Samples::U8(v) => more(reader, v, count, swap),
        Samples::I8(v) => more(reader, v, count, swap),
        Samples::U16(v) => more(reader, v, count, swap),
        Samples::I16(v) => more(reader, v, count, swap),
        Samples::U32(v) => more(reader, v, count, swap),
        Samples::I32(v) => more(reader, v, count, swap),
        Samples::F32(v) => more(reader, v, count, swap),
        Samples::F64(v) => more(reader, v, count, swap),
    }
}

/// The smallest and largest stored sample, `None` when there is no number among them.
type StoredRange = Option<(f64, f64)>;

/// Reads the `count` samples stored from byte `offset` of `file`, which holds them all
/// (the caller has checked its length), straight into the final buffer, with their
/// stored range: parts of `RANGE_PART` samples are read at their own offsets (`pread`)
/// across the rayon pool, and each part's byte order is fixed and its range folded while
/// it is still in cache. Against the block-by-block `read_samples` this saves a copy and
/// the separate range pass, and the page faults of the new buffer are taken on every core
/// (docs/benchmarks.md, "third steps"). `None` where positioned reads do not exist (not
/// Unix): the caller then streams.
///
/// # Errors
/// `OutOfMemory` when the buffer cannot be had; `ReadFile` when a read fails, or finds
/// the file shorter than it was (it shrank since its length was checked).
pub(super) fn read_at(
    path: &Path,
    file: &std::fs::File,
    offset: u64,
    count: usize,
    sample_type: SampleType,
    endian: Endian,
) -> Result<Option<(Samples, StoredRange)>, ReadError> {
    read_into(path, file, (offset, count), sample_type, endian, None)
}

/// `read_at` into `spare` when it is a buffer of the same sample type that holds `count`
/// samples (a window read into the memory of one already swept: no fresh pages to fault
/// in), else into a new buffer.
///
/// # Errors
/// As `read_at`.
pub(super) fn read_into(
    path: &Path,
    file: &std::fs::File,
    (offset, count): (u64, usize),
    sample_type: SampleType,
    endian: Endian,
    spare: Option<Samples>,
) -> Result<Option<(Samples, StoredRange)>, ReadError> {
    macro_rules! read {
        ($t:ty, $variant:ident) => {{
            let spare = match spare {
                Some(Samples::$variant(v)) => Some(v),
                _ => None,
            };
            read_parts::<$t>(path, file, offset, count, endian, spare)?
                .map(|(v, r)| (Samples::$variant(v), r))
        }};
    }
    Ok(match sample_type {
        SampleType::U8 => read!(u8, U8),
        SampleType::I8 => read!(i8, I8),
        SampleType::U16 => read!(u16, U16),
        SampleType::I16 => read!(i16, I16),
        SampleType::U32 => read!(u32, U32),
        SampleType::I32 => read!(i32, I32),
        SampleType::F32 => read!(f32, F32),
        SampleType::F64 => read!(f64, F64),
    })
}

/// `read_at` for one sample type.
#[cfg(unix)]
fn read_parts<T: bytemuck::Pod + Sample>(
    path: &Path,
    file: &std::fs::File,
    offset: u64,
    count: usize,
    endian: Endian,
    spare: Option<Vec<T>>,
) -> Result<Option<(Vec<T>, StoredRange)>, ReadError> {
    use rayon::prelude::*;
    use std::os::unix::fs::FileExt;
    let width = std::mem::size_of::<T>();
    let mut out = match spare {
        Some(mut v) if v.capacity() >= count => {
            // Every sample is overwritten by the read; only a longer window needs zeros.
            v.truncate(count);
            v.resize(count, T::zeroed());
            v
        }
        _ => bytemuck::allocation::try_zeroed_vec::<T>(count).map_err(|()| ReadError::OutOfMemory {
            path: path.to_path_buf(),
            bytes: (count * width) as u64,
        })?,
    };
    let swap = endian != native_endian();
    let parts = out
        .par_chunks_mut(RANGE_PART)
        .enumerate()
        .map(|(i, part)| {
            let bytes: &mut [u8] = bytemuck::cast_slice_mut(part);
            file.read_exact_at(bytes, offset + (i * RANGE_PART * width) as u64)?;
            if swap {
                bytes.chunks_exact_mut(width).for_each(<[u8]>::reverse);
            }
            Ok(part_range(part))
        })
        .collect::<std::io::Result<Vec<(T, T)>>>()
        .map_err(|source| ReadError::ReadFile { path: path.to_path_buf(), source })?;
    let range = joined_range(&parts);
    Ok(Some((out, range)))
}

/// `read_at` for one sample type, where there are no positioned reads.
#[cfg(not(unix))]
fn read_parts<T: bytemuck::Pod + Sample>(
    _: &Path,
    _: &std::fs::File,
    _: u64,
    _: usize,
    _: Endian,
    _: Option<Vec<T>>,
) -> Result<Option<(Vec<T>, StoredRange)>, ReadError> {
    Ok(None)
}

/// The machine's byte order.
pub(super) fn native_endian() -> Endian {
    if cfg!(target_endian = "little") {
        Endian::Little
    } else {
        Endian::Big
    }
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

/// Bytes that `dims` samples of `width` bytes take, before a buffer of them is allocated:
/// `TooLarge` beyond `MAX_SAMPLE_BYTES`, `OverMemoryLimit` beyond the run's memory limit.
pub(super) fn sample_bytes(path: &Path, dims: &[usize], width: usize) -> Result<u64, ReadError> {
    let bytes = declared_bytes(path, dims, width)?;
    let limit = super::memory::memory_limit();
    if bytes > limit {
        return Err(ReadError::OverMemoryLimit { path: path.to_path_buf(), bytes, limit });
    }
    Ok(bytes)
}

/// Bytes that `dims` samples of `width` bytes take, when not all of them are allocated at
/// once (the frames of a 4-D file, of which one is read), or `TooLarge`.
pub(super) fn declared_bytes(path: &Path, dims: &[usize], width: usize) -> Result<u64, ReadError> {
    let bytes = dims.iter().try_fold(width as u64, |acc, &d| acc.checked_mul(d as u64)).unwrap_or(u64::MAX);
    if bytes > MAX_SAMPLE_BYTES {
        return Err(ReadError::TooLarge { path: path.to_path_buf(), bytes, limit: MAX_SAMPLE_BYTES });
    }
    Ok(bytes)
}

/// Bytes a compressed stream may hold past the samples its header declares before it is
/// refused (a decompression bomb declares little and expands to much).
pub(super) const MAX_TRAILING_BYTES: u64 = 1 << 20;

/// Reads a decompressing stream to its end after the samples: at most `MAX_TRAILING_BYTES`
/// more, then the end, where the decoder checks the stream's checksum and length (gzip's
/// CRC-32 and ISIZE of every member, zlib's Adler-32). A damaged stream is an error, never
/// samples.
///
/// # Errors
/// `ReadFile` with the decoder's complaint; `TooMuchData` past the tolerance.
pub(super) fn finish_compressed(
    path: &Path,
    mut reader: &mut dyn Read,
    declared: u64,
) -> Result<(), ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let sink = &mut std::io::sink();
    let extra = std::io::copy(&mut (&mut reader).take(MAX_TRAILING_BYTES + 1), sink).map_err(read_error)?;
    if extra > MAX_TRAILING_BYTES {
        return Err(ReadError::TooMuchData { path: path.to_path_buf(), declared, limit: MAX_TRAILING_BYTES });
    }
    Ok(())
}

/// Widest `%Nd` a data-file pattern may ask for: an i64 has at most 20 characters.
const MAX_NUMBER_WIDTH: usize = 20;

/// Most files a numbered data-file list may name.
pub(super) const MAX_DATA_FILES: i128 = 1_000_000;

/// The numbers `min`, `min + step`, ... up to `max` (inclusive) of a data-file pattern, in
/// exact arithmetic; `None` unless the step is not zero, leads from `min` toward `max` and
/// gives at most `MAX_DATA_FILES` numbers.
pub(super) fn pattern_numbers(min: i64, max: i64, step: i64) -> Option<impl Iterator<Item = i64>> {
    let (lo, hi, by) = (i128::from(min), i128::from(max), i128::from(step));
    if by == 0 || (hi - lo).signum() * by.signum() < 0 {
        return None;
    }
    let count = (hi - lo) / by + 1;
    // Every number lies between min and max, so it fits in an i64.
    (count <= MAX_DATA_FILES).then(|| (0..count).map(move |i| (lo + i * by) as i64))
}

/// Substitutes `n` for the one `%d`, `%Nd` or `%0Nd` in `format`; `None` for any other
/// pattern, or a width over 20.
pub(super) fn format_number(format: &str, n: i64) -> Option<String> {
    let start = format.find('%')?;
    let rest = &format[start + 1..];
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    if rest.as_bytes().get(digits) != Some(&b'd') || rest[digits + 1..].contains('%') {
        return None;
    }
    let spec = &rest[..digits];
    let width: usize = spec.parse().unwrap_or(usize::MAX);
    let width = if spec.is_empty() { 0 } else { width };
    if width > MAX_NUMBER_WIDTH {
        return None;
    }
    let number = if spec.starts_with('0') { format!("{n:0width$}") } else { format!("{n:width$}") };
    Some(format!("{}{number}{}", &format[..start], &rest[digits + 1..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `read_at` on `bytes` written after a `skip`-byte header, against the stream reader
    /// and `stored_range`.
    fn read_both(
        bytes: &[u8],
        skip: usize,
        count: usize,
        t: SampleType,
        e: Endian,
    ) -> (Samples, Option<(f64, f64)>) {
        let mut file = tempfile::tempfile().unwrap();
        std::io::Write::write_all(&mut file, &vec![7u8; skip]).unwrap();
        std::io::Write::write_all(&mut file, bytes).unwrap();
        let (samples, range) = read_at(Path::new("t"), &file, skip as u64, count, t, e).unwrap().unwrap();
        let streamed = read_samples(&mut &bytes[..], count, t, e).unwrap();
        let same_bits = match (&samples, &streamed) {
            (Samples::F32(a), Samples::F32(b)) => {
                a.iter().map(|x| x.to_bits()).eq(b.iter().map(|x| x.to_bits()))
            }
            (a, b) => a == b,
        };
        assert!(same_bits, "the parallel read differs from the stream");
        let bits = |r: Option<(f64, f64)>| r.map(|(a, b)| (a.to_bits(), b.to_bits()));
        assert_eq!(bits(range), bits(streamed.stored_range()));
        (samples, range)
    }

    #[test]
    fn parallel_reads_match_the_stream() {
        // Three parts and a bit, behind an odd header, in both byte orders.
        let n = RANGE_PART * 3 + 17;
        let values: Vec<u16> = (0..n).map(|i| ((i * 7919) % 60000) as u16 + 3).collect();
        for e in [Endian::Little, Endian::Big] {
            let bytes: Vec<u8> = values
                .iter()
                .flat_map(|v| if e == Endian::Little { v.to_le_bytes() } else { v.to_be_bytes() })
                .collect();
            let (samples, range) = read_both(&bytes, 5, n, SampleType::U16, e);
            assert!(samples == Samples::U16(values.clone()), "{e:?} samples differ");
            assert_eq!(range, Some((3.0, 60002.0)));
        }
        // Floats: NaN skipped, and of the two zeros at the bottom the one the fold keeps.
        let mut floats: Vec<f32> = (0..n).map(|i| 1.0 + (i % 97) as f32).collect();
        floats[RANGE_PART + 3] = 0.0;
        floats[5] = -0.0;
        floats[9] = f32::NAN;
        let bytes: Vec<u8> = floats.iter().flat_map(|v| v.to_le_bytes()).collect();
        let (_, range) = read_both(&bytes, 0, n, SampleType::F32, Endian::Little);
        assert_eq!(range.map(|r| r.1), Some(97.0));
        let nan: Vec<u8> = std::iter::repeat_n(f32::NAN.to_le_bytes(), 40).flatten().collect();
        assert_eq!(read_both(&nan, 3, 40, SampleType::F32, Endian::Little).1, None);
    }

    #[test]
    fn a_parallel_read_past_the_end_is_an_error() {
        let mut file = tempfile::tempfile().unwrap();
        std::io::Write::write_all(&mut file, &[1u8; 1000]).unwrap();
        let read = read_at(Path::new("t"), &file, 10, 600, SampleType::I16, Endian::Little);
        assert!(matches!(read, Err(ReadError::ReadFile { .. })), "{read:?}");
    }

    #[test]
    fn formats_fill_in_numbers() {
        assert_eq!(format_number("quarter.%d", 7).as_deref(), Some("quarter.7"));
        assert_eq!(format_number("s%03d.raw", 7).as_deref(), Some("s007.raw"));
        assert_eq!(format_number("s%d%d", 7), None);
        assert_eq!(format_number("s%s", 7), None);
        assert_eq!(format_number("s%0999999999d.raw", 7), None);
        assert_eq!(format_number("s%099999999999999999999999d.raw", 7), None);
        assert_eq!(format_number("s%020d", -1).map(|s| s.len()), Some(21));
    }

    #[test]
    fn pattern_ranges_are_exact() {
        assert_eq!(pattern_numbers(1, 3, 1).map(Iterator::collect::<Vec<_>>), Some(vec![1, 2, 3]));
        assert_eq!(pattern_numbers(3, 1, -1).map(Iterator::collect::<Vec<_>>), Some(vec![3, 2, 1]));
        assert_eq!(pattern_numbers(1, 7, 3).map(Iterator::collect::<Vec<_>>), Some(vec![1, 4, 7]));
        assert!(pattern_numbers(1, 3, 0).is_none() && pattern_numbers(1, 3, -1).is_none());
        assert!(pattern_numbers(i64::MIN, i64::MAX, 1).is_none());
        assert!(pattern_numbers(i64::MAX, i64::MIN, -1).is_none());
        let last = pattern_numbers(i64::MIN, i64::MIN, -1).map(|n| n.collect::<Vec<_>>());
        assert_eq!(last, Some(vec![i64::MIN]));
    }
}
