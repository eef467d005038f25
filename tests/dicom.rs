//! DICOM series: discovery and selection on real study folders, exact geometry for tilted
//! and unevenly spaced stacks (checked against positions read from the tags here, and
//! against an analytic ball written as a tilted series), values through every transfer
//! syntax, and the outcomes for broken series.

use crate::dicom_fixtures::*;
use crate::util::*;
use mcube::io::dicom::{self, Scan};
use mcube::mc33::{extract, ExtractOptions, Space};
use mcube::mesh::{area_and_volume, Mesh};
use mcube::volume::{Samples, Volume};
use std::path::{Path, PathBuf};

fn scan(path: &Path) -> Scan {
    dicom::scan(path, &|_, _| {}).unwrap()
}

fn read_default(path: &Path) -> Volume {
    let s = scan(path);
    let chosen = dicom::choose(&s, None).unwrap();
    dicom::read_candidate(&s.candidates[chosen], false, &|_, _| {}).unwrap()
}

/// Position, orientation and pixel spacing of every image file under `dir`, read with
/// dicom-object directly (not through mcube's loader).
struct TagGeometry {
    position: [f64; 3],
    row: [f64; 3],
    col: [f64; 3],
    spacing: [f64; 2],
}

fn tag_geometry(dir: &Path, series_number: i64) -> Vec<TagGeometry> {
    use dicom_dictionary_std::tags;
    let mut out = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                pending.push(p)
            } else {
                files.push(p)
            }
        }
    }
    for f in files {
        let Ok(obj) = dicom_object::OpenFileOptions::new().read_until(tags::PIXEL_DATA).open_file(&f) else {
            continue;
        };
        let get = |tag| obj.get(tag).and_then(|e| e.to_multi_float64().ok());
        let number = obj.get(tags::SERIES_NUMBER).and_then(|e| e.to_int::<i64>().ok());
        let (Some(p), Some(o), Some(s)) = (
            get(tags::IMAGE_POSITION_PATIENT),
            get(tags::IMAGE_ORIENTATION_PATIENT),
            get(tags::PIXEL_SPACING),
        ) else {
            continue;
        };
        if number != Some(series_number)
            || obj.get(tags::ROWS).and_then(|e| e.to_int::<u32>().ok()) != Some(512)
        {
            continue;
        }
        out.push(TagGeometry {
            position: [p[0], p[1], p[2]],
            row: [o[0], o[1], o[2]],
            col: [o[3], o[4], o[5]],
            spacing: [s[0], s[1]],
        });
    }
    let n = normal(out[0].row, out[0].col);
    out.sort_by(|a, b| dot(a.position, n).total_cmp(&dot(b.position, n)));
    out
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn normal(r: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let n = [r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]];
    let l = dot(n, n).sqrt();
    n.map(|v| v / l)
}

/// Maps an index-space vertex through the per-slice positions, as the DICOM standard
/// defines them: IPP + x * PixelSpacing[1] * row + y * PixelSpacing[0] * col, linear
/// between slices.
fn map_through_slices(g: &[TagGeometry], p: [f32; 3]) -> [f64; 3] {
    let [x, y, z] = p.map(f64::from);
    let k = (z.floor() as usize).min(g.len() - 2);
    let f = z - k as f64;
    let (a, b) = (g[k].position, g[k + 1].position);
    let (row, col, s) = (g[0].row, g[0].col, g[0].spacing);
    [0, 1, 2].map(|i| a[i] + f * (b[i] - a[i]) + x * s[1] * row[i] + y * s[0] * col[i])
}

/// The mesh of a real tilted series equals its index-space mesh mapped through the slice
/// positions read from the tags, is closed, and lies in the slab of the slices.
fn check_true_grid(dir: &Path, series_number: i64, iso: f64) {
    let volume = read_default(dir);
    let patient = extract(&volume, &ExtractOptions::new().iso(iso)).unwrap();
    let index = extract(&volume, &ExtractOptions::new().iso(iso).space(Space::Index)).unwrap();
    assert_watertight(&patient);
    assert_eq!(patient.positions.len(), index.positions.len());
    let g = tag_geometry(dir, series_number);
    assert_eq!(g.len(), volume.dims()[2]);
    let n = normal(g[0].row, g[0].col);
    let (lo, hi) = (dot(g[0].position, n), dot(g[g.len() - 1].position, n));
    // Caps lie 1/256 of the outermost step outside the outer slices (docs/mc33.md, Capping).
    let steps = (dot(g[1].position, n) - lo, hi - dot(g[g.len() - 2].position, n));
    let (lo, hi) = (lo - steps.0 / 256.0 - 1e-4, hi + steps.1 / 256.0 + 1e-4);
    let mut worst: f64 = 0.0;
    for (p, q) in patient.positions.iter().zip(&index.positions) {
        let expected = map_through_slices(&g, *q);
        let d = (0..3).map(|i| (f64::from(p[i]) - expected[i]).powi(2)).sum::<f64>().sqrt();
        worst = worst.max(d);
        let h = dot(p.map(f64::from), n);
        assert!(h >= lo && h <= hi, "vertex {p:?} at {h} mm outside the slab {lo}..{hi}");
    }
    assert!(worst < 1e-3, "a vertex is {worst} mm from its position through the slice positions");
}

