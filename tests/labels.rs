//! Label maps: three touching boxes give three closed meshes whose shared faces coincide
//! and whose volumes are the boxes'; the command writes one named file per label and refuses
//! what it cannot do before writing anything.

use crate::util::{assert_watertight, read_stl, Cli};
use mcube::mc33::{extract_label, Space};
use mcube::volume::labels::label_boxes;
use mcube::volume::{Geometry, Rescale, Samples, Volume};

const DIMS: [usize; 3] = [70, 40, 70];

/// Label 1: x 3..33, label 2: x 33..66 (touching 1 at x = 32.5), both y 3..37, z 3..33;
/// label 3: x 3..66, y 3..37, z 33..66 (on top of both). Returns the samples and each
/// label's voxel count.
fn three_boxes() -> (Vec<u16>, [usize; 3]) {
    let mut v = vec![0u16; DIMS.iter().product()];
    let mut counts = [0; 3];
    for z in 0..DIMS[2] {
        for y in 3..37 {
            for x in 3..66 {
                let label = match (x, z) {
                    (_, 33..66) => 3,
                    (3..33, 3..33) => 1,
                    (33.., 3..33) => 2,
                    _ => continue,
                };
                v[(z * DIMS[1] + y) * DIMS[0] + x] = label;
                counts[label as usize - 1] += 1;
            }
        }
    }
    (v, counts)
}

/// A rotated (about z by atan(3/4)), anisotropic, shifted geometry.
fn geometry() -> Geometry {
    let s = [0.6, 0.8, 1.2];
    Geometry::Affine {
        origin: [10.0, -20.0, 5.0],
        axes: [[0.8 * s[0], 0.6 * s[0], 0.0], [-0.6 * s[1], 0.8 * s[1], 0.0], [0.0, 0.0, s[2]]],
    }
}

#[test]
fn touching_boxes_give_closed_meshes_with_shared_faces_and_their_volumes() {
    let (values, counts) = three_boxes();
    let volume = Volume::new(DIMS, Samples::U16(values), geometry(), Rescale::IDENTITY).unwrap();
    let boxes = label_boxes(&volume).unwrap();
    assert_eq!(boxes.iter().map(|b| b.label).collect::<Vec<_>>(), [1, 2, 3]);
    assert_eq!(boxes.iter().map(|b| b.voxels as usize).collect::<Vec<_>>(), counts);
    assert_eq!((boxes[1].min, boxes[1].max), ([33, 3, 3], [65, 36, 32]));
    let voxel_mm3 = 0.6 * 0.8 * 1.2;
    let mut patient = Vec::new();
    let mut index = Vec::new();
    for (b, count) in boxes.iter().zip(counts) {
        let mesh = extract_label(&volume, b, Space::Patient).unwrap();
        let report = assert_watertight(&mesh);
        assert_eq!(report.components, 1);
        assert_eq!(report.euler_characteristic, 2);
        let enclosed = mcube::mesh::enclosed_volume(&mesh);
        let expected = count as f64 * voxel_mm3;
        let error = (enclosed - expected).abs() / expected;
        assert!(
            error < 0.005,
            "label {}: volume {enclosed:.1} mm^3, the box is {expected:.1} ({error:.4})",
            b.label
        );
        patient.push(mesh);
        index.push(extract_label(&volume, b, Space::Index).unwrap());
    }
    // The face labels 1 and 2 share lies at x = 32.5 (index); labels 1 and 3 share z = 32.5.
    for (a, b, axis, (lo, hi)) in
        [(0, 1, 0, ([3.0, 3.0], [36.0, 32.0])), (0, 2, 2, ([3.0, 3.0], [32.0, 36.0]))]
    {
        let others: Vec<usize> = (0..3).filter(|&k| k != axis).collect();
        let on_face = |m: &mcube::mesh::Mesh, p: &mcube::mesh::Mesh| -> Vec<([u32; 3], [u32; 3])> {
            let mut v: Vec<([u32; 3], [u32; 3])> = m
                .positions
                .iter()
                .zip(&p.positions)
                .filter(|(q, _)| {
                    q[axis] == 32.5
                        && others
                            .iter()
                            .enumerate()
                            .all(|(i, &k)| q[k] as f64 >= lo[i] && q[k] as f64 <= hi[i])
                })
                .map(|(q, r)| (q.map(f32::to_bits), r.map(f32::to_bits)))
                .collect();
            v.sort();
            v
        };
        let (fa, fb) = (on_face(&index[a], &patient[a]), on_face(&index[b], &patient[b]));
        assert!(fa.len() > 500, "{} vertices on the shared face", fa.len());
        // Every vertex of one label's face is the other's, to the bit, in index and in mm.
        let inner = |f: &[([u32; 3], [u32; 3])]| -> Vec<([u32; 3], [u32; 3])> {
            f.iter()
                .filter(|(q, _)| {
                    others.iter().enumerate().all(|(i, &k)| {
                        let c = f32::from_bits(q[k]) as f64;
                        c > lo[i] + 1.0 && c < hi[i] - 1.0
                    })
                })
                .copied()
                .collect()
        };
        assert_eq!(inner(&fa), inner(&fb), "labels {} and {} on their shared face", a + 1, b + 1);
        // And the triangles there cover the same area.
        let face_area = |m: &mcube::mesh::Mesh, p: &mcube::mesh::Mesh| -> f64 {
            let single = mcube::mesh::Mesh {
                positions: p.positions.clone(),
                triangles: m
                    .triangles
                    .iter()
                    .copied()
                    .filter(|t| {
                        t.iter().all(|&i| {
                            let q = m.positions[i as usize];
                            q[axis] == 32.5
                                && others
                                    .iter()
                                    .enumerate()
                                    .all(|(j, &k)| q[k] as f64 >= lo[j] && q[k] as f64 <= hi[j])
                        })
                    })
                    .collect(),
            };
            mcube::mesh::area_and_volume(&single).0
        };
        let (area_a, area_b) = (face_area(&index[a], &patient[a]), face_area(&index[b], &patient[b]));
        assert!((area_a - area_b).abs() < 1e-6 * area_a, "shared face areas {area_a} and {area_b}");
    }
}

