//! The `mcube` command end to end: success paths, exit codes, and bad input that must
//! fail with one clear line, exit code 1 and no file left behind.

use crate::util::*;

pub fn ball(dims: [usize; 3]) -> Vec<i16> {
    let c = dims.map(|d| (d as f64 - 1.0) / 2.0);
    let r = dims.iter().copied().min().unwrap() as f64 / 3.0;
    sample(dims, |p| {
        let d = (0..3).map(|a| (p[a] as f64 - c[a]).powi(2)).sum::<f64>().sqrt();
        (1000.0 * ((r - d) / 1.5).tanh()).round()
    })
    .into_iter()
    .map(|v| v as i16)
    .collect()
}

/// `mcube INPUT` with a raw layout, an iso value and an output.
fn raw_command<'a>(
    input: &'a str,
    dims: &'a str,
    dtype: &'a str,
    spacing: &'a str,
    iso: &'a str,
    out: &'a str,
) -> Vec<&'a str> {
    vec![input, "--dims", dims, "--dtype", dtype, "--spacing", spacing, "--iso", iso, "-o", out]
}

/// The layout of the `ball([20, 18, 16])` test volume.
fn raw_args<'a>(input: &'a str, out: &'a str) -> Vec<&'a str> {
    raw_command(input, "20,18,16", "i16", "0.5,0.5,1", "0", out)
}

#[track_caller]
fn assert_fails_cleanly(cli: &Cli, run: &Run, code: i32, needle: &str) {
    assert_eq!(run.code, code, "{run}");
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line of error:\n{run}");
    assert!(lines[0].starts_with("mcube: "), "{run}");
    assert!(run.stderr.contains(needle), "expected {needle:?} in:\n{run}");
    assert!(
        !cli.files().iter().any(|f| f.ends_with(".stl") || f.ends_with(".part")),
        "files left: {:?}",
        cli.files()
    );
}

#[test]
fn raw_volume_to_stl() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let run = cli.run(&raw_args("ball.raw", "ball.stl"));
    assert_eq!(run.code, 0, "{run}");
    assert!(
        run.stderr.contains("closed yes, manifold yes, oriented yes, clean yes, 1 component, check passed"),
        "{run}"
    );
    let mesh = read_stl(&cli.path("ball.stl"));
    let r = assert_watertight(&mesh);
    assert_eq!(r.genus(), 0);
    let header = std::fs::read(cli.path("ball.stl")).unwrap();
    assert!(String::from_utf8_lossy(&header[..80]).contains("SPACE=LPS"));
    assert_eq!(cli.files(), ["ball.raw", "ball.stl"]);
}

#[test]
fn stdout_output_equals_file_output_and_frames_differ_as_stated() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let file = cli.run(&raw_args("ball.raw", "ball.stl"));
    assert_eq!(file.code, 0, "{file}");
    let mut args = raw_args("ball.raw", "-");
    args.push("--quiet");
    let stream = cli.run(&args);
    assert_eq!(stream.code, 0, "{stream}");
    assert!(stream.stderr.is_empty(), "{stream}");
    assert_eq!(stream.stdout, std::fs::read(cli.path("ball.stl")).unwrap());

    let mut ras = raw_args("ball.raw", "ras.stl");
    ras.extend(["--frame", "ras"]);
    assert_eq!(cli.run(&ras).code, 0);
    let (lps, ras) = (read_stl(&cli.path("ball.stl")), read_stl(&cli.path("ras.stl")));
    assert_eq!(lps.triangles, ras.triangles);
    for (p, q) in lps.positions.iter().zip(&ras.positions) {
        assert_eq!([-p[0], -p[1], p[2]], *q);
    }
}

#[test]
fn threads_do_not_change_the_output() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([30, 28, 40]));
    let mut outputs = Vec::new();
    for threads in ["1", "2", "8"] {
        let out = format!("t{threads}.stl");
        let mut args = raw_command("ball.raw", "30,28,40", "i16", "1,1,1", "0", &out);
        args.extend(["--threads", threads]);
        let run = cli.run(&args);
        assert_eq!(run.code, 0, "{run}");
        outputs.push(std::fs::read(cli.path(&out)).unwrap());
    }
    assert!(outputs[0] == outputs[1] && outputs[1] == outputs[2]);
}

