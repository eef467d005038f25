//! Output formats: every format and mode read back by an independent reader (stl_io,
//! ply-rs-bw, a small OBJ reader here) gives the same vertices and triangles; the frame
//! statement is in every file; frames and centring move vertices exactly as stated; small
//! ASCII outputs match golden files.

use crate::util::*;
use mcube::io::{write_mesh, Frame, MeshFormat, Placement};
use mcube::mesh::Mesh;
use std::path::Path;

/// A small closed mesh with non-round coordinates (a tetrahedron, outward).
fn tetrahedron() -> Mesh {
    Mesh {
        positions: vec![[0.1, -2.5, 3.0], [10.75, -2.5, 3.0], [0.1, 7.125, 3.0], [0.1, -2.5, 12.3]],
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    }
}

fn written(mesh: &Mesh, format: MeshFormat, placement: &Placement) -> Vec<u8> {
    let mut bytes = Vec::new();
    write_mesh(mesh, format, placement, &mut bytes).unwrap();
    bytes
}

/// Triangles as position triples, for formats without shared vertices.
fn soup(mesh: &Mesh) -> Vec<[[f32; 3]; 3]> {
    mesh.triangles.iter().map(|t| t.map(|i| mesh.positions[i as usize])).collect()
}

fn read_stl_bytes(bytes: &[u8]) -> Mesh {
    let read = stl_io::read_stl(&mut std::io::Cursor::new(bytes)).unwrap();
    Mesh {
        positions: read.vertices.iter().map(|v| [v[0], v[1], v[2]]).collect(),
        triangles: read.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect(),
    }
}

/// Reads a PLY with ply-rs-bw: the mesh, and the header's comments.
pub fn read_ply_bytes(bytes: &[u8]) -> (Mesh, Vec<String>) {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let ply = Parser::<DefaultElement>::new().read_ply(&mut std::io::Cursor::new(bytes)).unwrap();
    let float = |e: &DefaultElement, k: &str| match e.get(k) {
        Some(Property::Float(v)) => *v,
        other => panic!("{k} is {other:?}"),
    };
    let positions =
        ply.payload["vertex"].iter().map(|v| [float(v, "x"), float(v, "y"), float(v, "z")]).collect();
    let triangles = ply.payload["face"]
        .iter()
        .map(|f| match f.get("vertex_indices") {
            Some(Property::ListInt(v)) => [v[0] as u32, v[1] as u32, v[2] as u32],
            other => panic!("vertex_indices is {other:?}"),
        })
        .collect();
    (Mesh { positions, triangles }, ply.header.comments.clone())
}

/// A minimal OBJ reader: `v` and `f` lines (1-based, `a`, `a/b` or `a//c` forms).
fn read_obj_bytes(bytes: &[u8]) -> Mesh {
    let text = std::str::from_utf8(bytes).unwrap();
    let mut mesh = Mesh { positions: Vec::new(), triangles: Vec::new() };
    for line in text.lines() {
        let mut parts = line.split_whitespace();
        match parts.next() {
            Some("v") => {
                let v: Vec<f32> = parts.map(|p| p.parse().unwrap()).collect();
                mesh.positions.push([v[0], v[1], v[2]]);
            }
            Some("f") => {
                let f: Vec<u32> =
                    parts.map(|p| p.split('/').next().unwrap().parse::<u32>().unwrap() - 1).collect();
                assert_eq!(f.len(), 3, "{line}");
                mesh.triangles.push([f[0], f[1], f[2]]);
            }
            _ => {}
        }
    }
    mesh
}