fn write_labels(cli: &Cli) {
    let (values, _) = three_boxes();
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(cli.path("labels.raw"), bytes).unwrap();
}

fn label_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["labels.raw", "--dims", "70,40,70", "--dtype", "u16", "--spacing", "0.6,0.8,1.2"];
    args.extend_from_slice(extra);
    args
}

#[test]
fn the_command_writes_one_named_mesh_per_label() {
    let cli = Cli::new();
    write_labels(&cli);
    std::fs::write(cli.path("names.txt"), "# organs\n1 left box\n2 ../../outside/right\n").unwrap();
    let run =
        cli.run(&label_args(&["--labels", "--label-names", "names.txt", "-o", "out", "--report", "r.json"]));
    assert_eq!(run.code, 0, "{run}");
    let mut files: Vec<String> = std::fs::read_dir(cli.path("out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    // The path in a name stays inside the folder; label 3 has no name.
    assert_eq!(files, ["label_3.stl", "left_box.stl", "outside_right.stl"]);
    for f in &files {
        assert_watertight(&read_stl(&cli.path("out").join(f)));
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
    assert_eq!(report["labels_present"], 3);
    let labels = report["labels"].as_array().unwrap();
    assert_eq!(labels.len(), 3);
    assert_eq!(labels[1]["name"], "../../outside/right");
    assert_eq!(labels[2]["index_box"]["min"], serde_json::json!([3, 3, 33]));
    for l in labels {
        assert_eq!(l["checks"]["passed"], true, "{l}");
        assert!(l["triangles"].as_u64().unwrap() > 1000);
    }

    // Only some labels, smoothed, as PLY.
    let run = cli.run(&label_args(&["--label", "3,1", "--smooth", "10", "--format", "ply", "-o", "some"]));
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("after smooth"), "{run}");
    assert!(cli.path("some/label_1.ply").exists() && cli.path("some/label_3.ply").exists());
    assert!(!cli.path("some/label_2.ply").exists());
}

#[test]
fn the_command_refuses_before_writing() {
    let cli = Cli::new();
    write_labels(&cli);
    // A label that is not there.
    let run = cli.run(&label_args(&["--label", "2,9", "-o", "out"]));
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("label 9 is not in the volume; it holds: 1, 2, 3"), "{run}");
    assert!(!cli.path("out").exists(), "nothing is written");
    // A names file with a bad line names the file and the line.
    std::fs::write(cli.path("bad.txt"), "1 liver\nspleen 2\n").unwrap();
    let run = cli.run(&label_args(&["--labels", "--label-names", "bad.txt", "-o", "out"]));
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("bad.txt, line 2"), "{run}");
    // Usage errors.
    for extra in [
        &["--labels", "--iso", "1", "-o", "out"][..],
        &["--labels", "-o", "-"],
        &["--labels", "--center", "-o", "o"],
    ] {
        let run = cli.run(&label_args(extra));
        assert_eq!(run.code, 2, "{run}");
    }
    // A volume of fractional values is not a label map.
    let floats: Vec<u8> = (0..8).flat_map(|i| (i as f32 * 0.25).to_le_bytes()).collect();
    std::fs::write(cli.path("f.raw"), floats).unwrap();
    let run =
        cli.run(&["f.raw", "--dims", "2,2,2", "--dtype", "f32", "--spacing", "1,1,1", "--labels", "-o", "o"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("not a label map"), "{run}");
}

/// The header lines, the vertex records (`stride` bytes each) and the face records of a
/// binary PLY as mcube writes it.
fn ply_sections(bytes: &[u8]) -> (Vec<String>, Vec<&[u8]>, &[u8]) {
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header: Vec<String> =
        String::from_utf8(bytes[..end].to_vec()).unwrap().lines().map(str::to_string).collect();
    let count = |element: &str| -> usize {
        let line = header.iter().find(|l| l.starts_with(&format!("element {element} "))).unwrap();
        line.rsplit(' ').next().unwrap().parse().unwrap()
    };
    let stride = if header.iter().any(|l| l == "property uchar alpha") { 16 } else { 12 };
    let vertices = count("vertex");
    let records = bytes[end..end + stride * vertices].chunks(stride).collect();
    (header, records, &bytes[end + stride * vertices..])
}

#[test]
fn the_command_writes_every_label_as_a_part_of_one_file() {
    let cli = Cli::new();
    write_labels(&cli);
    // A Slicer colour-table line for label 1, a plain name for label 2, nothing for 3.
    std::fs::write(cli.path("names.txt"), "1 left_box 10 20 30 40\n2 right box\n").unwrap();
    let names = ["--label-names", "names.txt"];
    let run = cli.run(&label_args(&[&names[..], &["-o", "organs.ply", "--report", "r.json"]].concat()));
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("3 of 3 labels meshed as the parts of organs.ply"), "{run}");
    let run = cli.run(&label_args(&[&names[..], &["-o", "own", "--format", "ply", "-q"]].concat()));
    assert_eq!(run.code, 0, "{run}");

    // The parts are the labels' own files, one after the other, each in its colour.
    let whole = std::fs::read(cli.path("organs.ply")).unwrap();
    let (header, records, faces) = ply_sections(&whole);
    let own: Vec<Vec<u8>> = ["left_box", "right_box", "label_3"]
        .iter()
        .map(|n| std::fs::read(cli.path("own").join(format!("{n}.ply"))).unwrap())
        .collect();
    // Label 2's name came without a colour, label 3 without either: the palette's.
    let colours = [[10, 20, 30, 40], mcube::io::palette(2).0, mcube::io::palette(3).0];
    let (mut v, mut t, mut at) = (0usize, 0usize, 0usize);
    for (k, (bytes, colour)) in own.iter().zip(colours).enumerate() {
        let (_, own_records, own_faces) = ply_sections(bytes);
        let (nv, nt) = (own_records.len(), own_faces.len() / 13);
        let word = ["left_box", "right_box", "label_3"][k];
        let line = format!("comment part {} {word} vertices {v} {} faces {t} {}", k + 1, v + nv, t + nt);
        assert!(header.contains(&line), "{line} not in {header:?}");
        for (i, record) in own_records.iter().enumerate() {
            assert_eq!(&records[v + i][..12], *record, "part {word}, vertex {i}");
            assert_eq!(records[v + i][12..], colour, "part {word}, vertex {i}");
        }
        // Faces: the own file's indices, moved by the part's first vertex.
        for (i, face) in own_faces.chunks(13).enumerate() {
            let moved: Vec<u8> = std::iter::once(3u8)
                .chain(
                    face[1..]
                        .chunks(4)
                        .flat_map(|c| (u32::from_le_bytes(c.try_into().unwrap()) + v as u32).to_le_bytes()),
                )
                .collect();
            assert_eq!(&faces[at..at + 13], moved.as_slice(), "part {word}, face {i}");
            at += 13;
        }
        (v, t) = (v + nv, t + nt);
    }
    assert_eq!((v, at), (records.len(), faces.len()));

    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
    assert_eq!(report["output"]["kind"], "file");
    assert_eq!(report["output"]["bytes"], whole.len() as u64);
    assert_eq!(report["labels"][0]["colour"], "#0A141E28");
    assert_eq!(report["labels"][1]["name"], "right box");
    assert_eq!(report["labels"][2]["path"], "organs.ply");

    // OBJ: a group per part, the materials beside it, and nothing else left behind.
    let run = cli.run(&label_args(&["--labels", "-o", "organs.obj", "-q"]));
    assert_eq!(run.code, 0, "{run}");
    let obj = std::fs::read_to_string(cli.path("organs.obj")).unwrap();
    assert!(
        obj.contains("\nmtllib organs.mtl\n") && obj.contains("\ng label_3\nusemtl label_3\nf "),
        "groups"
    );
    let mtl = std::fs::read_to_string(cli.path("organs.mtl")).unwrap();
    assert_eq!(mtl.matches("newmtl label_").count(), 3, "{mtl}");
    let mut left: Vec<String> = std::fs::read_dir(cli.path(""))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["labels.raw", "names.txt", "organs.mtl", "organs.obj", "organs.ply", "own", "r.json"]);

    // STL holds one part; a label that is not there writes nothing.
    let run = cli.run(&label_args(&["--labels", "-o", "organs.stl"]));
    assert_eq!(run.code, 2, "{run}");
    assert!(run.stderr.contains("binary STL holds one unnamed part"), "{run}");
    let run = cli.run(&label_args(&["--labels", "--format", "stl", "-o", "organs.3mf"]));
    assert_eq!(run.code, 2, "{run}");
    let run = cli.run(&label_args(&["--label", "9", "-o", "none.3mf"]));
    assert_eq!(run.code, 1, "{run}");
    assert!(!cli.path("none.3mf").exists() && !cli.path("organs.stl").exists());

    // --color: the colour of the labels without one of their own; not for a folder.
    let run = cli.run(&label_args(&[
        "--label-names",
        "names.txt",
        "--color",
        "1,2,3",
        "-o",
        "c.3mf",
        "--report",
        "c.json",
    ]));
    assert_eq!(run.code, 0, "{run}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("c.json")).unwrap()).unwrap();
    let colours: Vec<&str> =
        report["labels"].as_array().unwrap().iter().map(|l| l["colour"].as_str().unwrap()).collect();
    assert_eq!(colours, ["#0A141E28", "#010203FF", "#010203FF"]);
    let run = cli.run(&label_args(&["--labels", "--color", "bone", "-o", "folder"]));
    assert_eq!(run.code, 2, "{run}");
    assert!(
        run.stderr.contains("a folder's label files hold no colour") && !cli.path("folder").exists(),
        "{run}"
    );

    // One file is made from the map held whole: over the memory limit it is refused (a
    // folder streams it).
    let mut map = vec![0u8; 200 * 100 * 100];
    map[100 * 200 * 50 + 200 * 50 + 100] = 4;
    std::fs::write(cli.path("big.raw"), map).unwrap();
    let big = ["big.raw", "--dims", "200,100,100", "--dtype", "u8", "--spacing", "1,1,1", "--labels"];
    let run = cli.run(&[&big[..], &["--max-memory", "1M", "-o", "big.3mf"]].concat());
    assert_eq!(run.code, 2, "{run}");
    assert!(run.stderr.contains("one file of its labels is made from the whole map"), "{run}");
    assert!(run.stderr.contains("into a folder (-o DIR)"), "{run}");
    assert!(!cli.path("big.3mf").exists());
    let run = cli.run(&[&big[..], &["--max-memory", "1M", "-o", "big", "--format", "ply", "-q"]].concat());
    assert_eq!(run.code, 0, "{run}");
    assert!(cli.path("big/label_4.ply").exists());
}

