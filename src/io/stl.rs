//! STL writers, binary and ASCII, in a stated frame.
//!
//! Binary STL: an 80-byte header, a u32 triangle count, then per triangle a unit normal,
//! three vertices (12 little-endian f32 values) and a u16 attribute (0). The header says
//! the frame and unit (`SPACE=LPS UNITS=mm`, the form 3D Slicer writes and reads) and never
//! starts with "solid", so no reader mistakes it for ASCII. ASCII STL names the solid
//! `mcube SPACE=LPS UNITS=mm` and writes each value in the shortest form that reads back
//! to the same f32 (Ryu, Adams 2018). Normals are recomputed from the written positions. STL has no shared
//! vertices; PLY and OBJ keep them. Both forms can also be written chunk by chunk as a
//! streamed mesh is made (`ChunkWriter`, the same bytes): binary STL fills in its triangle
//! count at the end, so it needs an output that seeks.

use super::format::{ChunkWriter, MeshFormat, MeshOut, MeshWriter, WriteSeek};
use super::placement::Placement;
use super::text::{push_floats, scaled, write_blocks};
use crate::geom::unit_normal_f32;
use crate::mesh::{Chunk, Mesh};
use std::io::Write;

/// Binary STL.
pub const BINARY: MeshFormat = MeshFormat(&BinaryStl);
/// ASCII STL.
pub const ASCII: MeshFormat = MeshFormat(&AsciiStl);

struct BinaryStl;
struct AsciiStl;

impl MeshWriter for BinaryStl {
    fn name(&self) -> &'static str {
        "binary STL"
    }
    fn about(&self) -> &'static str {
        "a record per triangle, no shared vertices"
    }
    fn extension(&self) -> &'static str {
        "stl"
    }
    fn text(&self) -> bool {
        false
    }
    fn stores_vertex_normals(&self) -> bool {
        false
    }
    fn max_triangles(&self) -> u64 {
        u64::from(u32::MAX)
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        write_binary_stl(m.mesh, placement, out)
    }
    fn frame_bytes(&self, _: u64, _: u64, _: bool, _: &Placement) -> u64 {
        84
    }
    fn body_bytes(&self, chunk: Chunk<'_>, _: Option<&[[f32; 3]]>, _: &Placement) -> u64 {
        50 * chunk.triangles.len() as u64
    }
    fn chunked(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        Some(Box::new(BinaryChunks { placement: *placement, triangles: 0 }))
    }
}

/// Binary STL written chunk by chunk: the count is filled in at the end.
struct BinaryChunks {
    placement: Placement,
    triangles: u64,
}

impl ChunkWriter for BinaryChunks {
    fn seeks(&self) -> bool {
        true
    }
    fn begin(&mut self, out: &mut dyn Write, _: &std::path::Path) -> std::io::Result<()> {
        out.write_all(&header(&self.placement))?;
        out.write_all(&0u32.to_le_bytes())
    }
    fn chunk(&mut self, chunk: Chunk<'_>, out: &mut dyn Write) -> std::io::Result<()> {
        self.triangles += chunk.triangles.len() as u64;
        if self.placement.is_identity() {
            binary_records(chunk.triangles, |i| chunk.position(i), out)
        } else {
            binary_records(chunk.triangles, |i| self.placement.apply(chunk.position(i)), out)
        }
    }
    fn finish(&mut self, out: &mut dyn WriteSeek) -> std::io::Result<()> {
        use std::io::SeekFrom;
        let count = u32::try_from(self.triangles).map_err(|_| {
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "more than 4294967295 triangles")
        })?;
        out.seek(SeekFrom::Start(80))?;
        out.write_all(&count.to_le_bytes())?;
        out.seek(SeekFrom::End(0))?;
        out.flush()
    }
}

