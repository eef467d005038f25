//! 3MF writer (3D Manufacturing Format, 3MF Consortium's Core Specification 1.3): an Open
//! Packaging Conventions package, a ZIP archive (`zip.rs`) of three parts:
//! `[Content_Types].xml`, `_rels/.rels` (the relationship to the model) and
//! `3D/3dmodel.model`, the XML model in millimetres (`unit="millimeter"`): one
//! `<object type="model">` per part (the whole mesh as `mesh` when it has no parts) with its
//! name, its shared vertices and its triangles (counter-clockwise seen from outside, as the
//! specification's outward normal asks), and one build item each. Coloured parts have a
//! base material each (`<basematerials>`, `displaycolor` `#RRGGBBAA`, named as the part)
//! that their object names as its `pid`/`pindex`. The frame statement (`SPACE=LPS UNITS=mm`) is model metadata under
//! mcube's namespace (`mcube:frame`), beside `Application`.
//!
//! The model is formatted in parallel blocks (`text::write_blocks`), values in their
//! shortest exact form, and deflated as it is written (level `MODEL_LEVEL`, chosen by
//! measurement: docs/formats.md); nothing holds the whole XML. An empty mesh is a model
//! with no object and no build item. The size estimate deflates contiguous runs of the
//! mesh's records and scales (never exact; a mesh with parts is estimated as one object).
//! Not done here: vertex normals (3MF has none), a mesh that arrives in chunks.

use super::colour::{Part, Rgba};
use super::format::{MeshFormat, MeshOut, MeshWriter};
use super::placement::Placement;
use super::text::{push_floats, write_blocks};
use super::zip::{Method, ZipWriter};
use crate::mesh::Chunk;
use std::io::Write;

/// 3MF.
pub const THREEMF: MeshFormat = MeshFormat(&ThreeMf);

struct ThreeMf;

/// The deflate level of the model part (docs/formats.md, "3MF").
const MODEL_LEVEL: u32 = 1;

/// The namespace of mcube's metadata.
const MCUBE_NAMESPACE: &str = "urn:x-mcube:3mf:2026";

const CONTENT_TYPES: &str = concat!(
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n",
    "<Types xmlns=\"http://schemas.openxmlformats.org/package/2006/content-types\">",
    "<Default Extension=\"rels\" ContentType=\"application/vnd.openxmlformats-package.relationships+xml\"/>",
    "<Default Extension=\"model\" ContentType=\"application/vnd.ms-package.3dmanufacturing-3dmodel+xml\"/>",
    "</Types>\n"
);

const RELATIONSHIPS: &str = concat!(
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n",
    "<Relationships xmlns=\"http://schemas.openxmlformats.org/package/2006/relationships\">",
    "<Relationship Target=\"/3D/3dmodel.model\" Id=\"rel0\" ",
    "Type=\"http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel\"/>",
    "</Relationships>\n"
);

impl MeshWriter for ThreeMf {
    fn name(&self) -> &'static str {
        "3MF"
    }
    fn about(&self) -> &'static str {
        "3D Manufacturing Format, zipped XML in millimetres"
    }
    fn extension(&self) -> &'static str {
        "3mf"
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
        false
    }
    fn stores_parts(&self) -> bool {
        true
    }
    fn write(&self, m: MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
        let mut zip = ZipWriter::new(out);
        zip.entry("[Content_Types].xml", Method::Stored, |o| o.write_all(CONTENT_TYPES.as_bytes()))?;
        zip.entry("_rels/.rels", Method::Stored, |o| o.write_all(RELATIONSHIPS.as_bytes()))?;
        zip.entry("3D/3dmodel.model", Method::Deflated(MODEL_LEVEL), |o| write_model(&m, placement, o))?;
        zip.finish()
    }
    /// The package around the records: the two small parts stored, the model's head and
    /// tail, the archive's headers and directory (the head and tail counted as if stored).
    fn frame_bytes(&self, vertices: u64, triangles: u64, _: bool, placement: &Placement) -> u64 {
        let empty = vertices == 0 && triangles == 0;
        let whole = Object { id: 1, name: "mesh", material: None, vertices: 0..0, triangles: 0..0 };
        let objects = if empty { Vec::new() } else { vec![whole] };
        let around: usize =
            objects.iter().map(|o| object_open(o).len() + BETWEEN.len() + OBJECT_CLOSE.len()).sum();
        let xml = (prologue(placement).len() + around + epilogue(&objects).len()) as u64;
        let names = "[Content_Types].xml".len() + "_rels/.rels".len() + "3D/3dmodel.model".len();
        // Local headers, descriptors, directory records, the end record.
        let archive = 3 * (30 + 16 + 46) + 2 * names as u64 + 22;
        (CONTENT_TYPES.len() + RELATIONSHIPS.len()) as u64 + xml + archive
    }
    /// The base materials and the object's reference to its colour (counted as stored).
    fn colour_bytes(&self, _: u64, _: u64, _: bool, colour: Rgba) -> u64 {
        (materials_element(&[("mesh", colour)]).len() + " pid=\"1\" pindex=\"0\"".len()) as u64
    }
    /// The records of the chunk's new vertices and triangles deflated: runs of them
    /// deflated, scaled to the whole.
    fn body_bytes(&self, chunk: Chunk<'_>, _: Option<&[[f32; 3]]>, placement: &Placement) -> u64 {
        let positions = chunk.new_positions();
        let vertices =
            deflated_runs(positions.len(), |i, text| vertex_record(text, &placement.apply(positions[i])));
        let triangles =
            deflated_runs(chunk.triangles.len(), |i, text| triangle_record(text, chunk.triangles[i]));
        vertices + triangles
    }
}

