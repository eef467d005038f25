//! PLY writer (binary little endian or ASCII) with shared vertices, in a stated frame.
//!
//! Header: `ply`, the format line, `comment mcube <version>`, `comment SPACE=LPS UNITS=mm`
//! (the frame and unit, as 3D Slicer states them in PLY comments), `element vertex N` with
//! float x, y, z, `element face M` with `property list uchar int vertex_indices`. A mesh
//! of parts names them in comments (`comment part <k> <name> vertices <first> <end> faces
//! <first> <end>`, half-open ranges, the name one ASCII word) and, when they are coloured,
//! gives every vertex its part's colour (`uchar red green blue alpha`, after the normals). Triangles
//! wind counter-clockwise seen from outside. Values in ASCII are the shortest form that
//! reads back to the same f32 (Ryu). Follows the format as Turk (1994) describes it; the blocks
//! are streamed from the mesh, never copied whole. A streamed mesh is written through
//! `spilled.rs` with the same section functions, so its bytes are the same.

use super::colour::{unique_words, vertex_colour, Part, Rgba};
use super::format::{ChunkWriter, MeshFormat, MeshOut, MeshWriter};
use super::placement::Placement;
use super::text::{index_digits, push_floats, scaled, write_blocks};
use crate::mesh::Chunk;
use std::io::Write;

/// Binary little-endian PLY.
pub const BINARY: MeshFormat = MeshFormat(&Ply { binary: true });
/// ASCII PLY.
pub const ASCII: MeshFormat = MeshFormat(&Ply { binary: false });

struct Ply {
    binary: bool,
}

impl MeshWriter for Ply {
    fn name(&self) -> &'static str {
        if self.binary {
            "binary PLY"
        } else {
            "ASCII PLY"
        }
    }
    fn about(&self) -> &'static str {
        if self.binary {
            "shared vertices, little endian"
        } else {
            "shared vertices"
        }
    }
    fn extension(&self) -> &'static str {
        "ply"
    }
    fn text(&self) -> bool {
        !self.binary
    }
    fn stores_vertex_normals(&self) -> bool {
        true
    }
    fn stores_parts(&self) -> bool {
        true
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        write_ply(m, placement, self.binary, out)
    }
    fn frame_bytes(&self, vertices: u64, triangles: u64, normals: bool, placement: &Placement) -> u64 {
        header(vertices, triangles, normals, &[], placement, self.binary).len() as u64
    }
    /// Binary: exact (12 bytes a vertex, 12 more with normals, 13 a face). ASCII: the
    /// vertex lines measured on a sample, "3 a b c\n" counted digit by digit.
    fn body_bytes(&self, chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>, placement: &Placement) -> u64 {
        let positions = chunk.new_positions();
        let (v, t) = (positions.len() as u64, chunk.triangles.len() as u64);
        if self.binary {
            return 12 * v + if normals.is_some() { 12 * v } else { 0 } + 13 * t;
        }
        let vertices = scaled(positions.len(), |i, text| {
            push_floats(text, &placement.apply(positions[i]));
            if let Some(n) = normals {
                text.push(b' ');
                push_floats(text, &placement.apply_direction(n[i]));
            }
            text.push(b'\n');
        });
        vertices + 5 * t + index_digits(chunk.triangles, 0)
    }
    /// The part's comment and the four colour properties in the header, and the colour of
    /// every vertex (4 bytes, or " r g b a").
    fn colour_bytes(&self, vertices: u64, triangles: u64, normals: bool, colour: Rgba) -> u64 {
        let part = Part::whole("mesh", colour, vertices as usize, triangles as usize);
        let placement = Placement::new(super::Frame::Lps);
        let with = header(vertices, triangles, normals, std::slice::from_ref(&part), &placement, self.binary);
        let without = header(vertices, triangles, normals, &[], &placement, self.binary);
        let [r, g, b, a] = colour.0;
        let each = if self.binary { 4 } else { format!(" {r} {g} {b} {a}").len() as u64 };
        (with.len() - without.len()) as u64 + each * vertices
    }
    fn chunked(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        let sections = Sections { placement: *placement, binary: self.binary, normals: false };
        Some(Box::new(super::spilled::Spilled::new(sections, false)))
    }
    fn chunked_with_normals(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        let sections = Sections { placement: *placement, binary: self.binary, normals: true };
        Some(Box::new(super::spilled::Spilled::new(sections, true)))
    }
}

