//! The command is a thin shell over `pipeline::run`: for a matrix of options (every format,
//! normals, frames, centring, no capping, the mesh stages, the strict gate's refusal, an
//! estimate, standard output, label maps) the library, given the equivalent settings and
//! job, writes byte-identical files and an equal report (but for the command line and the
//! times).

use crate::cli::ball;
use crate::util::*;
use mcube::io::{Endian, Frame, RawOptions, SampleType};
use mcube::mesh::{SelectOptions, SmoothOptions, DEFAULT_PASS_BAND};
use mcube::pipeline::{
    run, Decimation, Job, LabelSelection, Outcome, Output, Prep, Settings, Silent, Target,
};
use serde_json::Value;
use std::sync::{Arc, Mutex};

const DIMS: [usize; 3] = [20, 18, 16];
const RAW: [&str; 6] = ["--dims", "20,18,16", "--dtype", "i16", "--spacing", "0.5,0.5,1"];

fn raw_settings(spacing_mm: [f64; 3]) -> Settings {
    let raw = RawOptions {
        dims: DIMS,
        sample_type: SampleType::I16,
        endian: Endian::Little,
        spacing_mm,
        header_bytes: 0,
    };
    Settings { raw: Some(raw), ..Settings::default() }
}

/// The report without what differs between two runs of the same job: the command line and
/// every time.
fn comparable(mut doc: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(map) => {
                map.retain(|k, _| k != "seconds" && k != "command_line");
                map.values_mut().for_each(strip);
            }
            Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut doc);
    doc
}

