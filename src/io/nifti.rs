//! NIfTI reader (`.nii`, `.nii.gz`): a NIfTI-1 header through the `nifti` crate, a
//! NIfTI-2 header (540 bytes, 64-bit dimensions and offsets, f64 fields; the `nifti` crate
//! reads only NIfTI-1) by our own code, and the samples and the geometry by our own code for
//! both.
//!
//! Geometry: the sform when `sform_code > 0`, else the qform when `qform_code > 0` (the
//! quaternion is turned into a rotation here, with |pixdim| as the voxel size, so negative
//! pixdim values cannot make it fail), else a plain scaling by |pixdim| (an ANALYZE-style
//! file; a warning says so). NIfTI world space is RAS; it is converted once to LPS by
//! negating x and y. `scl_slope = 0` means no scaling; a slope or intercept that is not
//! finite is an error. A .nii.gz is read to its end: every declared frame must be there,
//! at most 1 MiB more, and every gzip member's CRC-32 and length must match. For 4-D files one
//! volume is read: the first, with a warning, or the one asked for. Header/image pairs
//! (`.hdr` + `.img`, NIfTI-1 `ni1` or NIfTI-2 `ni2`) are recognised and refused with a clear
//! message.

use super::samples::{declared_bytes, finish_compressed, read_at, read_samples, sample_bytes};
use super::stream::{Part, PlaneSource};
use super::{invalid, open_decompressed, Endian, ReadError, SampleType};
use crate::volume::{Geometry, Rescale, Volume};
use ::nifti::{Endianness, NiftiHeader};

/// The header fields the reader uses, from either version.
struct Header {
    /// "NIfTI-1" or "NIfTI-2".
    version: &'static str,
    /// Bytes of the header proper (348 or 540).
    size: u64,
    dim: [i64; 8],
    datatype: i16,
    pixdim: [f64; 8],
    vox_offset: f64,
    scl_slope: f64,
    scl_inter: f64,
    qform_code: i32,
    sform_code: i32,
    quatern: [f64; 3],
    qoffset: [f64; 3],
    srow: [[f64; 4]; 3],
    endian: Endian,
}

impl Header {
    fn from_nifti1(h: &NiftiHeader) -> Header {
        Header {
            version: "NIfTI-1",
            size: 348,
            // The crate stores dim as u16; the standard's field is a signed short (-16 is
            // -16, not 65520).
            dim: h.dim.map(|d| i64::from(d as i16)),
            datatype: h.datatype,
            pixdim: h.pixdim.map(f64::from),
            vox_offset: h.vox_offset.into(),
            scl_slope: h.scl_slope.into(),
            scl_inter: h.scl_inter.into(),
            qform_code: h.qform_code.into(),
            sform_code: h.sform_code.into(),
            quatern: [h.quatern_b, h.quatern_c, h.quatern_d].map(f64::from),
            qoffset: [h.quatern_x, h.quatern_y, h.quatern_z].map(f64::from),
            srow: [h.srow_x, h.srow_y, h.srow_z].map(|r| r.map(f64::from)),
            endian: match h.endianness {
                Endianness::Little => Endian::Little,
                Endianness::Big => Endian::Big,
            },
        }
    }

