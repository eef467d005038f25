//! Wavefront OBJ writer with shared vertices, in a stated frame.
//!
//! A comment line `# mcube <version> SPACE=LPS UNITS=mm` states the frame and unit, then
//! `v x y z` per vertex, `vn` per vertex normal when given, and `f a b c` (or `f a//a ...`)
//! per triangle (1-based indices, counter-clockwise seen
//! from outside). Values are the shortest form that reads back to the same f32. Lines are
//! formatted in parallel blocks and written in order.

use super::write::{push_floats, MeshOut, Placement};
use std::io::Write;

/// Writes `mesh` as OBJ to `out`.
///
/// # Errors
/// What `out` returns.
pub fn write_obj(m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let mesh = m.mesh;
    writeln!(out, "# mcube {} {}", env!("CARGO_PKG_VERSION"), placement.contract())?;
    writeln!(out, "# {} vertices, {} triangles", mesh.vertex_count(), mesh.triangle_count())?;
    super::write::write_blocks(&mesh.positions, 16384, out, |_, chunk, text| {
        for p in chunk {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(*p));
            text.push(b'\n');
        }
    })?;
    if let Some(normals) = m.normals {
        super::write::write_blocks(normals, 16384, out, |_, chunk, text| {
            for n in chunk {
                text.extend_from_slice(b"vn ");
                push_floats(text, &placement.apply_direction(*n));
                text.push(b'\n');
            }
        })?;
    }
    let with_normals = m.normals.is_some();
    super::write::write_blocks(&mesh.triangles, 16384, out, |_, chunk, text| {
        for t in chunk {
            let [a, b, c] = t.map(|i| u64::from(i) + 1);
            let _ = if with_normals {
                writeln!(text, "f {a}//{a} {b}//{b} {c}//{c}")
            } else {
                writeln!(text, "f {a} {b} {c}")
            };
        }
    })?;
    out.flush()
}