#[test]
fn every_format_reads_back_exactly() {
    // A real mesh: a ball with many shared vertices and irregular coordinates.
    let volume = mcube::volume::Volume::new(
        [18, 16, 14],
        mcube::volume::Samples::F64(sample([18, 16, 14], |[x, y, z]| {
            let d = ((x as f64 - 8.3).powi(2) + (y as f64 - 7.1).powi(2) + (z as f64 - 6.4).powi(2)).sqrt();
            5.2 - d
        })),
        mcube::volume::Geometry::scaled([0.7, 0.9, 1.3]),
        mcube::volume::Rescale::IDENTITY,
    )
    .unwrap();
    let mesh = mcube::mc33::extract(&volume, &mcube::mc33::ExtractOptions::new()).unwrap();
    let place = Placement::new(Frame::Lps);
    for format in [mcube::io::stl::BINARY, mcube::io::stl::ASCII] {
        let back = read_stl_bytes(&written(&mesh, format, &place));
        assert_eq!(soup(&back), soup(&mesh), "{format:?}");
    }
    for format in [mcube::io::ply::BINARY, mcube::io::ply::ASCII] {
        let (back, comments) = read_ply_bytes(&written(&mesh, format, &place));
        assert_eq!(back.positions, mesh.positions, "{format:?}");
        assert_eq!(back.triangles, mesh.triangles, "{format:?}");
        assert!(comments.iter().any(|c| c == "SPACE=LPS UNITS=mm"), "{comments:?}");
    }
    let back = read_obj_bytes(&written(&mesh, mcube::io::obj::OBJ, &place));
    assert_eq!((back.positions, back.triangles), (mesh.positions.clone(), mesh.triangles.clone()));
}

#[test]
fn every_file_states_its_frame_and_unit() {
    let mesh = tetrahedron();
    for (frame, space, unit) in
        [(Frame::Lps, "LPS", "mm"), (Frame::Ras, "RAS", "mm"), (Frame::Voxel, "IJK", "voxel")]
    {
        let statement = format!("SPACE={space} UNITS={unit}");
        let place = Placement::new(frame);
        let stl = written(&mesh, mcube::io::stl::BINARY, &place);
        assert!(String::from_utf8_lossy(&stl[..80]).contains(&statement));
        assert!(!stl.starts_with(b"solid"));
        let ascii = String::from_utf8(written(&mesh, mcube::io::stl::ASCII, &place)).unwrap();
        assert!(ascii.starts_with(&format!("solid mcube {statement}\n")), "{ascii}");
        assert!(ascii.trim_end().ends_with(&format!("endsolid mcube {statement}")));
        let ply = String::from_utf8_lossy(&written(&mesh, mcube::io::ply::BINARY, &place)).into_owned();
        assert!(ply.contains(&format!("\ncomment {statement}\n")));
        let obj = String::from_utf8(written(&mesh, mcube::io::obj::OBJ, &place)).unwrap();
        assert!(obj.lines().next().unwrap().ends_with(&statement), "{obj}");
    }
}

#[test]
fn small_ascii_outputs_match_golden_files() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/golden");
    let version = env!("CARGO_PKG_VERSION");
    let place = Placement::new(Frame::Ras);
    for (format, name) in [
        (mcube::io::stl::ASCII, "tetra.stl"),
        (mcube::io::ply::ASCII, "tetra.ply"),
        (mcube::io::obj::OBJ, "tetra.obj"),
    ] {
        let text =
            String::from_utf8(written(&tetrahedron(), format, &place)).unwrap().replace(version, "VERSION");
        let path = golden.join(name);
        if std::env::var_os("MCUBE_BLESS").is_some() {
            std::fs::create_dir_all(&golden).unwrap();
            std::fs::write(&path, &text).unwrap();
        }
        let expected = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, expected, "{name} differs from {} (MCUBE_BLESS=1 rewrites it)", path.display());
    }
}

#[test]
fn ras_negates_x_and_y_and_centring_moves_the_box_centre_to_the_origin() {
    let mesh = tetrahedron();
    let lps = read_obj_bytes(&written(&mesh, mcube::io::obj::OBJ, &Placement::new(Frame::Lps)));
    let ras = read_obj_bytes(&written(&mesh, mcube::io::obj::OBJ, &Placement::new(Frame::Ras)));
    for (a, b) in lps.positions.iter().zip(&ras.positions) {
        assert_eq!([-a[0], -a[1], a[2]], *b);
    }
    assert_eq!(lps.triangles, ras.triangles, "a rotation keeps the winding");
    let centred = Placement::centred(Frame::Ras, &mesh);
    assert_eq!(centred.offset, [-5.425, -2.3125, 7.65]);
    let moved = read_obj_bytes(&written(&mesh, mcube::io::obj::OBJ, &centred));
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &moved.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    for k in 0..3 {
        assert!((lo[k] + hi[k]).abs() < 1e-5, "axis {k}: {lo:?}..{hi:?}");
    }
    let statement = String::from_utf8(written(&mesh, mcube::io::obj::OBJ, &centred)).unwrap();
    assert!(statement.lines().next().unwrap().contains("CENTERED_BY=-5.425,-2.3125,7.65"), "{statement}");
}

