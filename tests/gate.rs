//! The validation gate: each defect kind on a hand-made broken mesh is found, `strict`
//! turns it into `GateFailed` and keeps no file, and without `strict` the file is written
//! with the defects listed; triangles that cross (`check_intersections`) likewise, located
//! in written coordinates, on hand-made meshes and on the GE head CT.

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
        intersections: None,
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

/// Whether `t` and `u` meet, by Moller's interval test ("A fast triangle-triangle
/// intersection test", 1997) in f64, written here apart from mcube's exact test; `None`
/// when a corner is too near the other's plane for f64 to be sure.
fn meet_by_intervals(t: &[[f32; 3]; 3], u: &[[f32; 3]; 3]) -> Option<bool> {
    let f = |x: &[[f32; 3]; 3]| x.map(|p| p.map(f64::from));
    let (t, u) = (f(t), f(u));
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    };
    let normal = |x: &[[f64; 3]; 3]| cross(sub(x[1], x[0]), sub(x[2], x[0]));
    let (nt, nu) = (normal(&t), normal(&u));
    let side = |n: [f64; 3], o: [f64; 3], x: &[[f64; 3]; 3]| x.map(|p| dot(n, sub(p, o)));
    let (du, dt) = (side(nt, t[0], &u), side(nu, u[0], &t));
    let scale = |n: [f64; 3]| dot(n, n).sqrt() * 1e-9;
    if du.iter().any(|d| d.abs() < scale(nt)) || dt.iter().any(|d| d.abs() < scale(nu)) {
        return None;
    }
    if du.iter().all(|&d| d > 0.0) || du.iter().all(|&d| d < 0.0) {
        return Some(false);
    }
    if dt.iter().all(|&d| d > 0.0) || dt.iter().all(|&d| d < 0.0) {
        return Some(false);
    }
    let line = cross(nt, nu);
    let interval = |x: &[[f64; 3]; 3], d: [f64; 3]| {
        let mut ends = Vec::new();
        for k in 0..3 {
            let (i, j) = (k, (k + 1) % 3);
            if (d[i] > 0.0) != (d[j] > 0.0) {
                let s = d[i] / (d[i] - d[j]);
                ends.push(dot(line, [0, 1, 2].map(|c| x[i][c] + (x[j][c] - x[i][c]) * s)));
            }
        }
        (ends[0].min(ends[1]), ends[0].max(ends[1]))
    };
    let (a, b) = (interval(&t, dt), interval(&u, du));
    Some(a.0 <= b.1 && b.0 <= a.1)
}

/// The distance of `p` from the plane of triangle `t`.
fn off_plane(t: &[[f32; 3]; 3], p: [f64; 3]) -> f64 {
    let [a, b, c] = t.map(|q| q.map(f64::from));
    let (u, v) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    let d = (0..3).map(|k| n[k] * (p[k] - a[k])).sum::<f64>();
    d.abs() / (0..3).map(|k| n[k] * n[k]).sum::<f64>().sqrt()
}

#[test]
fn crossing_triangles_fail_the_gate_and_are_located_where_they_are_written() {
    // Two closed tetrahedra, the second pushed through a face of the first: each alone is
    // watertight, so the crossings are the only defect.
    let mut mesh = tetrahedron();
    let second = tetrahedron();
    mesh.positions.extend(second.positions.iter().map(|p| [p[0] + 0.2, p[1] + 0.25, p[2] + 0.3]));
    mesh.triangles.extend(second.triangles.iter().map(|t| t.map(|v| v + 4)));
    let cli = Cli::new();
    let out = cli.path("crossed.ply");
    let checking = |strict: bool, frame: mcube::io::Frame| Settings {
        check_intersections: true,
        frame,
        ..settings(strict)
    };
    let mut s = summary(&mesh);
    match check_and_write(
        &checking(true, mcube::io::Frame::Lps),
        &mesh,
        None,
        &mut s,
        Destination::File(&out),
        &Silent,
    ) {
        Err(Error::GateFailed { defects, .. }) => {
            assert!(defects.len() == 1 && defects[0].ends_with("pairs of crossing triangles"), "{defects:?}")
        }
        other => panic!("{other:?}"),
    }
    assert!(cli.files().is_empty(), "{:?} left behind", cli.files());
    let mut lps = summary(&mesh);
    check_and_write(
        &checking(false, mcube::io::Frame::Lps),
        &mesh,
        None,
        &mut lps,
        Destination::File(&out),
        &Silent,
    )
    .unwrap();
    let found = lps.intersections.clone().expect("looked for");
    assert!(found.pairs >= 2 && found.first.len() == found.pairs, "{found:?}");
    assert_eq!(lps.defects, vec![format!("{} pairs of crossing triangles", found.pairs)]);
    let corners = |t: u32| mesh.triangles[t as usize].map(|v| mesh.positions[v as usize]);
    for c in &found.first {
        let [a, b] = c.triangles;
        // One triangle of each tetrahedron, which meet by an independent test, and the
        // point lies on both.
        assert!(a < 4 && b >= 4, "{c:?}");
        assert_eq!(meet_by_intervals(&corners(a), &corners(b)), Some(true), "{c:?}");
        assert!(off_plane(&corners(a), c.point) < 1e-6 && off_plane(&corners(b), c.point) < 1e-6, "{c:?}");
    }
    // In RAS the same pairs, at the points written there: x and y negated.
    let mut ras = summary(&mesh);
    check_and_write(
        &checking(false, mcube::io::Frame::Ras),
        &mesh,
        None,
        &mut ras,
        Destination::File(&out),
        &Silent,
    )
    .unwrap();
    let in_ras = ras.intersections.expect("looked for");
    assert_eq!(in_ras.pairs, found.pairs);
    for (r, l) in in_ras.first.iter().zip(&found.first) {
        assert_eq!(r.triangles, l.triangles);
        assert_eq!(r.point, [-l.point[0], -l.point[1], l.point[2]]);
    }
    // Apart, none; and without the check asked for, nothing is looked for.
    let mut apart = mesh.clone();
    apart.positions[4..].iter_mut().for_each(|p| p[0] += 5.0);
    let mut s = summary(&apart);
    check_and_write(
        &checking(true, mcube::io::Frame::Lps),
        &apart,
        None,
        &mut s,
        Destination::File(&out),
        &Silent,
    )
    .unwrap();
    assert_eq!((s.intersections.map(|i| i.pairs), s.defects.len()), (Some(0), 0));
    let mut s = summary(&mesh);
    check_and_write(&settings(true), &mesh, None, &mut s, Destination::File(&out), &Silent).unwrap();
    assert!(s.intersections.is_none() && s.defects.is_empty());
}

