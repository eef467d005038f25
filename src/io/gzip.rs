//! Inflating a whole gzip stream in one call, straight into the sample buffer, when the
//! size of what it holds is known from its header (a `.nii.gz`, or the data of a gzip
//! NRRD after its text header). libdeflate (through the
//! `libdeflater` crate) inflates a buffer about twice as fast as a streaming inflater
//! (measured in docs/benchmarks.md), and it checks the member's CRC-32 and ISIZE
//! (RFC 1952) as the streaming reader does.
//!
//! It does only the plain case: one gzip member that ends at the end of the file, whose
//! data holds the samples and at most `MAX_TRAILING_BYTES` more, with the compressed file
//! and the samples together within the run's memory limit. For anything else (several
//! members, a truncated or damaged stream, too much data, too little memory) it says so
//! and the caller reads the file through the streaming decoder, which handles every case
//! and names what is wrong. libdeflate does not say where a member ends, so "one member
//! that ends at the end of the file" is checked by the file's last eight bytes: they must
//! be the CRC-32 and the length of everything inflated (a second member would have to
//! hold data with the same CRC and length, modulo 2^32, as the first, and even then the
//! samples are the first member's, checked by its own CRC).

use super::samples::{native_endian, MAX_TRAILING_BYTES};
use super::{open, Endian, ReadError};
use crate::volume::{SampleType, Samples};
use std::io::{Read, Seek};
use std::path::Path;

/// The `count` samples of `sample_type` that start `start` bytes into the data of the
/// gzip stream that fills the file at `path` (`file_len` bytes on disk) from byte `at` to
/// its end, or `None` when the streaming decoder must read it (see the module comment).
///
/// # Errors
/// `OpenFile`/`ReadFile` when the file cannot be read.
pub(super) fn read_samples(
    path: &Path,
    at: u64,
    file_len: u64,
    start: u64,
    count: usize,
    sample_type: SampleType,
    endian: Endian,
) -> Result<Option<Samples>, ReadError> {
    macro_rules! inflate {
        ($t:ty, $variant:ident) => {
            inflate_as::<$t>(path, at, file_len, start, count, endian, |v| {
                for x in v.iter_mut() {
                    let mut b = x.to_ne_bytes();
                    b.reverse();
                    *x = <$t>::from_ne_bytes(b);
                }
            })?
            .map(Samples::$variant)
        };
    }
    Ok(match sample_type {
        SampleType::U8 => inflate!(u8, U8),
        SampleType::I8 => inflate!(i8, I8),
        SampleType::U16 => inflate!(u16, U16),
        SampleType::I16 => inflate!(i16, I16),
        SampleType::U32 => inflate!(u32, U32),
        SampleType::I32 => inflate!(i32, I32),
        SampleType::F32 => inflate!(f32, F32),
        SampleType::F64 => inflate!(f64, F64),
    })
}

/// `read_samples` for one type; `swap` reverses the bytes of every sample, for samples
/// stored in the other byte order than the machine's.
fn inflate_as<T: bytemuck::Pod>(
    path: &Path,
    at: u64,
    file_len: u64,
    start: u64,
    count: usize,
    endian: Endian,
    swap: impl Fn(&mut [T]),
) -> Result<Option<Vec<T>>, ReadError> {
    let width = std::mem::size_of::<T>() as u64;
    let Some(stored) = file_len.checked_sub(at) else { return Ok(None) };
    // The samples must start on a whole sample of the buffer, so they can stay in it.
    if start % width != 0 {
        return Ok(None);
    }
    let Some(wanted) = (count as u64).checked_mul(width).and_then(|b| b.checked_add(start)) else {
        return Ok(None);
    };
    // Deflate expands at most 1032-fold: a header that asks for more than the file can
    // hold gets no buffer of that size (the stream reports the file as truncated).
    let room = wanted + MAX_TRAILING_BYTES;
    let limit = super::memory::memory_limit();
    if stored.saturating_add(room) > limit
        || wanted > stored.saturating_mul(1032)
        || stored < MIN_GZIP_BYTES
        || room > isize::MAX as u64
    {
        return Ok(None);
    }
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let mut compressed = Vec::new();
    if compressed.try_reserve_exact(stored as usize).is_err() {
        return Ok(None);
    }
    let mut file = open(path)?;
    file.seek(std::io::SeekFrom::Start(at)).map_err(read_error)?;
    file.take(stored).read_to_end(&mut compressed).map_err(read_error)?;
    let Ok(mut buffer) = bytemuck::allocation::try_zeroed_vec::<T>(room.div_ceil(width) as usize) else {
        return Ok(None);
    };
    let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut buffer);
    let room_bytes = bytes.len().min(room as usize);
    let Ok(inflated) =
        libdeflater::Decompressor::new().gzip_decompress(&compressed, &mut bytes[..room_bytes])
    else {
        return Ok(None);
    };
    let n = compressed.len();
    if (n as u64) < MIN_GZIP_BYTES {
        return Ok(None); // the file shrank since it was opened
    }
    let trailer = (
        u32::from_le_bytes([compressed[n - 8], compressed[n - 7], compressed[n - 6], compressed[n - 5]]),
        u32::from_le_bytes([compressed[n - 4], compressed[n - 3], compressed[n - 2], compressed[n - 1]]),
    );
    if (inflated as u64) < wanted || trailer != (libdeflater::crc32(&bytes[..inflated]), inflated as u32) {
        return Ok(None);
    }
    drop(compressed);
    buffer.drain(..(start / width) as usize);
    buffer.truncate(count);
    if endian != native_endian() {
        swap(&mut buffer);
    }
    Ok(Some(buffer))
}