    /// Parses a NIfTI-2 header (the layout of nifti2.h: sizeof_hdr, magic, datatype,
    /// bitpix, dim[8] i64, intent_p1..3, pixdim[8], vox_offset i64, scl_slope, scl_inter,
    /// ..., qform_code, sform_code, quatern_b..d, qoffset_x..z, srow_x..z).
    fn from_nifti2(head: &[u8; 540]) -> Header {
        let endian = if i32::from_le_bytes(head[0..4].try_into().unwrap()) == 540 {
            Endian::Little
        } else {
            Endian::Big
        };
        let bytes = |at: usize, n: usize| -> [u8; 8] {
            let mut b = [0u8; 8];
            let src = &head[at..at + n];
            match endian {
                Endian::Little => b[..n].copy_from_slice(src),
                Endian::Big => {
                    // Right-align so from_be_bytes on the full width reads the value.
                    b[8 - n..].copy_from_slice(src)
                }
            }
            b
        };
        let int = |at: usize, n: usize| -> i64 {
            let b = bytes(at, n);
            let v = match endian {
                Endian::Little => i64::from_le_bytes(b),
                Endian::Big => i64::from_be_bytes(b),
            };
            // Sign-extend the narrower fields.
            let shift = 64 - 8 * n as u32;
            (v << shift) >> shift
        };
        let real = |at: usize| -> f64 {
            let b = bytes(at, 8);
            match endian {
                Endian::Little => f64::from_le_bytes(b),
                Endian::Big => f64::from_be_bytes(b),
            }
        };
        let reals = |at: usize| -> [f64; 4] { [0, 1, 2, 3].map(|i| real(at + 8 * i)) };
        Header {
            version: "NIfTI-2",
            size: 540,
            dim: [0, 1, 2, 3, 4, 5, 6, 7].map(|i| int(16 + 8 * i, 8)),
            datatype: int(12, 2) as i16,
            pixdim: [0, 1, 2, 3, 4, 5, 6, 7].map(|i| real(104 + 8 * i)),
            vox_offset: int(168, 8) as f64,
            scl_slope: real(176),
            scl_inter: real(184),
            qform_code: int(344, 4) as i32,
            sform_code: int(348, 4) as i32,
            quatern: [real(352), real(360), real(368)],
            qoffset: [real(376), real(384), real(392)],
            srow: [reals(400), reals(432), reals(464)],
            endian,
        }
    }
}
use std::io::Read;
use std::path::Path;

/// What a header's first bytes say.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum HeaderKind {
    Nifti1,
    Nifti2,
}

/// Recognises a NIfTI header from its first bytes (at least 348 for NIfTI-1).
pub(super) fn header_kind(head: &[u8]) -> Option<HeaderKind> {
    if head.len() < 8 {
        return None;
    }
    let size = [
        i32::from_le_bytes(head[0..4].try_into().unwrap()),
        i32::from_be_bytes(head[0..4].try_into().unwrap()),
    ];
    if size.contains(&540) && (&head[4..7] == b"n+2" || &head[4..7] == b"ni2") {
        return Some(HeaderKind::Nifti2);
    }
    if size.contains(&348) && head.len() >= 348 && (&head[344..347] == b"n+1" || &head[344..347] == b"ni1") {
        return Some(HeaderKind::Nifti1);
    }
    None
}

/// Options for `read_nifti`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NiftiOptions {
    /// Which volume of a 4-D file to read (default: the first, with a warning).
    pub frame_index: Option<usize>,
}

fn sample_type(path: &Path, datatype: i16) -> Result<SampleType, ReadError> {
    Ok(match datatype {
        2 => SampleType::U8,
        4 => SampleType::I16,
        8 => SampleType::I32,
        16 => SampleType::F32,
        64 => SampleType::F64,
        256 => SampleType::I8,
        512 => SampleType::U16,
        768 => SampleType::U32,
        other => {
            let name = match other {
                32 => "complex64",
                128 => "rgb24",
                1024 => "i64",
                1280 => "u64",
                1536 => "float128",
                1792 => "complex128",
                2048 => "complex256",
                2304 => "rgba32",
                _ => "unknown",
            };
            return Err(ReadError::UnsupportedSampleType {
                path: path.to_path_buf(),
                found: format!("{name} (NIfTI datatype {other})"),
            });
        }
    })
}

/// Rotation matrix of the unit quaternion (a, b, c, d), a = sqrt(1 - b^2 - c^2 - d^2).
/// As the NIfTI-1 reference code does, when a^2 < 1e-7 the rotation is taken as 180
/// degrees (a = 0) with (b, c, d) renormalised: header floats cannot say better.
fn quaternion_rotation(b: f64, c: f64, d: f64) -> [[f64; 3]; 3] {
    let a2 = 1.0 - (b * b + c * c + d * d);
    let (a, b, c, d) = if a2 < 1e-7 {
        let n = (b * b + c * c + d * d).sqrt();
        (0.0, b / n, c / n, d / n)
    } else {
        (a2.sqrt(), b, c, d)
    };
    [
        [a * a + b * b - c * c - d * d, 2.0 * (b * c - a * d), 2.0 * (b * d + a * c)],
        [2.0 * (b * c + a * d), a * a + c * c - b * b - d * d, 2.0 * (c * d - a * b)],
        [2.0 * (b * d - a * c), 2.0 * (c * d + a * b), a * a + d * d - b * b - c * c],
    ]
}

