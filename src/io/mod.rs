//! Readers (DICOM series, NIfTI-1 and -2, NRRD, MetaImage, raw volumes, PNG, TIFF and raw
//! slice stacks) that build a `Volume`, and writers (binary and ASCII STL, binary and ASCII
//! PLY, OBJ, 3MF, GLB) that save a `Mesh`, whole or as named, coloured parts.
//!
//! Readers return the data as the file has it, with its geometry converted once to LPS mm;
//! they set no policy (iso, smoothing). Writers write through a temporary file in the
//! target folder that is renamed into place, so a failure never leaves a partial file.

mod colour;
pub mod dicom;
mod format;
pub mod glb;
mod gzip;
mod label_names;
mod memory;
mod mesh_spill;
mod metaimage;
mod nifti;
mod nrrd;
pub mod obj;
mod placement;
pub mod ply;
mod png;
mod raw;
mod samples;
mod slice_image;
mod slices;
mod spilled;
mod stack;
pub mod stl;
mod stream;
mod temp;
mod text;
pub mod threemf;
pub(crate) use text::short_number;
mod write;
mod zip;

pub use self::colour::{palette, Part, Rgba, TISSUE_COLOURS};
pub use self::dicom::DicomOptions;
pub use self::format::{ChunkWriter, MeshFormat, MeshOut, MeshWriter, SizeEstimate, WriteSeek};
pub use self::label_names::{label_file_stem, read_label_names, LabelEntry};
pub use self::memory::{
    available_memory, describe_bytes, memory_limit, parse_size, peak_resident_memory,
    reset_peak_resident_memory, resident_memory, set_memory_limit,
};
pub use self::mesh_spill::{MeshSpill, PartSpill};
pub use self::metaimage::{open_metaimage_planes, read_metaimage};
pub use self::nifti::{open_nifti_planes, read_nifti, read_nifti_affine, read_nifti_versioned, NiftiOptions};
pub use self::nrrd::{open_nrrd_planes, read_nrrd, read_nrrd_segments};
pub use self::placement::{Affine, Frame, Placement};
pub use self::png::write_png;
pub use self::raw::{read_raw, RawOptions};
pub use self::samples::{DataFiles, Endian};
pub use self::slices::{natural_cmp, StackInfo};
pub use self::stack::{read_stack, RawSliceLayout, StackOptions};
pub use self::stream::{open_raw_planes, open_stack_planes, PlaneSource};
pub(crate) use self::temp::WRITE_BUFFER_BYTES;
pub use self::temp::{remove_temp_files, temp_name};
pub(crate) use self::write::resolve_links;
pub use self::write::{
    add_colour, estimate_sizes, format_for, request_stop, stop_requested, write_mesh, write_mesh_counted,
    write_mesh_to, write_text_file, ChunkedOutput, OutputFile, Pending, SizeTally, WriteProgress, FORMATS,
};
pub use crate::volume::SampleType;

use std::path::{Path, PathBuf};

/// An `InvalidHeader` error: `field` of the header `path` holds `found`, not `expected`.
pub(super) fn invalid(
    path: &Path,
    field: &'static str,
    found: impl ToString,
    expected: &'static str,
) -> ReadError {
    ReadError::InvalidHeader { path: path.to_path_buf(), field, found: found.to_string(), expected }
}

/// Largest sample buffer a reader allocates (64 GiB): a header that declares more is
/// rejected before any allocation.
pub const MAX_SAMPLE_BYTES: u64 = 64 << 30;

/// A layout that a raw file's size would fit, offered when the given one does not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum RawFit {
    /// The same x and y with this many slices.
    Dims([usize; 3]),
    /// The same dimensions after a header of this many bytes.
    HeaderBytes(u64),
}

/// Log target of the warning that a 4-D file holds several volumes and the first is read;
/// a caller can add how to choose another.
pub const LOG_TARGET_FRAMES: &str = "mcube::frames";