#[test]
fn the_check_for_crossings_is_reported_and_goes_with_the_check_only() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([20, 18, 16]));
    let raw = ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "0.5,0.5,1", "--iso", "0"];
    let mut args = raw.to_vec();
    args.extend_from_slice(&["--check-intersections", "--strict", "-o", "ok.stl", "--report", "ok.json"]);
    let run = cli.run(&args);
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("ok.json")).unwrap()).unwrap();
    let found = &doc["mesh"]["checks"]["intersections"];
    assert_eq!((found["pairs"].as_u64(), found["triangles"].as_u64()), (Some(0), Some(0)), "{found}");
    assert!(found["located"].as_array().is_some_and(Vec::is_empty) && found["seconds"].as_f64().is_some());
    // Not asked for: null.
    let mut args = raw.to_vec();
    args.extend_from_slice(&["-o", "plain.stl", "--report", "plain.json"]);
    assert_eq!(cli.run(&args).code, 0);
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("plain.json")).unwrap()).unwrap();
    assert!(doc["mesh"]["checks"]["intersections"].is_null());
    let mut args = raw.to_vec();
    args.extend_from_slice(&["--check-intersections", "--no-check", "-o", "no.stl"]);
    assert_eq!(cli.run(&args).code, 2);
}

#[test]
fn the_ge_head_has_no_crossing_as_extracted_or_smoothed() {
    let Some(ge) = testdata("dcm_qa_ct/In/GE") else { return };
    let cli = Cli::new();
    let ge = ge.to_str().unwrap();
    // As extracted: the cells that would fold are untangled (src/mc33/untangle.rs; 115
    // pairs before, in 20 cells).
    let run = cli.run(&[ge, "--iso", "300", "--check-intersections", "--strict", "-o", "x.stl"]);
    assert_eq!(run.code, 0, "{run}");
    // Smoothing folds one of those cells again (3 pairs, PyMeshLab agrees:
    // tests/validate_intersections.py); checked, it pulls their vertices back.
    let smooth = [ge, "--iso", "300", "--smooth", "20", "--check-intersections", "--strict"];
    let run = cli.run(&[&smooth[..], &["-o", "ge.stl", "--report", "ge.json"]].concat());
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("ge.json")).unwrap()).unwrap();
    let found = &doc["mesh"]["checks"]["intersections"];
    assert_eq!((found["pairs"].as_u64(), found["triangles"].as_u64()), (Some(0), Some(0)), "{found}");
    let stage = |doc: &serde_json::Value, name: &str| {
        doc["stages"].as_array().unwrap().iter().find(|s| s["name"] == name).cloned().unwrap()
    };
    let smoothed = stage(&doc, "smooth");
    assert_eq!(smoothed["crossings_repaired"], 3, "{smoothed}");
    // Unchecked, the crossings stay and nobody looks for them.
    let run = cli.run(&[ge, "--iso", "300", "--smooth", "20", "-o", "plain.stl", "--report", "plain.json"]);
    assert_eq!(run.code, 0, "{run}");
    let plain: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("plain.json")).unwrap()).unwrap();
    assert!(stage(&plain, "smooth")["crossings_repaired"].is_null());
    let mesh = read_stl(&cli.path("plain.stl"));
    let found = mcube::mesh::self_intersections(&mesh.positions, &mesh.triangles, 0);
    assert_eq!((found.pairs, found.triangles), (3, 4));
    // Read in windows, the mesh is held whole for the check and smoothed whole: the same
    // file.
    let run = cli.run(&[&smooth[..], &["--stream", "-o", "s.stl", "--report", "s.json"]].concat());
    assert_eq!(run.code, 0, "{run}");
    let streamed: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("s.json")).unwrap()).unwrap();
    assert_eq!(streamed["input"]["streamed"]["mesh_streamed"], false);
    assert!(std::fs::read(cli.path("s.stl")).unwrap() == std::fs::read(cli.path("ge.stl")).unwrap());
}