/// The RAS affine as (columns per axis, origin), chosen as the module comment says.
fn ras_affine(path: &Path, h: &Header) -> ([[f64; 3]; 3], [f64; 3]) {
    let pixdim = [1, 2, 3].map(|i| h.pixdim[i].abs());
    if h.sform_code > 0 {
        let rows = h.srow;
        let columns = [0, 1, 2].map(|j| [rows[0][j], rows[1][j], rows[2][j]]);
        return (columns, [rows[0][3], rows[1][3], rows[2][3]]);
    }
    if h.qform_code > 0 {
        let r = quaternion_rotation(h.quatern[0], h.quatern[1], h.quatern[2]);
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let scale = [pixdim[0], pixdim[1], pixdim[2] * qfac];
        let columns = [0, 1, 2].map(|j| [r[0][j] * scale[j], r[1][j] * scale[j], r[2][j] * scale[j]]);
        return (columns, h.qoffset);
    }
    log::warn!(
        "{}: no sform or qform (both codes are 0); assuming axes along RAS with voxel size {:?} mm",
        path.display(),
        pixdim
    );
    ([[pixdim[0], 0.0, 0.0], [0.0, pixdim[1], 0.0], [0.0, 0.0, pixdim[2]]], [0.0; 3])
}

/// The geometry in LPS: RAS with x and y negated.
fn lps_geometry(path: &Path, h: &Header) -> Geometry {
    let (columns, origin) = ras_affine(path, h);
    let lps = |v: [f64; 3]| [-v[0], -v[1], v[2]];
    Geometry::Affine { origin: lps(origin), axes: columns.map(lps) }
}

/// The RAS affine of a NIfTI header as the 3x4 matrix nibabel reports.
fn nifti_ras_affine(path: &Path, h: &Header) -> [[f64; 4]; 3] {
    let (c, o) = ras_affine(path, h);
    [0, 1, 2].map(|i| [c[0][i], c[1][i], c[2][i], o[i]])
}

/// The header's scaling: none for `scl_slope = 0` (the standard's "no scaling"); a slope
/// or (with a slope) an intercept that is not finite is an error, not a guess.
fn rescale(path: &Path, h: &Header) -> Result<Rescale, ReadError> {
    let (slope, intercept) = (h.scl_slope, h.scl_inter);
    if slope == 0.0 {
        return Ok(Rescale::IDENTITY);
    }
    if !slope.is_finite() {
        return Err(invalid(path, "scl_slope", slope, "a finite number (0 for no scaling)"));
    }
    if !intercept.is_finite() {
        return Err(invalid(path, "scl_inter", intercept, "a finite number"));
    }
    Ok(Rescale { slope, intercept })
}

/// An opened NIfTI file: its header, and the stream positioned just after it.
struct Opened {
    header: Header,
    reader: Box<dyn Read + Send>,
    gzipped: bool,
    file_len: u64,
}

fn open_header(path: &Path) -> Result<Opened, ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let (mut reader, gzipped, file_len) = open_decompressed(path)?;
    let mut head = Vec::with_capacity(540);
    reader.by_ref().take(348).read_to_end(&mut head).map_err(read_error)?;
    match header_kind(&head) {
        Some(HeaderKind::Nifti1) => {}
        Some(HeaderKind::Nifti2) => {
            if &head[4..8] == b"ni2\0" {
                return Err(ReadError::UnsupportedFormat {
                    path: path.to_path_buf(),
                    format: "a NIfTI-2 header/image pair (.hdr + .img)",
                });
            }
            reader.by_ref().take(540 - 348).read_to_end(&mut head).map_err(read_error)?;
            let Ok(full) = <&[u8; 540]>::try_from(&head[..]) else {
                return Err(ReadError::Truncated {
                    path: path.to_path_buf(),
                    expected: 540,
                    found: head.len() as u64,
                });
            };
            return Ok(Opened { header: Header::from_nifti2(full), reader, gzipped, file_len });
        }
        None => return Err(ReadError::UnknownFormat { path: path.to_path_buf() }),
    }
    if &head[344..347] == b"ni1" {
        return Err(ReadError::UnsupportedFormat {
            path: path.to_path_buf(),
            format: "a NIfTI header/image pair (.hdr + .img)",
        });
    }
    let header = NiftiHeader::from_reader(&head[..])
        .map_err(|source| ReadError::NiftiHeader { path: path.to_path_buf(), source })?;
    let mut header = Header::from_nifti1(&header);
    // The crate guesses the byte order from dim[0]; sizeof_hdr (348) tells it for sure. When
    // they disagree, dim[0] is out of range in the true order: report it as stored (9, not
    // the byte-swapped 2304).
    let little = i32::from_le_bytes([head[0], head[1], head[2], head[3]]) == 348;
    if header.endian != if little { Endian::Little } else { Endian::Big } {
        let stored = [head[40], head[41]];
        header.dim[0] =
            i64::from(if little { i16::from_le_bytes(stored) } else { i16::from_be_bytes(stored) });
    }
    Ok(Opened { header, reader, gzipped, file_len })
}

