//! The formats mcube writes, listed once (`FORMATS`), and how a mesh reaches a file:
//! the format's writer, through a temporary file in the target folder (`temp.rs`; made
//! before any work, so a missing or read-only folder fails at once) that is renamed into
//! place only when complete and committed; or chunk by chunk as a streamed mesh is made
//! (`ChunkedOutput`).
//!
//! The format modules (`stl.rs`, `ply.rs`, `obj.rs`) stream from the mesh in blocks; none
//! builds a second copy of it.

use super::format::{MeshFormat, MeshOut, SizeEstimate};
use super::placement::Placement;
use super::temp::{TempFile, WRITE_BUFFER_BYTES};
use super::WriteError;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Every output format, one line each, in the order `estimate_sizes` lists them.
pub const FORMATS: &[MeshFormat] = &[
    super::stl::BINARY,
    super::stl::ASCII,
    super::ply::BINARY,
    super::ply::ASCII,
    super::obj::OBJ,
    super::threemf::THREEMF,
    super::glb::GLB,
];

/// The format with `extension` ("stl", any case): its binary form, or its text form when
/// `text` is asked for or it has no other (OBJ). `None` when no format has the extension,
/// or `text` is asked for and it has no text form.
pub fn format_for(extension: &str, text: bool) -> Option<MeshFormat> {
    let mut named = FORMATS.iter().copied().filter(|f| f.extension().eq_ignore_ascii_case(extension));
    let first = named.clone().next()?;
    named.find(|f| f.text() == text).or((!text).then_some(first))
}

/// Writes `mesh` in `format` to `out`.
///
/// # Errors
/// What `out` returns; `InvalidInput` when the mesh has vertex normals and the format has
/// none, or not one normal per vertex, or more triangles than the format holds, or parts
/// the format cannot keep or that do not cover the mesh (`MeshOut::parts_cover`).
pub fn write_mesh<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let m = mesh.into();
    let invalid = |what: String| Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, what));
    if let Some(n) = m.normals {
        if n.len() != m.mesh.positions.len() {
            return invalid("vertex normals do not match the vertices".into());
        }
        if !format.stores_vertex_normals() {
            return invalid(format!("{} has no vertex normals", format.name()));
        }
    }
    if m.mesh.triangle_count() as u64 > format.max_triangles() {
        return invalid(format!("{} holds at most {} triangles", format.name(), format.max_triangles()));
    }
    if !m.parts.is_empty() && !format.stores_parts() {
        return invalid(format!("{} holds one part of no name or colour", format.name()));
    }
    if !m.parts_cover() {
        return invalid("the parts do not cover the mesh in order".into());
    }
    format.writer().write(m, placement, out)
}

/// The size of the file every format in `FORMATS` would write for `mesh` placed by
/// `placement`, with `normals` (one per vertex) where the format stores them.
///
/// # Cost
/// O(triangles) integer work for index digits, plus a few thousand formatted values.
pub fn estimate_sizes(
    mesh: &crate::mesh::Mesh,
    placement: &Placement,
    normals: Option<&[[f32; 3]]>,
) -> Vec<SizeEstimate> {
    FORMATS
        .iter()
        .map(|&format| {
            let m = MeshOut::new(mesh, normals.filter(|_| format.stores_vertex_normals()));
            SizeEstimate { format, bytes: estimate(m, format, placement), exact: format.exact_size() }
        })
        .collect()
}

/// The bytes `format` writes for `m`: exact for a binary format, measured on a sample of
/// the values for text.
fn estimate(m: MeshOut<'_>, format: MeshFormat, placement: &Placement) -> u64 {
    let (v, t) = (m.mesh.vertex_count() as u64, m.mesh.triangle_count() as u64);
    let writer = format.writer();
    writer.frame_bytes(v, t, m.normals.is_some(), placement)
        + writer.body_bytes(m.mesh.as_chunk(), m.normals, placement)
}