/// Errors from reading a volume. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The memory for the samples could not be reserved.
    #[error("{path}: cannot reserve {bytes} bytes for the samples (not enough memory)")]
    OutOfMemory {
        /// The file.
        path: PathBuf,
        /// Bytes asked for.
        bytes: u64,
    },
    /// A detached header names a data file outside its folder (`DataFiles`).
    #[error("{header} names the data file {file}, which lies outside the header's folder {folder}")]
    DataOutsideFolder {
        /// The header.
        header: PathBuf,
        /// The data file as named.
        file: PathBuf,
        /// The header's folder, resolved.
        folder: PathBuf,
    },
    /// A compressed stream holds more than its header declares (a decompression bomb, or a
    /// header that does not describe the data).
    #[error("{path} expands to more than the {declared} bytes of samples its header declares (over {limit} more); the header does not describe the data")]
    TooMuchData {
        /// The file.
        path: PathBuf,
        /// Sample bytes the header declares.
        declared: u64,
        /// Bytes past them that are tolerated.
        limit: u64,
    },
    /// The path is a device, a named pipe, a socket or a folder where a file's bytes are
    /// read: only regular files are data (a device never ends, a pipe may never start).
    #[error("{path} is {kind}; mcube reads data only from regular files")]
    NotAFile {
        /// The path.
        path: PathBuf,
        /// What it is ("a named pipe").
        kind: &'static str,
    },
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
    #[error("cannot tell the format of {path}: mcube reads DICOM series (a folder, or a DICOM file), NIfTI-1 and -2 (.nii, .nii.gz), NRRD (.nrrd, .nhdr), MetaImage (.mha, .mhd), multi-page TIFF, folders of PNG/TIFF slices and raw volumes or slices")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// A format mcube recognises but does not read yet.
    #[error(
        "{path} is {format}, which mcube does not read yet; convert it to NIfTI-1 (for example with nibabel)"
    )]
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
    /// The samples would take more memory than the run's limit (`memory.rs`).
    #[error("{path} needs {} for its samples, more than the memory limit of {}", memory::describe_bytes(*bytes), memory::describe_bytes(*limit))]
    OverMemoryLimit {
        /// The file.
        path: PathBuf,
        /// Bytes the samples take.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
    /// The requested 4-D frame does not exist.
    #[error("{path} has {frames} volumes; volume {frame} is out of range (0..{frames})")]
    FrameOutOfRange {
        /// The file.
        path: PathBuf,
        /// Frame asked for.
        frame: usize,
        /// Frames in the file.
        frames: usize,
    },
    /// A raw file whose size does not match the given layout.
    #[error("{path} has {found} bytes, but dimensions {dims:?} of {dtype} after {header_bytes} header bytes need {expected}")]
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
        /// A layout the size would fit, when one is plausible.
        fits: Option<RawFit>,
    },
    /// No file under the folder is a DICOM image slice.
    #[error(
        "{path}: {} a DICOM image slice (skipped: {skipped}); point mcube at the folder of a CT or MR series",
        if *files == 1 { "its one file is not".to_string() } else { format!("none of its {files} files is") }
    )]
    DicomNoImages {
        /// The folder (or file).
        path: PathBuf,
        /// Files looked at.
        files: usize,
        /// Counts per skip reason.
        skipped: String,
    },
    /// Image slices exist, but none forms a volume.
    #[error("{path} holds no volume (a single image or a localizer is not one): {found}")]
    DicomNotAVolume {
        /// The folder (or file).
        path: PathBuf,
        /// What was found.
        found: String,
    },
    /// A SeriesInstanceUID prefix that several series share.
    #[error("{path}: the series choice {asked} is ambiguous: it matches {count} series ({matches})")]
    DicomSeriesAmbiguous {
        /// The folder.
        path: PathBuf,
        /// What was asked for.
        asked: String,
        /// How many series it matches.
        count: usize,
        /// Their SeriesInstanceUIDs.
        matches: String,
    },
    /// The series choice names no candidate.
    #[error("{path}: no series matches the choice {asked}; there are: {available}")]
    DicomSeriesNotFound {
        /// The folder.
        path: PathBuf,
        /// What was asked for.
        asked: String,
        /// The candidates.
        available: String,
    },
    /// One series and orientation with slices of different sizes or spacings.
    #[error("series {series} mixes {detail} ({path} is one of the odd ones); choose series {} or {}", choices[0], choices[1])]
    DicomMixedSeries {
        /// A file of the other group.
        path: PathBuf,
        /// The series.
        series: String,
        /// The two groups.
        detail: String,
        /// The labels of the two groups, either of which can be chosen.
        choices: [String; 2],
    },
    /// A missing slice.
    #[error("missing slice between {before} and {after}: they are {step:.3} mm apart where the median step is {median:.3} mm")]
    DicomGap {
        /// The slice before the gap.
        before: PathBuf,
        /// The slice after the gap.
        after: PathBuf,
        /// The step across the gap, mm.
        step: f64,
        /// The median step, mm.
        median: f64,
    },
    /// Two slices at one position with different pixels.
    #[error("{first} and {second} lie at the same position ({height:.3} mm along the slice normal) with different pixels; choose one acquisition (mcube info lists them) or remove one of the files")]
    DicomDuplicate {
        /// One slice.
        first: PathBuf,
        /// The other.
        second: PathBuf,
        /// Their distance along the normal, mm.
        height: f64,
    },
    /// A DICOM file could not be read.
    #[error("cannot read DICOM file {path}")]
    DicomOpen {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<dicom_object::ReadError>,
    },
    /// Pixel data could not be decoded.
    #[error("cannot decode the pixel data of {path} ({transfer_syntax})")]
    DicomDecode {
        /// The file.
        path: PathBuf,
        /// Name and UID of its transfer syntax.
        transfer_syntax: String,
        /// The cause.
        #[source]
        source: Box<dicom_pixeldata::Error>,
    },
    /// Decoded pixels that do not match the header, or a layout mcube does not read.
    #[error("{path}: {detail}")]
    DicomMismatch {
        /// The file.
        path: PathBuf,
        /// What does not match.
        detail: String,
    },
    /// No file in the folder (or matching the pattern) can be a slice.
    #[error("{path}: no {what} to read as a slice; {found}")]
    StackEmpty {
        /// The folder or pattern.
        path: PathBuf,
        /// What was looked for.
        what: &'static str,
        /// What the folder or pattern held instead ("the pattern matches 2 other files:
        /// a.txt, b.txt").
        found: String,
    },
    /// Two slice names carry the same number, so their order is unknown.
    #[error("{first} and {second} carry the same slice number; rename or remove one of them")]
    StackAmbiguousOrder {
        /// One file.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// A slice whose size or type differs from the stack's.
    #[error("slice {path} is {found}, expected {expected}")]
    SliceSize {
        /// The odd slice.
        path: PathBuf,
        /// What it is.
        found: String,
        /// What the stack needs.
        expected: String,
    },
    /// A slice stack without a spacing.
    #[error("{path}: the spacing is not known: {reason}")]
    MissingSpacing {
        /// The stack.
        path: PathBuf,
        /// Why it is not known.
        reason: &'static str,
    },
    /// One 2-D image is not a volume.
    #[error("{path} is one {what}, not a volume; point mcube at the folder of slices")]
    SingleImage {
        /// The file.
        path: PathBuf,
        /// "PNG image", "single-page TIFF".
        what: &'static str,
    },
    /// An image mcube does not read (colour, palette, low bit depth).
    #[error("{path} is {found}")]
    UnsupportedImage {
        /// The file.
        path: PathBuf,
        /// What it is, and what mcube reads.
        found: String,
    },
    /// A PNG could not be decoded.
    #[error("cannot decode the PNG image {path}")]
    PngDecode {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: ::png::DecodingError,
    },
    /// A TIFF could not be decoded.
    #[error("cannot decode the TIFF image {path}")]
    TiffDecode {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: tiff::TiffError,
    },
    /// A line of a label-names file that cannot be used.
    #[error(
        "{path}, line {line}: {reason} (found {found:?}); each line is <n> <name>, like \"3 left kidney\""
    )]
    LabelNamesLine {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The line.
        found: String,
        /// What is wrong.
        reason: &'static str,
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
    #[error("cannot move the finished file into place at {path}")]
    Rename {
        /// The target.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The output is a folder.
    #[error("{path} is a folder; name a file in it")]
    IsFolder {
        /// The output.
        path: PathBuf,
    },
    /// The mesh has more triangles than the format can count.
    #[error("{path}: {triangles} triangles do not fit in a {format} (binary STL holds at most 4294967295); write PLY or OBJ instead")]
    TooManyTriangles {
        /// The target.
        path: PathBuf,
        /// Triangles in the mesh.
        triangles: usize,
        /// The format.
        format: &'static str,
    },
}

/// Input formats mcube reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputFormat {
    /// A DICOM series: a folder (searched recursively) or one (multi-frame) file.
    Dicom,
    /// NIfTI-1 or NIfTI-2, `.nii` or `.nii.gz`.
    Nifti,
    /// NRRD, `.nrrd` (data attached) or `.nhdr` (data detached).
    Nrrd,
    /// MetaImage, `.mha` (data attached) or `.mhd` (data detached).
    MetaImage,
    /// Headerless (or fixed-header) samples; layout given by the caller.
    Raw,
    /// A slice stack: a folder (or wildcard pattern) of PNG, TIFF or raw slices, or one
    /// multi-page TIFF file.
    Stack,
}