/// Reads one 3-D volume from a NIfTI-1 or NIfTI-2 file.
///
/// # Errors
/// `OpenFile`/`ReadFile`; `NiftiHeader` for an unparsable header; `InvalidHeader` for
/// dimensions or offsets out of range; `UnsupportedSampleType`; `UnsupportedFormat` for a
/// header/image pair; `FrameOutOfRange`; `TooLarge`; `Truncated` when the file
/// ends before the declared data; `InvalidVolume` for an unusable geometry.
pub fn read_nifti(path: &Path, options: &NiftiOptions) -> Result<Volume, ReadError> {
    read_nifti_versioned(path, options).map(|(volume, _)| volume)
}

/// A NIfTI file's header checked, and where its samples are.
struct Layout {
    h: Header,
    reader: Box<dyn Read + Send>,
    gzipped: bool,
    file_len: u64,
    dims: [usize; 3],
    /// The volume to read, of the `frames` the file holds.
    frame: usize,
    frames: usize,
    sample_type: SampleType,
    vox_offset: u64,
    frame_bytes: u64,
    /// Bytes of every volume the header declares.
    declared: u64,
    geometry: Geometry,
    rescale: Rescale,
}

/// Opens and checks a NIfTI file's header: everything `read_nifti` checks before it reads
/// a sample; the memory limit too when the volume is to be read `whole`.
fn layout(path: &Path, options: &NiftiOptions, whole: bool) -> Result<Layout, ReadError> {
    let Opened { header: h, reader, gzipped, file_len } = open_header(path)?;
    if !(1..=7).contains(&h.dim[0]) {
        return Err(invalid(path, "dim[0]", h.dim[0], "1 to 7"));
    }
    let rank = h.dim[0] as usize;
    if (1..=rank).any(|i| h.dim[i] < 1 || h.dim[i] > 1 << 40) {
        return Err(invalid(path, "dim", format!("{:?}", &h.dim[1..=rank]), "at least 1 on every axis"));
    }
    let dim = |i: usize| if i <= rank { h.dim[i] as usize } else { 1 };
    let dims = [dim(1), dim(2), dim(3)];
    // Each dim is at most 2^40, so their product can overflow (found by the nifti fuzzer).
    let Some(frames) = (4..=7).map(dim).try_fold(1usize, usize::checked_mul) else {
        return Err(invalid(
            path,
            "dim",
            format!("{:?}", &h.dim[1..=rank]),
            "a number of volumes that can exist",
        ));
    };
    let frame = options.frame_index.unwrap_or(0);
    if frame >= frames {
        return Err(ReadError::FrameOutOfRange { path: path.to_path_buf(), frame, frames });
    }
    // Said once: a gzipped file opened for windows says it when its first window is read
    // (if it is read whole instead, the whole reader says it).
    if frames > 1 && options.frame_index.is_none() && (whole || !gzipped) {
        warn_frames(path, frames);
    }
    let sample_type = sample_type(path, h.datatype)?;
    let vox_offset = h.vox_offset;
    if !(vox_offset >= h.size as f64 && vox_offset.fract() == 0.0 && vox_offset < 1e12) {
        let expected = if h.size == 348 {
            "a whole number of bytes from 348 on"
        } else {
            "a whole number of bytes from 540 on"
        };
        return Err(invalid(path, "vox_offset", vox_offset, expected));
    }
    let vox_offset = vox_offset as u64;
    let all = [dims[0], dims[1], dims[2], frames];
    let (frame_bytes, declared) = if whole {
        (sample_bytes(path, &dims, sample_type.width())?, declared_bytes(path, &all, sample_type.width())?)
    } else {
        // Nothing is allocated for the whole: only the file's length bounds it (checked
        // below), and the sizes must be numbers.
        let bytes =
            |d: &[usize]| d.iter().try_fold(sample_type.width() as u64, |acc, &n| acc.checked_mul(n as u64));
        match (bytes(&dims), bytes(&all)) {
            (Some(f), Some(d)) => (f, d),
            _ => {
                return Err(invalid(
                    path,
                    "dim",
                    format!("{:?}", &h.dim[1..=rank]),
                    "a volume of at most 2^64 bytes",
                ))
            }
        }
    };
    let geometry = lps_geometry(path, &h);
    Volume::check_layout(dims, &geometry)
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })?;
    let rescale = rescale(path, &h)?;
    // Every frame the header declares must be there, not only the one read.
    if !gzipped && vox_offset.saturating_add(declared) > file_len {
        return Err(ReadError::Truncated {
            path: path.to_path_buf(),
            expected: declared,
            found: file_len.saturating_sub(vox_offset),
        });
    }

    Ok(Layout {
        h,
        reader,
        gzipped,
        file_len,
        dims,
        frame,
        frames,
        sample_type,
        vox_offset,
        frame_bytes,
        declared,
        geometry,
        rescale,
    })
}