/// The winding number of the closed `mesh` around `p`: about 1 inside, 0 outside (the sum
/// of the triangles' solid angles, Van Oosterom and Strackee's formula, over 4 pi).
fn winding_number(mesh: &mcube::mesh::Mesh, p: [f64; 3]) -> f64 {
    let sub = |q: [f32; 3]| [q[0] as f64 - p[0], q[1] as f64 - p[1], q[2] as f64 - p[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let len = |a: [f64; 3]| dot(a, a).sqrt();
    let mut sum = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| sub(mesh.positions[i as usize]));
        let bc = [b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]];
        let (la, lb, lc) = (len(a), len(b), len(c));
        let div = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
        sum += 2.0 * dot(a, bc).atan2(div);
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// The faces of `mesh` as the sorted bits of their three positions.
fn face_set(mesh: &mcube::mesh::Mesh) -> std::collections::HashSet<[[u32; 3]; 3]> {
    mesh.triangles
        .iter()
        .map(|t| {
            let mut f = t.map(|i| mesh.positions[i as usize].map(f32::to_bits));
            f.sort_unstable();
            f
        })
        .collect()
}

/// How `a` and `b` meet: the faces they share, and the centroids of `a`'s other faces and
/// the vertices of `a` that `b` has not (near `b`'s box) that lie inside `b`.
fn contact(a: &mcube::mesh::Mesh, b: &mcube::mesh::Mesh) -> (usize, usize) {
    let (fa, fb) = (face_set(a), face_set(b));
    let shared = fa.intersection(&fb).count();
    let vb: std::collections::HashSet<[u32; 3]> = b.positions.iter().map(|p| p.map(f32::to_bits)).collect();
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in &b.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] as f64 - 1.0);
            hi[k] = hi[k].max(p[k] as f64 + 1.0);
        }
    }
    let near = |p: &[f64; 3]| (0..3).all(|k| p[k] > lo[k] && p[k] < hi[k]);
    let centroids = a
        .triangles
        .iter()
        .filter(|t| {
            let mut f = t.map(|i| a.positions[i as usize].map(f32::to_bits));
            f.sort_unstable();
            !fb.contains(&f)
        })
        .map(|t| {
            let [p, q, r] = t.map(|i| a.positions[i as usize].map(|c| c as f64));
            [0, 1, 2].map(|k| (p[k] + q[k] + r[k]) / 3.0)
        });
    let vertices =
        a.positions.iter().filter(|p| !vb.contains(&p.map(f32::to_bits))).map(|p| p.map(|c| c as f64));
    let inside = centroids.chain(vertices).filter(near).filter(|&p| winding_number(b, p) > 0.5).count();
    (shared, inside)
}

