//! Wavefront OBJ writer with shared vertices, in a stated frame.
//!
//! A comment line `# mcube <version> SPACE=LPS UNITS=mm` states the frame and unit, then
//! `v x y z` per vertex, `vn` per vertex normal when given, and `f a b c` (or `f a//a ...`)
//! per triangle (1-based indices, counter-clockwise seen
//! from outside). Values are the shortest form that reads back to the same f32. Lines are
//! formatted in parallel blocks and written in order. A mesh of parts has a group per part
//! (`g <name>`, the name one word), each of its triangles under its part's group; coloured
//! parts have a material each (`usemtl`) in a material library written beside the file
//! (`<stem>.mtl`, named by `mtllib`; none for a stream). A streamed mesh is written through
//! `spilled.rs` with the same line functions, so its bytes are the same.

use super::colour::{unique_words, Part, Rgba};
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
    fn stores_parts(&self) -> bool {
        true
    }
    /// The material library's line, the group and its material (the library's name
    /// counted as `mesh.mtl`: the output's stem is not known here).
    fn colour_bytes(&self, _: u64, _: u64, _: bool, _: Rgba) -> u64 {
        ("mtllib mesh.mtl\n".len() + "g mesh\nusemtl mesh\n".len()) as u64
    }
    fn companion(&self, mesh: &MeshOut<'_>) -> Option<(&'static str, String)> {
        mesh.parts.iter().any(|p| p.colour.is_some()).then(|| ("mtl", material_library(mesh.parts)))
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
    if let Some(library) = m.companion {
        writeln!(out, "mtllib {library}")?;
    }
    vertex_lines(&mesh.positions, placement, out)?;
    if let Some(normals) = m.normals {
        normal_lines(normals, placement, out)?;
    }
    if m.parts.is_empty() {
        face_lines(&mesh.triangles, m.normals.is_some(), out)?;
    }
    for (part, word) in m.parts.iter().zip(unique_words(m.parts, false)) {
        writeln!(out, "g {word}")?;
        if part.colour.is_some() {
            writeln!(out, "usemtl {word}")?;
        }
        face_lines(&mesh.triangles[part.triangles.clone()], m.normals.is_some(), out)?;
    }
    out.flush()
}

/// The material library of `parts`: a material per coloured part, named as its group, with
/// its colour as the diffuse colour (`Kd`) and its alpha as the dissolve (`d`).
fn material_library(parts: &[Part]) -> String {
    let mut text = format!("# mcube {}\n", env!("CARGO_PKG_VERSION"));
    for (part, word) in parts.iter().zip(unique_words(parts, false)) {
        let Some(colour) = part.colour else { continue };
        let [r, g, b, a] = colour.unit().map(super::short_number);
        text.push_str(&format!("newmtl {word}\nKd {r} {g} {b}\nd {a}\n"));
    }
    text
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
