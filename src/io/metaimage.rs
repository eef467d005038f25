//! MetaImage reader (`.mha` with the data after the header, `.mhd` with a data file), the
//! format of ITK's MetaIO library.
//!
//! Reads 3-D scalar images: `NDims = 3`, `DimSize`, `ElementType` (MET_UCHAR, MET_CHAR,
//! MET_USHORT, MET_SHORT, MET_UINT, MET_INT, MET_FLOAT, MET_DOUBLE), `ElementSpacing` (else
//! `ElementSize`), `Offset` (or `Origin`, `Position`), `TransformMatrix` (or `Rotation`,
//! `Orientation`), `ElementByteOrderMSB` (or `BinaryDataByteOrderMSB`), `CompressedData`
//! (a zlib stream), `HeaderSize` (-1: the data ends the file, uncompressed only) and
//! `ElementDataFile` (`LOCAL`, one file, a `%d` pattern with min max step, or `LIST`),
//! which must be the last field. Multi-channel images, other element types and other
//! dimensions are refused with the field and the value found.
//!
//! Geometry: as ITK reads it, the direction of axis i is row i of `TransformMatrix` (nine
//! numbers, row by row), `p = Offset + sum_i index_i * ElementSpacing_i * row_i`, in ITK's
//! world frame, which is LPS. `AnatomicalOrientation` is not used for geometry (ITK
//! ignores it too).

use super::samples::{
    finish_compressed, format_number, pattern_numbers, read_samples, read_split, sample_bytes, DataFiles,
    SampleLayout,
};
use super::stream::{OpenPart, Part, PlaneSource};
use super::{invalid, open, Endian, ReadError, SampleType};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::io::{BufRead, BufReader, Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Parsed header: fields in file order (keys as written), and for `ElementDataFile = LIST`
/// the lines after it.
struct Header {
    path: PathBuf,
    fields: Vec<(String, String)>,
    list: Vec<String>,
}

impl Header {
    fn get(&self, names: &[&str]) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| names.iter().any(|n| k.eq_ignore_ascii_case(n)))
            .map(|(_, v)| v.as_str())
    }

    fn numbers(&self, names: &[&str], field: &'static str, n: usize) -> Result<Option<Vec<f64>>, ReadError> {
        let Some(text) = self.get(names) else { return Ok(None) };
        let values: Vec<f64> =
            text.split_whitespace().map(|t| t.parse::<f64>().unwrap_or(f64::NAN)).collect();
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            let expected = if n == 9 { "nine finite numbers" } else { "three finite numbers" };
            return Err(invalid(&self.path, field, text, expected));
        }
        Ok(Some(values))
    }

    fn flag(&self, names: &[&str], field: &'static str) -> Result<bool, ReadError> {
        match self.get(names) {
            None => Ok(false),
            Some(v) if v.eq_ignore_ascii_case("true") || v == "1" => Ok(true),
            Some(v) if v.eq_ignore_ascii_case("false") || v == "0" => Ok(false),
            Some(v) => Err(invalid(&self.path, field, v, "True or False")),
        }
    }
}

/// Reads "Key = Value" lines up to and including `ElementDataFile`.
fn read_header(path: &Path, reader: &mut BufReader<std::fs::File>) -> Result<Header, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let mut fields = Vec::new();
    let mut line = Vec::new();
    loop {
        line.clear();
        if reader.read_until(b'\n', &mut line).map_err(read_error)? == 0 {
            return Err(invalid(
                path,
                "ElementDataFile",
                "missing",
                "the last field, naming the data (LOCAL for data after the header)",
            ));
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let Some((key, value)) = text.split_once('=') else {
            return Err(invalid(path, "header line", text, "\"Key = Value\""));
        };
        let (key, value) = (key.trim().to_string(), value.trim().to_string());
        let last = key.eq_ignore_ascii_case("ElementDataFile");
        fields.push((key, value));
        if last {
            break;
        }
    }
    let mut header = Header { path: path.to_path_buf(), fields, list: Vec::new() };
    if header.get(&["ElementDataFile"]).is_some_and(|v| v.starts_with("LIST")) {
        let mut rest = String::new();
        reader.read_to_string(&mut rest).map_err(read_error)?;
        header.list = rest.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect();
    }
    Ok(header)
}

/// Whether the first bytes look like a MetaImage header (a known first key).
pub(super) fn looks_like_metaimage(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(&head[..head.len().min(64)]);
    let key = text.split('=').next().unwrap_or_default().trim();
    ["ObjectType", "NDims", "Comment", "ObjectSubType", "TransformType"]
        .iter()
        .any(|k| key.eq_ignore_ascii_case(k))
        && text.contains('=')
}

