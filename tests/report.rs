//! The JSON report (`--report`): its numbers agree with the mesh it describes, read back
//! independently, and with the input it came from.

use crate::util::*;
use mcube::mesh::{area_and_volume, Mesh};

fn read_ply(path: &std::path::Path) -> Mesh {
    crate::formats::read_ply_bytes(&std::fs::read(path).unwrap()).0
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

#[test]
fn report_numbers_match_the_written_mesh() {
    let cli = Cli::new();
    // Two balls of different size: two components.
    let dims = [40usize, 30, 24];
    let values: Vec<i16> = sample(dims, |[x, y, z]| {
        let d1 = ((x as f64 - 11.0).powi(2) + (y as f64 - 14.5).powi(2) + (z as f64 - 11.3).powi(2)).sqrt();
        let d2 = ((x as f64 - 29.0).powi(2) + (y as f64 - 15.2).powi(2) + (z as f64 - 12.1).powi(2)).sqrt();
        (1000.0 * ((8.0 - d1).max(5.0 - d2) / 1.5).tanh()).round()
    })
    .into_iter()
    .map(|v| v as i16)
    .collect();
    write_raw_i16(&cli.path("two.raw"), &values);
    let run = cli.run(&[
        "two.raw",
        "--dims",
        "40,30,24",
        "--dtype",
        "i16",
        "--spacing",
        "0.5,0.6,0.8",
        "--iso",
        "0",
        "--frame",
        "ras",
        "--center",
        "-o",
        "two.ply",
        "--report",
        "two.json",
    ]);
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("two.json")).unwrap()).unwrap();
    let mesh = read_ply(&cli.path("two.ply"));
    let (area, volume) = area_and_volume(&mesh);
    let m = &doc["mesh"];
    assert_eq!(m["triangles"].as_u64(), Some(mesh.triangle_count() as u64));
    assert_eq!(m["vertices"].as_u64(), Some(mesh.vertex_count() as u64));
    // The report measures the mesh before centring and RAS: a rigid motion, f32 rounding.
    assert!(close(m["area"].as_f64().unwrap(), area, 1e-6), "{} vs {area}", m["area"]);
    assert!(close(m["volume"].as_f64().unwrap(), volume, 1e-6), "{} vs {volume}", m["volume"]);
    assert_eq!(m["frame"], "RAS");
    let list = m["component_list"].as_array().unwrap();
    assert_eq!((m["components"].as_u64(), list.len()), (Some(2), 2));
    let sum: f64 = list.iter().map(|c| c["volume"].as_f64().unwrap()).sum();
    assert!(close(sum, m["volume"].as_f64().unwrap(), 1e-9));
    assert!(list[0]["volume"].as_f64() > list[1]["volume"].as_f64(), "largest first");
    assert!(list.iter().all(|c| c["genus"] == 0), "{list:?}");
    // The bounding box is that of the written vertices, centred at the origin.
    let bb = &m["bounding_box"];
    for k in 0..3 {
        let lo = mesh.positions.iter().map(|p| p[k]).fold(f32::MAX, f32::min);
        let hi = mesh.positions.iter().map(|p| p[k]).fold(f32::MIN, f32::max);
        assert_eq!(
            (bb["min"][k].as_f64(), bb["max"][k].as_f64()),
            (Some(f64::from(lo)), Some(f64::from(hi)))
        );
        assert!((lo + hi).abs() < 1e-4, "axis {k} not centred: {lo}..{hi}");
    }
    assert!(m["center_offset"].is_array());
    assert_eq!(m["checks"]["passed"], true);
    assert_eq!(m["checks"]["genus"], 0);
    assert_eq!(doc["output"]["bytes"].as_u64(), Some(std::fs::metadata(cli.path("two.ply")).unwrap().len()));
    assert_eq!(doc["output"]["format"], "binary PLY");
    assert_eq!(doc["volume"]["dims"], serde_json::json!([40, 30, 24]));
    assert_eq!(doc["input"]["format"], "raw");
    let names: Vec<&str> =
        doc["stages"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["load", "extract", "check", "write"]);
    // To standard output, and never together with the mesh there.
    // The same volume on a unit grid, for the standard-output cases.
    let unit = ["two.raw", "--dims", "40,30,24", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "0"];
    let with = |extra: &[&'static str]| -> Vec<&'static str> { unit.iter().chain(extra).copied().collect() };
    let run = cli.run(&with(&["-q", "-o", "x.obj", "--report", "-"]));
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(doc["output"]["format"], "OBJ");
    let run = cli.run(&with(&["-o", "-", "--report", "-"]));
    assert_eq!(run.code, 2, "{run}");
}

#[test]
fn report_carries_the_dicom_series_and_its_geometry() {
    let Some(dir) = testdata("dcm_qa_ct/In/GE") else { return };
    let cli = Cli::new();
    let run = cli.run(&[dir.to_str().unwrap(), "--iso", "300", "-o", "ge.stl", "--report", "ge.json"]);
    assert_eq!(run.code, 0, "{run}");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("ge.json")).unwrap()).unwrap();
    let d = &doc["input"]["dicom"];
    assert_eq!(
        (d["series"].as_str(), d["slices"].as_u64(), d["modality"].as_str()),
        (Some("2"), Some(28), Some("CT"))
    );
    assert!((d["tilt_deg"].as_f64().unwrap() - 18.5).abs() < 0.05);
    assert!((d["slice_step_mm"]["max"].as_f64().unwrap() - 7.0).abs() < 0.01);
    assert_eq!(doc["volume"]["geometry"], "per-slice");
    assert_eq!(doc["volume"]["sample_type"], "i16");
    assert_eq!(doc["mesh"]["checks"]["closed"], true);
}
