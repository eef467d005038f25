//! GLB writer: binary glTF 2.0 (Khronos' glTF 2.0 specification, "GLB File Format
//! Specification"): a 12-byte header (`glTF`, version 2, the file's length), a JSON chunk
//! (padded with spaces to 4 bytes) and a binary chunk (padded with zeros).
//!
//! glTF fixes its own frame: metres, +Y up, +Z the asset's front, right-handed. A mesh in
//! LPS or RAS millimetres goes there by a rotation and a scale (docs/coordinates.md, "GLB"):
//! +X the patient's left, +Y superior, +Z anterior, so (x, y, z) in LPS becomes
//! (x, z, -y) / 1000 and in RAS (-x, z, y) / 1000, after any centring; normals are rotated
//! with it. The mesh's frame statement (`SPACE=LPS UNITS=mm`) and that conversion are in
//! `asset.extras`. One mesh and node per part (the whole mesh as `mesh` when it has no
//! parts), named as the part, each with its own POSITION (with the min and max the
//! specification requires), NORMAL when given, and 32-bit indices from its first vertex
//! (counter-clockwise seen from outside, as glTF's front faces are), triangles mode. A
//! coloured part has a material: `baseColorFactor` the colour converted from sRGB to linear
//! (glTF's factors are linear), metallic 0, roughness 0.9, `BLEND` when not opaque.
//! An empty mesh is a scene with no node and no buffer.
//!
//! The binary chunk is written straight from the mesh in blocks; the JSON (a few hundred
//! bytes a part) is built first, since the header holds the file's length. A GLB holds
//! at most 4 GiB (the length is 32-bit): a mesh past that is refused before anything is
//! written. Not done here: a mesh that arrives in chunks (a streamed mesh is held whole),
//! voxel units (glTF states metres).

use super::colour::{Part, Rgba};
use super::format::{MeshFormat, MeshOut, MeshWriter};
use super::placement::{Affine, Frame, Placement};
use crate::mesh::Chunk;
use serde_json::{json, Value};
use std::io::Write;

/// Binary glTF 2.0.
pub const GLB: MeshFormat = MeshFormat(&Glb);

struct Glb;

/// The map from the output frame (LPS or RAS millimetres) to glTF's metres, +Y up.
fn to_gltf(frame: Frame) -> Option<Affine> {
    let m = 0.001;
    match frame {
        Frame::Lps => Some(Affine::new([[m, 0.0, 0.0], [0.0, 0.0, m], [0.0, -m, 0.0]], [0.0; 3])),
        Frame::Ras => Some(Affine::new([[-m, 0.0, 0.0], [0.0, 0.0, m], [0.0, m, 0.0]], [0.0; 3])),
        Frame::Voxel => None,
    }
}

/// What `asset.extras` says of the conversion.
const CONVERTED: &str = "glTF: metres, +X patient left, +Y superior, +Z anterior";