/// Opens a NIfTI file to be read in windows of planes of the volume `options` names
/// (`PlaneSource`), with the checks of `read_nifti` but the memory limit: an uncompressed
/// file is read at offsets, a gzipped one in order. Also says which version the file is.
///
/// # Errors
/// As `read_nifti` for the header, but never `OverMemoryLimit`; a gzipped file's data
/// errors come when its windows are read.
pub fn open_nifti_planes(
    path: &Path,
    options: &NiftiOptions,
) -> Result<(PlaneSource, &'static str), ReadError> {
    let l = layout(path, options, false)?;
    if l.gzipped {
        // Inflated in order from the start of the file when the first window is read: the
        // frames before the one meshed are skipped, and the stream is checked to its end
        // after the last window.
        let skip = l.vox_offset + l.frame as u64 * l.frame_bytes;
        let frames_left = l.declared - (l.frame as u64 + 1) * l.frame_bytes;
        let (declared, vox_offset) = (l.declared, l.vox_offset);
        let warn = l.frames > 1 && options.frame_index.is_none();
        let (file, frames) = (path.to_path_buf(), l.frames);
        let open = move || {
            if warn {
                warn_frames(&file, frames);
            }
            let (mut reader, _, _) = open_decompressed(&file)?;
            let read_error = |source| ReadError::ReadFile { path: file.clone(), source };
            let skipped =
                std::io::copy(&mut reader.by_ref().take(skip), &mut std::io::sink()).map_err(read_error)?;
            if skipped < skip {
                let found = skipped.saturating_sub(vox_offset);
                return Err(ReadError::Truncated { path: file, expected: declared, found });
            }
            Ok(reader)
        };
        let file = path.to_path_buf();
        let finish = move |rest: &mut dyn Read| verify_gzip_rest(&file, rest, frames_left, declared);
        let samples = l.dims.iter().product();
        let part = Part { path: path.to_path_buf(), samples, open: Box::new(open), finish: Box::new(finish) };
        let (dims, sample_type, endian, version) = (l.dims, l.sample_type, l.h.endian, l.h.version);
        let (geometry, rescale) = (l.geometry.clone(), l.rescale);
        // Read whole instead: the checks `layout` makes for a whole read, then its read.
        let file = path.to_path_buf();
        let whole = Box::new(move || {
            let width = l.sample_type.width();
            sample_bytes(&file, &l.dims, width)?;
            declared_bytes(&file, &[l.dims[0], l.dims[1], l.dims[2], l.frames], width)?;
            if warn {
                warn_frames(&file, l.frames);
            }
            read_laid_out(&file, l).map(|(volume, _)| volume)
        });
        let planes =
            PlaneSource::in_order(path, vec![part], whole, dims, sample_type, endian, geometry, rescale);
        return Ok((planes, version));
    }
    drop(l.reader);
    let file = super::open(path)?;
    let at = l.vox_offset + l.frame as u64 * l.frame_bytes;
    let planes = PlaneSource::new(path, file, l.dims, l.sample_type, l.h.endian, at, l.geometry, l.rescale);
    Ok((planes, l.h.version))
}

