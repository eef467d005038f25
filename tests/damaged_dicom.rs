//! DICOM files that are damaged or old but readable, as scanners and archives write them:
//! bytes after the pixel data, no file meta header (ACR-NEMA style), a RescaleSlope of 0.
//! Each must load, mesh to the same bytes as its clean twin, and say what it met in one
//! warning; and the limits of the DICOM walk and parser are refused cleanly.

use crate::dicom_fixtures::*;
use crate::hostile::*;
use crate::util::*;

/// A four-slice series, clean, and the same with `damage` applied to every file; meshes
/// both at iso 100 and returns the damaged run (the meshes must be byte-identical).
fn mesh_beside_clean(edit: impl Fn(&mut Slice) + Copy, damage: impl Fn(Vec<u8>) -> Vec<u8>) -> Run {
    let cli = Cli::new();
    let clean = dicom_series(4, edit);
    let damaged: Vec<(String, Vec<u8>)> =
        clean.iter().map(|(n, b)| (n.replace("scan/", "damaged/"), damage(b.clone()))).collect();
    put(&cli, &clean);
    put(&cli, &damaged);
    let run = run_limited(&cli, &["scan", "--iso", "100", "-o", "clean.stl"]);
    assert_eq!(run.code, 0, "{run}");
    let run = run_limited(&cli, &["damaged", "--iso", "100", "-o", "damaged.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert_eq!(
        std::fs::read(cli.path("clean.stl")).unwrap(),
        std::fs::read(cli.path("damaged.stl")).unwrap()
    );
    run
}

fn appended(tail: &'static [u8]) -> impl Fn(Vec<u8>) -> Vec<u8> {
    move |mut b| {
        b.extend_from_slice(tail);
        b
    }
}

const TAIL_WARNING: &str =
    "4 of 4 files end with bytes after their pixel data that are not whole DICOM elements";

#[test]
fn bytes_after_the_pixel_data_load_with_one_warning() {
    // Zero padding, as a 1.5 T MR scanner wrote it.
    let run = mesh_beside_clean(|_| {}, appended(&[0; 8]));
    assert_eq!(run.stderr.matches(TAIL_WARNING).count(), 1, "{run}");
    // Half an element header.
    let run = mesh_beside_clean(|_| {}, appended(&[0x08, 0x00, 0x10]));
    assert!(run.stderr.contains(TAIL_WARNING), "{run}");
    // An element that declares 3.5 GB after the pixels (the dicom_file fuzzer's first find):
    // nothing after the pixel data is read, so nothing is allocated for it.
    const LYING: [u8; 16] = [0x09, 0x00, 0x10, 0x00, b'O', b'B', 0, 0, 0x00, 0x00, 0x00, 0xD5, 0, 0, 0, 0];
    let run = mesh_beside_clean(|_| {}, appended(&LYING));
    assert!(run.stderr.contains(TAIL_WARNING), "{run}");
    // Whole elements after the pixels (trailing padding, FFFC,FFFC) are no damage.
    const PADDING: [u8; 16] = [0xFC, 0xFF, 0xFC, 0xFF, b'O', b'B', 0, 0, 4, 0, 0, 0, 0, 0, 0, 0];
    let run = mesh_beside_clean(|_| {}, appended(&PADDING));
    assert!(!run.stderr.contains("warning"), "{run}");
}

/// The file without its preamble, "DICM" and meta group: the data set alone.
fn without_meta(b: Vec<u8>) -> Vec<u8> {
    assert_eq!(&b[128..132], b"DICM");
    let group_length = u32::from_le_bytes(b[140..144].try_into().unwrap()) as usize;
    b[144 + group_length..].to_vec()
}

#[test]
fn files_without_a_meta_header_load_with_the_syntax_inferred() {
    let run = mesh_beside_clean(|_| {}, without_meta);
    assert!(!run.stderr.contains("warning"), "{run}");
    let cli = Cli::new();
    put(&cli, &dicom_series(3, |_| {}).into_iter().map(|(n, b)| (n, without_meta(b))).collect::<Vec<_>>());
    let info = cli.run(&["info", "scan"]);
    assert_eq!(info.code, 0, "{info}");
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("Explicit VR Little Endian (inferred: no file meta header)"), "{text}");
}

