//! Wavefront OBJ writer with shared vertices, in a stated frame.
//!
//! A comment line `# mcube <version> SPACE=LPS UNITS=mm` states the frame and unit, then
//! `v x y z` per vertex, `vn` per vertex normal when given, and `f a b c` (or `f a//a ...`)
//! per triangle (1-based indices, counter-clockwise seen
//! from outside). Values are the shortest form that reads back to the same f32. Lines are
//! formatted in parallel blocks and written in order. A streamed mesh is written through
//! `spilled.rs` with the same line functions, so its bytes are the same.

use super::format::{ChunkWriter, MeshFormat, MeshOut, MeshWriter};
use super::placement::Placement;
use super::text::{index_digits, push_floats, scaled, write_blocks};
use crate::mesh::Chunk;
use std::io::Write;

/// Wavefront OBJ.
pub const OBJ: MeshFormat = MeshFormat(&Obj);

struct Obj;

impl MeshWriter for Obj {
    fn name(&self) -> &'static str {
        "OBJ"
    }
    fn about(&self) -> &'static str {
        "Wavefront, shared vertices, always text"
    }
    fn extension(&self) -> &'static str {
        "obj"
    }
    fn text(&self) -> bool {
        true
    }
    fn stores_vertex_normals(&self) -> bool {
        true
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        write_obj(m, placement, out)
    }
    /// The two comment lines.
    fn frame_bytes(&self, vertices: u64, triangles: u64, _: bool, placement: &Placement) -> u64 {
        header(vertices as usize, triangles as usize, placement).len() as u64
    }
    /// The `v` and `vn` lines measured on a sample; the `f` lines counted digit by digit.
    fn body_bytes(&self, chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>, placement: &Placement) -> u64 {
        let positions = chunk.new_positions();
        let t = chunk.triangles.len() as u64;
        let vertices = scaled(positions.len(), |i, text| {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(positions[i]));
            text.push(b'\n');
        });
        let normal_lines = normals.map_or(0, |n| {
            scaled(n.len(), |i, text| {
                text.extend_from_slice(b"vn ");
                push_floats(text, &placement.apply_direction(n[i]));
                text.push(b'\n');
            })
        });
        // "f a b c\n", or "f a//a b//b c//c\n" with normals.
        let digits = index_digits(chunk.triangles, 1);
        let faces = if normals.is_some() { 11 * t + 2 * digits } else { 5 * t + digits };
        vertices + normal_lines + faces
    }
    fn chunked(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        Some(Box::new(super::spilled::Spilled::new(
            Sections { placement: *placement, normals: false },
            false,
        )))
    }
    fn chunked_with_normals(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        Some(Box::new(super::spilled::Spilled::new(Sections { placement: *placement, normals: true }, true)))
    }
}

/// The two comment lines: version and frame, then the counts.
fn header(vertices: usize, triangles: usize, placement: &Placement) -> String {
    format!(
        "# mcube {} {}\n# {vertices} vertices, {triangles} triangles\n",
        env!("CARGO_PKG_VERSION"),
        placement.contract()
    )
}

/// Writes `mesh` as OBJ to `out`.
///
/// # Errors
/// What `out` returns.
fn write_obj(m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let mesh = m.mesh;
    out.write_all(header(mesh.vertex_count(), mesh.triangle_count(), placement).as_bytes())?;
    vertex_lines(&mesh.positions, placement, out)?;
    if let Some(normals) = m.normals {
        normal_lines(normals, placement, out)?;
    }
    face_lines(&mesh.triangles, m.normals.is_some(), out)?;
    out.flush()
}

/// The `v` lines of `positions`.
fn vertex_lines(positions: &[[f32; 3]], placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    write_blocks(positions, 16384, out, |_, chunk, text| {
        for p in chunk {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(*p));
            text.push(b'\n');
        }
    })
}

/// The `vn` lines of `normals`.
fn normal_lines(normals: &[[f32; 3]], placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    write_blocks(normals, 16384, out, |_, chunk, text| {
        for n in chunk {
            text.extend_from_slice(b"vn ");
            push_floats(text, &placement.apply_direction(*n));
            text.push(b'\n');
        }
    })
}

/// The `f` lines of `triangles`, with normal indices when `with_normals`.
fn face_lines(triangles: &[[u32; 3]], with_normals: bool, out: &mut dyn Write) -> std::io::Result<()> {
    write_blocks(triangles, 16384, out, |_, chunk, text| {
        for t in chunk {
            let [a, b, c] = t.map(|i| u64::from(i) + 1);
            let _ = if with_normals {
                writeln!(text, "f {a}//{a} {b}//{b} {c}//{c}")
            } else {
                writeln!(text, "f {a} {b} {c}")
            };
        }
    })
}

/// OBJ's sections, for the chunk writer (normals in a section of their own).
struct Sections {
    placement: Placement,
    normals: bool,
}

impl super::spilled::Sections for Sections {
    fn header(&self, vertices: u64, triangles: u64) -> String {
        header(vertices as usize, triangles as usize, &self.placement)
    }
    fn vertices(
        &self,
        positions: &[[f32; 3]],
        _normals: Option<&[[f32; 3]]>,
        out: &mut dyn Write,
    ) -> std::io::Result<()> {
        vertex_lines(positions, &self.placement, out)
    }
    fn normals_apart(&self) -> bool {
        true
    }
    fn normal_section(&self, normals: &[[f32; 3]], out: &mut dyn Write) -> std::io::Result<()> {
        normal_lines(normals, &self.placement, out)
    }
    fn faces(&self, triangles: &[[u32; 3]], out: &mut dyn Write) -> std::io::Result<()> {
        face_lines(triangles, self.normals, out)
    }
}
