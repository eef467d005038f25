//! NRRD reader (`.nrrd` with attached data, `.nhdr` with detached data), after the NRRD
//! file format specification (teem, NRRD0001 to NRRD0005).
//!
//! Reads 3-D scalar volumes: `dimension: 3`, the integer and float `type`s mcube holds,
//! `encoding` raw or gzip, `endian`, `sizes`, the geometry from `space` (or `space
//! dimension: 3`), `space directions` and `space origin` (or, without a space, `spacings`),
//! `space units` (mm, cm, m, um), and for the data `data file` (one file, a `%d` pattern
//! with min max step, or `LIST`), `line skip` and `byte skip` (-1: the data ends the file,
//! raw only). Line skip applies to the file before decompression, byte skip after it, as
//! the specification says. Anything else a 3-D scalar reader needs to know is refused with
//! the field and the value found: 4-D or vector volumes, `block` and 64-bit types, bzip2,
//! text and hex encodings.
//!
//! Geometry: `p = origin + i * d0 + j * d1 + k * d2` in the named space, converted once to
//! LPS (RAS negates x and y, LAS y). A space with no anatomical meaning (`scanner-xyz`,
//! `3D-right-handed`, `3D-left-handed`, or only `spacings`) is taken as LPS, with a note.
//! Comments are ignored, and so are key/value pairs (`key:=value`) but for the segment
//! names and colours of a 3D Slicer segmentation (`read_nrrd_segments`).

use super::colour::Rgba;
use super::label_names::LabelEntry;
use super::samples::{
    finish_compressed, format_number, pattern_numbers, read_samples, read_split, sample_bytes, DataFiles,
    SampleLayout,
};
use super::stream::{OpenPart, Part, PlaneSource};
use super::{invalid, open, Endian, ReadError, SampleType};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Parsed header fields, keys lower-cased with their values trimmed, in file order, and
/// the key/value pairs as written (values unescaped).
struct Header {
    path: PathBuf,
    fields: Vec<(String, String)>,
    key_values: Vec<(String, String)>,
}

impl Header {
    /// The value of the first field among `names` (the spellings the specification allows).
    fn get(&self, names: &[&str]) -> Option<&str> {
        self.fields.iter().find(|(k, _)| names.contains(&k.as_str())).map(|(_, v)| v.as_str())
    }

    fn required(&self, name: &'static str) -> Result<&str, ReadError> {
        self.get(&[name])
            .ok_or_else(|| invalid(&self.path, name, "missing", "a value (the field is required)"))
    }
}

/// Whether the first bytes are an NRRD magic line.
pub(super) fn looks_like_nrrd(head: &[u8]) -> bool {
    head.len() >= 8 && head.starts_with(b"NRRD000") && (b'1'..=b'5').contains(&head[7])
}

/// Reads the header lines: up to a blank line (data attached) or the end (detached).
fn read_header(path: &Path, reader: &mut BufReader<std::fs::File>) -> Result<Header, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let mut line = Vec::new();
    reader.read_until(b'\n', &mut line).map_err(read_error)?;
    if !looks_like_nrrd(&line) {
        return Err(invalid(
            path,
            "magic",
            String::from_utf8_lossy(&line[..line.len().min(16)]).trim(),
            "NRRD0001 to NRRD0005",
        ));
    }
    let (mut fields, mut key_values) = (Vec::new(), Vec::new());
    loop {
        line.clear();
        if reader.read_until(b'\n', &mut line).map_err(read_error)? == 0 {
            break;
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end_matches(['\n', '\r']);
        if text.is_empty() {
            break;
        }
        if text.starts_with('#') {
            continue;
        }
        if let Some((key, value)) = text.split_once(":=") {
            key_values.push((key.to_string(), unescape(value)));
            continue;
        }
        let Some((key, value)) = text.split_once(": ") else {
            return Err(invalid(
                path,
                "header line",
                text,
                "\"field: value\", \"key:=value\" or a # comment",
            ));
        };
        fields.push((key.trim().to_ascii_lowercase(), value.trim().to_string()));
        // The list of data files runs to the end of the header.
        if matches!(key.trim(), "data file" | "datafile") && value.trim().starts_with("LIST") {
            let mut rest = String::new();
            reader.read_to_string(&mut rest).map_err(read_error)?;
            fields.push(("data file list".into(), rest));
            break;
        }
    }
    Ok(Header { path: path.to_path_buf(), fields, key_values })
}