/// Adds to `sizes` (from `estimate_sizes` or `SizeTally`, of a mesh of these counts, with
/// vertex normals or without) what writing the mesh as one part of `colour` adds to each
/// format's file (`MeshWriter::colour_bytes`).
pub fn add_colour(
    sizes: &mut [SizeEstimate],
    colour: super::Rgba,
    vertices: u64,
    triangles: u64,
    normals: bool,
) {
    for s in sizes {
        let normals = normals && s.format.stores_vertex_normals();
        s.bytes += s.format.writer().colour_bytes(vertices, triangles, normals, colour);
    }
}

/// `estimate_sizes` for a mesh that arrives in chunks and is never whole (a streamed
/// extraction), with its vertex normals or without: each chunk is measured as it comes (each text
/// format on a sample of the chunk's values), the headers once the counts are known. The
/// binary sizes are exact, as for the whole mesh.
pub struct SizeTally {
    placement: Placement,
    /// Body bytes so far, one per format of `FORMATS`.
    bytes: Vec<u64>,
    vertices: u64,
    triangles: u64,
    /// Whether the chunks came with normals.
    normals: bool,
}

impl SizeTally {
    /// Nothing counted yet; positions will be placed by `placement`.
    pub fn new(placement: &Placement) -> SizeTally {
        let bytes = vec![0; FORMATS.len()];
        SizeTally { placement: *placement, bytes, vertices: 0, triangles: 0, normals: false }
    }

    /// Counts `chunk`'s new vertices and its triangles, and with `normals` their normals
    /// (in the formats that store them; every chunk comes with them or none).
    ///
    /// # Cost
    /// O(triangles) integer work for index digits, plus a few thousand formatted values
    /// per text format.
    pub fn add(&mut self, chunk: crate::mesh::Chunk<'_>, normals: Option<&[[f32; 3]]>) {
        debug_assert!(
            self.vertices == 0 || self.normals == normals.is_some(),
            "normals with every chunk or none"
        );
        self.normals = normals.is_some();
        for (bytes, format) in self.bytes.iter_mut().zip(FORMATS) {
            let normals = normals.filter(|_| format.stores_vertex_normals());
            *bytes += format.writer().body_bytes(chunk, normals, &self.placement);
        }
        self.vertices += chunk.new_positions().len() as u64;
        self.triangles += chunk.triangles.len() as u64;
    }

    /// The size of each format's file, in the order of `FORMATS`.
    pub fn finish(self) -> Vec<SizeEstimate> {
        let (v, t, placement) = (self.vertices, self.triangles, self.placement);
        FORMATS
            .iter()
            .zip(self.bytes)
            .map(|(&format, body)| SizeEstimate {
                format,
                bytes: format.writer().frame_bytes(
                    v,
                    t,
                    self.normals && format.stores_vertex_normals(),
                    &placement,
                ) + body,
                exact: format.exact_size(),
            })
            .collect()
    }
}

/// What a mesh write calls as it goes: `(bytes written, bytes expected)`, the expected size
/// being the format's estimate (exact for binary formats).
pub type WriteProgress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// Writes `mesh` in `format` into `file` (made by `OutputFile::prepare`), completely, to
/// disk, calling `progress` about every MiB; the result goes into place when committed.
/// A format's companion file (`MeshWriter::companion`: OBJ's materials) is written beside
/// it, named as the target with the companion's extension, and goes into place with it.
///
/// # Errors
/// `WriteFile`; `TooManyTriangles` before anything is written.
pub fn write_mesh_to<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    file: OutputFile,
    progress: WriteProgress<'_>,
) -> Result<Pending, WriteError> {
    let mut mesh = mesh.into();
    if mesh.mesh.triangle_count() as u64 > format.max_triangles() {
        return Err(WriteError::TooManyTriangles {
            path: file.target().to_path_buf(),
            triangles: mesh.mesh.triangle_count(),
            format: format.name(),
        });
    }
    let companion = match format.writer().companion(&mesh) {
        Some((extension, text)) if !file.special => {
            let path = file.target().with_extension(extension);
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let pending = OutputFile::prepare(&path)?.write(|w| w.write_all(text.as_bytes()))?;
            Some((name, pending))
        }
        _ => None,
    };
    mesh.companion = companion.as_ref().map(|(name, _)| name.as_str());
    let total = estimate(mesh, format, placement);
    let mut pending =
        file.write(|w| write_mesh(mesh, format, placement, &mut Stoppable::new(w, total, progress)))?;
    pending.companion = companion.map(|(_, p)| Box::new(p));
    Ok(pending)
}