#[test]
fn ge_tilted_uneven_head_is_meshed_on_the_true_grid() {
    let Some(dir) = testdata("dcm_qa_ct/In/GE") else { return };
    let s = scan(&dir);
    assert_eq!(s.candidates.len(), 1);
    let positions = s.candidates[0].positions();
    assert!((positions.tilt_deg - 18.5).abs() < 0.05, "tilt {}", positions.tilt_deg);
    assert!(positions.is_irregular() && positions.gaps.is_empty(), "{positions:?}");
    assert!(matches!(read_default(&dir).samples(), Samples::I16(_)));
    check_true_grid(&dir, 2, 300.0);
}

#[test]
fn philips_tilted_stack_is_meshed_on_the_true_grid() {
    let Some(dir) = testdata("dcm_qa_ct/In/Philips/S21610/S2010") else { return };
    let positions = scan(&dir).candidates[0].positions();
    assert!((positions.tilt_deg - 18.5).abs() < 0.05, "tilt {}", positions.tilt_deg);
    assert!(!positions.is_irregular());
    check_true_grid(&dir, 201, 300.0);
}

#[test]
fn philips_study_folder_picks_the_5mm_series_and_skips_the_rest() {
    let Some(dir) = testdata("dcm_qa_ct/In/Philips/S21570") else { return };
    let s = scan(&dir);
    let chosen = &s.candidates[dicom::choose(&s, None).unwrap()];
    assert_eq!((chosen.slices.len(), chosen.modality.as_str()), (28, "CT"));
    let (lo, med, hi) = chosen.positions().step_stats().unwrap();
    assert!((lo - 5.0).abs() < 1e-3 && (med - 5.0).abs() < 1e-3 && (hi - 5.0).abs() < 1e-3);
    let localizer = s.candidates.iter().find(|c| c.localizer).expect("the localizer is listed");
    assert_eq!(localizer.slices.len(), 1);
    let reasons: Vec<(dicom::Skip, usize)> = s.skipped.iter().map(|k| (k.reason, k.count)).collect();
    assert!(reasons.contains(&(dicom::Skip::SecondaryCapture, 6)), "{reasons:?}");
    assert!(reasons.contains(&(dicom::Skip::Dicomdir, 4)), "{reasons:?}");
    // Values are HU: uint16 with intercept -1024 comes out as i16 from -1024.
    let volume = read_default(&dir);
    assert!(matches!(volume.samples(), Samples::I16(_)));
    assert_eq!(volume.value_range().unwrap().0, -1024.0);
}

#[test]
fn info_lists_candidates_and_skipped_files() {
    let Some(dir) = testdata("dcm_qa_ct/In/Philips/S21570") else { return };
    let cli = Cli::new();
    let dir = dir.to_str().unwrap();
    let run = cli.run(&["info", dir]);
    assert_eq!(run.code, 0, "{run}");
    let table = String::from_utf8(run.stdout).unwrap();
    for expected in ["STD BRAIN 5MM", "localizer", "secondary capture", "DICOMDIR", "* default: series 201"] {
        assert!(table.contains(expected), "{expected:?} missing from:\n{table}");
    }
    let run = cli.run(&["info", "--json", dir]);
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let candidates = doc["candidates"].as_array().unwrap();
    let default: Vec<&serde_json::Value> = candidates.iter().filter(|c| c["default"] == true).collect();
    assert_eq!(default.len(), 1);
    assert_eq!(default[0]["dims"], serde_json::json!([512, 512, 28]));
    assert_eq!(default[0]["slice_step_mm"]["median"].as_f64().map(|v| (v * 1000.0).round()), Some(5000.0));
    let skipped = doc["skipped"].as_array().unwrap();
    assert!(skipped.iter().any(|s| s["reason"] == "secondary capture" && s["count"] == 6), "{skipped:?}");
}