#[test]
fn touching_labels_smoothed_and_decimated_together_still_meet_face_for_face() {
    let cli = Cli::new();
    write_labels(&cli);
    let read = |folder: &str| -> Vec<mcube::mesh::Mesh> {
        (1..=3).map(|k| read_stl(&cli.path(folder).join(format!("label_{k}.stl")))).collect()
    };
    let pairs = [(0, 1), (1, 0), (0, 2), (2, 0), (1, 2), (2, 1)];
    let run = cli.run(&label_args(&["--labels", "-o", "plain", "-q"]));
    assert_eq!(run.code, 0, "{run}");
    let plain = read("plain");
    let extracted: Vec<usize> = pairs.iter().map(|&(a, b)| contact(&plain[a], &plain[b]).0).collect();
    assert!(extracted.iter().all(|&n| n > 1500), "{extracted:?}");

    // Each label smoothed on its own (one label a run): the shared faces part, and one
    // label's surface goes into the other's.
    for k in ["1", "2", "3"] {
        let run = cli.run(&label_args(&["--label", k, "--smooth", "20", "-o", "alone", "-q"]));
        assert_eq!(run.code, 0, "{run}");
    }
    let alone = read("alone");
    let (shared, inside) = contact(&alone[0], &alone[1]);
    assert!(shared < extracted[0] / 10 && inside > 50, "alone: {shared} shared faces, {inside} inside");

    for (folder, stages) in [
        ("smooth", &["--smooth", "20"][..]),
        ("decimate", &["--decimate", "0.3"]),
        ("both", &["--smooth", "20", "--decimate", "0.3", "--max-error-mm", "0.5"]),
    ] {
        let args = [&["--labels", "-o", folder, "--report", "r.json", "-q"][..], stages].concat();
        let run = cli.run(&label_args(&args));
        assert_eq!(run.code, 0, "{run}");
        let meshes = read(folder);
        for m in &meshes {
            assert_watertight(m);
        }
        for (&(a, b), &before) in pairs.iter().zip(&extracted) {
            let (shared, inside) = contact(&meshes[a], &meshes[b]);
            // Smoothing keeps every shared face (same vertices, moved once for both);
            // decimation makes them fewer, the same in both.
            if folder == "smooth" {
                assert_eq!(shared, before, "{folder}: labels {} and {}", a + 1, b + 1);
            } else {
                assert!(shared > 20 && shared < before / 2, "{folder}: {shared} of {before} shared faces");
            }
            assert_eq!(inside, 0, "{folder}: label {} inside label {}", a + 1, b + 1);
        }
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
        let joint = &report["joint"];
        assert_eq!(joint["smooth"].is_null(), folder == "decimate", "{joint}");
        assert_eq!(joint["decimate"].is_null(), folder == "smooth", "{joint}");
        if folder != "decimate" {
            assert!(joint["smooth"]["shared_vertices"].as_u64().unwrap() > 2000, "{joint}");
        }
        if folder != "smooth" {
            assert_eq!(joint["decimate"]["interfaces"], 3, "{joint}");
            let faces = extracted[0] + extracted[2] + extracted[4];
            assert_eq!(joint["decimate"]["shared_triangles_before"], faces, "{joint}");
        }
    }
    // The same bytes on one thread.
    let args = [
        "--labels",
        "--smooth",
        "20",
        "--decimate",
        "0.3",
        "--max-error-mm",
        "0.5",
        "--threads",
        "1",
        "-o",
        "one",
        "-q",
    ];
    let run = cli.run(&label_args(&args));
    assert_eq!(run.code, 0, "{run}");
    for k in 1..=3 {
        let name = format!("label_{k}.stl");
        let (a, b) = (cli.path("one").join(&name), cli.path("both").join(&name));
        assert!(std::fs::read(a).unwrap() == std::fs::read(b).unwrap(), "{name} differs on one thread");
    }
}

