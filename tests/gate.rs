//! The validation gate: each defect kind on a hand-made broken mesh is found, `strict`
//! turns it into `GateFailed` and keeps no file, and without `strict` the file is written
//! with the defects listed.

use crate::util::*;
use mcube::mesh::{area_and_volume, Mesh};
use mcube::pipeline::{check_and_write, Destination, Error, Settings, Silent, Summary};

fn tetrahedron() -> Mesh {
    Mesh {
        positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    }
}

fn settings(strict: bool) -> Settings {
    Settings { format: mcube::io::ply::BINARY, strict, ..Settings::default() }
}

fn summary(mesh: &Mesh) -> Summary {
    let (area, volume) = area_and_volume(mesh);
    Summary {
        dims: [2, 2, 2],
        sample_type: "f32",
        spacing_mm: [1.0; 3],
        value_range: (0.0, 1.0),
        iso: 0.5,
        triangle_count: mesh.triangle_count(),
        vertex_count: mesh.vertex_count(),
        extracted: (mesh.triangle_count(), mesh.vertex_count()),
        area,
        volume,
        findings: None,
        center_offset: None,
        bounding_box: None,
        components: Vec::new(),
        input: Default::default(),
        bytes_written: 0,
        defects: Vec::new(),
        timings: Default::default(),
        prep: Vec::new(),
        parts: Vec::new(),
    }
}

#[test]
fn each_defect_fails_the_strict_gate_and_keeps_no_file() {
    let mut hole = tetrahedron();
    hole.triangles.pop();
    let mut flipped = tetrahedron();
    flipped.triangles[3] = [1, 3, 2];
    let mut fin = tetrahedron();
    fin.positions.push([1.0, 1.0, -1.0]);
    fin.triangles.push([0, 1, 4]);
    let mut duplicate = tetrahedron();
    duplicate.triangles.push([0, 2, 1]);
    let mut nan = tetrahedron();
    nan.positions[3][2] = f32::NAN;
    let mut inward = tetrahedron();
    inward.flip_winding();
    let cases = [
        ("hole", hole, "3 boundary edges"),
        ("flipped triangle", flipped, "misoriented edges"),
        ("non-manifold edge", fin, "1 non-manifold edges"),
        ("duplicate triangle", duplicate, "1 duplicate triangles"),
        ("NaN vertex", nan, "1 non-finite positions"),
        ("inward normals", inward, "negative enclosed volume"),
    ];
    let cli = Cli::new();
    for (name, mesh, expected) in cases {
        let out = cli.path("out.ply");
        let mut s = summary(&mesh);
        match check_and_write(&settings(true), &mesh, None, &mut s, Destination::File(&out), &Silent) {
            Err(Error::GateFailed { defects, after }) => {
                assert_eq!(after, "extraction");
                assert!(defects.iter().any(|d| d.contains(expected)), "{name}: {defects:?}")
            }
            other => panic!("{name}: {other:?}"),
        }
        assert!(cli.files().is_empty(), "{name}: {:?} left behind", cli.files());
        // Without strict the file is written and the defects are in the summary.
        let mut s = summary(&mesh);
        check_and_write(&settings(false), &mesh, None, &mut s, Destination::File(&out), &Silent).unwrap();
        assert!(s.defects.iter().any(|d| d.contains(expected)), "{name}: {:?}", s.defects);
        assert!(s.bytes_written > 0 && out.exists());
        std::fs::remove_file(&out).unwrap();
    }
    // A good mesh passes the strict gate.
    let mesh = tetrahedron();
    let mut s = summary(&mesh);
    check_and_write(&settings(true), &mesh, None, &mut s, Destination::File(&cli.path("ok.ply")), &Silent)
        .unwrap();
    assert_eq!((s.defects.len(), s.bytes_written), (0, std::fs::metadata(cli.path("ok.ply")).unwrap().len()));
}

#[test]
fn strict_passes_good_meshes_and_excludes_no_check() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([20, 18, 16]));
    let raw = ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "0.5,0.5,1", "--iso", "0"];
    let mut args = raw.to_vec();
    args.extend_from_slice(&["--strict", "-o", "ok.stl"]);
    assert_eq!(cli.run(&args).code, 0);
    let mut args = raw.to_vec();
    args.extend_from_slice(&["--strict", "--no-check", "-o", "no.stl"]);
    assert_eq!(cli.run(&args).code, 2);
    // A spacing so small that f32 positions collapse (a spacing so large that they would
    // overflow is refused when the volume is read): the gate catches the zero-area
    // triangles; --strict exits 3, keeps no file, and the report says why.
    let huge =
        ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "1e-44,1e-44,1e-44", "--iso", "0"];
    let mut args = huge.to_vec();
    args.extend_from_slice(&["--strict", "-o", "huge.stl", "--report", "huge.json"]);
    let run = cli.run(&args);
    assert_eq!(run.code, 3, "{run}");
    assert!(
        run.stderr.contains("zero-area triangles") && run.stderr.contains("--strict kept no output"),
        "{run}"
    );
    assert!(!cli.path("huge.stl").exists());
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("huge.json")).unwrap()).unwrap();
    assert_eq!(
        (doc["output"]["kept"].as_bool(), doc["mesh"]["checks"]["passed"].as_bool()),
        (Some(false), Some(false))
    );
    // Without --strict the same run writes the mesh for inspection, and still exits 3.
    let mut args = huge.to_vec();
    args.extend_from_slice(&["-o", "huge.stl"]);
    let run = cli.run(&args);
    assert_eq!(run.code, 3, "{run}");
    assert!(run.stderr.contains("the mesh failed its check") && cli.path("huge.stl").exists(), "{run}");
}