#[test]
fn the_mesh_command_reads_a_dicom_folder_and_says_which_series() {
    let Some(dir) = testdata("dcm_qa_ct/In/Philips/S21570") else { return };
    let cli = Cli::new();
    let run = cli.run(&[dir.to_str().unwrap(), "--iso", "300", "-o", "bone.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert!(
        run.stderr.contains("DICOM series 201") && run.stderr.contains("also there: series 100"),
        "{run}"
    );
    assert_watertight(&read_stl(&cli.path("bone.stl")));
    let run = cli.run(&[dir.to_str().unwrap(), "--series", "100", "--iso", "300", "-o", "loc.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("one slice position"), "{run}");
    let run = cli.run(&[dir.to_str().unwrap(), "--series", "77", "--iso", "300", "-o", "none.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("no series matches the choice 77") && run.stderr.contains("201"), "{run}");
    assert_eq!(cli.files(), vec!["bone.stl"]);
    // DICOM options on other input are an error, not ignored.
    write_raw_i16(&cli.path("x.raw"), &[0; 8]);
    let run = cli.run(&[
        "x.raw",
        "--dims",
        "2,2,2",
        "--dtype",
        "i16",
        "--spacing",
        "1,1,1",
        "--series",
        "2",
        "--iso",
        "0",
        "-o",
        "x.stl",
    ]);
    assert_eq!(run.code, 2, "{run}");
    assert!(run.stderr.contains("apply to DICOM input"), "{run}");
}

/// Centre of the enclosed volume of a closed mesh (signed tetrahedra from the origin).
fn centroid(mesh: &Mesh) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let mut volume = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
        let v =
            dot(a, [b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]]) / 6.0;
        volume += v;
        for i in 0..3 {
            sum[i] += v * (a[i] + b[i] + c[i]) / 4.0;
        }
    }
    sum.map(|s| s / volume)
}

/// Meshes a ball written as a DICOM series with these slice origins and axes; returns the
/// enclosed volume and its centre.
fn ball_series(name: &str, tilt_deg: f64, steps: &[f64]) -> (f64, [f64; 3]) {
    let cli = Cli::new();
    let dir = cli.path(name);
    let (centre, radius, n, spacing) = ([1.3, -2.1, 3.7], 20.0, 96u16, 0.8);
    let t = tilt_deg.to_radians();
    let (row, col) = ([1.0, 0.0, 0.0], [0.0, t.cos(), -t.sin()]);
    let half = f64::from(n) * spacing / 2.0;
    let mut z = centre[2] - 28.0;
    let mut origins = Vec::new();
    for k in 0.. {
        if z > centre[2] + 28.0 {
            break;
        }
        // The plane through (cx, cy, z), its pixel (n/2, n/2) there.
        origins.push([0, 1, 2].map(|i| [centre[0], centre[1], z][i] - half * row[i] - half * col[i]));
        z += steps[k % steps.len()];
    }
    write_ball_series(&dir, &origins, [row, col], n, spacing, centre, radius);
    let volume = read_default(&dir);
    let mesh = extract(&volume, &ExtractOptions::new().iso(0.0)).unwrap();
    assert_watertight(&mesh);
    let (_, enclosed) = area_and_volume(&mesh);
    (enclosed, centroid(&mesh))
}

#[test]
fn tilted_unevenly_spaced_ball_keeps_its_volume_and_centre() {
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 20.0f64.powi(3);
    let (tilted, c) = ball_series("tilted", 20.0, &[0.9, 1.4, 1.1, 0.7, 1.3]);
    let (straight, c0) = ball_series("straight", 0.0, &[1.0]);
    for (v, c) in [(tilted, c), (straight, c0)] {
        assert!((v / exact - 1.0).abs() < 5e-3, "volume {v} vs {exact}");
        let off = ((c[0] - 1.3).powi(2) + (c[1] + 2.1).powi(2) + (c[2] - 3.7).powi(2)).sqrt();
        assert!(off < 0.1, "centre {c:?} is {off} mm from the ball's");
    }
    assert!((tilted / straight - 1.0).abs() < 5e-3, "tilted {tilted} vs untilted {straight}");
}

#[test]
fn one_image_in_nine_encodings_decodes_identically_and_is_not_a_volume() {
    let Some(dir) = testdata("dcm_qa_ts/In") else { return };
    let mut decoded = Vec::new();
    for k in 1..=9 {
        let file = dir.join(format!("{k}.dcm"));
        let s = scan(&file);
        decoded.push((file, dicom::decode_all(&s.candidates[0]).unwrap()));
    }
    let syntaxes: std::collections::BTreeSet<String> =
        scan(&dir).candidates[0].transfer_syntaxes().iter().map(|t| t.to_string()).collect();
    assert!(syntaxes.len() >= 7, "{syntaxes:?}");
    for (file, samples) in &decoded[1..] {
        assert!(
            samples == &decoded[0].1,
            "{} decodes differently from {}",
            file.display(),
            decoded[0].0.display()
        );
    }
    let cli = Cli::new();
    let run = cli.run(&[dir.to_str().unwrap(), "--iso", "100", "-o", "x.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("holds no volume"), "{run}");
    assert!(cli.files().is_empty());
    let run = cli.run(&["info", "--stats", dir.to_str().unwrap()]);
    assert_eq!(run.code, 0, "{run}");
    let table = String::from_utf8(run.stdout).unwrap();
    assert!(table.contains("values") && table.contains("no candidate is a volume"), "{table}");
}

#[test]
fn wg04_lossless_encodings_decode_identical_to_the_reference() {
    let Some(root) = testdata("dicom-test-files/data/WG04") else { return };
    for image in ["CT1", "CT2", "MR1", "MR2", "MR3", "MR4"] {
        let reference =
            dicom::decode_all(&scan(&root.join(format!("REF/{image}_UNC"))).candidates[0]).unwrap();
        for encoding in ["J2KR", "JLSL", "JPLL", "RLE"] {
            let file = root.join(format!("{encoding}/{image}_{encoding}"));
            let samples = dicom::decode_all(&scan(&file).candidates[0]).unwrap();
            assert!(samples == reference, "{} differs from the uncompressed reference", file.display());
        }
        // Lossy encodings decode to the reference's size, or fail naming the syntax.
        for encoding in ["J2KI", "JLSN", "JPLY"] {
            let file = root.join(format!("{encoding}/{image}_{encoding}"));
            if !file.exists() {
                continue; // the collection has no lossy JPEG of the CT images
            }
            let s = scan(&file);
            let Some(c) = s.candidates.first() else { continue };
            match dicom::decode_all(c) {
                Ok(samples) => assert_eq!(samples.len(), reference.len()),
                Err(e) => {
                    let message = e.to_string();
                    assert!(
                        message.contains(&file.display().to_string())
                            && message.contains("1.2.840.10008.1.2.4."),
                        "{message}"
                    );
                }
            }
        }
    }
}

#[test]
fn info_marks_what_cannot_be_decoded() {
    let Some(file) = testdata("dicom-test-files/data/WG04/JPLY/MR1_JPLY") else { return };
    let cli = Cli::new();
    let run = cli.run(&["info", file.to_str().unwrap()]);
    assert_eq!(run.code, 0, "{run}");
    let table = String::from_utf8(run.stdout).unwrap();
    assert!(table.contains("JPEG Extended [cannot decode: 12-bit JPEG extended"), "{table}");
}

#[test]
fn dicom2nifti_tilted_series_is_meshed_on_the_true_grid() {
    let Some(dir) = testdata("dicom2nifti/tests/data/failing/gantrytilting") else { return };
    let positions = scan(&dir).candidates[0].positions();
    assert!((positions.tilt_deg - 14.0).abs() < 0.05, "tilt {}", positions.tilt_deg);
    check_true_grid(&dir, 4, -900.0);
}

#[test]
fn broken_series_from_dicom2nifti_get_the_right_outcome() {
    let Some(root) = testdata("dicom2nifti/tests/data/failing") else { return };
    let cli = Cli::new();
    let mesh = |dir: &str, extra: &[&str]| {
        let input = root.join(dir);
        let iso = if dir == "sliceorientation" { "100" } else { "-900" };
        let mut args = vec![input.to_str().unwrap(), "--iso", iso, "-o", "out.stl"];
        args.extend_from_slice(extra);
        let run = cli.run(&args);
        let _ = std::fs::remove_file(cli.path("out.stl"));
        run
    };
    // A missing slice: an error naming the slices around the gap, unless --allow-gaps.
    let run = mesh("sliceincrement", &[]);
    assert_eq!(run.code, 1, "{run}");
    assert!(
        run.stderr.contains("missing slice between") && run.stderr.contains("IM-0001-0009-0001.dcm"),
        "{run}"
    );
    assert!(run.stderr.contains("--allow-gaps"), "{run}");
    let run = mesh("sliceincrement", &["--allow-gaps"]);
    assert_eq!(run.code, 0, "{run}");
    // Tilt with a missing instance, in the same folder as series 3.
    let run = mesh("sliceincrement", &["--series", "3"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("missing slice"), "{run}");
    // Four images at one position are not a volume.
    let run = mesh("notavolume", &[]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("holds no volume"), "{run}");
    // A tilted stack is meshed on its true grid.
    let run = mesh("gantrytilting", &[]);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("gantry tilt 14.00 deg"), "{run}");
    // Two series of different orientation and spacing in one folder: the first is meshed.
    let run = mesh("sliceorientation", &[]);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("also there: series 501"), "{run}");
}

/// Physical value of sample `i` of `v`.
fn value(v: &Volume, i: usize) -> f64 {
    let stored = match v.samples() {
        Samples::U8(s) => f64::from(s[i]),
        Samples::I8(s) => f64::from(s[i]),
        Samples::U16(s) => f64::from(s[i]),
        Samples::I16(s) => f64::from(s[i]),
        Samples::U32(s) => f64::from(s[i]),
        Samples::I32(s) => f64::from(s[i]),
        Samples::F32(s) => f64::from(s[i]),
        Samples::F64(s) => s[i],
        _ => unreachable!(),
    };
    v.rescale().apply(stored)
}

/// Inverse of a 3x3 matrix given by its columns.
fn inverse(cols: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let [a, b, c] = cols;
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    };
    let (bc, ca, ab) = (cross(b, c), cross(c, a), cross(a, b));
    let det = dot(a, bc);
    // Rows of the inverse.
    [bc.map(|x| x / det), ca.map(|x| x / det), ab.map(|x| x / det)]
}

/// Every voxel of the DICOM volume, mapped to patient space, lands on a voxel of the
/// reference NIfTI (dcm2niix, RAS; our NIfTI reader converts to LPS) with the same value.
fn assert_matches_reference(dicom_dir: &Path, reference: &Path) {
    let ours = read_default(dicom_dir);
    let theirs = mcube::io::read_nifti(reference, &Default::default()).unwrap();
    let mcube::volume::Geometry::Affine { origin, axes } = theirs.geometry().clone() else {
        panic!("the reference is affine")
    };
    let inv = inverse(axes);
    let (d, e) = (ours.dims(), theirs.dims());
    assert_eq!(d[0] * d[1] * d[2], e[0] * e[1] * e[2], "sample counts differ: {d:?} vs {e:?}");
    let mut worst_offset: f64 = 0.0;
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                let p = ours.geometry().index_to_patient([x as f64, y as f64, z as f64]);
                let rel = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
                let q = inv.map(|row| dot(row, rel));
                let r = q.map(f64::round);
                worst_offset = worst_offset.max((0..3).map(|i| (q[i] - r[i]).abs()).fold(0.0, f64::max));
                let [i, j, k] = r.map(|v| v as usize);
                assert!(
                    i < e[0] && j < e[1] && k < e[2],
                    "voxel {x},{y},{z} maps outside the reference: {q:?}"
                );
                let (a, b) = (value(&ours, ours.index([x, y, z])), value(&theirs, theirs.index([i, j, k])));
                assert!((a - b).abs() <= 1e-3 * a.abs().max(1.0), "voxel {x},{y},{z}: {a} vs reference {b}");
            }
        }
    }
    // 0.01 voxel: dcm2niix's sform for dcm_qa_frag spaces slices 2.0001068 mm apart where
    // the positions in the files are 2.0000 mm apart (190.000 mm over 95 steps).
    assert!(worst_offset < 1e-2, "voxel centres are {worst_offset} voxels off the reference grid");
}