/// The model's XML before the resources' first object.
fn prologue(placement: &Placement) -> String {
    format!(
        concat!(
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n",
            "<model unit=\"millimeter\" xml:lang=\"en-US\" ",
            "xmlns=\"http://schemas.microsoft.com/3dmanufacturing/core/2015/02\" xmlns:mcube=\"{}\">\n",
            " <metadata name=\"Application\">mcube {}</metadata>\n",
            " <metadata name=\"mcube:frame\">{}</metadata>\n",
            " <resources>\n",
        ),
        MCUBE_NAMESPACE,
        env!("CARGO_PKG_VERSION"),
        placement.contract()
    )
}

/// One object of the model: a part (or the whole mesh), its id and its base material.
struct Object<'a> {
    id: usize,
    name: &'a str,
    /// The index of its colour in the base materials (id 1).
    material: Option<usize>,
    vertices: std::ops::Range<usize>,
    triangles: std::ops::Range<usize>,
}

/// The objects of `m`: one per part with triangles (the whole mesh as `mesh` without parts;
/// none for an empty mesh), and the base materials: the parts' colours, named as the parts.
fn objects<'a>(m: &MeshOut<'a>) -> (Vec<Object<'a>>, Vec<(&'a str, Rgba)>) {
    if m.parts.is_empty() {
        if m.mesh.triangles.is_empty() && m.mesh.positions.is_empty() {
            return (Vec::new(), Vec::new());
        }
        let whole = Object {
            id: 1,
            name: "mesh",
            material: None,
            vertices: 0..m.mesh.positions.len(),
            triangles: 0..m.mesh.triangles.len(),
        };
        return (vec![whole], Vec::new());
    }
    let parts: Vec<&Part> = m.parts.iter().filter(|p| !p.triangles.is_empty()).collect();
    let materials: Vec<(&str, Rgba)> =
        parts.iter().filter_map(|p| p.colour.map(|c| (p.name.as_str(), c))).collect();
    let first_id = if materials.is_empty() { 1 } else { 2 };
    let mut coloured = 0;
    let objects = parts
        .iter()
        .enumerate()
        .map(|(k, p)| Object {
            id: first_id + k,
            name: &p.name,
            material: p.colour.map(|_| {
                coloured += 1;
                coloured - 1
            }),
            vertices: p.vertices.clone(),
            triangles: p.triangles.clone(),
        })
        .collect();
    (objects, materials)
}

/// `text` escaped for an XML attribute value; characters XML 1.0 cannot hold are dropped.
fn attribute(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\t' => out.push_str("&#9;"),
            c if c.is_control() || c == '\u{FFFE}' || c == '\u{FFFF}' => {}
            c => out.push(c),
        }
    }
    out
}

/// The base materials' element (none without colours).
fn materials_element(materials: &[(&str, Rgba)]) -> String {
    if materials.is_empty() {
        return String::new();
    }
    let mut s = String::from("  <basematerials id=\"1\">\n");
    for (name, colour) in materials {
        s.push_str(&format!("   <base name=\"{}\" displaycolor=\"{}\"/>\n", attribute(name), colour.hex()));
    }
    s.push_str("  </basematerials>\n");
    s
}