#[test]
fn acr_nema_files_from_the_shared_data_are_read() {
    for name in ["vtk-data/Data/mr.001", "vtk-data/Data/prostate.img"] {
        let Some(path) = testdata(name) else {
            skip(&format!("{name} is not in the shared test data"));
            continue;
        };
        let cli = Cli::new();
        let info = cli.run(&["info", path.to_str().unwrap(), "--json"]);
        assert_eq!(info.code, 0, "{info}");
        let doc: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
        let syntax = &doc["candidates"][0]["transfer_syntaxes"][0];
        assert_eq!(syntax["uid"], "1.2.840.10008.1.2", "{doc}");
        assert_eq!(syntax["inferred"], true, "{doc}");
        assert_eq!(doc["candidates"][0]["dims"][0], if name.ends_with("001") { 256 } else { 512 }, "{doc}");
    }
}

#[test]
fn a_rescale_slope_of_zero_or_nan_reads_as_one_with_one_warning() {
    for (slope, shown) in [(0.0, "RescaleSlope 0"), (f64::NAN, "RescaleSlope NaN")] {
        let cli = Cli::new();
        put(&cli, &dicom_series(4, |s| s.slope = slope));
        let one = dicom_series(4, |_| {})
            .into_iter()
            .map(|(n, b)| (n.replace("scan/", "one/"), b))
            .collect::<Vec<_>>();
        put(&cli, &one);
        let run = run_limited(&cli, &["scan", "--iso", "100", "-o", "zero.stl"]);
        assert_eq!(run.code, 0, "{run}");
        assert_eq!(run.stderr.matches(shown).count(), 1, "{run}");
        assert!(run.stderr.contains("4 of 4 slices"), "{run}");
        let reference = run_limited(&cli, &["one", "--iso", "100", "-o", "one.stl"]);
        assert_eq!(reference.code, 0, "{reference}");
        assert_eq!(std::fs::read(cli.path("zero.stl")).unwrap(), std::fs::read(cli.path("one.stl")).unwrap());
    }
}

#[test]
fn deeply_nested_sequences_are_refused_by_info_too() {
    let cli = Cli::new();
    let files: Vec<(String, Vec<u8>)> = dicom_series(3, |_| {})
        .into_iter()
        .map(|(n, b)| (n, before_pixels(b, &nested_sequences(2000))))
        .collect();
    put(&cli, &files);
    let inputs = cli.files();
    let run = run_limited(&cli, &["info", "scan"]);
    assert_refused(&cli, &inputs, &run, "sequences nest more than 32 deep");
}

#[test]
fn a_folder_nested_past_path_max_is_named_not_counted_as_empty() {
    let cli = Cli::new();
    put(&cli, &dicom_series(3, |_| {}));
    // 40 folders of 120 characters: 4840 bytes, past Linux's PATH_MAX of 4096. Made with
    // relative steps (an absolute path that long cannot be created in one call).
    let name = "d".repeat(120);
    let made = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "cd scan && for i in $(seq 40); do mkdir {name} && cd {name} || exit 1; done; echo x > f.dcm"
        ))
        .current_dir(cli.dir.path())
        .status()
        .is_ok_and(|s| s.success());
    if !made {
        return skip("cannot make folders nested past PATH_MAX here");
    }
    let run = run_limited(&cli, &["scan", "--iso", "100", "-q", "-o", "out.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("name too long") || run.stderr.contains("too long"), "{run}");
    assert_eq!(run.stderr.lines().count(), 1, "{run}");
}
