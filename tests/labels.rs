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