/// Writes `text` to `path` through a temporary file renamed into place.
///
/// # Errors
/// As `OutputFile::prepare`, `OutputFile::write` and `Pending::commit`.
pub fn write_text_file(path: &Path, text: &str) -> Result<(), WriteError> {
    OutputFile::prepare(path)?.write(|w| w.write_all(text.as_bytes()))?.commit().map(|_| ())
}

/// `write_mesh` to a stream, returning the bytes written, calling `progress` about every
/// MiB.
///
/// # Errors
/// What `out` returns, with the bytes it had taken before.
pub fn write_mesh_counted<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    out: &mut dyn Write,
    progress: WriteProgress<'_>,
) -> Result<u64, (std::io::Error, u64)> {
    let mesh = mesh.into();
    let total = estimate(mesh, format, placement);
    counted(out, |w| write_mesh(mesh, format, placement, &mut Stoppable::new(w, total, progress)))
}

/// Follows symbolic links (up to 40) to the path that will really be written, so that the
/// rename replaces the link's target, not the link.
pub(crate) fn resolve_links(path: &Path) -> std::path::PathBuf {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => match std::fs::read_link(&p) {
                Ok(target) if target.is_absolute() => p = target,
                Ok(target) => p = p.parent().map_or(target.clone(), |d| d.join(&target)),
                Err(_) => break,
            },
            _ => break,
        }
    }
    p
}

/// Counts the bytes that pass through.
struct Counting<'a> {
    inner: &'a mut dyn Write,
    bytes: u64,
}

/// Set by `request_stop`.
static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Asks every mesh write of this process to stop: the next block a writer hands on fails
/// (`stop_requested` then tells why), and the pipeline stops at its next stage. For a
/// signal handler.
pub fn request_stop() {
    STOP.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Whether `request_stop` was called.
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::SeqCst)
}

/// The error a writer gets once a stop was requested. Not `ErrorKind::Interrupted`, which
/// `write_all` retries.
fn stopped() -> std::io::Error {
    std::io::Error::other("stopped on request")
}

/// A mesh writer's output, which fails once a stop was requested (a report is still
/// written after that, so the check is here and not in `Counting`) and tells `progress`
/// about every MiB.
struct Stoppable<'a, 'p> {
    inner: &'a mut dyn Write,
    written: u64,
    total: u64,
    reported: u64,
    progress: WriteProgress<'p>,
}

impl<'a, 'p> Stoppable<'a, 'p> {
    fn new(inner: &'a mut dyn Write, total: u64, progress: WriteProgress<'p>) -> Self {
        progress(0, total);
        Stoppable { inner, written: 0, total, reported: 0, progress }
    }

    fn wrote(&mut self, n: usize) {
        self.written += n as u64;
        if self.written - self.reported >= 1 << 20 {
            self.reported = self.written;
            (self.progress)(self.written, self.total.max(self.written));
        }
    }
}

