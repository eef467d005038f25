//! What every mesh writer shares: the output frame and placement, the format choice, and
//! writing through a temporary file in the target folder that is renamed into place.
//!
//! The format modules (`stl.rs`, `ply.rs`, `obj.rs`) stream from the mesh in blocks; none
//! builds a second copy of it.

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

/// Where positions go: the frame, then a translation (`--center`), applied to every vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The output frame.
    pub frame: Frame,
    /// Subtracted from every position after the frame is applied.
    pub offset: [f32; 3],
}

impl Placement {
    /// The written direction of internal unit vector `n` (the frame's rotation only).
    #[inline]
    pub fn apply_direction(&self, n: [f32; 3]) -> [f32; 3] {
        self.frame.apply(n)
    }

    /// The frame alone, no translation.
    pub fn new(frame: Frame) -> Placement {
        Placement { frame, offset: [0.0; 3] }
    }

    /// The frame, translated so that the bounding box of `mesh` in that frame is centred at
    /// the origin (the offset is the centre before the translation).
    pub fn centred(frame: Frame, mesh: &Mesh) -> Placement {
        let offset = match Placement::new(frame).bounds(mesh) {
            None => [0.0; 3],
            Some((lo, hi)) => [0, 1, 2].map(|k| ((f64::from(lo[k]) + f64::from(hi[k])) / 2.0) as f32),
        };
        Placement { frame, offset }
    }

    /// The smallest and largest written coordinate per axis of `mesh`; `None` when it has
    /// no vertices.
    pub fn bounds(&self, mesh: &Mesh) -> Option<([f32; 3], [f32; 3])> {
        let first = self.apply(*mesh.positions.first()?);
        Some(mesh.positions.iter().fold((first, first), |(mut lo, mut hi), p| {
            let q = self.apply(*p);
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
            (lo, hi)
        }))
    }

    /// The written position of internal position `p`.
    #[inline]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let q = self.frame.apply(p);
        [q[0] - self.offset[0], q[1] - self.offset[1], q[2] - self.offset[2]]
    }

    /// "SPACE=LPS UNITS=mm", as every format states it.
    pub fn contract(&self) -> String {
        let unit = if self.frame == Frame::Voxel { "voxel" } else { "mm" };
        let mut s = format!("SPACE={} UNITS={unit}", self.frame.space_name());
        if self.offset != [0.0; 3] {
            let [x, y, z] = self.offset;
            s += &format!(" CENTERED_BY={x},{y},{z}");
        }
        s
    }
}

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum MeshFormat {
    /// Binary STL (one record per triangle; no shared vertices).
    StlBinary,
    /// ASCII STL.
    StlAscii,
    /// Binary little-endian PLY with shared vertices.
    PlyBinary,
    /// ASCII PLY with shared vertices.
    PlyAscii,
    /// Wavefront OBJ with shared vertices.
    Obj,
}

impl MeshFormat {
    /// Human-readable name ("binary STL").
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::StlBinary => "binary STL",
            MeshFormat::StlAscii => "ASCII STL",
            MeshFormat::PlyBinary => "binary PLY",
            MeshFormat::PlyAscii => "ASCII PLY",
            MeshFormat::Obj => "OBJ",
        }
    }

    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::StlBinary | MeshFormat::StlAscii => "stl",
            MeshFormat::PlyBinary | MeshFormat::PlyAscii => "ply",
            MeshFormat::Obj => "obj",
        }
    }

    /// Largest triangle count the format can hold.
    fn max_triangles(self) -> usize {
        match self {
            MeshFormat::StlBinary => u32::MAX as usize,
            _ => usize::MAX,
        }
    }
}

/// A mesh to write: triangles and positions, and optional unit vertex normals (in the
/// internal frame, one per position; PLY and OBJ only, STL has facet normals).
#[derive(Clone, Copy, Debug)]
pub struct MeshOut<'a> {
    /// The mesh.
    pub mesh: &'a Mesh,
    /// Vertex normals, one per position.
    pub normals: Option<&'a [[f32; 3]]>,
}