#[test]
fn the_command_picks_the_format_from_the_extension_or_the_flags() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([20, 18, 16]));
    let raw = ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "0.5,0.5,1", "--iso", "0"];
    let run = |extra: &[&str]| {
        let mut args = raw.to_vec();
        args.extend_from_slice(extra);
        cli.run(&args)
    };
    assert_eq!(run(&["-o", "a.ply"]).code, 0);
    assert!(std::fs::read(cli.path("a.ply")).unwrap().starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert_eq!(run(&["-o", "b.PLY", "--ascii"]).code, 0);
    assert!(std::fs::read(cli.path("b.PLY")).unwrap().starts_with(b"ply\nformat ascii 1.0\n"));
    assert_eq!(run(&["-o", "c.stl", "--ascii"]).code, 0);
    assert!(std::fs::read(cli.path("c.stl")).unwrap().starts_with(b"solid mcube SPACE=LPS"));
    assert_eq!(run(&["-o", "d.obj"]).code, 0);
    assert_eq!(run(&["-o", "e.mesh", "--format", "obj"]).code, 0);
    assert_eq!(std::fs::read(cli.path("d.obj")).unwrap(), std::fs::read(cli.path("e.mesh")).unwrap());
    let bad = run(&["-o", "f.vtk"]);
    assert_eq!(bad.code, 2, "{bad}");
    assert!(bad.stderr.contains("name it .stl, .ply, .obj, .3mf or .glb, or give --format"), "{bad}");
    // 3MF: a ZIP package (read back by lib3mf and PrusaSlicer in tests/validate_3mf.py),
    // the same bytes on one thread and streamed; no text form, no normals, no voxel units.
    assert_eq!(run(&["-o", "g.3mf"]).code, 0);
    let package = std::fs::read(cli.path("g.3mf")).unwrap();
    assert!(package.starts_with(b"PK\x03\x04"), "not a ZIP archive");
    assert_eq!(run(&["-o", "g1.3mf", "--threads", "1"]).code, 0);
    assert_eq!(run(&["-o", "g2.3mf", "--stream", "--max-memory", "1"]).code, 0);
    for other in ["g1.3mf", "g2.3mf"] {
        assert!(std::fs::read(cli.path(other)).unwrap() == package, "{other} differs from g.3mf");
    }
    for (extra, needle) in [
        (&["--ascii"][..], "3MF has no text form"),
        (&["--normals"], "3MF stores no vertex normals; give --format ply, obj or glb"),
        (&["--frame", "voxel"], "3MF states a length unit, and --frame voxel meshes in sample units"),
    ] {
        let refused = run(&[extra, &["-o", "h.3mf"]].concat());
        assert_eq!(refused.code, 2, "{refused}");
        assert!(refused.stderr.contains(needle), "{refused}");
    }
    // GLB (read back by Khronos' validator in tests/validate_glb.py): binary glTF, the same
    // bytes streamed; metres, so no voxel units.
    assert_eq!(run(&["-o", "i.glb"]).code, 0);
    let glb = std::fs::read(cli.path("i.glb")).unwrap();
    assert!(glb.starts_with(b"glTF\x02\0\0\0") && glb[8..12] == (glb.len() as u32).to_le_bytes());
    assert_eq!(run(&["-o", "i2.glb", "--stream", "--max-memory", "1"]).code, 0);
    assert!(std::fs::read(cli.path("i2.glb")).unwrap() == glb, "the streamed GLB differs");
    let refused = run(&["--frame", "voxel", "-o", "j.glb"]);
    assert!(refused.code == 2 && refused.stderr.contains("GLB states a length unit"), "{refused}");
    // The same mesh in every format: same area and volume read back.
    let stl = read_stl(&cli.path("c.stl"));
    let (ply, _) = read_ply_bytes(&std::fs::read(cli.path("a.ply")).unwrap());
    let obj = read_obj_bytes(&std::fs::read(cli.path("d.obj")).unwrap());
    let measure = |m: &Mesh| mcube::mesh::area_and_volume(m);
    let (a, v) = measure(&ply);
    for other in [measure(&stl), measure(&obj)] {
        assert!((other.0 / a - 1.0).abs() < 1e-6 && (other.1 / v - 1.0).abs() < 1e-6, "{other:?} vs {a} {v}");
    }
    assert_watertight(&ply);
    assert!(!cli.files().iter().any(|f| f.starts_with(".mcube-") || f == "f.vtk"), "{:?}", cli.files());
    // --estimate writes nothing and gives the exact binary sizes.
    let before = cli.files();
    let est = run(&["--estimate"]);
    assert_eq!(est.code, 0, "{est}");
    let text = String::from_utf8(est.stdout).unwrap();
    let stl_size = std::fs::metadata(cli.path("a.ply")).unwrap().len();
    assert!(text.contains(&format!("binary PLY  {stl_size:>13} bytes")), "{text}");
    assert_eq!(cli.files(), before);
}