fn read_json(path: &std::path::Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// A writer whose bytes the test keeps.
#[derive(Clone, Default)]
struct Shared(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn the_command_and_the_library_write_the_same_files_and_reports() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball(DIMS));
    let smooth = SmoothOptions::taubin(5, DEFAULT_PASS_BAND);
    let stages = Prep {
        select: SelectOptions { keep_largest: Some(1), min_volume: None, drop_inner: true },
        smooth: Some(smooth),
        decimate: Some(Decimation { ratio: Some(0.5), target_triangles: None, max_error_mm: Some(0.2) }),
    };
    let base = raw_settings([0.5, 0.5, 1.0]);
    let cases: Vec<(&str, Vec<&str>, Settings)> = vec![
        ("a.stl", vec![], base.clone()),
        (
            "b.stl",
            vec!["--ascii", "--center"],
            Settings { format: mcube::io::stl::ASCII, center: true, ..base.clone() },
        ),
        (
            "c.ply",
            vec!["--normals"],
            Settings { format: mcube::io::ply::BINARY, normals: true, ..base.clone() },
        ),
        (
            "d.ply",
            vec!["--ascii", "--normals", "--frame", "ras", "--no-cap"],
            Settings {
                format: mcube::io::ply::ASCII,
                normals: true,
                frame: Frame::Ras,
                cap: false,
                ..base.clone()
            },
        ),
        (
            "e.obj",
            vec!["--normals", "--frame", "voxel"],
            Settings { format: mcube::io::obj::OBJ, normals: true, frame: Frame::Voxel, ..base.clone() },
        ),
        (
            "f.ply",
            vec![
                "--keep-largest",
                "1",
                "--drop-inner",
                "--smooth",
                "5",
                "--decimate",
                "0.5",
                "--max-error-mm",
                "0.2",
                "--normals",
            ],
            Settings { format: mcube::io::ply::BINARY, normals: true, prep: stages.clone(), ..base.clone() },
        ),
        (
            "g.obj",
            vec!["--preset", "print", "--center"],
            Settings {
                format: mcube::io::obj::OBJ,
                center: true,
                strict: true,
                prep: Prep {
                    smooth: Some(SmoothOptions::taubin(20, DEFAULT_PASS_BAND)),
                    decimate: Some(Decimation { max_error_mm: Some(0.1), ..Decimation::default() }),
                    ..stages.clone()
                },
                ..base.clone()
            },
        ),
    ];
    for (name, flags, settings) in &cases {
        let mut args = vec!["ball.raw"];
        args.extend_from_slice(&RAW);
        args.extend_from_slice(&["--iso", "0", "-o", name, "--report", "cli.json"]);
        args.extend_from_slice(flags);
        let command = cli.run(&args);
        assert_eq!(command.code, 0, "{command}");
        let ours = cli.path(&format!("lib-{name}"));
        let job =
            Job::new(cli.path("ball.raw"), Output::file(&ours)).report(Target::File(cli.path("lib.json")));
        let outcome = run(settings, job, &Silent).unwrap();
        let Outcome::Mesh(outcome) = outcome else { panic!("{name}: not a mesh outcome") };
        assert!(outcome.refused.is_none() && outcome.summary.defects.is_empty(), "{name}");
        assert_eq!(
            std::fs::read(&ours).unwrap(),
            std::fs::read(cli.path(name)).unwrap(),
            "{name}: the meshes differ"
        );
        let (a, mut b) =
            (comparable(read_json(&cli.path("cli.json"))), comparable(read_json(&cli.path("lib.json"))));
        // The library was given another output path.
        b["output"]["path"] = a["output"]["path"].clone();
        b["input"]["path"] = a["input"]["path"].clone();
        assert_eq!(a, b, "{name}: the reports differ");
        assert!(a["mesh"]["triangles"].as_u64().unwrap() > 100, "{name}");
    }

    // Standard output: the same bytes as the file.
    let mut args = vec!["ball.raw"];
    args.extend_from_slice(&RAW);
    args.extend_from_slice(&["--iso", "0", "--format", "ply", "-o", "-"]);
    let command = cli.run(&args);
    assert_eq!(command.code, 0, "{command}");
    let stream = Shared::default();
    let settings = Settings { format: mcube::io::ply::BINARY, ..base.clone() };
    run(&settings, Job::new(cli.path("ball.raw"), Output::Stream(Box::new(stream.clone()))), &Silent)
        .unwrap();
    assert_eq!(command.stdout, *stream.0.lock().unwrap());

    // The estimate: the command prints the sizes the library returns.
    let mut args = vec!["ball.raw"];
    args.extend_from_slice(&RAW);
    args.extend_from_slice(&["--iso", "0", "--estimate", "--normals", "--format", "obj"]);
    let command = cli.run(&args);
    assert_eq!(command.code, 0, "{command}");
    let settings = Settings { format: mcube::io::obj::OBJ, normals: true, ..base.clone() };
    let Outcome::Mesh(outcome) =
        run(&settings, Job::new(cli.path("ball.raw"), Output::Estimate), &Silent).unwrap()
    else {
        panic!("not a mesh outcome")
    };
    let printed = String::from_utf8(command.stdout.clone()).unwrap();
    let estimate = outcome.estimate.expect("an estimate");
    // The counts, a line per format, and the peak memory.
    assert_eq!(printed.lines().count(), 2 + estimate.sizes.len(), "{printed}");
    for e in &estimate.sizes {
        assert!(printed.contains(&format!("{} bytes", e.bytes)), "{} missing from {printed}", e.bytes);
    }
    // The peak is measured in the process that runs (here the command's, not the test's).
    assert!(printed.lines().last().unwrap().starts_with("peak memory about "), "{printed}");
    // Normals from the field stream too: both peaks are estimated.
    assert!(estimate.peak.in_memory > 0 && estimate.peak.streamed.is_some(), "{:?}", estimate.peak);

    // The strict gate's refusal: f32 positions collapse; no file either way, equal reports.
    let mut args = vec!["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "1e-44,1e-44,1e-44"];
    args.extend_from_slice(&["--iso", "0", "--strict", "-o", "huge.stl", "--report", "cli.json"]);
    let command = cli.run(&args);
    assert_eq!(command.code, 3, "{command}");
    let settings = Settings { strict: true, ..raw_settings([1e-44; 3]) };
    let job = Job::new(cli.path("ball.raw"), Output::file(cli.path("lib-huge.stl")))
        .report(Target::File(cli.path("lib.json")));
    let Outcome::Mesh(outcome) = run(&settings, job, &Silent).unwrap() else { panic!("not a mesh outcome") };
    let refusal = outcome.refused.expect("refused by the strict gate");
    assert_eq!(refusal.after, "extraction");
    assert!(refusal.defects.iter().any(|d| d.contains("zero-area triangles")), "{refusal:?}");
    assert!(!cli.path("huge.stl").exists() && !cli.path("lib-huge.stl").exists());
    let (a, mut b) =
        (comparable(read_json(&cli.path("cli.json"))), comparable(read_json(&cli.path("lib.json"))));
    b["output"]["path"] = a["output"]["path"].clone();
    b["input"]["path"] = a["input"]["path"].clone();
    assert_eq!(a, b, "the refusal reports differ");
}

#[test]
fn label_runs_go_through_the_same_door() {
    let cli = Cli::new();
    // Three labels: two boxes side by side (sharing a face) and a ball.
    let dims = [24, 20, 18];
    let labels = sample(dims, |[x, y, z]| {
        let ball = ((x as f64 - 17.0).powi(2) + (y as f64 - 10.0).powi(2) + (z as f64 - 9.0).powi(2)).sqrt();
        if ball < 4.5 {
            9.0
        } else if (2..7).contains(&x) && (3..15).contains(&y) && (3..14).contains(&z) {
            1.0
        } else if (7..11).contains(&x) && (3..15).contains(&y) && (3..14).contains(&z) {
            4.0
        } else {
            0.0
        }
    });
    std::fs::write(cli.path("labels.raw"), labels.iter().map(|&v| v as u8).collect::<Vec<u8>>()).unwrap();
    std::fs::write(cli.path("names.txt"), "1 left box\n4 right box\n9 ball\n").unwrap();
    let mut args = vec!["labels.raw", "--dims", "24,20,18", "--dtype", "u8", "--spacing", "0.7,0.8,1.1"];
    args.extend_from_slice(&["--labels", "--label-names", "names.txt", "--smooth", "3", "--normals"]);
    args.extend_from_slice(&["--format", "ply", "-o", "cli", "--report", "cli.json"]);
    let command = cli.run(&args);
    assert_eq!(command.code, 0, "{command}");
    let settings = Settings {
        raw: Some(RawOptions {
            dims,
            sample_type: SampleType::U8,
            endian: Endian::Little,
            spacing_mm: [0.7, 0.8, 1.1],
            header_bytes: 0,
        }),
        format: mcube::io::ply::BINARY,
        normals: true,
        prep: Prep { smooth: Some(SmoothOptions::taubin(3, DEFAULT_PASS_BAND)), ..Prep::default() },
        labels: Some(LabelSelection { names_file: Some(cli.path("names.txt")), ..LabelSelection::default() }),
        ..Settings::default()
    };
    let job = Job::new(cli.path("labels.raw"), Output::Folder(cli.path("lib")))
        .report(Target::File(cli.path("lib.json")));
    let Outcome::Labels(summary) = run(&settings, job, &Silent).unwrap() else {
        panic!("not a label outcome")
    };
    assert_eq!(summary.labels.len(), 3);
    assert!(summary.refused.is_empty());
    for file in ["left_box.ply", "right_box.ply", "ball.ply"] {
        let (a, b) = (std::fs::read(cli.path("cli").join(file)), std::fs::read(cli.path("lib").join(file)));
        assert_eq!(a.unwrap(), b.unwrap(), "{file} differs");
    }
    let (a, mut b) =
        (comparable(read_json(&cli.path("cli.json"))), comparable(read_json(&cli.path("lib.json"))));
    b["input"]["path"] = a["input"]["path"].clone();
    b["output"]["path"] = a["output"]["path"].clone();
    for (k, label) in b["labels"].as_array_mut().unwrap().iter_mut().enumerate() {
        label["path"] = a["labels"][k]["path"].clone();
    }
    assert_eq!(a, b, "the label reports differ");
    // A folder output without labels, and a label run into a file, are refused.
    let job = Job::new(cli.path("labels.raw"), Output::Folder(cli.path("x")));
    let without = Settings { labels: None, ..settings.clone() };
    assert!(matches!(run(&without, job, &Silent), Err(mcube::pipeline::Error::OutputKind { labels: false })));
    // A label run into a file of a format that keeps no parts is refused; into one that
    // does, the file holds every label's mesh, as in the folder.
    let stl = Settings { format: mcube::io::stl::BINARY, ..settings.clone() };
    let job = Job::new(cli.path("labels.raw"), Output::file(cli.path("x.stl")));
    assert!(matches!(run(&stl, job, &Silent), Err(mcube::pipeline::Error::OutputKind { labels: true })));
    assert!(!cli.path("x.stl").exists());
    let job = Job::new(cli.path("labels.raw"), Output::file(cli.path("x.ply")));
    let Outcome::Labels(summary) = run(&settings, job, &Silent).unwrap() else {
        panic!("not a label outcome")
    };
    let whole = std::fs::read(cli.path("x.ply")).unwrap();
    assert_eq!(summary.file_bytes, Some(whole.len() as u64));
    let header = |b: &[u8]| b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let records: usize = ["left_box.ply", "right_box.ply", "ball.ply"]
        .iter()
        .map(|f| std::fs::read(cli.path("lib").join(f)).unwrap())
        .map(|b| b.len() - header(&b))
        .sum();
    // The parts' records (positions, normals, faces) and a colour of 4 bytes a vertex,
    // under one header.
    let vertices: usize = summary.labels.iter().map(|l| l.summary.vertex_count).sum();
    assert_eq!(whole.len(), header(&whole) + records + 4 * vertices);
}