impl MeshWriter for AsciiStl {
    fn name(&self) -> &'static str {
        "ASCII STL"
    }
    fn about(&self) -> &'static str {
        "a facet per triangle, no shared vertices"
    }
    fn extension(&self) -> &'static str {
        "stl"
    }
    fn text(&self) -> bool {
        true
    }
    fn stores_vertex_normals(&self) -> bool {
        false
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        write_ascii_stl(m.mesh, placement, out)
    }
    /// The solid's first and last lines.
    fn frame_bytes(&self, _: u64, _: u64, _: bool, placement: &Placement) -> u64 {
        let name = solid_name(placement).len() as u64;
        "solid \n".len() as u64 + "endsolid \n".len() as u64 + 2 * name
    }
    /// The facet text measured on a sample of triangles (their normals recomputed as the
    /// writer does).
    fn body_bytes(&self, chunk: Chunk<'_>, _: Option<&[[f32; 3]]>, placement: &Placement) -> u64 {
        scaled(chunk.triangles.len(), |i, text| {
            let [a, b, c] = chunk.triangles[i].map(|k| placement.apply(chunk.position(k)));
            push_facet(
                text,
                unit_normal_f32(a, b, c),
                [a, b, c].iter().map(|p| {
                    let mut v = Vec::new();
                    push_floats(&mut v, p);
                    v
                }),
            );
        })
    }
    fn chunked(&self, placement: &Placement) -> Option<Box<dyn ChunkWriter>> {
        Some(Box::new(AsciiChunks { placement: *placement }))
    }
}

/// ASCII STL written chunk by chunk.
struct AsciiChunks {
    placement: Placement,
}

impl ChunkWriter for AsciiChunks {
    fn seeks(&self) -> bool {
        false
    }
    fn begin(&mut self, out: &mut dyn Write, _: &std::path::Path) -> std::io::Result<()> {
        writeln!(out, "solid {}", solid_name(&self.placement))
    }
    fn chunk(&mut self, chunk: Chunk<'_>, out: &mut dyn Write) -> std::io::Result<()> {
        ascii_facets(chunk.triangles, chunk.base, chunk.positions, &self.placement, out)
    }
    fn finish(&mut self, out: &mut dyn WriteSeek) -> std::io::Result<()> {
        writeln!(out, "endsolid {}", solid_name(&self.placement))?;
        out.flush()
    }
}

/// The name of the ASCII solid, which states the frame and unit.
fn solid_name(placement: &Placement) -> String {
    format!("mcube {}", placement.contract())
}

/// One ASCII facet: its normal and the text of its three vertices.
fn push_facet<V: AsRef<[u8]>>(text: &mut Vec<u8>, normal: [f32; 3], vertices: impl Iterator<Item = V>) {
    text.extend_from_slice(b"  facet normal ");
    push_floats(text, &normal);
    text.extend_from_slice(b"\n    outer loop\n");
    for v in vertices {
        text.extend_from_slice(b"      vertex ");
        text.extend_from_slice(v.as_ref());
        text.push(b'\n');
    }
    text.extend_from_slice(b"    endloop\n  endfacet\n");
}

/// The 80-byte header naming the frame and unit (and the centring offset, when it fits).
fn header(placement: &Placement) -> [u8; 80] {
    let mut text = format!("mcube {} binary STL {}", env!("CARGO_PKG_VERSION"), placement.contract());
    if text.len() > 80 {
        let plain = Placement::new(placement.frame).contract();
        text = format!("mcube {} STL {plain} CENTERED", env!("CARGO_PKG_VERSION"));
    }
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
fn write_binary_stl(mesh: &Mesh, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let count = u32::try_from(mesh.triangle_count()).map_err(|_| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "more than 4294967295 triangles")
    })?;
    out.write_all(&header(placement))?;
    out.write_all(&count.to_le_bytes())?;
    // The default placement changes nothing: skip it (bit-exact, see `is_identity`).
    let at = |i: u32| mesh.positions[i as usize];
    if placement.is_identity() {
        binary_records(&mesh.triangles, at, out)?;
    } else {
        binary_records(&mesh.triangles, |i| placement.apply(at(i)), out)?;
    }
    out.flush()
}

