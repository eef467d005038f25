//! `--estimate`: the size of the file each format would write, without writing it.
//!
//! Binary sizes are exact (fixed record sizes). Text sizes are exact for everything but the
//! coordinates: headers and index lines are counted digit by digit; coordinate text is
//! measured on up to 4096 evenly spaced vertices (or triangles, for ASCII STL, whose normals
//! are recomputed) formatted exactly as the writers format them, and scaled up.

use super::stl::unit_normal;
use super::write::{push_floats, MeshFormat, Placement};
use crate::mesh::Mesh;

/// The expected size of one output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeEstimate {
    /// The format.
    pub format: MeshFormat,
    /// Bytes.
    pub bytes: u64,
    /// Whether `bytes` is exact (binary formats) or measured on a sample (text).
    pub exact: bool,
}

const SAMPLE: usize = 4096;

fn digits(mut n: u64) -> u64 {
    let mut d = 1;
    while n >= 10 {
        n /= 10;
        d += 1;
    }
    d
}

/// Evenly spaced indices into 0..n, at most SAMPLE of them.
fn sample(n: usize) -> impl Iterator<Item = usize> {
    let step = n.div_ceil(SAMPLE).max(1);
    (0..n).step_by(step)
}

/// Mean bytes of `line(i)` over the sample of 0..n, times n.
fn scaled(n: usize, mut line: impl FnMut(usize, &mut Vec<u8>)) -> u64 {
    if n == 0 {
        return 0;
    }
    let (mut bytes, mut count, mut text) = (0u64, 0u64, Vec::new());
    for i in sample(n) {
        text.clear();
        line(i, &mut text);
        bytes += text.len() as u64;
        count += 1;
    }
    (bytes as f64 / count as f64 * n as f64).round() as u64
}

/// Expected sizes of every format for `mesh` placed by `placement`, with `normals` (one per
/// vertex) in PLY and OBJ when given.
///
/// # Cost
/// O(triangles) integer work for index digits, plus a few thousand formatted values.
pub fn estimate_sizes(mesh: &Mesh, placement: &Placement, normals: Option<&[[f32; 3]]>) -> Vec<SizeEstimate> {
    let with_normals = normals.is_some();
    let (v, t) = (mesh.vertex_count() as u64, mesh.triangle_count() as u64);
    let version = env!("CARGO_PKG_VERSION");
    let contract = placement.contract();
    let vertex_text = |prefix: &[u8]| {
        scaled(mesh.positions.len(), |i, text| {
            text.extend_from_slice(prefix);
            push_floats(text, &placement.apply(mesh.positions[i]));
            text.push(b'\n');
        })
    };
    let normal_text = |prefix: &[u8]| {
        let Some(normals) = normals else { return 0 };
        scaled(normals.len(), |i, text| {
            text.extend_from_slice(prefix);
            push_floats(text, &placement.apply_direction(normals[i]));
            text.push(b'\n');
        })
    };
    let index_digits: u64 =
        mesh.triangles.iter().map(|tri| tri.iter().map(|&i| digits(u64::from(i))).sum::<u64>()).sum();
    let index_digits_1: u64 =
        mesh.triangles.iter().map(|tri| tri.iter().map(|&i| digits(u64::from(i) + 1)).sum::<u64>()).sum();
    let ply_header = |binary| super::ply::header(mesh, with_normals, placement, binary).len() as u64;
    let stl_name = format!("mcube {contract}");
    let ascii_stl = scaled(mesh.triangles.len(), |i, text| {
        let [a, b, c] = mesh.triangles[i].map(|k| placement.apply(mesh.positions[k as usize]));
        text.extend_from_slice(b"  facet normal ");
        push_floats(text, &unit_normal(a, b, c));
        text.extend_from_slice(b"\n    outer loop\n");
        for p in [a, b, c] {
            text.extend_from_slice(b"      vertex ");
            push_floats(text, &p);
            text.push(b'\n');
        }
        text.extend_from_slice(b"    endloop\n  endfacet\n");
    }) + 2 * (stl_name.len() as u64 + 1)
        + "solid ".len() as u64
        + "endsolid ".len() as u64;
    let obj_header = format!("# mcube {version} {contract}\n# {v} vertices, {t} triangles\n").len() as u64;
    // "f a b c\n", or "f a//a b//b c//c\n" with normals.
    let obj_faces = if with_normals { 11 * t + 2 * index_digits_1 } else { 5 * t + index_digits_1 };
    let normal_bytes = if with_normals { 12 * v } else { 0 };
    vec![
        SizeEstimate { format: MeshFormat::StlBinary, bytes: 84 + 50 * t, exact: true },
        SizeEstimate { format: MeshFormat::StlAscii, bytes: ascii_stl, exact: false },
        SizeEstimate {
            format: MeshFormat::PlyBinary,
            bytes: ply_header(true) + 12 * v + normal_bytes + 13 * t,
            exact: true,
        },
        SizeEstimate {
            format: MeshFormat::PlyAscii,
            // "3 a b c\n" per face; vertex lines carry " nx ny nz" with normals.
            bytes: ply_header(false) + vertex_text(b"") + normal_text(b" ")
                - if with_normals { v } else { 0 }
                + 5 * t
                + index_digits,
            exact: false,
        },
        SizeEstimate {
            format: MeshFormat::Obj,
            bytes: obj_header + vertex_text(b"v ") + normal_text(b"vn ") + obj_faces,
            exact: false,
        },
    ]
}

#[cfg(test)]
mod tests {
    #[test]
    fn digits_count() {
        assert_eq!([0, 9, 10, 99, 100, 4294967295].map(super::digits), [1, 1, 2, 2, 3, 10]);
    }
}