#[test]
fn decimated_labels_of_a_real_segmentation_do_not_fold_into_each_other() {
    // The Slicer segmentation at a quarter: merging junction-curve vertices away used to
    // turn one label's faces over another's vertices (47 of them, up to 0.72 mm inside).
    // Every vertex of one label next to a vertex it shares with another, and not shared
    // itself, must lie outside the other (winding number) or on its surface (1e-3 mm).
    let Some(segmentation) = crate::util::testdata("slicerio/Segmentation.seg.nrrd") else { return };
    let cli = Cli::new();
    let input = segmentation.to_str().unwrap();
    let run = cli.run(&[input, "--labels", "--decimate", "0.25", "-o", "out", "-q"]);
    assert_eq!(run.code, 0, "{run}");
    let mut names: Vec<std::path::PathBuf> =
        std::fs::read_dir(cli.path("out")).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    let meshes: Vec<mcube::mesh::Mesh> = names.iter().map(|p| read_stl(p)).collect();
    assert!(meshes.len() >= 5, "{names:?}");
    let (mut tried, mut inside) = (0, Vec::new());
    for (a, ma) in meshes.iter().enumerate() {
        let mut ring: Vec<Vec<u32>> = vec![Vec::new(); ma.positions.len()];
        for t in &ma.triangles {
            for c in 0..3 {
                ring[t[c] as usize].push(t[(c + 1) % 3]);
            }
        }
        for (b, mb) in meshes.iter().enumerate().filter(|&(b, _)| b != a) {
            let of_b: std::collections::HashSet<[u32; 3]> =
                mb.positions.iter().map(|p| p.map(f32::to_bits)).collect();
            let shared = |v: u32| of_b.contains(&ma.positions[v as usize].map(f32::to_bits));
            let surface = mcube::mesh::SurfaceIndex::new(mb);
            for v in 0..ma.positions.len() as u32 {
                if shared(v) || !ring[v as usize].iter().any(|&w| shared(w)) {
                    continue;
                }
                tried += 1;
                let p = ma.positions[v as usize].map(f64::from);
                if winding_number(mb, p) > 0.5 && surface.distance(p) > 1e-3 {
                    let (of, into) = (names[a].file_name().unwrap(), names[b].file_name().unwrap());
                    inside.push((of.to_owned(), into.to_owned(), v, surface.distance(p)));
                }
            }
        }
    }
    assert!(tried > 1000, "{tried} vertices next to another label");
    assert!(
        inside.is_empty(),
        "{} of {tried} inside another label: {:?}",
        inside.len(),
        &inside[..inside.len().min(5)]
    );
}
