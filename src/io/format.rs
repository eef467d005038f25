//! What a mesh writer is: the `MeshWriter` trait every output format implements, the
//! `MeshFormat` handle that settings and reports carry, the mesh it is given (`MeshOut`)
//! and its size estimate.
//!
//! The formats themselves live one per file (`stl.rs`, `ply.rs`, `obj.rs`, `threemf.rs`) and are
//! listed once, in `write::FORMATS`; nothing else names them. A new format is a new file with a
//! `MeshWriter` and one line in that list: the command line's format values, the
//! extension rule, the vertex-normal check and the size estimates all read the list.

use super::colour::{Part, Rgba};
use super::placement::Placement;
use crate::mesh::{Chunk, Mesh};
use std::io::Write;

/// One output format: what it is called, what it can hold, how it is written, and how
/// large it would be.
pub trait MeshWriter: Sync {
    /// Human-readable name ("binary STL").
    fn name(&self) -> &'static str;

    /// What sets it apart, in a few words ("shared vertices, little endian").
    fn about(&self) -> &'static str;

    /// The file extension, without the dot ("stl"); formats that share it (binary and
    /// ASCII STL) are told apart by `text`.
    fn extension(&self) -> &'static str;

    /// Whether the file is text (ASCII STL, ASCII PLY, OBJ).
    fn text(&self) -> bool;

    /// Whether `frame_bytes` and `body_bytes` give the file's size to the byte (binary
    /// formats that are not compressed).
    fn exact_size(&self) -> bool {
        !self.text()
    }

    /// Whether the file states millimetres in a form its readers act on (3MF's unit), so
    /// that a mesh in sample units cannot be written to it truthfully.
    fn states_millimetres(&self) -> bool {
        false
    }

    /// Whether the format stores one normal per vertex (PLY, OBJ, GLB; STL stores facet normals).
    fn stores_vertex_normals(&self) -> bool;

    /// Largest triangle count the format can hold.
    fn max_triangles(&self) -> u64 {
        u64::MAX
    }

    /// Whether the format keeps a mesh's parts apart with their names and colours (3MF's
    /// objects and base materials, PLY's vertex colours, OBJ's groups and materials).
    fn stores_parts(&self) -> bool {
        false
    }

    /// The bytes that writing a mesh of these counts as one part of `colour` adds to its
    /// file (`frame_bytes` and `body_bytes` count an uncoloured mesh): exact where they are.
    fn colour_bytes(&self, _vertices: u64, _triangles: u64, _normals: bool, _colour: Rgba) -> u64 {
        0
    }

    /// A file that goes beside this one for `mesh` (OBJ's material library of its parts'
    /// colours): its extension and its text; `None` when there is none.
    fn companion(&self, _mesh: &MeshOut<'_>) -> Option<(&'static str, String)> {
        None
    }

    /// Writes the mesh to `out`. The caller has checked `stores_vertex_normals` and
    /// `max_triangles`.
    ///
    /// # Errors
    /// What `out` returns.
    fn write(&self, mesh: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()>;

    /// The bytes `write` writes besides the vertex and triangle records (header and end)
    /// for a mesh of these counts, with vertex normals or without.
    fn frame_bytes(&self, vertices: u64, triangles: u64, normals: bool, placement: &Placement) -> u64;

    /// The bytes of the records of `chunk`'s new vertices (with `normals`, one per new
    /// vertex, when given) and of its triangles: exact for a binary format, measured on a
    /// sample of the chunk's values for text. A whole mesh is one chunk
    /// (`Mesh::as_chunk`); the chunks of a mesh, summed, with `frame_bytes`, are the file.
    fn body_bytes(&self, chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>, placement: &Placement) -> u64;

    /// A writer for a mesh that arrives in chunks, without vertex normals, when the format
    /// can be written so: the file is then the one `write` writes of the whole mesh, byte
    /// for byte. `None` for formats that cannot.
    fn chunked(&self, _placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        None
    }

    /// `chunked` for a mesh with a normal per vertex (`ChunkWriter::chunk_with_normals`).
    /// `None` for formats that cannot.
    fn chunked_with_normals(&self, _placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        None
    }
}

/// A format's writer for a mesh that arrives in chunks (`Chunk`, in order) and is never
/// whole in memory (see `MeshWriter::chunked`).
pub trait ChunkWriter: Send {
    /// Whether `finish` goes back into the file (to fill in a count), so the output must
    /// be seekable.
    fn seeks(&self) -> bool;

    /// Whether it keeps temporary files beside the output (which a device or pipe
    /// output has no folder for).
    fn spills(&self) -> bool {
        false
    }

    /// Writes what comes before the first triangle of the file that will be `target`
    /// (beside which a writer may keep temporary files of its own).
    ///
    /// # Errors
    /// What `out` returns, or making those files.
    fn begin(&mut self, out: &mut dyn Write, target: &std::path::Path) -> std::io::Result<()>;