#[test]
fn nifti_input_is_detected() {
    let Some(path) = testdata("nibabel/standard.nii.gz") else { return };
    let cli = Cli::new();
    let run = cli.run(&[path.to_str().unwrap(), "--iso", "0.5", "-o", "std.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert_watertight(&read_stl(&cli.path("std.stl")));
}

#[test]
fn usage_errors_exit_2() {
    let cli = Cli::new();
    assert_eq!(cli.run(&["x.nii"]).code, 2);
    assert_eq!(cli.run(&["x.nii", "--iso", "1"]).code, 2);
    let run = cli.run(&["x.raw", "--dims", "4,4,4", "--iso", "1", "-o", "y.stl"]);
    assert_fails_cleanly(&cli, &run, 2, "missing --dtype, --spacing");
    std::fs::write(cli.path("x.raw"), [0u8; 64]).unwrap();
    let raw = |dims: &str, spacing: &str| cli.run(&raw_command("x.raw", dims, "u8", spacing, "1", "y.stl"));
    for (dims, spacing) in [("4,4", "1,1,1"), ("4,4,4", "1,0,1"), ("4,4,4", "1,nan,1"), ("1,4,4", "1,1,1")] {
        let run = raw(dims, spacing);
        assert_eq!(run.code, 2, "{run}");
    }
}

#[test]
fn missing_and_unknown_inputs_fail_cleanly() {
    let cli = Cli::new();
    let run = cli.run(&["nope.nii", "--iso", "1", "-o", "out.stl"]);
    assert_fails_cleanly(&cli, &run, 1, "cannot open nope.nii");
    std::fs::write(cli.path("notes.txt"), "not a volume at all").unwrap();
    let run = cli.run(&["notes.txt", "--iso", "1", "-o", "out.stl"]);
    assert_fails_cleanly(&cli, &run, 1, "NRRD (.nrrd, .nhdr), MetaImage (.mha, .mhd), multi-page TIFF");
    // A folder is read as a DICOM series; this one holds none.
    let run = cli.run(&[".", "--iso", "1", "-o", "out.stl"]);
    assert_fails_cleanly(&cli, &run, 1, "its one file is not a DICOM image slice (skipped: 1 not DICOM)");
}

#[test]
fn wrong_raw_size_says_what_fits() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let run = cli.run(&raw_command("ball.raw", "20,18,15", "i16", "1,1,1", "0", "b.stl"));
    assert_fails_cleanly(&cli, &run, 1, "the size fits --dims 20,18,16");
    let run = cli.run(&raw_command("ball.raw", "20,18,16", "i32", "1,1,1", "0", "b.stl"));
    assert_fails_cleanly(&cli, &run, 1, "need 23040");
}

#[test]
fn iso_outside_the_data_prints_the_range() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let mut args = raw_args("ball.raw", "b.stl");
    args[8] = "5000";
    let run = cli.run(&args);
    assert_fails_cleanly(
        &cli,
        &run,
        5,
        "values span -1000 to 995; choose an iso from -1000 up to (not including) 995",
    );
    // With --allow-empty an iso above the data is an empty mesh, not a failure.
    args.push("--allow-empty");
    let run = cli.run(&args);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("0 triangles"), "{run}");
    assert_eq!(std::fs::metadata(cli.path("b.stl")).unwrap().len(), 84);
    std::fs::remove_file(cli.path("b.stl")).unwrap();
    // Below every sample is no surface too (all would be inside), and --allow-empty
    // accepts it the same way.
    args[8] = "-5000";
    let run = cli.run(&args);
    assert_eq!(run.code, 0, "{run}");
    assert_eq!(std::fs::metadata(cli.path("b.stl")).unwrap().len(), 84);
    std::fs::remove_file(cli.path("b.stl")).unwrap();
    args.pop();
    let run = cli.run(&args);
    assert_fails_cleanly(&cli, &run, 5, "no surface at iso -5000");
    let flat = cli.path("flat.raw");
    write_raw_i16(&flat, &[7; 20 * 18 * 16]);
    let run = cli.run(&raw_args("flat.raw", "b.stl"));
    assert_fails_cleanly(&cli, &run, 5, "every sample is 7");
}

#[test]
fn unwritable_output_fails_cleanly() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let run = cli.run(&raw_args("ball.raw", "no/such/dir/b.stl"));
    assert_fails_cleanly(&cli, &run, 4, "cannot create a file in no/such/dir");
    std::fs::create_dir(cli.path("taken.stl")).unwrap();
    let run = cli.run(&raw_args("ball.raw", "taken.stl"));
    assert_eq!(run.code, 4, "{run}");
    assert!(run.stderr.contains("taken.stl is a folder"), "{run}");
    assert!(!cli.files().iter().any(|f| f.ends_with(".part")), "{:?}", cli.files());
}

/// A NIfTI header copied from a real file, then damaged.
fn nifti_bytes() -> Option<Vec<u8>> {
    let path = testdata("nibabel/anatomical.nii")?;
    Some(std::fs::read(path).unwrap())
}

/// A copy of a big-endian NIfTI header with every spatial dimension set to `n`.
fn with_dims(good: &[u8], n: i16) -> Vec<u8> {
    let mut bytes = good.to_vec();
    for k in 0..3 {
        bytes[42 + 2 * k..44 + 2 * k].copy_from_slice(&n.to_be_bytes());
    }
    bytes
}