fn sample_type(path: &Path, name: &str) -> Result<SampleType, ReadError> {
    Ok(match name {
        "MET_UCHAR" => SampleType::U8,
        "MET_CHAR" => SampleType::I8,
        "MET_USHORT" => SampleType::U16,
        "MET_SHORT" => SampleType::I16,
        "MET_UINT" => SampleType::U32,
        "MET_INT" => SampleType::I32,
        "MET_FLOAT" => SampleType::F32,
        "MET_DOUBLE" => SampleType::F64,
        other => {
            return Err(ReadError::UnsupportedSampleType {
                path: path.to_path_buf(),
                found: format!("MetaImage ElementType {other}"),
            })
        }
    })
}

fn geometry(h: &Header) -> Result<Geometry, ReadError> {
    let spacing = match h.numbers(&["ElementSpacing"], "ElementSpacing", 3)? {
        Some(s) => s,
        None => h.numbers(&["ElementSize"], "ElementSize", 3)?.unwrap_or_else(|| vec![1.0; 3]),
    };
    if spacing.iter().any(|s| *s <= 0.0) {
        return Err(invalid(&h.path, "ElementSpacing", format!("{spacing:?}"), "positive numbers"));
    }
    let origin = h.numbers(&["Offset", "Origin", "Position"], "Offset", 3)?.unwrap_or_else(|| vec![0.0; 3]);
    let matrix = h
        .numbers(&["TransformMatrix", "Rotation", "Orientation"], "TransformMatrix", 9)?
        .unwrap_or_else(|| vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let axis = |i: usize| [0, 1, 2].map(|j| matrix[3 * i + j] * spacing[i]);
    Ok(Geometry::Affine { origin: [origin[0], origin[1], origin[2]], axes: [axis(0), axis(1), axis(2)] })
}

/// The data files; `None` for LOCAL.
fn data_files(h: &Header) -> Result<Option<Vec<PathBuf>>, ReadError> {
    let path = &h.path;
    let spec = h.get(&["ElementDataFile"]).unwrap_or("LOCAL");
    if spec.eq_ignore_ascii_case("LOCAL") {
        return Ok(None);
    }
    let folder = path.parent().unwrap_or(Path::new("."));
    let resolve =
        |name: &str| if Path::new(name).is_absolute() { PathBuf::from(name) } else { folder.join(name) };
    if spec.starts_with("LIST") {
        if h.list.is_empty() {
            return Err(invalid(path, "ElementDataFile", spec, "LIST followed by one file name per line"));
        }
        return Ok(Some(h.list.iter().map(|n| resolve(n)).collect()));
    }
    let parts: Vec<&str> = spec.split_whitespace().collect();
    if parts.len() >= 3 && parts[0].contains('%') {
        let n: Vec<i64> =
            parts[1..].iter().take(3).map(|p| p.parse::<i64>()).collect::<Result<_, _>>().map_err(|_| {
                invalid(path, "ElementDataFile", spec, "a format, then integer min, max and step")
            })?;
        let (min, max, step) = (n[0], n[1], n.get(2).copied().unwrap_or(1));
        let numbers = pattern_numbers(min, max, step).filter(|_| step > 0).ok_or_else(|| {
            invalid(
                path,
                "ElementDataFile",
                spec,
                "min max step with min <= max, step > 0, at most 1000000 files",
            )
        })?;
        let files = numbers
            .map(|n| format_number(parts[0], n).map(|n| resolve(&n)))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                invalid(
                    path,
                    "ElementDataFile",
                    spec,
                    "one %d (optionally %0Nd, N at most 20) in the file name",
                )
            })?;
        return Ok(Some(files));
    }
    Ok(Some(vec![resolve(spec)]))
}

/// Where the samples of one stream start: `header_size` bytes in (-1: `bytes` before
/// the end, where `file_len` is known), or `None` when the stream is shorter.
fn data_start(
    path: &Path,
    file_len: Option<u64>,
    header_size: i64,
    bytes: u64,
) -> Result<Option<u64>, ReadError> {
    match (header_size, file_len) {
        (-1, Some(len)) => Ok(len.checked_sub(bytes)),
        (-1, None) => Err(invalid(path, "HeaderSize", -1, "-1 only for data in its own file")),
        (n, _) => Ok(Some(n as u64)),
    }
}

