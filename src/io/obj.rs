//! Wavefront OBJ writer with shared vertices, in a stated frame.
//!
//! A comment line `# mcube <version> SPACE=LPS UNITS=mm` states the frame and unit, then
//! `v x y z` per vertex and `f a b c` per triangle (1-based indices, counter-clockwise seen
//! from outside). Values are the shortest form that reads back to the same f32. Lines are
//! formatted in parallel blocks and written in order.

use super::write::{push_floats, Placement};
use crate::mesh::Mesh;
use std::io::Write;

/// Writes `mesh` as OBJ to `out`.
///
/// # Errors
/// What `out` returns.
pub fn write_obj(mesh: &Mesh, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    writeln!(out, "# mcube {} {}", env!("CARGO_PKG_VERSION"), placement.contract())?;
    writeln!(out, "# {} vertices, {} triangles", mesh.vertex_count(), mesh.triangle_count())?;
    super::write::write_blocks(&mesh.positions, 16384, out, |chunk, text| {
        for p in chunk {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(*p));
            text.push(b'\n');
        }
    })?;
    super::write::write_blocks(&mesh.triangles, 16384, out, |chunk, text| {
        for t in chunk {
            let [a, b, c] = t.map(|i| u64::from(i) + 1);
            let _ = writeln!(text, "f {a} {b} {c}");
        }
    })?;
    out.flush()
}