#[test]
fn frames_agree_on_a_mirrored_nifti() {
    // anatomical.nii maps x to -2 mm in RAS, +2 mm in LPS with y reversed: a mirror.
    let Some(input) = testdata("nibabel/anatomical.nii") else { return };
    let cli = Cli::new();
    let input = input.to_str().unwrap();
    for frame in ["lps", "ras", "voxel"] {
        let run = cli.run(&[input, "--iso", "5000", "--frame", frame, "-o", &format!("{frame}.obj")]);
        assert_eq!(run.code, 0, "{run}");
    }
    let read = |name: &str| read_obj_bytes(&std::fs::read(cli.path(name)).unwrap());
    let (lps, ras, voxel) = (read("lps.obj"), read("ras.obj"), read("voxel.obj"));
    assert_eq!(lps.triangles, ras.triangles);
    for (a, b) in lps.positions.iter().zip(&ras.positions) {
        assert_eq!([-a[0], -a[1], a[2]], *b);
    }
    // Voxel positions map to LPS through the file's geometry.
    let volume = mcube::io::read_nifti(Path::new(input), &Default::default()).unwrap();
    assert!(volume.geometry().is_mirroring());
    assert_eq!(voxel.positions.len(), lps.positions.len());
    for (v, l) in voxel.positions.iter().zip(&lps.positions) {
        let p = volume.geometry().index_to_patient(v.map(f64::from));
        assert!((0..3).all(|k| (p[k] - f64::from(l[k])).abs() < 1e-3), "{v:?} -> {p:?}, written {l:?}");
    }
    // Outward in every frame: the enclosed volume is positive.
    for (name, mesh) in [("lps", &lps), ("ras", &ras), ("voxel", &voxel)] {
        let (_, v) = mcube::mesh::area_and_volume(mesh);
        assert!(v > 0.0, "{name}: enclosed volume {v}");
    }
}

#[test]
fn estimates_match_the_written_sizes() {
    // A gyroid of 150 000 triangles at an odd spacing: varied coordinate text.
    let n = 56;
    let t = |i: usize| i as f64 * (2.0 * std::f64::consts::PI / 14.0);
    let values = sample([n; 3], |[x, y, z]| {
        t(x).sin() * t(y).cos() + t(y).sin() * t(z).cos() + t(z).sin() * t(x).cos()
    });
    let volume = mcube::volume::Volume::new(
        [n; 3],
        mcube::volume::Samples::F64(values),
        mcube::volume::Geometry::scaled([0.7137, 0.7137, 1.25]),
        mcube::volume::Rescale::IDENTITY,
    )
    .unwrap();
    let mesh = mcube::mc33::extract(&volume, &mcube::mc33::ExtractOptions::new()).unwrap();
    assert!(mesh.triangle_count() > 100_000);
    let placement = Placement::new(Frame::Ras);
    for normals in [false, true] {
        let vn: Vec<[f32; 3]> = if normals {
            mcube::mc33::gradient_normals(
                &volume,
                &mcube::mc33::extract(
                    &volume,
                    &mcube::mc33::ExtractOptions::new().space(mcube::mc33::Space::Index),
                )
                .unwrap()
                .positions,
                mcube::mc33::Space::Patient,
            )
        } else {
            Vec::new()
        };
        for e in mcube::io::estimate_sizes(&mesh, &placement, normals.then_some(vn.as_slice())) {
            // A format without vertex normals is estimated, and written, without them.
            let with = normals && e.format.stores_vertex_normals();
            let out = mcube::io::MeshOut::new(&mesh, with.then_some(vn.as_slice()));
            let mut bytes = Vec::new();
            write_mesh(out, e.format, &placement, &mut bytes).unwrap();
            let actual = bytes.len() as f64;
            if e.exact {
                assert_eq!(e.bytes as usize, bytes.len(), "{:?}", e.format);
            } else {
                assert!(
                    (e.bytes as f64 / actual - 1.0).abs() < 0.01,
                    "{:?} normals {normals}: {} vs {actual}",
                    e.format,
                    e.bytes
                );
            }
        }
    }
}