#[test]
fn enhanced_multiframe_matches_the_reference_nifti() {
    let Some(root) = testdata("dcm_qa_xa30") else { return };
    assert_matches_reference(&root.join("In"), &root.join("Ref/5_anat-T1w_acq-tfl.nii"));
}

#[test]
fn fragmented_jpeg_lossless_matches_the_reference_nifti() {
    let Some(root) = testdata("dcm_qa_frag") else { return };
    assert_matches_reference(&root.join("In"), &root.join("Ref/anat-T1w_acq-tfl_5001.nii"));
}

/// A small stack of 4x3 axial slices 1.5 mm apart whose stored values are `stored(x, y, k)`.
fn small_stack(dir: &Path, n: usize, edit: impl Fn(usize, &mut Slice)) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        let mut s = Slice::axial(k as f64 * 1.5);
        s.instance = k as i32 + 1;
        s.stored = (0..12).map(|i| (i * 10 + k * 100) as i32).collect();
        edit(k, &mut s);
        write_slice(&dir.join(format!("s{}", (k * 5) % n)), &s);
    }
}

fn values(v: &Volume) -> Vec<f64> {
    (0..v.samples().len()).map(|i| value(v, i)).collect()
}

#[test]
fn geometry_of_sagittal_coronal_and_oblique_series_maps_samples_to_their_positions() {
    // Stored values are a linear function of the patient position, so every sample must
    // sit where the geometry puts it, whatever the orientation and the file order.
    let f = |p: [f64; 3]| 2.0 * p[0] - 3.0 * p[1] + 5.0 * p[2];
    let (a, b) = (0.6f64, 0.8f64);
    let orientations: [(&str, [[f64; 3]; 2]); 4] = [
        ("axial", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
        ("sagittal", [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]),
        ("coronal", [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
        ("oblique", [[a, b, 0.0], [0.0, 0.0, -1.0]]),
    ];
    let cli = Cli::new();
    for (name, [row, col]) in orientations {
        let dir = cli.path(name);
        let normal = normal(row, col);
        std::fs::create_dir_all(&dir).unwrap();
        let (spacing, columns, rows) = ([0.5, 0.75], 5u16, 4u16);
        for k in 0..6 {
            let origin = [0, 1, 2].map(|i| [3.0, -4.0, 10.0][i] + 1.25 * k as f64 * normal[i]);
            let mut stored = Vec::new();
            for y in 0..rows {
                for x in 0..columns {
                    let p = [0, 1, 2].map(|i| {
                        origin[i] + f64::from(x) * spacing[1] * row[i] + f64::from(y) * spacing[0] * col[i]
                    });
                    stored.push((f(p) * 100.0).round() as i32);
                }
            }
            let s = Slice {
                position: origin,
                orientation: [row, col],
                pixel_spacing: spacing,
                rows,
                columns,
                stored,
                slope: 0.01,
                instance: 6 - k,
                ..Slice::axial(0.0)
            };
            write_slice(&dir.join(format!("f{}", (k * 5) % 6)), &s);
        }
        let v = read_default(&dir);
        assert_eq!(v.dims(), [5, 4, 6], "{name}");
        for z in 0..6 {
            for y in 0..4 {
                for x in 0..5 {
                    let p = v.geometry().index_to_patient([x as f64, y as f64, z as f64]);
                    let got = value(&v, v.index([x, y, z]));
                    assert!(
                        (got - f(p)).abs() < 0.01,
                        "{name} sample {x},{y},{z}: {got} where {p:?} gives {}",
                        f(p)
                    );
                }
            }
        }
    }
}

#[test]
fn monochrome1_is_inverted_and_rescale_applies_per_slice() {
    let cli = Cli::new();
    let (plain, inverted, rescaled) = (cli.path("plain"), cli.path("inverted"), cli.path("rescaled"));
    let unsigned12 = |_: usize, s: &mut Slice| {
        s.signed = false;
        s.bits_stored = 12;
    };
    small_stack(&plain, 4, unsigned12);
    small_stack(&inverted, 4, |k, s| {
        unsigned12(k, s);
        s.photometric = "MONOCHROME1";
        s.stored.iter_mut().for_each(|v| *v = 4095 - *v);
    });
    assert_eq!(values(&read_default(&plain)), values(&read_default(&inverted)));
    // Slice k stores (v + 100 k) / (k + 1) with slope k + 1 and intercept -100 k.
    small_stack(&rescaled, 4, |k, s| {
        s.slope = (k + 1) as f64;
        s.intercept = -100.0 * k as f64;
        s.stored.iter_mut().for_each(|v| *v = (*v + 100 * k as i32) / (k as i32 + 1));
    });
    let expected: Vec<f64> = (0..4)
        .flat_map(|k| {
            (0..12).map(move |i| ((i * 10 + k * 100 + 100 * k) / (k + 1) * (k + 1)) as f64 - 100.0 * k as f64)
        })
        .collect();
    let v = read_default(&rescaled);
    assert!(matches!(v.samples(), Samples::I16(_)), "integral rescale keeps i16");
    assert_eq!(values(&v), expected);
}

#[test]
fn padding_samples_become_the_smallest_real_value() {
    let cli = Cli::new();
    let dir = cli.path("padded");
    small_stack(&dir, 3, |_, s| {
        s.padding = Some(-2000);
        s.stored[0] = -2000;
        s.stored[11] = -2000;
        s.stored[5] = -1000;
    });
    let v = read_default(&dir);
    let vals = values(&v);
    assert!(!vals.contains(&-2000.0), "padding survived: {vals:?}");
    assert_eq!(vals[0], -1000.0);
    assert_eq!(v.value_range(), Some((-1000.0, 300.0)));
}

#[test]
fn repeated_positions_are_dropped_split_or_refused() {
    let cli = Cli::new();
    // An identical copy of a slice under another name is dropped.
    let same = cli.path("same");
    small_stack(&same, 3, |_, _| {});
    std::fs::copy(same.join("s0"), same.join("copy")).unwrap();
    assert_eq!(read_default(&same).dims(), [4, 3, 3]);
    // Different pixels at one position with nothing to tell them apart: an error.
    let different = cli.path("different");
    small_stack(&different, 3, |_, _| {});
    let mut s = Slice::axial(0.0);
    s.stored = vec![7; 12];
    s.instance = 9;
    write_slice(&different.join("other"), &s);
    let run = cli.run(&[different.to_str().unwrap(), "--iso", "50", "-o", "d.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("same position") && run.stderr.contains("different pixels"), "{run}");
    // Two acquisitions of the same positions: two candidates, the first by default.
    let two = cli.path("two");
    small_stack(&two, 3, |_, s| s.acquisition = Some(1));
    small_stack(&two.join("second"), 3, |_, s| {
        s.acquisition = Some(2);
        s.stored.iter_mut().for_each(|v| *v += 1);
    });
    let s = scan(&two);
    let parts: Vec<(String, Option<String>)> =
        s.candidates.iter().map(|c| (c.label.clone(), c.part.clone())).collect();
    assert_eq!(
        parts,
        vec![("3.1".into(), Some("acquisition 1".into())), ("3.2".into(), Some("acquisition 2".into()))]
    );
    let chosen = dicom::choose(&s, Some("3.2")).unwrap();
    let v = dicom::read_candidate(&s.candidates[chosen], false, &|_, _| {}).unwrap();
    assert_eq!(values(&v)[0], 1.0);
    assert_eq!(cli.files(), vec!["different", "same", "two"]);
}

#[test]
fn bad_dicom_input_fails_clearly_without_output() {
    let cli = Cli::new();
    let run_on = |input: &Path| {
        let run = cli.run(&[input.to_str().unwrap(), "--iso", "50", "-o", "out.stl"]);
        assert_eq!(run.code, 1, "{run}");
        assert!(!cli.path("out.stl").exists(), "{run}");
        assert_eq!(
            run.stderr.trim().lines().filter(|l| !l.contains("mcube: DICOM series")).count(),
            1,
            "{run}"
        );
        run.stderr
    };
    // A truncated slice: the error names the file.
    let truncated = cli.path("truncated");
    small_stack(&truncated, 3, |_, _| {});
    let bytes = std::fs::read(truncated.join("s1")).unwrap();
    std::fs::write(truncated.join("s1"), &bytes[..bytes.len() - 10]).unwrap();
    let err = run_on(&truncated);
    assert!(err.contains("s1"), "{err}");
    // A folder with no DICOM images: the error says what was found.
    let empty = cli.path("nothing");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "not an image").unwrap();
    let err = run_on(&empty);
    assert!(err.contains("its one file is not a DICOM image slice") && err.contains("1 not DICOM"), "{err}");
    // A file that claims to be DICOM but is not.
    let fake = cli.path("fake.dcm");
    let mut junk = vec![0u8; 128];
    junk.extend_from_slice(b"DICMjunkjunkjunk");
    std::fs::write(&fake, junk).unwrap();
    let err = run_on(&fake);
    assert!(err.contains("damaged DICOM header"), "{err}");
    // One series with slices of two sizes at the same orientation.
    let mixed = cli.path("mixed");
    small_stack(&mixed, 4, |_, _| {});
    let mut odd = Slice::axial(7.0);
    odd.columns = 5;
    odd.stored = vec![0; 15];
    odd.instance = 20;
    write_slice(&mixed.join("odd"), &odd);
    let err = run_on(&mixed);
    assert!(err.contains("mixes 4 slices of 4x3") && err.contains("--series 3.1 or --series 3.2"), "{err}");
}

#[test]
fn htj2k_lossless_decodes_to_the_encoded_samples() {
    // The shared data has no HTJ2K file; OpenJPH's encoder (Debian openjph-tools, which
    // scripts/setup installs) makes one from samples known here.
    let Ok(encoder) = which("ojph_compress") else {
        skip("ojph_compress is not installed (Debian package openjph-tools)");
        return;
    };
    let cli = Cli::new();
    let (columns, rows) = (40u16, 30u16);
    let stored: Vec<i32> = (0..rows as i32 * columns as i32).map(|i| (i * 37) % 4096).collect();
    let raw: Vec<u8> = stored.iter().flat_map(|&v| (v as u16).to_le_bytes()).collect();
    std::fs::write(cli.path("in.yuv"), raw).unwrap();
    let out = std::process::Command::new(encoder)
        .args(["-i", "in.yuv", "-o", "out.j2c", "-reversible", "true", "-num_comps", "1", "-signed", "false"])
        .args(["-bit_depth", "12", "-downsamp", "{1,1}", "-dims", &format!("{{{columns},{rows}}}")])
        .current_dir(cli.dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let codestream = std::fs::read(cli.path("out.j2c")).unwrap();
    let dir = cli.path("series");
    std::fs::create_dir_all(&dir).unwrap();
    for k in 0..2 {
        let s = Slice {
            rows,
            columns,
            stored: stored.clone(),
            signed: false,
            bits_stored: 12,
            intercept: -1024.0,
            instance: k + 1,
            ..Slice::axial(f64::from(k) * 2.0)
        };
        write_slice_encoded(
            &dir.join(format!("s{k}")),
            &s,
            Some(("1.2.840.10008.1.2.4.201", codestream.clone())),
        );
    }
    let v = read_default(&dir);
    let expected: Vec<f64> = stored.iter().chain(&stored).map(|&v| f64::from(v) - 1024.0).collect();
    assert_eq!(values(&v), expected);
    // Signed samples would come back wrong from the decoder: refused, naming the syntax.
    let signed = cli.path("signed");
    std::fs::create_dir_all(&signed).unwrap();
    for k in 0..2 {
        let s = Slice {
            rows,
            columns,
            stored: stored.clone(),
            instance: k + 1,
            ..Slice::axial(f64::from(k) * 2.0)
        };
        write_slice_encoded(
            &signed.join(format!("s{k}")),
            &s,
            Some(("1.2.840.10008.1.2.4.201", codestream.clone())),
        );
    }
    let run = cli.run(&[signed.to_str().unwrap(), "--iso", "0", "-o", "x.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("signed samples in High-Throughput JPEG 2000"), "{run}");
}

/// The path of `program` on PATH.
fn which(program: &str) -> Result<PathBuf, ()> {
    let path = std::env::var_os("PATH").ok_or(())?;
    std::env::split_paths(&path).map(|d| d.join(program)).find(|p| p.is_file()).ok_or(())
}

#[test]
fn dicom2nifti_series_in_five_encodings_match_their_ground_truth() {
    let Some(root) = testdata("dicom2nifti/tests/data/generic") else { return };
    for case in ["anatomical", "compressed_j2k", "compressed_jpeg", "compressed_jpegls", "compressed_rle"] {
        let dir = root.join(case);
        assert_matches_reference(&dir.join("001"), &dir.join("001_ground_truth.nii.gz"));
    }
}

#[test]
fn enhanced_frames_get_their_own_rescale() {
    // Philips enhanced MR: slope 4.2588... in every frame's Pixel Value Transformation
    // Sequence and none at the top level or in the shared groups.
    let Some(dir) = testdata("dicom2nifti/tests/data/philips_enhanced/anatomical/001") else { return };
    let v = read_default(&dir);
    assert_eq!(v.dims()[2], 8);
    assert!(matches!(v.samples(), Samples::F32(_)));
    let slope = 4.25885225885225;
    let vals = values(&v);
    assert!(
        vals.iter().all(|x| ((x / slope) - (x / slope).round()).abs() < 1e-3),
        "values are not multiples of the slope"
    );
    assert!(vals.iter().cloned().fold(0.0, f64::max) > 1000.0);
}