/// Recognises the format of `path` from its name and first bytes.
///
/// # Errors
/// `OpenFile`/`ReadFile` when it cannot be read, `SingleImage` for one PNG,
/// `UnknownFormat` otherwise. NIfTI, NRRD and DICOM are known by their magic bytes (also
/// inside gzip for NIfTI), MetaImage by its first key (`ObjectType`, `NDims`, ...). A folder is a slice stack when its top level holds more PNG/TIFF images than
/// DICOM files (at least two), else a DICOM series; a wildcard pattern is a slice stack; a
/// TIFF file is a multi-page stack.
pub fn detect_format(path: &Path) -> Result<InputFormat, ReadError> {
    use std::io::Read;
    if slices::is_pattern(path) {
        return Ok(InputFormat::Stack);
    }
    if path.is_dir() {
        return Ok(if folder_holds_images(path)? { InputFormat::Stack } else { InputFormat::Dicom });
    }
    let mut head = Vec::with_capacity(348);
    let (mut reader, _, _) = open_decompressed(path)?;
    // A .gz that is not gzip inside falls through to UnknownFormat.
    let _ = reader.by_ref().take(348).read_to_end(&mut head);
    match nifti::header_kind(&head) {
        Some(nifti::HeaderKind::Nifti1 | nifti::HeaderKind::Nifti2) => Ok(InputFormat::Nifti),
        None => {
            if dicom::looks_like_dicom(&head) {
                return Ok(InputFormat::Dicom);
            }
            if nrrd::looks_like_nrrd(&head) {
                return Ok(InputFormat::Nrrd);
            }
            if metaimage::looks_like_metaimage(&head) {
                return Ok(InputFormat::MetaImage);
            }
            match slice_image::image_kind(&head) {
                Some(slice_image::ImageKind::Tiff) => Ok(InputFormat::Stack),
                Some(slice_image::ImageKind::Png) => {
                    Err(ReadError::SingleImage { path: path.to_path_buf(), what: "PNG image" })
                }
                None => Err(ReadError::UnknownFormat { path: path.to_path_buf() }),
            }
        }
    }
}