/// As `read_nifti`, and says which version the file is ("NIfTI-1" or "NIfTI-2").
///
/// # Errors
/// As `read_nifti`.
pub fn read_nifti_versioned(
    path: &Path,
    options: &NiftiOptions,
) -> Result<(Volume, &'static str), ReadError> {
    read_laid_out(path, layout(path, options, true)?)
}

/// `read_nifti_versioned` once the header is read and checked.
fn read_laid_out(path: &Path, layout: Layout) -> Result<(Volume, &'static str), ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let Layout {
        h,
        mut reader,
        gzipped,
        file_len,
        dims,
        frame,
        frames,
        sample_type,
        vox_offset,
        frame_bytes,
        declared,
        geometry,
        rescale,
    } = layout;
    let count = dims.iter().product();
    let endian = h.endian;
    // A one-volume .nii.gz in the plain case is inflated in one call into the samples;
    // anything else is streamed (`gzip` says which).
    if gzipped && frames == 1 {
        drop(reader);
        if let Some(samples) =
            super::gzip::read_samples(path, 0, file_len, vox_offset, count, sample_type, endian)?
        {
            return Volume::new(dims, samples, geometry, rescale)
                .map(|v| (v, h.version))
                .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source });
        }
        reader = open_header(path)?.reader;
    }
    if !gzipped {
        // The length was checked above: every sample is in the file, so read them in
        // parallel at their offset.
        drop(reader);
        let file = super::open(path)?;
        let at = vox_offset + frame as u64 * frame_bytes;
        if let Some((samples, range)) = read_at(path, &file, at, count, sample_type, endian)? {
            return Volume::new(dims, samples, geometry, rescale)
                .map(|v| (v.with_stored_range(range), h.version))
                .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source });
        }
        reader = open_header(path)?.reader;
    }
    let skip = vox_offset - h.size + frame as u64 * frame_bytes;
    let skipped = std::io::copy(&mut reader.by_ref().take(skip), &mut std::io::sink()).map_err(read_error)?;
    let samples = read_samples(&mut reader, count, sample_type, endian).map_err(read_error)?;
    if skipped < skip || samples.len() < count {
        let found =
            skipped.saturating_sub(vox_offset - h.size) + (samples.len() * sample_type.width()) as u64;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: declared, found });
    }
    if gzipped {
        verify_gzip_rest(path, &mut reader, declared - (frame as u64 + 1) * frame_bytes, declared)?;
    }
    Volume::new(dims, samples, geometry, rescale)
        .map(|v| (v, h.version))
        .map_err(|source| ReadError::InvalidVolume { path: path.to_path_buf(), source })
}

/// Says that the file holds several volumes and the first is meshed.
fn warn_frames(path: &Path, frames: usize) {
    log::warn!(
        target: super::LOG_TARGET_FRAMES,
        "{}: {} volumes in the file; meshing the first",
        path.display(),
        frames
    );
}

/// Reads the rest of a gzipped file: the `frames_left` bytes of the frames after the one
/// read must be there, then the stream must end (`finish_compressed`).
fn verify_gzip_rest(
    path: &Path,
    mut reader: &mut dyn Read,
    frames_left: u64,
    declared: u64,
) -> Result<(), ReadError> {
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let rest =
        std::io::copy(&mut (&mut reader).take(frames_left), &mut std::io::sink()).map_err(read_error)?;
    if rest < frames_left {
        let found = declared - frames_left + rest;
        return Err(ReadError::Truncated { path: path.to_path_buf(), expected: declared, found });
    }
    finish_compressed(path, reader, declared)
}

/// Reads only the header of a NIfTI-1 or NIfTI-2 file and returns its RAS affine (3x4), for tests
/// and reports.
///
/// # Errors
/// As `read_nifti`, for the header.
pub fn read_nifti_affine(path: &Path) -> Result<[[f64; 4]; 3], ReadError> {
    let opened = open_header(path)?;
    Ok(nifti_ras_affine(path, &opened.header))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_quaternion_is_identity() {
        assert_eq!(quaternion_rotation(0.0, 0.0, 0.0), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        // 180 degrees about z: (b, c, d) = (0, 0, 1).
        let r = quaternion_rotation(0.0, 0.0, 1.0);
        assert_eq!(r, [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]);
    }
}