impl Write for Stoppable<'_, '_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if stop_requested() {
            return Err(stopped());
        }
        let n = self.inner.write(buf)?;
        self.wrote(n);
        Ok(n)
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        if stop_requested() {
            return Err(stopped());
        }
        self.inner.write_all(buf)?;
        self.wrote(buf.len());
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Write for Counting<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(buf)?;
        self.bytes += buf.len() as u64;
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Runs `write` on `out`, returning the bytes it wrote; on failure, the error and the bytes
/// written before it.
pub(super) fn counted(
    out: &mut dyn Write,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<u64, (std::io::Error, u64)> {
    let mut counting = Counting { inner: out, bytes: 0 };
    match write(&mut counting) {
        Ok(()) => Ok(counting.bytes),
        Err(e) => Err((e, counting.bytes)),
    }
}

/// Where a file output goes, checked before any work: a regular file whose folder was
/// proven to take files (its temporary file was made and removed at once, so that it is
/// not there for a folder scan to see), or a device, FIFO or socket (`/dev/null`,
/// `/dev/stdout`, a named pipe), written directly (renaming over it would replace the
/// special file with a regular one, so what was written there cannot be withdrawn).
/// Symbolic links are followed: the rename replaces the link's target.
pub struct OutputFile {
    target: PathBuf,
    special: bool,
}

impl OutputFile {
    /// Checks `path` as an output: not a folder, and for a regular file a folder that
    /// takes files.
    ///
    /// # Errors
    /// `IsFolder` when `path` is a folder; `CreateFile` when its folder is missing or not
    /// writable.
    pub fn prepare(path: &Path) -> Result<OutputFile, WriteError> {
        let metadata = std::fs::metadata(path);
        if metadata.as_ref().is_ok_and(|m| m.is_dir()) {
            return Err(WriteError::IsFolder { path: path.to_path_buf() });
        }
        if metadata.is_ok_and(|m| !m.is_file()) {
            return Ok(OutputFile { target: path.to_path_buf(), special: true });
        }
        let target = resolve_links(path);
        let dir = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let create_error =
            |source| WriteError::CreateFile { path: path.to_path_buf(), dir: dir.clone(), source };
        if !dir.is_dir() {
            return Err(create_error(std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder")));
        }
        drop(TempFile::create(&target).map_err(create_error)?);
        Ok(OutputFile { target, special: false })
    }

    /// The file that will be written (after symbolic links).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Whether the target is a special file (a device or a pipe), written in place.
    pub fn is_special(&self) -> bool {
        self.special
    }

    /// Runs `write` on a temporary file beside the target (or on a special file
    /// directly), buffered, and makes the data reach the disk; a temporary file is renamed
    /// into place only when the result is committed.
    ///
    /// # Errors
    /// `CreateFile` when the temporary file cannot be made; `WriteFile` when `write` or the
    /// flush fails (the temporary file is then removed).
    pub fn write(
        self,
        write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<Pending, WriteError> {
        let OutputFile { target, special } = self;
        let write_error = |source| WriteError::WriteFile { path: target.clone(), source };
        let (file, temp) = open(&target, special)?;
        let mut buffered = std::io::BufWriter::with_capacity(WRITE_BUFFER_BYTES, file);
        let bytes = counted(&mut buffered, write).map_err(|(e, _)| write_error(e))?;
        let file = buffered.into_inner().map_err(|e| write_error(e.into_error()))?;
        // Data reaches the disk before the name does, so a crash leaves the old file or the new.
        if temp.is_some() {
            file.sync_data().map_err(write_error)?;
        }
        Ok(Pending { target, temp, bytes, companion: None })
    }
}

/// A mesh file written as the mesh is made (`MeshWriter::chunked`): started before the
/// first chunk, given each chunk in order, finished into a `Pending` like any other.
pub struct ChunkedOutput {
    writer: Box<dyn super::format::ChunkWriter>,
    out: Positioned<std::io::BufWriter<std::fs::File>>,
    target: PathBuf,
    temp: Option<TempFile>,
    format: MeshFormat,
    triangles: u64,
}

impl ChunkedOutput {
    /// Whether `format` has a chunk writer (with vertex normals, when `normals`), and so
    /// can be written chunk by chunk into a regular file.
    pub fn writes(format: MeshFormat, normals: bool) -> bool {
        writer_of(format, &Placement::new(super::Frame::Lps), normals).is_some()
    }

    /// Whether `format` can be written chunk by chunk into `file`: it has a chunk writer,
    /// and a special file (not a regular one) suits it: the writer keeps no temporary
    /// files beside it, and it can seek when the writer needs to (a character device such
    /// as /dev/null; not a pipe).
    pub fn fits(format: MeshFormat, normals: bool, file: &OutputFile) -> bool {
        let Some(writer) = writer_of(format, &Placement::new(super::Frame::Lps), normals) else {
            return false;
        };
        if !file.special {
            return true;
        }
        if writer.spills() {
            return false;
        }
        if !writer.seeks() {
            return true;
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            std::fs::metadata(&file.target).is_ok_and(|m| m.file_type().is_char_device())
        }
        #[cfg(not(unix))]
        false
    }

    /// Opens `file`'s temporary file (or the special file) and writes what comes before the
    /// first triangle.
    ///
    /// With `normals`, every chunk comes with its new vertices' normals (`chunk_with_normals`).
    ///
    /// # Errors
    /// `CreateFile`, `WriteFile`; `WriteFile` with `InvalidInput` when `format` has no
    /// chunk writer (`fits` says).
    pub fn start(
        file: OutputFile,
        format: MeshFormat,
        placement: &Placement,
        normals: bool,
    ) -> Result<Self, WriteError> {
        let OutputFile { target, special } = file;
        let write_error = |source| WriteError::WriteFile { path: target.clone(), source };
        let writer = writer_of(format, placement, normals).ok_or_else(|| {
            let what = format!("{} cannot be written as the mesh is made", format.name());
            write_error(std::io::Error::new(std::io::ErrorKind::InvalidInput, what))
        })?;
        let (file, temp) = open(&target, special)?;
        let out =
            Positioned { inner: std::io::BufWriter::with_capacity(WRITE_BUFFER_BYTES, file), at: 0, len: 0 };
        let mut output = ChunkedOutput { writer, out, target, temp, format, triangles: 0 };
        output.writer.begin(&mut output.out, &output.target).map_err(|e| output.error(e))?;
        Ok(output)
    }

    fn error(&self, source: std::io::Error) -> WriteError {
        WriteError::WriteFile { path: self.target.clone(), source }
    }

    /// Writes `chunk`'s triangles.
    ///
    /// # Errors
    /// `WriteFile` (also once a stop was requested); `TooManyTriangles` when the format
    /// cannot hold the triangles so far.
    pub fn chunk(&mut self, chunk: crate::mesh::Chunk<'_>) -> Result<(), WriteError> {
        self.chunk_with(chunk, None)
    }

    /// `chunk`, with the normals of the chunk's new vertices (for an output started with
    /// normals).
    ///
    /// # Errors
    /// As `chunk`.
    pub fn chunk_with(
        &mut self,
        chunk: crate::mesh::Chunk<'_>,
        normals: Option<&[[f32; 3]]>,
    ) -> Result<(), WriteError> {
        if stop_requested() {
            return Err(self.error(stopped()));
        }
        self.triangles += chunk.triangles.len() as u64;
        if self.triangles > self.format.max_triangles() {
            return Err(WriteError::TooManyTriangles {
                path: self.target.clone(),
                triangles: self.triangles as usize,
                format: self.format.name(),
            });
        }
        let ChunkedOutput { writer, out, .. } = self;
        let written = match normals {
            None => writer.chunk(chunk, out),
            Some(normals) => writer.chunk_with_normals(chunk, normals, out),
        };
        written.map_err(|e| self.error(e))
    }

    /// Ends the file and makes its data reach the disk; it goes into place when committed.
    ///
    /// # Errors
    /// `WriteFile`.
    pub fn finish(mut self) -> Result<Pending, WriteError> {
        let ChunkedOutput { writer, out, .. } = &mut self;
        writer.finish(out).map_err(|e| self.error(e))?;
        let ChunkedOutput { out, target, temp, .. } = self;
        let write_error = |source| WriteError::WriteFile { path: target.clone(), source };
        let bytes = out.len;
        let file = out.inner.into_inner().map_err(|e| write_error(e.into_error()))?;
        if temp.is_some() {
            file.sync_data().map_err(write_error)?;
        }
        Ok(Pending { target, temp, bytes, companion: None })
    }
}

/// The chunk writer of `format`, with vertex normals when `normals`.
fn writer_of(
    format: MeshFormat,
    placement: &Placement,
    normals: bool,
) -> Option<Box<dyn super::ChunkWriter>> {
    if normals {
        format.writer().chunked_with_normals(placement)
    } else {
        format.writer().chunked(placement)
    }
}

/// A seekable output that knows its own position and length, whatever the file below
/// says (a character device reports 0).
struct Positioned<W> {
    inner: W,
    at: u64,
    len: u64,
}

impl<W: Write> Write for Positioned<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.at += n as u64;
        self.len = self.len.max(self.at);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: std::io::Seek> std::io::Seek for Positioned<W> {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(to)?;
        self.at = match to {
            std::io::SeekFrom::Start(x) => x,
            std::io::SeekFrom::End(d) => self.len.saturating_add_signed(d),
            std::io::SeekFrom::Current(d) => self.at.saturating_add_signed(d),
        };
        Ok(self.at)
    }
}

/// Opens what `target` is written through: its temporary file (made here), or the special
/// file itself.
///
/// # Errors
/// `CreateFile` for the temporary file, `WriteFile` for a special file.
fn open(target: &Path, special: bool) -> Result<(std::fs::File, Option<TempFile>), WriteError> {
    if special {
        let file = std::fs::OpenOptions::new().write(true).open(target);
        return Ok((
            file.map_err(|source| WriteError::WriteFile { path: target.to_path_buf(), source })?,
            None,
        ));
    }
    let dir = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let (temp, file) = TempFile::create(target).map_err(|source| WriteError::CreateFile {
        path: target.to_path_buf(),
        dir: dir.to_path_buf(),
        source,
    })?;
    Ok((file, Some(temp)))
}

/// A file written completely, not yet in place: `commit` renames it to its target; dropping
/// it removes it (a device or pipe output was written directly and stays written).
pub struct Pending {
    target: PathBuf,
    temp: Option<TempFile>,
    bytes: u64,
    /// A file that goes into place with this one, just before it.
    companion: Option<Box<Pending>>,
}

impl Pending {
    /// Bytes written.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Renames the file into place; returns the bytes written.
    ///
    /// # Errors
    /// `Rename`.
    pub fn commit(self) -> Result<u64, WriteError> {
        let Pending { target, temp, bytes, companion } = self;
        if let Some(companion) = companion {
            companion.commit()?;
        }
        if let Some(temp) = temp {
            temp.persist(&target).map_err(|source| WriteError::Rename { path: target.clone(), source })?;
        }
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_list_is_unambiguous() {
        for (i, f) in FORMATS.iter().enumerate() {
            // Formats compare by name, and an extension with `text` names one format.
            assert!(FORMATS[i + 1..].iter().all(|g| g.name() != f.name()), "{f} twice");
            let same = FORMATS.iter().filter(|g| g.extension() == f.extension() && g.text() == f.text());
            assert_eq!(same.count(), 1, "{f}");
            assert_eq!(format_for(&f.extension().to_ascii_uppercase(), f.text()), Some(*f));
        }
        assert_eq!(format_for("obj", false), Some(crate::io::obj::OBJ));
        assert_eq!(format_for("stl", false), Some(crate::io::stl::BINARY));
        assert_eq!(format_for("nii", false), None);
    }
}
