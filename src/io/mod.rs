//! Readers (NIfTI-1, raw) that build a `Volume`, and writers (binary STL) that save a `Mesh`.
//!
//! Readers return the data as the file has it, with its geometry converted once to LPS mm;
//! they set no policy (iso, smoothing). Writers write through a temporary file in the
//! target folder that is renamed into place, so a failure never leaves a partial file.

mod nifti;
mod raw;
mod stl;

pub use self::nifti::{read_nifti, read_nifti_affine, NiftiOptions};
pub use self::raw::{read_raw, Endian, RawOptions, SampleType};
pub use self::stl::{write_binary_stl, write_binary_stl_file, Frame};

use std::path::{Path, PathBuf};

/// Largest sample buffer a reader allocates (64 GiB): a header that declares more is
/// rejected before any allocation.
pub const MAX_SAMPLE_BYTES: u64 = 64 << 30;

/// Errors from reading a volume. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be opened.
    #[error("cannot open {path}")]
    OpenFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Reading failed part way.
    #[error("cannot read {path}")]
    ReadFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file ends before the data its header declares.
    #[error("{path} is truncated: it holds {found} bytes of sample data, the header declares {expected}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Bytes declared.
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// The format could not be recognised.
    #[error("cannot tell the format of {path}: mcube reads NIfTI-1 (.nii, .nii.gz) and raw volumes (give --dims, --dtype and --spacing, or --input-format raw)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// A format mcube recognises but does not read yet.
    #[error("{path} is {format}, which mcube does not read yet; convert it to NIfTI-1 (for example with dcm2niix or nibabel)")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// What it is.
        format: &'static str,
    },
    /// The NIfTI header could not be parsed.
    #[error("invalid NIfTI header in {path}")]
    NiftiHeader {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: ::nifti::NiftiError,
    },
    /// A header field holds a value mcube cannot use.
    #[error("{path}: {field} is {found}, expected {expected}")]
    InvalidHeader {
        /// The file.
        path: PathBuf,
        /// The header field.
        field: &'static str,
        /// The value found.
        found: String,
        /// What would be valid.
        expected: &'static str,
    },
    /// The sample type is not one mcube holds.
    #[error("{path}: sample type {found} is not supported; mcube reads u8, i8, u16, i16, u32, i32, f32 and f64 samples")]
    UnsupportedSampleType {
        /// The file.
        path: PathBuf,
        /// The type found.
        found: String,
    },
    /// The declared data is larger than `MAX_SAMPLE_BYTES`.
    #[error("{path} declares {bytes} bytes of samples, more than the {limit} bytes mcube allocates")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Bytes declared.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
    /// The requested 4-D frame does not exist.
    #[error("{path} has {frames} volumes; --frame-index {frame} is out of range (0..{frames})")]
    FrameOutOfRange {
        /// The file.
        path: PathBuf,
        /// Frame asked for.
        frame: usize,
        /// Frames in the file.
        frames: usize,
    },
    /// A raw file whose size does not match the given layout.
    #[error("{path} has {found} bytes, but --dims {dims:?} of {dtype} after {header_bytes} header bytes need {expected}{hint}")]
    RawSize {
        /// The file.
        path: PathBuf,
        /// Bytes the layout needs.
        expected: u64,
        /// Bytes in the file.
        found: u64,
        /// Dimensions given.
        dims: [usize; 3],
        /// Sample type given.
        dtype: SampleType,
        /// Header bytes given.
        header_bytes: u64,
        /// A suggestion, when one is plausible.
        hint: String,
    },
    /// The data does not make a valid volume.
    #[error("{path} does not describe a usable volume")]
    InvalidVolume {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: crate::volume::Error,
    },
}

/// Errors from writing a mesh. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The temporary file next to the target could not be created.
    #[error("cannot create a file in {dir} (for {path})")]
    CreateFile {
        /// The target.
        path: PathBuf,
        /// The folder.
        dir: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Writing failed.
    #[error("cannot write {path}")]
    WriteFile {
        /// The target.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The finished file could not be renamed into place.
    #[error("cannot move the finished mesh into place at {path}")]
    Rename {
        /// The target.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The mesh has more triangles than the format can count.
    #[error("{path}: {triangles} triangles do not fit in a binary STL (at most 4294967295)")]
    TooManyTriangles {
        /// The target.
        path: PathBuf,
        /// Triangles in the mesh.
        triangles: usize,
    },
}

/// Input formats mcube reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputFormat {
    /// NIfTI-1, `.nii` or `.nii.gz`.
    Nifti,
    /// Headerless (or fixed-header) samples; layout given by the caller.
    Raw,
}

/// Recognises the format of `path` from its name and first bytes.
///
/// # Errors
/// `OpenFile`/`ReadFile` when it cannot be read, `UnsupportedFormat` for formats mcube
/// knows but does not read yet (a DICOM folder, NIfTI-2), `UnknownFormat` otherwise.
pub fn detect_format(path: &Path) -> Result<InputFormat, ReadError> {
    use std::io::Read;
    if path.is_dir() {
        return Err(ReadError::UnsupportedFormat {
            path: path.to_path_buf(),
            format: "a folder (DICOM series)",
        });
    }
    let mut head = Vec::with_capacity(348);
    let (mut reader, _, _) = open_decompressed(path)?;
    // A .gz that is not gzip inside falls through to UnknownFormat.
    let _ = reader.by_ref().take(348).read_to_end(&mut head);
    match nifti::header_kind(&head) {
        Some(nifti::HeaderKind::Nifti1) => Ok(InputFormat::Nifti),
        Some(nifti::HeaderKind::Nifti2) => {
            Err(ReadError::UnsupportedFormat { path: path.to_path_buf(), format: "NIfTI-2" })
        }
        None => {
            if head.len() >= 132 && &head[128..132] == b"DICM" {
                return Err(ReadError::UnsupportedFormat {
                    path: path.to_path_buf(),
                    format: "a DICOM file",
                });
            }
            Err(ReadError::UnknownFormat { path: path.to_path_buf() })
        }
    }
}

fn open(path: &Path) -> Result<std::fs::File, ReadError> {
    std::fs::File::open(path).map_err(|source| ReadError::OpenFile { path: path.to_path_buf(), source })
}

/// Opens `path` as a stream, through gzip when the file starts with its magic bytes.
/// Returns the stream, whether it is gzipped, and the file's length on disk.
fn open_decompressed(path: &Path) -> Result<(Box<dyn std::io::Read>, bool, u64), ReadError> {
    use std::io::Read;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let file = open(path)?;
    let file_len = file.metadata().map_err(read_error)?.len();
    let mut buffered = std::io::BufReader::with_capacity(1 << 20, file);
    let mut magic = Vec::with_capacity(2);
    buffered.by_ref().take(2).read_to_end(&mut magic).map_err(read_error)?;
    let gzipped = magic == [0x1f, 0x8b];
    let chained = std::io::Cursor::new(magic).chain(buffered);
    let reader: Box<dyn Read> =
        if gzipped { Box::new(flate2::read::GzDecoder::new(chained)) } else { Box::new(chained) };
    Ok((reader, gzipped, file_len))
}