    /// Writes the chunk's triangles.
    ///
    /// # Errors
    /// What `out` returns.
    fn chunk(&mut self, chunk: Chunk<'_>, out: &mut dyn Write) -> std::io::Result<()>;

    /// Writes the chunk's triangles and the normals of its new vertices (one each), for a
    /// writer from `MeshWriter::chunked_with_normals`.
    ///
    /// # Errors
    /// What `out` returns; `Unsupported` for a writer that stores no vertex normals.
    fn chunk_with_normals(
        &mut self,
        _chunk: Chunk<'_>,
        _normals: &[[f32; 3]],
        _out: &mut dyn Write,
    ) -> std::io::Result<()> {
        Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "this format stores no vertex normals"))
    }

    /// Writes what comes after the last triangle, and what could only be known then.
    ///
    /// # Errors
    /// What `out` returns; `InvalidInput` when the format cannot hold the triangles.
    fn finish(&mut self, out: &mut dyn WriteSeek) -> std::io::Result<()>;
}

/// An output that can seek (a file).
pub trait WriteSeek: Write + std::io::Seek {}

impl<T: Write + std::io::Seek> WriteSeek for T {}

/// A handle on one output format (copyable, compared by name).
#[derive(Clone, Copy)]
pub struct MeshFormat(pub(super) &'static dyn MeshWriter);

impl MeshFormat {
    /// The format's writer.
    pub fn writer(self) -> &'static dyn MeshWriter {
        self.0
    }

    /// Human-readable name ("binary STL").
    pub fn name(self) -> &'static str {
        self.0.name()
    }

    /// What sets it apart, in a few words.
    pub fn about(self) -> &'static str {
        self.0.about()
    }

    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        self.0.extension()
    }

    /// Whether the file is text.
    pub fn text(self) -> bool {
        self.0.text()
    }

    /// Whether the file states millimetres (`MeshWriter::states_millimetres`).
    pub fn states_millimetres(self) -> bool {
        self.0.states_millimetres()
    }

    /// Whether its size estimates are exact.
    pub fn exact_size(self) -> bool {
        self.0.exact_size()
    }

    /// Whether the format stores vertex normals.
    pub fn stores_vertex_normals(self) -> bool {
        self.0.stores_vertex_normals()
    }

    /// Largest triangle count the format can hold.
    pub fn max_triangles(self) -> u64 {
        self.0.max_triangles()
    }

    /// Whether the format keeps a mesh's parts apart (`MeshWriter::stores_parts`).
    pub fn stores_parts(self) -> bool {
        self.0.stores_parts()
    }
}

impl PartialEq for MeshFormat {
    fn eq(&self, other: &MeshFormat) -> bool {
        self.name() == other.name()
    }
}

impl Eq for MeshFormat {}

impl std::fmt::Debug for MeshFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MeshFormat({})", self.name())
    }
}

impl std::fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A mesh to write: triangles and positions, optional unit vertex normals (in the
/// internal frame, one per position; only for formats that `stores_vertex_normals`), and
/// the named, coloured parts it is made of (none: one part of no name or colour; only for
/// formats that `stores_parts`).
#[derive(Clone, Copy, Debug)]
pub struct MeshOut<'a> {
    /// The mesh.
    pub mesh: &'a Mesh,
    /// Vertex normals, one per position.
    pub normals: Option<&'a [[f32; 3]]>,
    /// The parts, in vertex and triangle order, covering the mesh; empty for one part.
    pub parts: &'a [Part],
    /// The file name of the companion file (`MeshWriter::companion`) written beside this
    /// one, for the file to refer to; `None` when there is none (a stream).
    pub companion: Option<&'a str>,
}

impl<'a> MeshOut<'a> {
    /// `mesh` with `normals` (one per position, or none), as one part.
    pub fn new(mesh: &'a Mesh, normals: Option<&'a [[f32; 3]]>) -> MeshOut<'a> {
        MeshOut { mesh, normals, parts: &[], companion: None }
    }

    /// Whether `parts` cover the mesh: in order, contiguous, each triangle using its own
    /// part's vertices.
    pub fn parts_cover(&self) -> bool {
        if self.parts.is_empty() {
            return true;
        }
        let (mut v, mut t) = (0, 0);
        for p in self.parts {
            if p.vertices.start != v || p.triangles.start != t {
                return false;
            }
            (v, t) = (p.vertices.end, p.triangles.end);
            let Some(triangles) = self.mesh.triangles.get(p.triangles.clone()) else { return false };
            if !triangles.iter().flatten().all(|&i| p.vertices.contains(&(i as usize))) {
                return false;
            }
        }
        v == self.mesh.positions.len() && t == self.mesh.triangles.len()
    }
}

impl<'a> From<&'a Mesh> for MeshOut<'a> {
    fn from(mesh: &'a Mesh) -> Self {
        MeshOut::new(mesh, None)
    }
}

/// The expected size of one output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeEstimate {
    /// The format.
    pub format: MeshFormat,
    /// Bytes.
    pub bytes: u64,
    /// Whether `bytes` is exact (binary formats) or measured on a sample (text).
    pub exact: bool,
}