/// Triangles per block of records: just over `WRITE_BUFFER_BYTES`, so the buffer hands
/// each block straight to the file or stream instead of copying it first.
const BLOCK_TRIANGLES: usize = super::WRITE_BUFFER_BYTES / 50 + 1;

/// The 50-byte records of `triangles`, each corner written where `corner` puts it, in
/// blocks of `BLOCK_TRIANGLES`.
fn binary_records(
    triangles: &[[u32; 3]],
    corner: impl Fn(u32) -> [f32; 3],
    out: &mut dyn Write,
) -> std::io::Result<()> {
    let mut block = Vec::with_capacity(50 * BLOCK_TRIANGLES.min(triangles.len()));
    for chunk in triangles.chunks(BLOCK_TRIANGLES) {
        block.clear();
        for t in chunk {
            let [a, b, c] = t.map(&corner);
            let n = unit_normal_f32(a, b, c);
            let values = [n[0], n[1], n[2], a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]];
            let mut record = [0u8; 50];
            for (k, x) in values.iter().enumerate() {
                record[4 * k..4 * k + 4].copy_from_slice(&x.to_le_bytes());
            }
            block.extend_from_slice(&record);
        }
        out.write_all(&block)?;
    }
    Ok(())
}

/// The coordinates of vertices as text ("x y z"), formatted once, in parallel blocks.
struct VertexText {
    /// Per block of `BLOCK` vertices: the text and the end offset of each vertex in it.
    blocks: Vec<(Vec<u8>, Vec<u32>)>,
}

impl VertexText {
    const BLOCK: usize = 1 << 14;

    fn new(positions: &[[f32; 3]], placement: &Placement) -> VertexText {
        use rayon::prelude::*;
        let blocks = positions
            .par_chunks(Self::BLOCK)
            .map(|chunk| {
                let mut text = Vec::with_capacity(chunk.len() * 32);
                let mut ends = Vec::with_capacity(chunk.len());
                for p in chunk {
                    push_floats(&mut text, &placement.apply(*p));
                    ends.push(text.len() as u32);
                }
                (text, ends)
            })
            .collect();
        VertexText { blocks }
    }

    #[inline]
    fn get(&self, i: usize) -> &[u8] {
        let (text, ends) = &self.blocks[i / Self::BLOCK];
        let k = i % Self::BLOCK;
        let start = if k == 0 { 0 } else { ends[k - 1] as usize };
        &text[start..ends[k] as usize]
    }
}

/// Writes `mesh` as ASCII STL to `out`.
///
/// # Errors
/// What `out` returns.
///
/// # Cost
/// O(triangles), formatted in parallel blocks and written in order; the vertices' text is
/// held once (about 30 bytes per vertex) while writing.
fn write_ascii_stl(mesh: &Mesh, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let name = solid_name(placement);
    writeln!(out, "solid {name}")?;
    ascii_facets(&mesh.triangles, 0, &mesh.positions, placement, out)?;
    writeln!(out, "endsolid {name}")?;
    out.flush()
}

/// The facets of `triangles`, whose corners are vertices `first..` with `positions`.
fn ascii_facets(
    triangles: &[[u32; 3]],
    first: u32,
    positions: &[[f32; 3]],
    placement: &Placement,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    // Each vertex appears in about six triangles: format its coordinates once.
    let vertices = VertexText::new(positions, placement);
    write_blocks(triangles, 8192, out, |_, chunk, text| {
        for t in chunk {
            let [a, b, c] = t.map(|i| placement.apply(positions[(i - first) as usize]));
            push_facet(text, unit_normal_f32(a, b, c), t.iter().map(|&i| vertices.get((i - first) as usize)));
        }
    })
}