/// A key/value pair's value with its escapes (`\\n` a line break, `\\\\` a backslash) undone.
fn unescape(value: &str) -> String {
    let mut out = String::with_capacity(value.len());
    let mut chars = value.chars();
    while let Some(c) = chars.next() {
        match (c, chars.clone().next()) {
            ('\\', Some('n')) => {
                out.push('\n');
                chars.next();
            }
            ('\\', Some('\\')) => {
                out.push('\\');
                chars.next();
            }
            (c, _) => out.push(c),
        }
    }
    out
}

/// The segments of a 3D Slicer segmentation (`.seg.nrrd`) by label value, from the
/// header's key/value pairs `Segment<k>_Name`, `Segment<k>_Color` (three values in [0, 1])
/// and `Segment<k>_LabelValue`; empty for an NRRD without them. A segment without a whole
/// label value is left out (with a warning), and a colour that is not three numbers is
/// none: the names only describe the map, which is read and checked on its own.
///
/// # Errors
/// `OpenFile`/`ReadFile`; `InvalidHeader` when the file is not an NRRD.
pub fn read_nrrd_segments(path: &Path) -> Result<BTreeMap<i64, LabelEntry>, ReadError> {
    let mut reader = BufReader::new(open(path)?);
    let header = read_header(path, &mut reader)?;
    let value = |k: &str, field: &str| {
        let key = format!("Segment{k}_{field}");
        header.key_values.iter().find(|(name, _)| *name == key).map(|(_, v)| v.trim())
    };
    let mut segments = BTreeMap::new();
    for (key, name) in &header.key_values {
        let Some(k) = key.strip_prefix("Segment").and_then(|rest| rest.strip_suffix("_Name")) else {
            continue;
        };
        if k.is_empty() || !k.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Some(label) = value(k, "LabelValue").and_then(|v| v.parse::<i64>().ok()) else {
            log::warn!(
                "{}: segment {k} ({}) has no whole Segment{k}_LabelValue; its name is not used",
                path.display(),
                name.escape_debug()
            );
            continue;
        };
        let colour = value(k, "Color").and_then(|v| {
            let c: Vec<f64> = v.split_whitespace().map(str::parse).collect::<Result<_, _>>().ok()?;
            (c.len() == 3 && c.iter().all(|x| x.is_finite()))
                .then(|| Rgba::from_unit([c[0], c[1], c[2], 1.0]))
        });
        segments.entry(label).or_insert(LabelEntry { name: name.trim().to_string(), colour });
    }
    Ok(segments)
}

fn sample_type(path: &Path, name: &str) -> Result<SampleType, ReadError> {
    Ok(match name {
        "signed char" | "int8" | "int8_t" => SampleType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => SampleType::I16,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => SampleType::U16,
        "int" | "signed int" | "int32" | "int32_t" => SampleType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::U32,
        "float" => SampleType::F32,
        "double" => SampleType::F64,
        other => {
            return Err(ReadError::UnsupportedSampleType {
                path: path.to_path_buf(),
                found: format!("NRRD type \"{other}\""),
            })
        }
    })
}

/// How the data is compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Raw,
    Gzip,
}

fn encoding(path: &Path, name: &str) -> Result<Encoding, ReadError> {
    match name {
        "raw" => Ok(Encoding::Raw),
        "gzip" | "gz" => Ok(Encoding::Gzip),
        "bzip2" | "bz2" | "text" | "txt" | "ascii" | "hex" => {
            Err(invalid(path, "encoding", name, "raw or gzip (mcube does not read bzip2, text or hex data; re-save the file with raw or gzip encoding)"))
        }
        other => Err(invalid(path, "encoding", other, "raw or gzip")),
    }
}