impl MeshWriter for Glb {
    fn name(&self) -> &'static str {
        "GLB"
    }
    fn about(&self) -> &'static str {
        "binary glTF 2.0, metres, +Y up"
    }
    fn extension(&self) -> &'static str {
        "glb"
    }
    fn text(&self) -> bool {
        false
    }
    fn exact_size(&self) -> bool {
        false
    }
    fn states_millimetres(&self) -> bool {
        true
    }
    fn stores_vertex_normals(&self) -> bool {
        true
    }
    fn stores_parts(&self) -> bool {
        true
    }
    /// A bound below the 4 GiB a GLB holds: 12 bytes of indices a triangle and, with
    /// normals, at most 24 bytes of vertices (a closed mesh has about half as many vertices
    /// as triangles; `write` checks the exact length).
    fn max_triangles(&self) -> u64 {
        u64::from(u32::MAX) / 24
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        let invalid = |what: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, what);
        let Some(gltf) = to_gltf(placement.frame) else {
            return Err(invalid("GLB states metres: a mesh in sample units cannot be written to it".into()));
        };
        let placed = Placed { placement: *placement, gltf };
        let whole;
        let parts = if m.parts.is_empty() {
            whole = [Part {
                name: "mesh".into(),
                colour: None,
                vertices: 0..m.mesh.positions.len(),
                triangles: 0..m.mesh.triangles.len(),
            }];
            &whole[..]
        } else {
            m.parts
        };
        let parts: Vec<&Part> = parts.iter().filter(|p| !p.triangles.is_empty()).collect();
        let normals = m.normals.is_some();
        let bin: u64 = parts.iter().map(|p| part_bytes(p, normals)).sum();
        let json = document(&m, &parts, placement, &placed, bin);
        let json_len = padded(json.len() as u64);
        let total = 12 + 8 + json_len + if bin > 0 { 8 + bin } else { 0 };
        let Ok(total32) = u32::try_from(total) else {
            return Err(invalid(format!("a GLB holds at most 4 GiB, and this mesh needs {total} bytes")));
        };
        out.write_all(b"glTF")?;
        out.write_all(&2u32.to_le_bytes())?;
        out.write_all(&total32.to_le_bytes())?;
        out.write_all(&(json_len as u32).to_le_bytes())?;
        out.write_all(b"JSON")?;
        out.write_all(json.as_bytes())?;
        out.write_all(&b"   "[..(json_len - json.len() as u64) as usize])?;
        if bin > 0 {
            out.write_all(&(bin as u32).to_le_bytes())?;
            out.write_all(b"BIN\0")?;
            for part in &parts {
                write_part(&m, part, &placed, out)?;
            }
        }
        out.flush()
    }
    /// The header, the chunk headers and the JSON of one part, with its NORMAL accessor
    /// when `normals` (its minimum and maximum counted as zeros: an estimate).
    fn frame_bytes(&self, vertices: u64, triangles: u64, normals: bool, placement: &Placement) -> u64 {
        let Some(gltf) = to_gltf(placement.frame) else { return 0 };
        let placed = Placed { placement: *placement, gltf };
        let mesh = crate::mesh::Mesh::default();
        let part = Part { name: "mesh".into(), colour: None, vertices: 0..0, triangles: 0..0 };
        // No normals to write: only whether there are any shapes the JSON.
        let none: [[f32; 3]; 0] = [];
        let m = MeshOut::new(&mesh, normals.then_some(&none[..]));
        let bin = 12 * vertices * if normals { 2 } else { 1 } + 12 * triangles;
        let parts = if triangles == 0 { Vec::new() } else { vec![&part] };
        let json = document(&m, &parts, placement, &placed, bin);
        12 + 8 + padded(json.len() as u64) + if bin > 0 { 8 } else { 0 }
    }
    /// Exact: 12 bytes a vertex, 12 more with normals, 12 a triangle.
    fn body_bytes(&self, chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>, _: &Placement) -> u64 {
        let v = chunk.new_positions().len() as u64;
        12 * v * if normals.is_some() { 2 } else { 1 } + 12 * chunk.triangles.len() as u64
    }
    /// The material and the part's reference to it.
    fn colour_bytes(&self, _: u64, _: u64, _: bool, colour: Rgba) -> u64 {
        (material(&Part::whole("mesh", colour, 0, 0)).to_string().len()
            + ",\"materials\":[]".len()
            + ",\"material\":0".len()) as u64
    }
}

/// Where a vertex goes: placed as in every format (frame, centring), then into glTF's
/// frame, in two steps, so that the coordinates are the other formats' scaled and turned
/// (to the bit: `0.001 * x` of what PLY writes).
struct Placed {
    placement: Placement,
    gltf: Affine,
}

impl Placed {
    fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        self.gltf.apply(self.placement.apply(p))
    }

    fn apply_direction(&self, n: [f32; 3]) -> [f32; 3] {
        self.gltf.apply_direction(self.placement.apply_direction(n))
    }
}

/// `n` rounded up to a multiple of 4.
fn padded(n: u64) -> u64 {
    n.div_ceil(4) * 4
}

/// The bytes of a part in the binary chunk: positions, normals, indices.
fn part_bytes(part: &Part, normals: bool) -> u64 {
    let v = part.vertices.len() as u64;
    12 * v * if normals { 2 } else { 1 } + 12 * part.triangles.len() as u64
}

/// The material of a coloured part.
fn material(part: &Part) -> Value {
    let Some(colour) = part.colour else { return Value::Null };
    let [r, g, b, a] = colour.unit();
    let linear = |c: f64| if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
    let mut material = json!({
        "name": part.name,
        "pbrMetallicRoughness": {
            "baseColorFactor": [linear(r), linear(g), linear(b), a],
            "metallicFactor": 0.0,
            "roughnessFactor": 0.9,
        },
        "doubleSided": false,
    });
    if colour.0[3] < 255 {
        material["alphaMode"] = json!("BLEND");
    }
    material
}