fn header(
    vertices: u64,
    triangles: u64,
    normals: bool,
    parts: &[Part],
    placement: &Placement,
    binary: bool,
) -> String {
    let format = if binary { "binary_little_endian" } else { "ascii" };
    // int indices are what most readers expect; uint only when int cannot count them.
    let index = if vertices <= i32::MAX as u64 { "int" } else { "uint" };
    let mut named = String::new();
    for (k, (part, word)) in parts.iter().zip(unique_words(parts, true)).enumerate() {
        let (v, t) = (&part.vertices, &part.triangles);
        named.push_str(&format!(
            "comment part {} {word} vertices {} {} faces {} {}\n",
            k + 1,
            v.start,
            v.end,
            t.start,
            t.end
        ));
    }
    let colours = parts.iter().any(|p| p.colour.is_some());
    format!(
        "ply\nformat {format} 1.0\ncomment mcube {}\ncomment {}\n{named}element vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\n{}{}element face {triangles}\nproperty list uchar {index} vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        placement.contract(),
        if normals { "property float nx\nproperty float ny\nproperty float nz\n" } else { "" },
        if colours {
            "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
        } else {
            ""
        },
    )
}

fn write_ply(
    m: MeshOut<'_>,
    placement: &Placement,
    binary: bool,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let mesh = m.mesh;
    let (v, t) = (mesh.vertex_count() as u64, mesh.triangle_count() as u64);
    out.write_all(header(v, t, m.normals.is_some(), m.parts, placement, binary).as_bytes())?;
    let coloured = m.parts.iter().any(|p| p.colour.is_some());
    vertex_section(&mesh.positions, m.normals, coloured.then_some(m.parts), placement, binary, out)?;
    face_section(&mesh.triangles, binary, out)?;
    out.flush()
}

/// The vertex records of `positions`, with `normals` (one per position) when given, and
/// with `colours` each vertex's part's colour.
fn vertex_section(
    positions: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
    colours: Option<&[Part]>,
    placement: &Placement,
    binary: bool,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let normal = |i: usize| normals.map(|n| placement.apply_direction(n[i]));
    let colour = |i: usize| colours.map(|parts| vertex_colour(parts, i).0);
    if binary {
        let mut block = Vec::with_capacity(1 << 21);
        for (c, chunk) in positions.chunks(1 << 16).enumerate() {
            block.clear();
            for (k, p) in chunk.iter().enumerate() {
                for x in placement.apply(*p) {
                    block.extend_from_slice(&x.to_le_bytes());
                }
                if let Some(n) = normal((c << 16) + k) {
                    for x in n {
                        block.extend_from_slice(&x.to_le_bytes());
                    }
                }
                if let Some(rgba) = colour((c << 16) + k) {
                    block.extend_from_slice(&rgba);
                }
            }
            out.write_all(&block)?;
        }
        return Ok(());
    }
    write_blocks(positions, 16384, out, |first, chunk, text| {
        for (k, p) in chunk.iter().enumerate() {
            push_floats(text, &placement.apply(*p));
            if let Some(n) = normal(first + k) {
                text.push(b' ');
                push_floats(text, &n);
            }
            if let Some([r, g, b, a]) = colour(first + k) {
                let _ = write!(text, " {r} {g} {b} {a}");
            }
            text.push(b'\n');
        }
    })
}

/// The face records of `triangles`.
fn face_section(triangles: &[[u32; 3]], binary: bool, out: &mut dyn Write) -> std::io::Result<()> {
    if binary {
        let mut block = Vec::with_capacity(13 << 16);
        for chunk in triangles.chunks(1 << 16) {
            block.clear();
            for t in chunk {
                block.push(3);
                for i in t {
                    block.extend_from_slice(&i.to_le_bytes());
                }
            }
            out.write_all(&block)?;
        }
        return Ok(());
    }
    write_blocks(triangles, 16384, out, |_, chunk, text| {
        for [a, b, c] in chunk {
            let _ = writeln!(text, "3 {a} {b} {c}");
        }
    })
}

/// PLY's sections, for the chunk writer (normals in the vertex records).
struct Sections {
    placement: Placement,
    binary: bool,
    normals: bool,
}

impl super::spilled::Sections for Sections {
    fn header(&self, vertices: u64, triangles: u64) -> String {
        header(vertices, triangles, self.normals, &[], &self.placement, self.binary)
    }
    fn vertices(
        &self,
        positions: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        out: &mut dyn Write,
    ) -> std::io::Result<()> {
        vertex_section(positions, normals, None, &self.placement, self.binary, out)
    }
    fn faces(&self, triangles: &[[u32; 3]], out: &mut dyn Write) -> std::io::Result<()> {
        face_section(triangles, self.binary, out)
    }
}
