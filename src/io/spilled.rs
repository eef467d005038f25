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

    /// The records of vertices with `positions`, and `normals` (one each) when the format
    /// keeps them in the vertex records.
    ///
    /// # Errors
    /// What `out` returns.
    fn vertices(
        &self,
        positions: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        out: &mut dyn Write,
    ) -> std::io::Result<()>;

    /// Whether the format keeps normals in a section of their own between the vertices
    /// and the faces (OBJ's `vn`), written by `normal_section`; else in the vertex records.
    fn normals_apart(&self) -> bool {
        false
    }

    /// The records of `normals`, for a format whose normals are apart.
    ///
    /// # Errors
    /// What `out` returns.
    fn normal_section(&self, _normals: &[[f32; 3]], _out: &mut dyn Write) -> std::io::Result<()> {
        Ok(())
    }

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
    /// The normal section so far, for a format that keeps one (with `normals`).
    normal_spill: Option<Spill>,
    normals: bool,
    vertices: u64,
    triangles: u64,
}

impl<S: Sections> Spilled<S> {
    /// The writer of `sections`; with `normals`, every chunk comes with its new vertices'
    /// normals (`chunk_with_normals`).
    pub(super) fn new(sections: S, normals: bool) -> Spilled<S> {
        Spilled { sections, spills: None, normal_spill: None, normals, vertices: 0, triangles: 0 }
    }

    fn take(&mut self, chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>) -> std::io::Result<()> {
        let (vertices, faces) = self.spills.as_mut().ok_or_else(not_begun)?;
        let fresh = chunk.new_positions();
        match (normals, self.normal_spill.as_mut()) {
            (Some(normals), Some(spill)) => {
                self.sections.vertices(fresh, None, vertices.writer())?;
                self.sections.normal_section(normals, spill.writer())?;
            }
            (normals, _) => self.sections.vertices(fresh, normals, vertices.writer())?,
        }
        self.sections.faces(chunk.triangles, faces.writer())?;
        self.vertices += fresh.len() as u64;
        self.triangles += chunk.triangles.len() as u64;
        Ok(())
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
        if self.normals && self.sections.normals_apart() {
            self.normal_spill = Some(Spill::beside(target, "normals")?);
        }
        Ok(())
    }
    fn chunk(&mut self, chunk: Chunk<'_>, _: &mut dyn Write) -> std::io::Result<()> {
        if self.normals {
            return Err(std::io::Error::other("a chunk without the normals its writer was made for"));
        }
        self.take(chunk, None)
    }
    fn chunk_with_normals(
        &mut self,
        chunk: Chunk<'_>,
        normals: &[[f32; 3]],
        _: &mut dyn Write,
    ) -> std::io::Result<()> {
        if !self.normals || normals.len() != chunk.new_positions().len() {
            return Err(std::io::Error::other("normals its writer was not made for"));
        }
        self.take(chunk, Some(normals))
    }
    fn finish(&mut self, out: &mut dyn WriteSeek) -> std::io::Result<()> {
        let (vertices, faces) = self.spills.take().ok_or_else(not_begun)?;
        out.write_all(self.sections.header(self.vertices, self.triangles).as_bytes())?;
        vertices.copy_into(out)?;
        if let Some(normals) = self.normal_spill.take() {
            normals.copy_into(out)?;
        }
        faces.copy_into(out)?;
        out.flush()
    }
}