#[test]
fn a_colour_is_written_where_the_format_holds_one() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([20, 18, 16]));
    let raw =
        ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "0.5,0.5,1", "--iso", "0", "-q"];
    let run = |extra: &[&str]| cli.run(&[&raw[..], extra].concat());
    assert_eq!(run(&["-o", "plain.ply"]).code, 0);
    for (colour, rgba) in
        [("bone", [232u8, 220, 192, 255]), ("10,20,30", [10, 20, 30, 255]), ("1,2,3,4", [1, 2, 3, 4])]
    {
        let out = format!("{}.ply", rgba[0]);
        let r = run(&["--color", colour, "-o", &out, "--report", "r.json"]);
        assert_eq!(r.code, 0, "{r}");
        let (plain, coloured) =
            (std::fs::read(cli.path("plain.ply")).unwrap(), std::fs::read(cli.path(&out)).unwrap());
        let end = |b: &[u8]| b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = String::from_utf8(coloured[..end(&coloured)].to_vec()).unwrap();
        let vertices: usize =
            header.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().parse().unwrap();
        assert!(header.contains(
            "\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
        ));
        assert!(
            header.contains(&format!("\ncomment part 1 mesh vertices 0 {vertices} faces 0 ")),
            "{header}"
        );
        // Every vertex: the plain file's position and the colour; the faces unchanged.
        let (p, c) = (&plain[end(&plain)..], &coloured[end(&coloured)..]);
        for v in 0..vertices {
            assert_eq!(&c[16 * v..16 * v + 12], &p[12 * v..12 * v + 12], "vertex {v}");
            assert_eq!(c[16 * v + 12..16 * v + 16], rgba, "vertex {v}");
        }
        assert_eq!(&c[16 * vertices..], &p[12 * vertices..]);
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
        let [r, g, b, a] = rgba;
        assert_eq!(report["output"]["colour"], format!("#{r:02X}{g:02X}{b:02X}{a:02X}"));
    }
    // The estimate counts the colour (binary PLY exactly); a streamed run holds the mesh
    // whole to colour it, the same bytes.
    let estimate = run(&["--color", "bone", "--estimate"]);
    assert_eq!(estimate.code, 0, "{estimate}");
    let size = std::fs::metadata(cli.path("232.ply")).unwrap().len();
    let stdout = String::from_utf8(estimate.stdout.clone()).unwrap();
    let line = stdout.lines().find(|l| l.starts_with("binary PLY")).unwrap();
    assert_eq!(line.split_whitespace().nth(2), Some(size.to_string().as_str()), "{estimate}");
    assert_eq!(run(&["--color", "bone", "--stream", "--max-memory", "20000", "-o", "s.ply"]).code, 0);
    assert_eq!(std::fs::read(cli.path("s.ply")).unwrap(), std::fs::read(cli.path("232.ply")).unwrap());
    // OBJ: the material beside the file; STL, a bad colour and a folder of labels refused.
    assert_eq!(run(&["--color", "0,51,255,128", "-o", "m.obj"]).code, 0);
    let obj = std::fs::read_to_string(cli.path("m.obj")).unwrap();
    assert!(obj.contains("\nmtllib m.mtl\n") && obj.contains("\ng mesh\nusemtl mesh\nf "));
    let mtl = format!("# mcube {}\nnewmtl mesh\nKd 0 0.2 1\nd 0.502\n", env!("CARGO_PKG_VERSION"));
    assert_eq!(std::fs::read_to_string(cli.path("m.mtl")).unwrap(), mtl);
    for (extra, says) in [
        (&["--color", "bone", "-o", "x.stl"][..], "binary STL holds no colour"),
        (&["--color", "1,2", "-o", "x.ply"], "expected R,G,B or R,G,B,A"),
        (&["--color", "ivory", "-o", "x.ply"], "or one of bone, skin"),
    ] {
        let r = run(extra);
        assert_eq!(r.code, 2, "{r}");
        assert!(r.stderr.contains(says), "{r}");
    }
    assert!(!cli.path("x.stl").exists() && !cli.path("x.ply").exists());
}
