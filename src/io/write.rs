//! The formats mcube writes, listed once (`FORMATS`), and how a mesh reaches a file:
//! the format's writer, through a temporary file in the target folder that is renamed into
//! place only when complete.
//!
//! The format modules (`stl.rs`, `ply.rs`, `obj.rs`) stream from the mesh in blocks; none
//! builds a second copy of it.

use super::format::{MeshFormat, MeshOut, SizeEstimate};
use super::placement::Placement;
use super::WriteError;
use std::io::Write;
use std::path::Path;

/// Every output format, one line each, in the order `estimate_sizes` lists them.
pub const FORMATS: &[MeshFormat] =
    &[super::stl::BINARY, super::stl::ASCII, super::ply::BINARY, super::ply::ASCII, super::obj::OBJ];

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
/// none, or not one normal per vertex, or more triangles than the format holds.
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
            let m = MeshOut { mesh, normals: normals.filter(|_| format.stores_vertex_normals()) };
            let (bytes, exact) = format.writer().estimate(m, placement);
            SizeEstimate { format, bytes, exact }
        })
        .collect()
}

/// Writes `mesh` in `format` to `path`, through a temporary file in the same folder that is
/// renamed into place only once complete and only if `keep()` then says yes (the
/// validation gate); otherwise it is removed.
///
/// # Errors
/// `CreateFile` when the folder is not writable, `WriteFile`, `Rename`, `TooManyTriangles`.
pub fn write_mesh_file<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    path: &Path,
    keep: impl FnOnce() -> bool,
) -> Result<Written, WriteError> {
    let mesh = mesh.into();
    if mesh.mesh.triangle_count() as u64 > format.max_triangles() {
        return Err(WriteError::TooManyTriangles {
            path: path.to_path_buf(),
            triangles: mesh.mesh.triangle_count(),
            format: format.name(),
        });
    }
    write_atomically(path, |w| write_mesh(mesh, format, placement, w), keep)
}

/// Writes `text` to `path` through a temporary file renamed into place (for reports).
///
/// # Errors
/// As `write_mesh_file`.
pub fn write_text_file(path: &Path, text: &str) -> Result<(), WriteError> {
    write_atomically(path, |w| w.write_all(text.as_bytes()), || true).map(|_| ())
}

/// `write_mesh` to a stream, returning the bytes written.
///
/// # Errors
/// What `out` returns.
pub fn write_mesh_counted<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    out: &mut dyn Write,
) -> std::io::Result<u64> {
    let mesh = mesh.into();
    counted(out, |w| write_mesh(mesh, format, placement, w))
}

/// Follows symbolic links (up to 40) to the path that will really be written, so that the
/// rename replaces the link's target, not the link.
fn resolve_links(path: &Path) -> std::path::PathBuf {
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

/// What a file write did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Written {
    /// Bytes written.
    pub bytes: u64,
    /// Whether the file was kept (renamed into place); `false` when `keep` refused it.
    pub kept: bool,
}

/// Counts the bytes that pass through.
struct Counting<'a> {
    inner: &'a mut dyn Write,
    bytes: u64,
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

/// Runs `write` on `out`, returning the bytes it wrote.
pub(super) fn counted(
    out: &mut dyn Write,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<u64> {
    let mut counting = Counting { inner: out, bytes: 0 };
    write(&mut counting)?;
    Ok(counting.bytes)
}

/// Runs `write` on a temporary file next to `path`; once it is complete, asks `keep` and
/// renames the file to `path` only if it says yes, else removes it. On failure the
/// temporary file is removed. A path that is a device, a FIFO or a socket (`/dev/null`,
/// `/dev/stdout`, a named pipe) is written directly (renaming over it would replace the
/// special file with a regular one), so there `keep` cannot withdraw what was written.
/// Symbolic links are followed.
pub(super) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    keep: impl FnOnce() -> bool,
) -> Result<Written, WriteError> {
    let special = std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir());
    if special {
        let write_error = |source| WriteError::WriteFile { path: path.to_path_buf(), source };
        let file = std::fs::OpenOptions::new().write(true).open(path).map_err(write_error)?;
        let mut buffered = std::io::BufWriter::with_capacity(1 << 20, file);
        let bytes =
            counted(&mut buffered, write).and_then(|n| buffered.flush().map(|()| n)).map_err(write_error)?;
        return Ok(Written { bytes, kept: keep() });
    }
    let target = resolve_links(path);
    let path = target.as_path();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    if !dir.is_dir() {
        let source = std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder");
        return Err(WriteError::CreateFile { path: path.to_path_buf(), dir, source });
    }
    let temp =
        tempfile::Builder::new().prefix(".mcube-").suffix(".part").tempfile_in(&dir).map_err(|source| {
            WriteError::CreateFile { path: path.to_path_buf(), dir: dir.clone(), source }
        })?;
    let mut buffered = std::io::BufWriter::with_capacity(1 << 20, temp);
    let bytes = counted(&mut buffered, write)
        .map_err(|source| WriteError::WriteFile { path: path.to_path_buf(), source })?;
    let temp = buffered
        .into_inner()
        .map_err(|e| WriteError::WriteFile { path: path.to_path_buf(), source: e.into_error() })?;
    // Data reaches the disk before the name does, so a crash leaves the old file or the new.
    temp.as_file()
        .sync_data()
        .map_err(|source| WriteError::WriteFile { path: path.to_path_buf(), source })?;
    if !keep() {
        return Ok(Written { bytes, kept: false });
    }
    // A temporary file is private (0600); the mesh gets ordinary permissions.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = temp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    temp.persist(path).map_err(|e| WriteError::Rename { path: path.to_path_buf(), source: e.error })?;
    Ok(Written { bytes, kept: true })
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