#[test]
fn truncated_and_lying_nifti_files_fail_cleanly() {
    let Some(good) = nifti_bytes() else { return };
    let cli = Cli::new();
    let fails = |name: &str, bytes: &[u8], needle: &str| {
        std::fs::write(cli.path(name), bytes).unwrap();
        let run = cli.run(&[name, "--iso", "100", "-o", "out.stl"]);
        assert_fails_cleanly(&cli, &run, 1, needle);
    };
    fails("short.nii", &good[..good.len() - 100], "is truncated");
    // 30000^3 int16 (54 TB) declared by a 68 kB file: an uncompressed file could be
    // streamed at any size, so what refuses it is its length.
    fails("huge.nii", &with_dims(&good, 30000), "the header declares 54000000000000");
    // 1000^3 int16 (2 GB) declared, 68 kB present: rejected before allocating.
    fails("big.nii", &with_dims(&good, 1000), "is truncated");

    // A gzip stream that ends early.
    let mut gz = Vec::new();
    {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(&mut gz, flate2::Compression::fast());
        enc.write_all(&good[..good.len() / 2]).unwrap();
        enc.finish().unwrap();
    }
    fails("half.nii.gz", &gz, "is truncated");

    // The sform's x axis (srow_x[0], a big-endian f32 at byte 280) zero, or NaN.
    let mut flat = good.clone();
    flat[280..284].copy_from_slice(&0f32.to_be_bytes());
    fails("flat.nii", &flat, "spacing");
    let mut nan = good;
    nan[280..284].copy_from_slice(&f32::NAN.to_be_bytes());
    fails("nan.nii", &nan, "not finite");
}

#[test]
fn man_page_is_up_to_date() {
    let cli = Cli::new();
    let run = cli.run(&["generate", "man"]);
    assert_eq!(run.code, 0, "{run}");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("man/mcube.1");
    if std::env::var_os("MCUBE_BLESS").is_some() {
        std::fs::write(&path, &run.stdout).unwrap();
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(committed == run.stdout, "man/mcube.1 is out of date: run `MCUBE_BLESS=1 cargo test man_page`");
    let completions = cli.run(&["generate", "completions", "--shell", "bash"]);
    assert_eq!(completions.code, 0, "{completions}");
    assert!(String::from_utf8_lossy(&completions.stdout).contains("--iso"));
}

#[test]
fn four_d_input_warns_which_volume_it_meshes() {
    let Some(path) = testdata("nibabel/example4d.nii.gz") else { return };
    let cli = Cli::new();
    let run = cli.run(&[path.to_str().unwrap(), "--iso", "500", "-o", "f.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("warning:") && run.stderr.contains("2 volumes"), "{run}");
    let quiet = cli.run(&[path.to_str().unwrap(), "--iso", "500", "-q", "--frame-index", "1", "-o", "g.stl"]);
    assert_eq!(quiet.code, 0, "{quiet}");
    assert!(quiet.stderr.is_empty(), "{quiet}");
}

/// `-o` through a symbolic link writes the link's target and keeps the link; `-o` to a
/// named pipe (like /dev/null or /dev/stdout) writes into it instead of replacing it with
/// a regular file.
#[test]
fn links_and_special_files_are_written_through() {
    use std::os::unix::fs::FileTypeExt;
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    std::fs::create_dir(cli.path("real")).unwrap();
    std::os::unix::fs::symlink("real/mesh.stl", cli.path("link.stl")).unwrap();
    let run = cli.run(&raw_args("ball.raw", "link.stl"));
    assert_eq!(run.code, 0, "{run}");
    assert!(std::fs::symlink_metadata(cli.path("link.stl")).unwrap().file_type().is_symlink());
    let expected = std::fs::read(cli.path("real/mesh.stl")).unwrap();
    assert!(expected.len() > 84);

    let fifo = cli.path("pipe.stl");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if !made.is_ok_and(|s| s.success()) {
        skip("the FIFO case: mkfifo is not available");
        return;
    }
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let run = cli.run(&raw_args("ball.raw", "pipe.stl"));
    assert_eq!(run.code, 0, "{run}");
    assert_eq!(reader.join().unwrap(), expected);
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}

/// A failed report write and an unreadable names file say their step once, on one line.
#[test]
fn wrapped_errors_name_their_step_once() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &ball([20, 18, 16]));
    let mut args = raw_args("ball.raw", "a.stl");
    args.extend_from_slice(&["--report", "no/such/r.json"]);
    let run = cli.run(&args);
    assert_eq!(run.code, 4, "{run}");
    assert_eq!(run.stderr.lines().count(), 1, "{run}");
    assert_eq!(run.stderr.matches("cannot write the report").count(), 1, "{run}");
    assert!(run.stderr.contains("no/such"), "{run}");
    std::fs::write(cli.path("names.txt"), "x y\n").unwrap();
    let labels = ["ball.raw", "--dims", "20,18,16", "--dtype", "i16", "--spacing", "1,1,1", "--labels"];
    let mut args = labels.to_vec();
    args.extend_from_slice(&["--label-names", "names.txt", "-o", "out"]);
    let run = cli.run(&args);
    assert_eq!(run.code, 1, "{run}");
    assert_eq!(run.stderr.matches("cannot read the label names").count(), 1, "{run}");
    assert!(run.stderr.contains("names.txt, line 1"), "{run}");
}
