//! STL writers, binary and ASCII, in a stated frame.
//!
//! Binary STL: an 80-byte header, a u32 triangle count, then per triangle a unit normal,
//! three vertices (12 little-endian f32 values) and a u16 attribute (0). The header says
//! the frame and unit (`SPACE=LPS UNITS=mm`, the form 3D Slicer writes and reads) and never
//! starts with "solid", so no reader mistakes it for ASCII. ASCII STL names the solid
//! `mcube SPACE=LPS UNITS=mm` and writes each value in the shortest form that reads back
//! to the same f32 (Ryu, Adams 2018). Normals are recomputed from the written positions. STL has no shared
//! vertices; PLY and OBJ keep them.

use super::write::{push_floats, Placement};
use crate::mesh::Mesh;
use std::io::Write;

/// The unit facet normal of triangle `a b c` (zero for a degenerate triangle).
pub(super) fn unit_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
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
pub fn write_binary_stl(mesh: &Mesh, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let count = u32::try_from(mesh.triangle_count()).map_err(|_| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "more than 4294967295 triangles")
    })?;
    out.write_all(&header(placement))?;
    out.write_all(&count.to_le_bytes())?;
    let mut block = Vec::with_capacity(50 * 20_000);
    for chunk in mesh.triangles.chunks(20_000) {
        block.clear();
        for t in chunk {
            let [a, b, c] = t.map(|i| placement.apply(mesh.positions[i as usize]));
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

/// Every vertex's coordinates as text ("x y z"), formatted once, in parallel blocks.
struct VertexText {
    /// Per block of `BLOCK` vertices: the text and the end offset of each vertex in it.
    blocks: Vec<(Vec<u8>, Vec<u32>)>,
}

impl VertexText {
    const BLOCK: usize = 1 << 14;

    fn new(mesh: &Mesh, placement: &Placement) -> VertexText {
        use rayon::prelude::*;
        let blocks = mesh
            .positions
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
pub fn write_ascii_stl(mesh: &Mesh, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let name = format!("mcube {}", placement.contract());
    writeln!(out, "solid {name}")?;
    // Each vertex appears in about six triangles: format its coordinates once.
    let vertices = VertexText::new(mesh, placement);
    super::write::write_blocks(&mesh.triangles, 8192, out, |_, chunk, text| {
        for t in chunk {
            let [a, b, c] = t.map(|i| placement.apply(mesh.positions[i as usize]));
            let n = unit_normal(a, b, c);
            text.extend_from_slice(b"  facet normal ");
            push_floats(text, &n);
            text.extend_from_slice(b"\n    outer loop\n");
            for &i in t {
                text.extend_from_slice(b"      vertex ");
                text.extend_from_slice(vertices.get(i as usize));
                text.push(b'\n');
            }
            text.extend_from_slice(b"    endloop\n  endfacet\n");
        }
    })?;
    writeln!(out, "endsolid {name}")?;
    out.flush()
}