/// The smallest gzip file: a 10-byte header, an empty deflate block and the 8-byte trailer.
const MIN_GZIP_BYTES: u64 = 18;

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn gzip(data: &[u8]) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(data).unwrap();
        e.finish().unwrap()
    }

    fn file(bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.nii.gz");
        std::fs::write(&path, bytes).unwrap();
        (dir, path)
    }

    fn read(bytes: &[u8], start: u64, count: usize, t: SampleType, e: Endian) -> Option<Samples> {
        let (_dir, path) = file(bytes);
        read_samples(&path, 0, bytes.len() as u64, start, count, t, e).unwrap()
    }

    #[test]
    fn one_member_in_either_byte_order() {
        let values: Vec<i16> = (0..5000).map(|i| (i * 37 % 4001 - 2000) as i16).collect();
        let mut le = vec![9u8; 352];
        le.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        assert_eq!(
            read(&gzip(&le), 352, 5000, SampleType::I16, Endian::Little),
            Some(Samples::I16(values.clone()))
        );
        let mut be = vec![9u8; 352];
        be.extend(values.iter().flat_map(|v| v.to_be_bytes()));
        assert_eq!(
            read(&gzip(&be), 352, 5000, SampleType::I16, Endian::Big),
            Some(Samples::I16(values.clone()))
        );
        let floats: Vec<f32> = values.iter().map(|&v| f32::from(v) * 0.25).collect();
        let mut f = vec![0u8; 352];
        f.extend(floats.iter().flat_map(|v| v.to_be_bytes()));
        assert_eq!(read(&gzip(&f), 352, 5000, SampleType::F32, Endian::Big), Some(Samples::F32(floats)));
        // Trailing data up to the allowance is fine, as in the streaming reader.
        let mut more = le.clone();
        more.extend(vec![0u8; 1000]);
        assert_eq!(
            read(&gzip(&more), 352, 5000, SampleType::I16, Endian::Little),
            Some(Samples::I16(values))
        );
    }

    #[test]
    fn a_stream_after_a_text_header() {
        let data: Vec<u8> = (0..3000u32).map(|i| (i * 13 % 256) as u8).collect();
        let mut file_bytes = b"NRRD0004\nencoding: gzip\n\n".to_vec();
        let at = file_bytes.len() as u64;
        file_bytes.extend(gzip(&data));
        let (_dir, path) = file(&file_bytes);
        let len = file_bytes.len() as u64;
        let got = read_samples(&path, at, len, 1000, 2000, SampleType::U8, Endian::Little).unwrap();
        assert_eq!(got, Some(Samples::U8(data[1000..].to_vec())));
        // From the wrong byte it is not a gzip stream: the stream reader reports it.
        assert_eq!(read_samples(&path, at - 1, len, 0, 3000, SampleType::U8, Endian::Little).unwrap(), None);
        assert_eq!(read_samples(&path, len + 1, len, 0, 1, SampleType::U8, Endian::Little).unwrap(), None);
    }

    #[test]
    fn anything_but_the_plain_case_goes_to_the_stream() {
        let data: Vec<u8> = (0..20_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let whole = gzip(&data);
        let at = |s: u64, c: usize| read(&whole, s, c, SampleType::U8, Endian::Little);
        assert_eq!(at(0, 20_000), Some(Samples::U8(data.clone())));
        // Fewer bytes than the header needs (the stream says "truncated").
        assert_eq!(at(0, 20_001), None);
        // More trailing data than allowed (the stream says "too much data").
        let big = gzip(&vec![1u8; 20_000 + MAX_TRAILING_BYTES as usize + 1]);
        assert_eq!(read(&big, 0, 20_000, SampleType::U8, Endian::Little), None);
        // Samples that do not start on a whole sample.
        assert_eq!(read(&whole, 1, 100, SampleType::I16, Endian::Little), None);
        // Two members (as `cat a.gz b.gz` makes): the stream reads both.
        let mut two = gzip(&data[..9000]);
        two.extend(gzip(&data[9000..]));
        assert_eq!(read(&two, 0, 20_000, SampleType::U8, Endian::Little), None);
        // A member followed by a second one: not the plain case either.
        let mut extra = whole.clone();
        extra.extend(gzip(b"more"));
        assert_eq!(read(&extra, 0, 20_000, SampleType::U8, Endian::Little), None);
        // A damaged CRC, a damaged length, a damaged stream, a cut file.
        let n = whole.len();
        for (at, what) in [(n - 8, "crc"), (n - 3, "isize"), (n / 2, "data")] {
            let mut bad = whole.clone();
            bad[at] ^= 0x5A;
            assert_eq!(read(&bad, 0, 20_000, SampleType::U8, Endian::Little), None, "{what}");
        }
        assert_eq!(read(&whole[..n - 4], 0, 20_000, SampleType::U8, Endian::Little), None);
    }
}