/// An object's XML before its first vertex.
fn object_open(object: &Object<'_>) -> String {
    let material = object.material.map_or(String::new(), |k| format!(" pid=\"1\" pindex=\"{k}\""));
    format!(
        "  <object id=\"{}\" type=\"model\" name=\"{}\"{material}>\n   <mesh>\n    <vertices>\n",
        object.id,
        attribute(object.name)
    )
}

/// The XML between an object's vertices and its triangles.
const BETWEEN: &str = "    </vertices>\n    <triangles>\n";

/// An object's XML after its last triangle.
const OBJECT_CLOSE: &str = "    </triangles>\n   </mesh>\n  </object>\n";

/// The model's XML after the resources' last object: the build, one item per object.
fn epilogue(objects: &[Object<'_>]) -> String {
    if objects.is_empty() {
        return " </resources>\n <build/>\n</model>\n".into();
    }
    let mut s = String::from(" </resources>\n <build>\n");
    for o in objects {
        s.push_str(&format!("  <item objectid=\"{}\"/>\n", o.id));
    }
    s.push_str(" </build>\n</model>\n");
    s
}

/// One `<vertex>` record.
fn vertex_record(text: &mut Vec<u8>, p: &[f32; 3]) {
    text.extend_from_slice(b"     <vertex");
    for (name, v) in [" x=\"", " y=\"", " z=\""].iter().zip(p) {
        text.extend_from_slice(name.as_bytes());
        push_floats(text, std::slice::from_ref(v));
        text.push(b'"');
    }
    text.extend_from_slice(b"/>\n");
}

/// One `<triangle>` record (0-based vertex indices).
fn triangle_record(text: &mut Vec<u8>, t: [u32; 3]) {
    text.extend_from_slice(b"     <triangle");
    for (name, v) in [" v1=\"", " v2=\"", " v3=\""].iter().zip(t) {
        text.extend_from_slice(name.as_bytes());
        push_index(text, v);
        text.push(b'"');
    }
    text.extend_from_slice(b"/>\n");
}

/// Appends the decimal digits of `v`.
fn push_index(text: &mut Vec<u8>, mut v: u32) {
    let mut digits = [0u8; 10];
    let mut k = digits.len();
    loop {
        k -= 1;
        digits[k] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    text.extend_from_slice(&digits[k..]);
}

/// Writes the model of `m` to `out`: an object per part.
fn write_model(m: &MeshOut<'_>, placement: &Placement, out: &mut dyn Write) -> std::io::Result<()> {
    let (objects, materials) = objects(m);
    out.write_all(prologue(placement).as_bytes())?;
    out.write_all(materials_element(&materials).as_bytes())?;
    for object in &objects {
        out.write_all(object_open(object).as_bytes())?;
        write_blocks(&m.mesh.positions[object.vertices.clone()], 16384, out, |_, block, text| {
            for p in block {
                vertex_record(text, &placement.apply(*p));
            }
        })?;
        out.write_all(BETWEEN.as_bytes())?;
        // Indices are the object's own: from its first vertex.
        let first = object.vertices.start as u32;
        write_blocks(&m.mesh.triangles[object.triangles.clone()], 16384, out, |_, block, text| {
            for t in block {
                triangle_record(text, t.map(|i| i - first));
            }
        })?;
        out.write_all(OBJECT_CLOSE.as_bytes())?;
    }
    out.write_all(epilogue(&objects).as_bytes())
}

/// Runs of consecutive records deflated, and their count: at most this many runs of
/// `RUN` records.
const RUNS: usize = 16;
const RUN: usize = 1024;

/// The deflated bytes of `n` records formatted by `record(i, text)`, from up to `RUNS`
/// evenly spaced runs of `RUN` consecutive records deflated at `MODEL_LEVEL`, scaled to `n`.
fn deflated_runs(n: usize, mut record: impl FnMut(usize, &mut Vec<u8>)) -> u64 {
    if n == 0 {
        return 0;
    }
    let runs = n.div_ceil(RUN).min(RUNS);
    let stride = n / runs;
    let (mut sampled, mut text) = (0usize, Vec::new());
    for r in 0..runs {
        let start = r * stride;
        for i in start..(start + RUN).min(n) {
            record(i, &mut text);
            sampled += 1;
        }
    }
    let mut encoder = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::new(MODEL_LEVEL));
    let compressed = encoder.write_all(&text).and_then(|()| encoder.finish()).map_or(text.len(), |v| v.len());
    (compressed as f64 / sampled as f64 * n as f64).round() as u64
}
