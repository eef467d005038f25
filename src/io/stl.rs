//! Binary STL writer, in a stated frame, through a temporary file renamed into place.
//!
//! Binary STL: an 80-byte header, a u32 triangle count, then per triangle a unit normal,
//! three vertices (12 little-endian f32 values) and a u16 attribute (0). The header says
//! the frame and unit (`SPACE=LPS`, as 3D Slicer writes and reads it) and never starts
//! with "solid", so no reader mistakes it for ASCII. Normals are recomputed from the
//! written positions. ASCII STL, PLY and OBJ are not written here yet.

use super::WriteError;
use crate::mesh::Mesh;
use std::io::Write;
use std::path::Path;

/// The coordinate frame positions are written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// DICOM patient coordinates, mm: x toward the patient's left, y posterior, z superior.
    Lps,
    /// NIfTI world coordinates, mm: x toward the right, y anterior, z superior.
    Ras,
    /// Sample index units, no scaling (the mesh must have been extracted in index space).
    Voxel,
}

impl Frame {
    /// The name used in file headers (`SPACE=...`).
    pub fn space_name(self) -> &'static str {
        match self {
            Frame::Lps => "LPS",
            Frame::Ras => "RAS",
            Frame::Voxel => "IJK",
        }
    }

    /// Maps an internal position (LPS mm, or index units for `Voxel`) to this frame.
    #[inline]
    pub fn apply(self, p: [f32; 3]) -> [f32; 3] {
        match self {
            Frame::Lps | Frame::Voxel => p,
            Frame::Ras => [-p[0], -p[1], p[2]],
        }
    }
}

fn unit_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 {
        let inv = 1.0 / len;
        n.map(|c| c * inv)
    } else {
        [0.0; 3]
    }
}

/// The 80-byte header naming the frame and unit.
fn header(frame: Frame) -> [u8; 80] {
    let unit = if frame == Frame::Voxel { "voxel" } else { "mm" };
    let text =
        format!("mcube {} binary STL SPACE={} UNITS={unit}", env!("CARGO_PKG_VERSION"), frame.space_name());
    let mut h = [b' '; 80];
    h[..text.len()].copy_from_slice(text.as_bytes());
    h
}

/// Writes `mesh` as binary STL to `out`.
///
/// # Errors
/// What `out` returns; `InvalidInput` when the mesh has more than u32::MAX triangles.
///
/// # Cost
/// O(triangles); 50 bytes per triangle written in 1 MiB blocks.
pub fn write_binary_stl(mesh: &Mesh, frame: Frame, out: &mut dyn Write) -> std::io::Result<()> {
    let count = u32::try_from(mesh.triangle_count()).map_err(|_| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "more than 4294967295 triangles")
    })?;
    out.write_all(&header(frame))?;
    out.write_all(&count.to_le_bytes())?;
    let mut block = Vec::with_capacity(50 * 20_000);
    for chunk in mesh.triangles.chunks(20_000) {
        block.clear();
        for t in chunk {
            let [a, b, c] = t.map(|i| frame.apply(mesh.positions[i as usize]));
            let n = unit_normal(a, b, c);
            let values = [n[0], n[1], n[2], a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]];
            let mut record = [0u8; 50];
            for (k, x) in values.iter().enumerate() {
                record[4 * k..4 * k + 4].copy_from_slice(&x.to_le_bytes());
            }
            block.extend_from_slice(&record);
        }
        out.write_all(&block)?;
    }
    out.flush()
}

/// Writes `mesh` as binary STL to `path`, through a temporary file in the same folder that
/// is renamed into place only once complete.
///
/// # Errors
/// `CreateFile` when the folder is not writable, `WriteFile`, `Rename`, `TooManyTriangles`.
pub fn write_binary_stl_file(mesh: &Mesh, frame: Frame, path: &Path) -> Result<(), WriteError> {
    if u32::try_from(mesh.triangle_count()).is_err() {
        return Err(WriteError::TooManyTriangles {
            path: path.to_path_buf(),
            triangles: mesh.triangle_count(),
        });
    }
    write_atomically(path, |w| write_binary_stl(mesh, frame, w))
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

/// Runs `write` on a temporary file next to `path` and renames it to `path` on success;
/// on failure the temporary file is removed. A path that is a device, a FIFO or a socket
/// (`/dev/null`, `/dev/stdout`, a named pipe) is written directly: renaming over it would
/// replace the special file with a regular one. Symbolic links are followed.
pub(super) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let special = std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir());
    if special {
        let write_error = |source| WriteError::WriteFile { path: path.to_path_buf(), source };
        let file = std::fs::OpenOptions::new().write(true).open(path).map_err(write_error)?;
        let mut buffered = std::io::BufWriter::with_capacity(1 << 20, file);
        return write(&mut buffered).and_then(|()| buffered.flush()).map_err(write_error);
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
    write(&mut buffered).map_err(|source| WriteError::WriteFile { path: path.to_path_buf(), source })?;
    let temp = buffered
        .into_inner()
        .map_err(|e| WriteError::WriteFile { path: path.to_path_buf(), source: e.into_error() })?;
    // A temporary file is private (0600); the mesh gets ordinary permissions.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = temp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    temp.persist(path).map_err(|e| WriteError::Rename { path: path.to_path_buf(), source: e.error })?;
    Ok(())
}