/// Opens one stream at its first sample, after `header_size` bytes (`data_start`), through
/// zlib when `compressed`; `bytes` are the samples' bytes it must hold.
fn open_data(
    path: &Path,
    mut reader: Box<dyn BufRead + Send>,
    file_len: Option<u64>,
    header_size: i64,
    compressed: bool,
    bytes: u64,
) -> Result<Box<dyn Read + Send>, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let truncated = |found| ReadError::Truncated { path: path.to_path_buf(), expected: bytes, found };
    let skip =
        data_start(path, file_len, header_size, bytes)?.ok_or_else(|| truncated(file_len.unwrap_or(0)))?;
    let skipped = std::io::copy(&mut reader.by_ref().take(skip), &mut std::io::sink()).map_err(read_error)?;
    if skipped < skip {
        return Err(truncated(0));
    }
    Ok(if compressed { Box::new(flate2::bufread::ZlibDecoder::new(reader)) } else { reader })
}

/// Reads `count` samples from one stream (`open_data`).
fn read_part(
    path: &Path,
    reader: Box<dyn BufRead + Send>,
    file_len: Option<u64>,
    header_size: i64,
    compressed: bool,
    layout: SampleLayout,
) -> Result<Samples, ReadError> {
    let SampleLayout { count, sample_type, endian } = layout;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let bytes = layout.bytes();
    let mut data = open_data(path, reader, file_len, header_size, compressed, bytes)?;
    let samples = read_samples(&mut data, count, sample_type, endian).map_err(read_error)?;
    if samples.len() < count {
        let found = (samples.len() * sample_type.width()) as u64;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: bytes, found });
    }
    if compressed {
        finish_compressed(path, &mut data, bytes)?;
    }
    Ok(samples)
}

/// A header read and checked, before any sample is.
struct Opened {
    /// The file, just after the header.
    reader: BufReader<std::fs::File>,
    dims: [usize; 3],
    compressed: bool,
    header_size: i64,
    layout: SampleLayout,
    geometry: Geometry,
    /// The data files; `None` for LOCAL.
    files: Option<Vec<PathBuf>>,
}

/// Reads and checks the header: everything `read_metaimage` checks before it reads a
/// sample, except the memory limit and the cap of one buffer.
fn open_header(path: &Path) -> Result<Opened, ReadError> {
    let mut reader = BufReader::with_capacity(1 << 20, open(path)?);
    let h = read_header(path, &mut reader)?;
    if let Some(t) = h.get(&["ObjectType"]).filter(|t| !t.eq_ignore_ascii_case("Image")) {
        return Err(invalid(path, "ObjectType", t, "Image"));
    }
    let ndims = h.get(&["NDims"]).ok_or_else(|| invalid(path, "NDims", "missing", "3"))?;
    if ndims != "3" {
        return Err(invalid(path, "NDims", ndims, "3 (mcube reads 3-D images)"));
    }
    if let Some(c) = h.get(&["ElementNumberOfChannels"]).filter(|c| *c != "1") {
        return Err(invalid(path, "ElementNumberOfChannels", c, "1 (mcube reads scalar images)"));
    }
    let size_text =
        h.get(&["DimSize"]).ok_or_else(|| invalid(path, "DimSize", "missing", "three positive integers"))?;
    let sizes: Vec<usize> = size_text
        .split_whitespace()
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| invalid(path, "DimSize", size_text, "three positive integers"))?;
    let dims: [usize; 3] =
        sizes.try_into().map_err(|_| invalid(path, "DimSize", size_text, "three positive integers"))?;
    let sample_type = sample_type(
        path,
        h.get(&["ElementType"])
            .ok_or_else(|| invalid(path, "ElementType", "missing", "MET_UCHAR ... MET_DOUBLE"))?,
    )?;
    let msb = h.flag(&["ElementByteOrderMSB", "BinaryDataByteOrderMSB"], "ElementByteOrderMSB")?;
    let endian = if msb { Endian::Big } else { Endian::Little };
    let compressed = h.flag(&["CompressedData"], "CompressedData")?;
    let header_size = match h.get(&["HeaderSize"]) {
        None => 0,
        Some(v) => v
            .parse::<i64>()
            .ok()
            .filter(|n| *n >= -1)
            .ok_or_else(|| invalid(path, "HeaderSize", v, "an integer from -1 up"))?,
    };
    if header_size == -1 && compressed {
        return Err(invalid(path, "HeaderSize", -1, "0 or more for compressed data"));
    }
    let geometry = geometry(&h)?;
    Volume::check_layout(dims, &geometry)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })?;
    // No cap yet: a volume read in windows may be larger than one buffer may be.
    if dims.iter().try_fold(sample_type.width() as u64, |b, &d| b.checked_mul(d as u64)).is_none() {
        return Err(invalid(path, "DimSize", size_text, "a volume of at most 2^64 bytes"));
    }
    let count: usize = dims.iter().product();
    let layout = SampleLayout { count, sample_type, endian };
    let files = data_files(&h)?;
    Ok(Opened { reader, dims, compressed, header_size, layout, geometry, files })
}