/// The first bytes of a file (up to `n`).
fn file_head(path: &Path, n: u64) -> Result<Vec<u8>, ReadError> {
    use std::io::Read;
    let mut head = Vec::with_capacity(n as usize);
    open(path)?
        .take(n)
        .read_to_end(&mut head)
        .map_err(|source| ReadError::ReadFile { path: path.to_path_buf(), source })?;
    Ok(head)
}

/// Whether the folder's top level holds at least two PNG/TIFF images and more of them
/// than DICOM files.
fn folder_holds_images(folder: &Path) -> Result<bool, ReadError> {
    let entries = std::fs::read_dir(folder)
        .map_err(|source| ReadError::OpenFile { path: folder.to_path_buf(), source })?;
    let (mut images, mut dicoms) = (0usize, 0usize);
    for entry in entries {
        let entry = entry.map_err(|source| ReadError::ReadFile { path: folder.to_path_buf(), source })?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || !path.is_file() {
            continue;
        }
        let head = file_head(&path, 132)?;
        if slices::has_image_extension(&name) && slice_image::image_kind(&head).is_some() {
            images += 1;
        } else if dicom::looks_like_dicom(&head) {
            dicoms += 1;
        }
    }
    Ok(images >= 2 && images > dicoms)
}

pub(crate) fn open(path: &Path) -> Result<std::fs::File, ReadError> {
    let metadata =
        std::fs::metadata(path).map_err(|source| ReadError::OpenFile { path: path.to_path_buf(), source })?;
    if !metadata.is_file() {
        return Err(ReadError::NotAFile { path: path.to_path_buf(), kind: file_kind(&metadata) });
    }
    std::fs::File::open(path).map_err(|source| ReadError::OpenFile { path: path.to_path_buf(), source })
}

/// What a path that is not a regular file is, in words.
fn file_kind(metadata: &std::fs::Metadata) -> &'static str {
    let kind = metadata.file_type();
    if kind.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_fifo() {
            return "a named pipe";
        }
        if kind.is_char_device() {
            return "a character device";
        }
        if kind.is_block_device() {
            return "a block device";
        }
        if kind.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// Opens `path` as a stream, through gzip when the file starts with its magic bytes.
/// Returns the stream, whether it is gzipped, and the file's length on disk.
fn open_decompressed(path: &Path) -> Result<(Box<dyn std::io::Read + Send>, bool, u64), ReadError> {
    use std::io::Read;
    let read_error = |source| ReadError::ReadFile { path: path.to_path_buf(), source };
    let file = open(path)?;
    let file_len = file.metadata().map_err(read_error)?.len();
    let mut buffered = std::io::BufReader::with_capacity(1 << 20, file);
    let mut magic = Vec::with_capacity(2);
    buffered.by_ref().take(2).read_to_end(&mut magic).map_err(read_error)?;
    let gzipped = magic == [0x1f, 0x8b];
    let chained = std::io::Cursor::new(magic).chain(buffered);
    let reader: Box<dyn Read + Send> =
        if gzipped { Box::new(flate2::read::MultiGzDecoder::new(chained)) } else { Box::new(chained) };
    Ok((reader, gzipped, file_len))
}
