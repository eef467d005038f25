//! Wavefront OBJ writer with shared vertices, in a stated frame.
//!
//! A comment line `# mcube <version> SPACE=LPS UNITS=mm` states the frame and unit, then
//! `v x y z` per vertex, `vn` per vertex normal when given, and `f a b c` (or `f a//a ...`)
//! per triangle (1-based indices, counter-clockwise seen
//! from outside). Values are the shortest form that reads back to the same f32. Lines are
//! formatted in parallel blocks and written in order.

use super::format::{MeshFormat, MeshOut, MeshWriter};
use super::placement::Placement;
use super::text::{index_digits, push_floats, scaled, write_blocks};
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
    /// The `v` and `vn` lines measured on a sample; the header and the `f` lines counted
    /// digit by digit.
    fn estimate(&self, m: MeshOut<'_>, placement: &Placement) -> (u64, bool) {
        let mesh = m.mesh;
        let t = mesh.triangle_count() as u64;
        let head = header(mesh.vertex_count(), mesh.triangle_count(), placement).len() as u64;
        let vertices = scaled(mesh.positions.len(), |i, text| {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(mesh.positions[i]));
            text.push(b'\n');
        });
        let normals = m.normals.map_or(0, |n| {
            scaled(n.len(), |i, text| {
                text.extend_from_slice(b"vn ");
                push_floats(text, &placement.apply_direction(n[i]));
                text.push(b'\n');
            })
        });
        // "f a b c\n", or "f a//a b//b c//c\n" with normals.
        let digits = index_digits(&mesh.triangles, 1);
        let faces = if m.normals.is_some() { 11 * t + 2 * digits } else { 5 * t + digits };
        (head + vertices + normals + faces, false)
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
    write_blocks(&mesh.positions, 16384, out, |_, chunk, text| {
        for p in chunk {
            text.extend_from_slice(b"v ");
            push_floats(text, &placement.apply(*p));
            text.push(b'\n');
        }
    })?;
    if let Some(normals) = m.normals {
        write_blocks(normals, 16384, out, |_, chunk, text| {
            for n in chunk {
                text.extend_from_slice(b"vn ");
                push_floats(text, &placement.apply_direction(*n));
                text.push(b'\n');
            }
        })?;
    }
    let with_normals = m.normals.is_some();
    write_blocks(&mesh.triangles, 16384, out, |_, chunk, text| {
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