/// Reads a 3-D scalar MetaImage.
///
/// # Errors
/// `OpenFile`/`ReadFile` for the header or a data file; `InvalidHeader` naming the field
/// and the value; `UnsupportedSampleType`; `TooLarge`; `Truncated` naming the data file
/// that ends early; `InvalidVolume`; `DataOutsideFolder` for a data file that
/// `policy` does not allow.
pub fn read_metaimage(path: &Path, policy: DataFiles) -> Result<Volume, ReadError> {
    read_opened(path, open_header(path)?, policy)
}

/// `read_metaimage` once the header is read.
fn read_opened(path: &Path, opened: Opened, policy: DataFiles) -> Result<Volume, ReadError> {
    let Opened { reader, dims, compressed, header_size, layout, geometry, files } = opened;
    sample_bytes(path, &dims, layout.sample_type.width())?;
    let samples = match files {
        None => read_part(path, Box::new(reader), None, header_size, compressed, layout)?,
        Some(files) => {
            read_split(path, "ElementDataFile", &files, policy, layout, &|file, reader, len, share| {
                read_part(file, reader, Some(len), header_size, compressed, share)
            })?
        }
    };
    Volume::new(dims, samples, geometry, Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })
}

/// Opens a MetaImage to be read in windows of planes (`PlaneSource`), with the checks of
/// `read_metaimage` but the memory limit: uncompressed data in one stream (LOCAL, or one
/// data file) is read at its offset; compressed data and data split over several files
/// are read in order, each file opened when the reading reaches it.
///
/// # Errors
/// As `read_metaimage` for the header and the data files' names; the data's own errors
/// come when its windows are read.
pub fn open_metaimage_planes(path: &Path, policy: DataFiles) -> Result<PlaneSource, ReadError> {
    let mut opened = open_header(path)?;
    let Opened { dims, compressed, header_size, layout, .. } = opened;
    let SampleLayout { sample_type, endian, .. } = layout;
    let geometry = opened.geometry.clone();
    let bytes = layout.bytes();
    let at_offset = |data: &Path, mut reader: BufReader<std::fs::File>, attached: bool| {
        let read_error = |source| ReadError::ReadFile { path: data.to_path_buf(), source };
        let file_len = reader.get_ref().metadata().map_err(read_error)?.len();
        let here = reader.stream_position().map_err(read_error)?;
        let start = data_start(data, (!attached).then_some(file_len), header_size, bytes)?;
        let offset = start.and_then(|s| s.checked_add(here)).filter(|o| o.saturating_add(bytes) <= file_len);
        let offset = offset.ok_or_else(|| {
            let found = file_len.saturating_sub(here.saturating_add(header_size.max(0) as u64));
            ReadError::Truncated { path: data.to_path_buf(), expected: bytes, found }
        })?;
        let (file, rescale) = (reader.into_inner(), Rescale::IDENTITY);
        Ok(PlaneSource::new(data, file, dims, sample_type, endian, offset, geometry.clone(), rescale))
    };
    let parts = match opened.files.as_deref() {
        None if !compressed => return at_offset(path, opened.reader, true),
        Some([file]) if !compressed => {
            super::samples::check_data_file(path, file, policy)?;
            let reader = BufReader::with_capacity(1 << 20, open(file)?);
            return at_offset(file, reader, false);
        }
        None => {
            let open =
                move |file: &Path, reader| open_data(file, reader, None, header_size, compressed, bytes);
            let (samples, width) = (layout.count, sample_type.width());
            vec![Part::after_header(path, &mut opened.reader, samples, width, true, open)?]
        }
        Some(files) => {
            let share = bytes / files.len().max(1) as u64;
            let open: Arc<OpenPart> = Arc::new(move |file, reader, len| {
                open_data(file, reader, Some(len), header_size, compressed, share)
            });
            Part::split(path, "ElementDataFile", files, policy, layout, compressed, open)?
        }
    };
    let file = path.to_path_buf();
    let whole = Box::new(move || read_opened(&file, opened, policy));
    Ok(PlaneSource::in_order(path, parts, whole, dims, sample_type, endian, geometry, Rescale::IDENTITY))
}