/// Parses "(a,b,c)"; `none` is `None`.
fn parse_vector(path: &Path, field: &'static str, text: &str) -> Result<Option<[f64; 3]>, ReadError> {
    if text == "none" {
        return Ok(None);
    }
    let bad = || invalid(path, field, text, "vectors like (0.5,0,0), one per axis");
    let inner = text.strip_prefix('(').and_then(|t| t.strip_suffix(')')).ok_or_else(bad)?;
    let values: Vec<f64> =
        inner.split(',').map(|v| v.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    match values[..] {
        [x, y, z] if values.iter().all(|v| v.is_finite()) => Ok(Some([x, y, z])),
        _ => Err(bad()),
    }
}

/// Splits "(a,b,c) (d,e,f) none" into its vectors (spaces inside parentheses allowed).
fn vector_list(text: &str) -> Vec<String> {
    let mut items = Vec::new();
    let mut current = String::new();
    let mut depth = 0;
    for c in text.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            _ => {}
        }
        if c.is_whitespace() && depth == 0 {
            if !current.is_empty() {
                items.push(std::mem::take(&mut current));
            }
        } else if !c.is_whitespace() {
            current.push(c);
        }
    }
    if !current.is_empty() {
        items.push(current);
    }
    items
}

/// The map from the named space to LPS, per axis (+1 or -1); a space without anatomical
/// meaning is taken as LPS, with a note.
fn space_to_lps(path: &Path, space: &str) -> Result<[f64; 3], ReadError> {
    match space.to_ascii_lowercase().as_str() {
        "right-anterior-superior" | "ras" => Ok([-1.0, -1.0, 1.0]),
        "left-anterior-superior" | "las" => Ok([1.0, -1.0, 1.0]),
        "left-posterior-superior" | "lps" => Ok([1.0, 1.0, 1.0]),
        "scanner-xyz" | "3d-right-handed" | "3d-left-handed" => {
            log::info!("{}: space \"{space}\" names no patient axes; its x, y, z are taken as LPS", path.display());
            Ok([1.0, 1.0, 1.0])
        }
        other => Err(invalid(
            path,
            "space",
            other,
            "a 3-D space: right-anterior-superior, left-anterior-superior, left-posterior-superior, scanner-xyz, 3D-right-handed or 3D-left-handed",
        )),
    }
}

/// Millimetres per unit of `space units`.
fn unit_mm(path: &Path, units: &str) -> Result<f64, ReadError> {
    let names: Vec<&str> = units.split_whitespace().map(|u| u.trim_matches('"')).collect();
    let first = names.first().copied().unwrap_or("mm");
    if names.iter().any(|u| *u != first) {
        return Err(invalid(path, "space units", units, "one unit for all three axes"));
    }
    match first {
        "mm" | "" => Ok(1.0),
        "cm" => Ok(10.0),
        "m" => Ok(1000.0),
        "um" | "micron" => Ok(1e-3),
        other => Err(invalid(path, "space units", other, "mm, cm, m or um")),
    }
}

/// The geometry in LPS mm.
fn geometry(h: &Header) -> Result<Geometry, ReadError> {
    let path = &h.path;
    let directions = h.get(&["space directions"]);
    let space = h.get(&["space"]);
    let space_dimension = h.get(&["space dimension"]);
    if let Some(d) = space_dimension.filter(|d| *d != "3") {
        return Err(invalid(path, "space dimension", d, "3"));
    }
    let flip = match space {
        Some(s) => space_to_lps(path, s)?,
        None => {
            if space_dimension.is_some() {
                log::info!(
                    "{}: space dimension 3 without a space name; x, y, z taken as LPS",
                    path.display()
                );
            }
            [1.0; 3]
        }
    };
    let mm = unit_mm(path, h.get(&["space units"]).unwrap_or("mm"))?;
    let origin = match h.get(&["space origin"]) {
        Some(o) => parse_vector(path, "space origin", o)?
            .ok_or_else(|| invalid(path, "space origin", o, "a vector like (0,0,0)"))?,
        None => [0.0; 3],
    };
    let to_lps = |v: [f64; 3]| [v[0] * flip[0] * mm, v[1] * flip[1] * mm, v[2] * flip[2] * mm];
    let Some(directions) = directions else {
        // No directions: axis-aligned steps of `spacings` (or 1) along the space's axes.
        let spacings = match h.get(&["spacings"]) {
            Some(s) => {
                let v: Vec<f64> =
                    s.split_whitespace().map(|t| t.parse::<f64>().unwrap_or(f64::NAN)).collect();
                match v[..] {
                    [x, y, z] if v.iter().all(|s| s.is_finite() && *s != 0.0) => [x, y, z],
                    _ => return Err(invalid(path, "spacings", s, "three finite, non-zero numbers")),
                }
            }
            None => {
                log::warn!("{}: no space directions or spacings; taking steps of 1 mm", path.display());
                [1.0; 3]
            }
        };
        if space.is_none() && space_dimension.is_none() {
            log::info!(
                "{}: no world space in the header; axes taken as LPS, spacings {spacings:?} mm",
                path.display()
            );
        }
        let [x, y, z] = spacings;
        return Ok(Geometry::Affine {
            origin: to_lps(origin),
            axes: [to_lps([x, 0.0, 0.0]), to_lps([0.0, y, 0.0]), to_lps([0.0, 0.0, z])],
        });
    };
    let list = vector_list(directions);
    let axes: Vec<[f64; 3]> = list
        .iter()
        .map(|v| parse_vector(path, "space directions", v))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| {
            invalid(
                path,
                "space directions",
                directions,
                "three vectors, one per axis (no \"none\": mcube reads scalar 3-D volumes)",
            )
        })?;
    Ok(Geometry::Affine { origin: to_lps(origin), axes: [to_lps(axes[0]), to_lps(axes[1]), to_lps(axes[2])] })
}