/// The JSON chunk's text for `parts` of `m` placed by `placed`, `bin` bytes of binary.
fn document(m: &MeshOut<'_>, parts: &[&Part], placement: &Placement, placed: &Placed, bin: u64) -> String {
    let (mut accessors, mut views, mut meshes, mut nodes, mut materials) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut offset = 0u64;
    let mut view = |length: u64, target: u32, views: &mut Vec<Value>| {
        views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": length, "target": target }));
        offset += length;
        views.len() - 1
    };
    for part in parts {
        let (v, t) = (part.vertices.len() as u64, part.triangles.len() as u64);
        let (lo, hi) = bounds(&m.mesh.positions[part.vertices.clone()], placed);
        let positions = view(12 * v, 34962, &mut views);
        accessors.push(json!({
            "bufferView": positions, "componentType": 5126, "count": v, "type": "VEC3",
            "min": lo.map(f64::from), "max": hi.map(f64::from),
        }));
        let mut attributes = json!({ "POSITION": accessors.len() - 1 });
        if m.normals.is_some() {
            let normals = view(12 * v, 34962, &mut views);
            accessors
                .push(json!({ "bufferView": normals, "componentType": 5126, "count": v, "type": "VEC3" }));
            attributes["NORMAL"] = json!(accessors.len() - 1);
        }
        let indices = view(12 * t, 34963, &mut views);
        accessors
            .push(json!({ "bufferView": indices, "componentType": 5125, "count": 3 * t, "type": "SCALAR" }));
        let mut primitive = json!({ "attributes": attributes, "indices": accessors.len() - 1, "mode": 4 });
        let own = material(part);
        if !own.is_null() {
            materials.push(own);
            primitive["material"] = json!(materials.len() - 1);
        }
        meshes.push(json!({ "name": part.name, "primitives": [primitive] }));
        nodes.push(json!({ "name": part.name, "mesh": meshes.len() - 1 }));
    }
    let mut doc = json!({
        "asset": {
            "version": "2.0",
            "generator": format!("mcube {}", env!("CARGO_PKG_VERSION")),
            "extras": { "mcube:frame": placement.contract(), "mcube:converted": CONVERTED },
        },
        "scene": 0,
        "scenes": [if nodes.is_empty() { json!({}) } else { json!({ "nodes": (0..nodes.len()).collect::<Vec<_>>() }) }],
    });
    if !nodes.is_empty() {
        doc["nodes"] = json!(nodes);
        doc["meshes"] = json!(meshes);
        doc["accessors"] = json!(accessors);
        doc["bufferViews"] = json!(views);
        doc["buffers"] = json!([{ "byteLength": bin }]);
    }
    if !materials.is_empty() {
        doc["materials"] = json!(materials);
    }
    doc.to_string()
}

/// The smallest and largest placed coordinate per axis of `positions` (zeros for none).
fn bounds(positions: &[[f32; 3]], placed: &Placed) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in positions {
        let q = placed.apply(*p);
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    if positions.is_empty() {
        return ([0.0; 3], [0.0; 3]);
    }
    (lo, hi)
}

/// A part's positions, normals and indices (from its first vertex) into the binary chunk.
fn write_part(m: &MeshOut<'_>, part: &Part, placed: &Placed, out: &mut dyn Write) -> std::io::Result<()> {
    let mut block = Vec::with_capacity(12 << 16);
    for chunk in m.mesh.positions[part.vertices.clone()].chunks(1 << 16) {
        block.clear();
        for p in chunk {
            for x in placed.apply(*p) {
                block.extend_from_slice(&x.to_le_bytes());
            }
        }
        out.write_all(&block)?;
    }
    if let Some(normals) = m.normals {
        for chunk in normals[part.vertices.clone()].chunks(1 << 16) {
            block.clear();
            for n in chunk {
                for x in placed.apply_direction(*n) {
                    block.extend_from_slice(&x.to_le_bytes());
                }
            }
            out.write_all(&block)?;
        }
    }
    let first = part.vertices.start as u32;
    for chunk in m.mesh.triangles[part.triangles.clone()].chunks(1 << 16) {
        block.clear();
        for t in chunk {
            for i in t {
                block.extend_from_slice(&(i - first).to_le_bytes());
            }
        }
        out.write_all(&block)?;
    }
    Ok(())
}
