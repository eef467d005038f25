//! The chunk writer of formats that put every vertex before the first triangle, behind a
//! header that counts both (PLY, OBJ): each chunk's new vertices and its triangles go to
//! two temporary files beside the output, and at the end the header, the vertices and the
//! triangles are copied into the output in that order. The file is the one the format's
//! whole-mesh writer writes, byte for byte, since both format the same sections with the
//! same functions; it costs a second write of the mesh's bytes, and their disk space
//! twice until the end. The temporary files are removed when done, on failure, and by the
//! signal handler.

use super::format::{ChunkWriter, WriteSeek};
use super::temp::Spill;
use crate::mesh::Chunk;
use std::io::Write;

/// What a sectioned format writes.
pub(super) trait Sections: Send {
    /// The header of a mesh of `vertices` and `triangles`.
    fn header(&self, vertices: u64, triangles: u64) -> String;

    /// The records of vertices with `positions`.
    ///
    /// # Errors
    /// What `out` returns.
    fn vertices(&self, positions: &[[f32; 3]], out: &mut dyn Write) -> std::io::Result<()>;

    /// The records of `triangles`.
    ///
    /// # Errors
    /// What `out` returns.
    fn faces(&self, triangles: &[[u32; 3]], out: &mut dyn Write) -> std::io::Result<()>;
}

/// A sectioned format written chunk by chunk.
pub(super) struct Spilled<S> {
    sections: S,
    /// The vertex and face sections so far.
    spills: Option<(Spill, Spill)>,
    vertices: u64,
    triangles: u64,
}

impl<S: Sections> Spilled<S> {
    pub(super) fn new(sections: S) -> Spilled<S> {
        Spilled { sections, spills: None, vertices: 0, triangles: 0 }
    }
}

fn not_begun() -> std::io::Error {
    std::io::Error::other("a sectioned writer got a chunk before it began")
}

impl<S: Sections> ChunkWriter for Spilled<S> {
    fn seeks(&self) -> bool {
        false
    }
    fn spills(&self) -> bool {
        true
    }
    fn begin(&mut self, _: &mut dyn Write, target: &std::path::Path) -> std::io::Result<()> {
        self.spills = Some((Spill::beside(target, "vertices")?, Spill::beside(target, "faces")?));
        Ok(())
    }
    fn chunk(&mut self, chunk: Chunk<'_>, _: &mut dyn Write) -> std::io::Result<()> {
        let (vertices, faces) = self.spills.as_mut().ok_or_else(not_begun)?;
        let fresh = chunk.new_positions();
        self.sections.vertices(fresh, vertices.writer())?;
        self.sections.faces(chunk.triangles, faces.writer())?;
        self.vertices += fresh.len() as u64;
        self.triangles += chunk.triangles.len() as u64;
        Ok(())
    }
    fn finish(&mut self, out: &mut dyn WriteSeek) -> std::io::Result<()> {
        let (vertices, faces) = self.spills.take().ok_or_else(not_begun)?;
        out.write_all(self.sections.header(self.vertices, self.triangles).as_bytes())?;
        vertices.copy_into(out)?;
        faces.copy_into(out)?;
        out.flush()
    }
}