/// The data files: `None` for data attached after the header.
fn data_files(h: &Header) -> Result<Option<Vec<PathBuf>>, ReadError> {
    let path = &h.path;
    let Some(spec) = h.get(&["data file", "datafile"]) else { return Ok(None) };
    let folder = path.parent().unwrap_or(Path::new("."));
    let resolve = |name: &str| {
        let p = Path::new(name);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            folder.join(p)
        }
    };
    if spec.starts_with("LIST") {
        let list = h.get(&["data file list"]).unwrap_or_default();
        let files: Vec<PathBuf> =
            list.lines().map(str::trim).filter(|l| !l.is_empty()).map(resolve).collect();
        if files.is_empty() {
            return Err(invalid(
                path,
                "data file",
                "LIST with no file names after it",
                "one file name per line",
            ));
        }
        return Ok(Some(files));
    }
    let parts: Vec<&str> = spec.split_whitespace().collect();
    if parts.len() >= 4 && parts[0].contains('%') {
        let numbers: Vec<i64> = parts[1..4]
            .iter()
            .map(|p| p.parse::<i64>())
            .collect::<Result<_, _>>()
            .map_err(|_| invalid(path, "data file", spec, "a format, then integer min, max and step"))?;
        let (min, max, step) = (numbers[0], numbers[1], numbers[2]);
        let numbers = pattern_numbers(min, max, step).ok_or_else(|| {
            invalid(path, "data file", spec, "min max step that reach max from min in at most 1000000 files")
        })?;
        let files = numbers
            .map(|n| format_number(parts[0], n).map(|n| resolve(&n)))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                invalid(path, "data file", spec, "one %d (optionally %0Nd, N at most 20) in the file name")
            })?;
        return Ok(Some(files));
    }
    Ok(Some(vec![resolve(spec)]))
}

/// Skips `count` lines of `reader`: the bytes they took, or `None` when the stream ends
/// first.
fn skip_lines(reader: &mut dyn BufRead, count: u64) -> std::io::Result<Option<u64>> {
    let mut line = Vec::new();
    let mut consumed = 0u64;
    for _ in 0..count {
        line.clear();
        let n = reader.read_until(b'\n', &mut line)? as u64;
        if n == 0 {
            return Ok(None);
        }
        consumed += n;
    }
    Ok(Some(consumed))
}