impl<'a> From<&'a Mesh> for MeshOut<'a> {
    fn from(mesh: &'a Mesh) -> Self {
        MeshOut { mesh, normals: None }
    }
}

/// Writes `mesh` in `format` to `out`.
///
/// # Errors
/// What `out` returns; `InvalidInput` when the mesh has vertex normals for STL, or not one
/// normal per vertex.
pub fn write_mesh<'a>(
    mesh: impl Into<MeshOut<'a>>,
    format: MeshFormat,
    placement: &Placement,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let m = mesh.into();
    let invalid = |what: &str| Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, what.to_string()));
    if let Some(n) = m.normals {
        if n.len() != m.mesh.positions.len() {
            return invalid("vertex normals do not match the vertices");
        }
        if matches!(format, MeshFormat::StlBinary | MeshFormat::StlAscii) {
            return invalid("STL has facet normals only; write PLY or OBJ for vertex normals");
        }
    }
    match format {
        MeshFormat::StlBinary => super::stl::write_binary_stl(m.mesh, placement, out),
        MeshFormat::StlAscii => super::stl::write_ascii_stl(m.mesh, placement, out),
        MeshFormat::PlyBinary => super::ply::write_ply(m, placement, true, out),
        MeshFormat::PlyAscii => super::ply::write_ply(m, placement, false, out),
        MeshFormat::Obj => super::obj::write_obj(m, placement, out),
    }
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
    if mesh.mesh.triangle_count() > format.max_triangles() {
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

/// Appends `values` to `text`, separated by single spaces, each in the shortest decimal
/// form that reads back to the same f32 (Ryu; "3.0", "-0.1", "1e-7").
#[inline]
pub(super) fn push_floats(text: &mut Vec<u8>, values: &[f32]) {
    let mut buffer = ryu::Buffer::new();
    for (k, v) in values.iter().enumerate() {
        if k > 0 {
            text.push(b' ');
        }
        text.extend_from_slice(buffer.format(*v).as_bytes());
    }
}

/// Formats `items` in parallel blocks of `block` items with `format(first index, block,
/// text)` and writes the blocks in order. Two sets of text buffers (a few blocks per thread
/// each) alternate: one window is written while the next is formatted, and the buffers are
/// reused, so memory stays flat.
pub(super) fn write_blocks<T: Sync>(
    items: &[T],
    block: usize,
    out: &mut dyn Write,
    format: impl Fn(usize, &[T], &mut Vec<u8>) + Sync,
) -> std::io::Result<()> {
    use rayon::prelude::*;
    let per_window = 2 * rayon::current_num_threads().max(1);
    let window = block * per_window;
    let fill = |buffers: &mut Vec<Vec<u8>>, g: usize| {
        let group = &items[(g * window).min(items.len())..((g + 1) * window).min(items.len())];
        buffers.par_iter_mut().enumerate().for_each(|(c, text)| {
            text.clear();
            if let Some(chunk) = group.chunks(block).nth(c) {
                format(g * window + c * block, chunk, text);
            }
        });
    };
    let windows = items.len().div_ceil(window);
    let (mut ready, mut next): (Vec<Vec<u8>>, Vec<Vec<u8>>) =
        (vec![Vec::new(); per_window], vec![Vec::new(); per_window]);
    if windows > 0 {
        fill(&mut ready, 0);
    }
    for g in 0..windows {
        let mut written = Ok(());
        // The writer stays on this thread (the stream need not be Send); the pool formats.
        rayon::in_place_scope(|scope| {
            if g + 1 < windows {
                let next = &mut next;
                let fill = &fill;
                scope.spawn(move |_| fill(next, g + 1));
            }
            written = ready.iter().try_for_each(|text| out.write_all(text));
        });
        written?;
        std::mem::swap(&mut ready, &mut next);
    }
    Ok(())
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