/// Opens one data stream at its first sample: line skip on the stored bytes, then byte
/// skip after decompression (from the end for -1, raw only, where `file_len` is known);
/// `bytes` are the samples' bytes the stream must hold.
fn open_data(
    path: &Path,
    mut reader: Box<dyn BufRead + Send>,
    file_len: Option<u64>,
    (line_skip, byte_skip): (u64, i64),
    encoding: Encoding,
    bytes: u64,
) -> Result<Box<dyn Read + Send>, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let truncated = |found| ReadError::Truncated { path: path.to_path_buf(), expected: bytes, found };
    // The data ends before the lines to skip do.
    let consumed = skip_lines(&mut reader, line_skip).map_err(read_error)?.ok_or_else(|| truncated(0))?;
    let mut data: Box<dyn Read + Send> = match encoding {
        Encoding::Raw => reader,
        Encoding::Gzip => Box::new(flate2::bufread::MultiGzDecoder::new(reader)),
    };
    let skip = if byte_skip == -1 {
        let Some(len) = file_len else {
            return Err(invalid(path, "byte skip", -1, "-1 only for data in its own file"));
        };
        len.checked_sub(consumed + bytes).ok_or_else(|| truncated(len.saturating_sub(consumed)))?
    } else {
        byte_skip as u64
    };
    let skipped = std::io::copy(&mut data.by_ref().take(skip), &mut std::io::sink()).map_err(read_error)?;
    if skipped < skip {
        return Err(truncated(0));
    }
    Ok(data)
}

/// Where the samples of one raw data stream start in its file (`open_data`'s skips on
/// the file's bytes), once the file is known to hold them all.
fn raw_offset(
    path: &Path,
    reader: &mut BufReader<std::fs::File>,
    attached: bool,
    (line_skip, byte_skip): (u64, i64),
    bytes: u64,
) -> Result<u64, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let truncated = |found| ReadError::Truncated { path: path.to_path_buf(), expected: bytes, found };
    let file_len = reader.get_ref().metadata().map_err(read_error)?.len();
    skip_lines(reader, line_skip).map_err(read_error)?.ok_or_else(|| truncated(0))?;
    let after_lines = reader.stream_position().map_err(read_error)?;
    let start = match byte_skip {
        -1 if attached => return Err(invalid(path, "byte skip", -1, "-1 only for data in its own file")),
        -1 => file_len.checked_sub(bytes).filter(|o| *o >= after_lines),
        skip => after_lines.checked_add(skip as u64),
    };
    start.filter(|o| o.saturating_add(bytes) <= file_len).ok_or_else(|| {
        truncated(file_len.saturating_sub(after_lines.saturating_add(byte_skip.max(0) as u64)))
    })
}

/// Reads `count` samples from one data stream (`open_data`).
fn read_part(
    path: &Path,
    reader: Box<dyn BufRead + Send>,
    file_len: Option<u64>,
    skips: (u64, i64),
    encoding: Encoding,
    layout: SampleLayout,
) -> Result<Samples, ReadError> {
    let SampleLayout { count, sample_type, endian } = layout;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let bytes = layout.bytes();
    let mut data = open_data(path, reader, file_len, skips, encoding, bytes)?;
    let samples = read_samples(&mut data, count, sample_type, endian).map_err(read_error)?;
    if samples.len() < count {
        let found = (samples.len() * sample_type.width()) as u64;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: bytes, found });
    }
    if encoding == Encoding::Gzip {
        finish_compressed(path, &mut data, bytes)?;
    }
    Ok(samples)
}

/// A header read and checked, before any sample is.
struct Opened {
    /// The file, just after the header.
    reader: BufReader<std::fs::File>,
    dims: [usize; 3],
    encoding: Encoding,
    /// Line skip and byte skip.
    skips: (u64, i64),
    layout: SampleLayout,
    geometry: Geometry,
    /// The data files; `None` for data attached.
    files: Option<Vec<PathBuf>>,
}

/// Reads and checks the header: everything `read_nrrd` checks before it reads a sample,
/// except the memory limit and the cap of one buffer.
fn open_header(path: &Path) -> Result<Opened, ReadError> {
    let mut reader = BufReader::with_capacity(1 << 20, open(path)?);
    let h = read_header(path, &mut reader)?;
    let dimension = h.required("dimension")?;
    if dimension != "3" {
        return Err(invalid(path, "dimension", dimension, "3 (mcube reads scalar 3-D volumes)"));
    }
    let sample_type = sample_type(path, h.required("type")?)?;
    let sizes_text = h.required("sizes")?;
    let sizes: Vec<usize> = sizes_text
        .split_whitespace()
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| invalid(path, "sizes", sizes_text, "three positive integers"))?;
    let dims: [usize; 3] =
        sizes.try_into().map_err(|_| invalid(path, "sizes", sizes_text, "three positive integers"))?;
    let encoding = encoding(path, h.required("encoding")?)?;
    let endian = match (h.get(&["endian"]), sample_type.width()) {
        (Some("little"), _) => Endian::Little,
        (Some("big"), _) => Endian::Big,
        (Some(other), _) => return Err(invalid(path, "endian", other, "little or big")),
        (None, 1) => Endian::Little,
        (None, _) => {
            return Err(invalid(path, "endian", "missing", "little or big (required for multi-byte types)"))
        }
    };
    let number = |names: &[&str], field: &'static str| -> Result<i64, ReadError> {
        match h.get(names) {
            None => Ok(0),
            Some(v) => v
                .parse::<i64>()
                .ok()
                .filter(|n| *n >= -1)
                .ok_or_else(|| invalid(path, field, v, "an integer from -1 up")),
        }
    };
    let line_skip = number(&["line skip", "lineskip"], "line skip")?;
    let byte_skip = number(&["byte skip", "byteskip"], "byte skip")?;
    if line_skip < 0 {
        return Err(invalid(path, "line skip", line_skip, "0 or more"));
    }
    if byte_skip == -1 && encoding != Encoding::Raw {
        return Err(invalid(path, "byte skip", -1, "0 or more with gzip encoding (-1 is for raw data only)"));
    }
    let geometry = geometry(&h)?;
    Volume::check_layout(dims, &geometry)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })?;
    // No cap yet: a volume read in windows may be larger than one buffer may be.
    if dims.iter().try_fold(sample_type.width() as u64, |b, &d| b.checked_mul(d as u64)).is_none() {
        return Err(invalid(path, "sizes", sizes_text, "a volume of at most 2^64 bytes"));
    }
    let count: usize = dims.iter().product();
    let layout = SampleLayout { count, sample_type, endian };
    let files = data_files(&h)?;
    let skips = (line_skip as u64, byte_skip);
    Ok(Opened { reader, dims, encoding, skips, layout, geometry, files })
}

/// Reads a 3-D scalar NRRD volume, data attached or detached.
///
/// # Errors
/// `OpenFile`/`ReadFile` for the header or a data file; `InvalidHeader` naming the field
/// and the value for anything outside the module comment's list; `UnsupportedSampleType`;
/// `TooLarge`; `Truncated` naming the data file that ends early; `InvalidVolume`;
/// `DataOutsideFolder` for a data file that `policy` does not allow.
pub fn read_nrrd(path: &Path, policy: DataFiles) -> Result<Volume, ReadError> {
    read_opened(path, open_header(path)?, policy)
}

/// `read_nrrd` once the header is read.
fn read_opened(path: &Path, opened: Opened, policy: DataFiles) -> Result<Volume, ReadError> {
    let Opened { mut reader, dims, encoding, skips, layout, geometry, files } = opened;
    sample_bytes(path, &dims, layout.sample_type.width())?;
    let SampleLayout { count, sample_type, endian } = layout;
    let samples = match files {
        None => {
            // Attached gzip data without skipped lines: inflated in one call when it is
            // the plain case (`gzip` says which), else streamed.
            let mut inflated = None;
            if encoding == Encoding::Gzip && skips.0 == 0 {
                let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
                let at = reader.stream_position().map_err(read_error)?;
                let file_len = reader.get_ref().metadata().map_err(read_error)?.len();
                let start = skips.1 as u64;
                inflated = super::gzip::read_samples(path, at, file_len, start, count, sample_type, endian)?;
            }
            match inflated {
                Some(samples) => samples,
                None => read_part(path, Box::new(reader), None, skips, encoding, layout)?,
            }
        }
        Some(files) => read_split(path, "data file", &files, policy, layout, &|file, reader, len, share| {
            read_part(file, reader, Some(len), skips, encoding, share)
        })?,
    };
    Volume::new(dims, samples, geometry, Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })
}

/// Opens an NRRD volume to be read in windows of planes (`PlaneSource`), with the checks
/// of `read_nrrd` but the memory limit: raw data in one stream (attached, or one data
/// file) is read at its offset; gzip data and data split over several files are read in
/// order, each file opened when the reading reaches it.
///
/// # Errors
/// As `read_nrrd` for the header and the data files' names; the data's own errors come
/// when its windows are read.
pub fn open_nrrd_planes(path: &Path, policy: DataFiles) -> Result<PlaneSource, ReadError> {
    let mut opened = open_header(path)?;
    let Opened { dims, encoding, skips, layout, .. } = opened;
    let SampleLayout { sample_type, endian, .. } = layout;
    let geometry = opened.geometry.clone();
    let bytes = layout.bytes();
    let at_offset = |data: &Path, mut reader: BufReader<std::fs::File>, attached: bool| {
        let offset = raw_offset(data, &mut reader, attached, skips, bytes)?;
        let (file, rescale) = (reader.into_inner(), Rescale::IDENTITY);
        Ok(PlaneSource::new(data, file, dims, sample_type, endian, offset, geometry.clone(), rescale))
    };
    let parts = match opened.files.as_deref() {
        None if encoding == Encoding::Raw => return at_offset(path, opened.reader, true),
        Some([file]) if encoding == Encoding::Raw => {
            super::samples::check_data_file(path, file, policy)?;
            let reader = BufReader::with_capacity(1 << 20, open(file)?);
            return at_offset(file, reader, false);
        }
        None => {
            let open = move |file: &Path, reader| open_data(file, reader, None, skips, encoding, bytes);
            let (samples, width) = (layout.count, sample_type.width());
            vec![Part::after_header(path, &mut opened.reader, samples, width, true, open)?]
        }
        Some(files) => {
            let share = bytes / files.len().max(1) as u64;
            let open: Arc<OpenPart> =
                Arc::new(move |file, reader, len| open_data(file, reader, Some(len), skips, encoding, share));
            Part::split(path, "data file", files, policy, layout, encoding == Encoding::Gzip, open)?
        }
    };
    let file = path.to_path_buf();
    let whole = Box::new(move || read_opened(&file, opened, policy));
    Ok(PlaneSource::in_order(path, parts, whole, dims, sample_type, endian, geometry, Rescale::IDENTITY))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_lists_split_on_outer_spaces() {
        assert_eq!(vector_list("(1, 0,0) (0,1,0)  none"), ["(1,0,0)", "(0,1,0)", "none"]);
    }

    #[test]
    fn a_segmentation_names_and_colours_its_segments() {
        let dir = std::env::temp_dir().join(format!("mcube-seg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.seg.nrrd");
        let header = concat!(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n",
            "Segment0_Color:=0.992157 0.909804 0.619608\nSegment0_LabelValue:=1\nSegment0_Name:=ribs\n",
            "Segment1_Name:=a \\\\ b\\nc\nSegment1_LabelValue:=5\nSegment1_Color:=red\n",
            "Segment2_Name:=no value\n",
            "Segment3_Name:=x\nSegment3_LabelValue:=five\n",
            "Segment10_LabelValue:=7\nSegment10_Name:=ten\nSegment10_Color:=0 0.5 1\n",
            "Segment_Name:=not a segment\n\n"
        );
        let mut bytes = header.as_bytes().to_vec();
        bytes.extend([0u8; 8]);
        std::fs::write(&path, bytes).unwrap();
        let segments = read_nrrd_segments(&path).unwrap();
        let entry =
            |name: &str, colour: Option<[u8; 4]>| LabelEntry { name: name.into(), colour: colour.map(Rgba) };
        assert_eq!(segments.len(), 3, "{segments:?}");
        assert_eq!(segments[&1], entry("ribs", Some([253, 232, 158, 255])));
        // Escapes undone; a colour that is not three numbers is none.
        assert_eq!(segments[&5], entry("a \\ b\nc", None));
        assert_eq!(segments[&7], entry("ten", Some([0, 128, 255, 255])));
        // A plain NRRD has none; a file that is not one is an error.
        std::fs::write(&path, "NRRD0004\ntype: uchar\n\n").unwrap();
        assert!(read_nrrd_segments(&path).unwrap().is_empty());
        std::fs::write(&path, "P5 2 2\n").unwrap();
        assert!(read_nrrd_segments(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
