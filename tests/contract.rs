//! The run contract (docs/reliability.md): each exit code from a real situation, a failed
//! check that `-q` cannot hide, output paths checked before any work, a report on every
//! outcome, nothing left by a signal or a closed pipe, and the guards against one slip.

use crate::util::*;
use serde_json::Value;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DIMS: &str = "24,24,24";

/// A ball in 24^3 int16 samples as `ball.raw`, and the flags that read it.
fn ball(cli: &Cli) -> Vec<&'static str> {
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([24, 24, 24]));
    vec!["ball.raw", "--dims", DIMS, "--dtype", "i16", "--spacing", "1,1,1"]
}

fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(extra).copied().collect()
}

fn report(cli: &Cli, name: &str) -> Value {
    serde_json::from_slice(&std::fs::read(cli.path(name)).unwrap()).unwrap()
}

/// The report of a failed run: its status, kind and stage, and a message.
fn assert_failed_report(cli: &Cli, name: &str, kind: &str, stage: &str) -> Value {
    let r = report(cli, name);
    assert_eq!(r["schema_version"], 4);
    assert_eq!(r["status"], "failed", "{r}");
    assert_eq!(r["error"]["kind"], kind, "{r}");
    assert_eq!(r["error"]["stage"], stage, "{r}");
    assert!(!r["error"]["message"].as_str().unwrap().is_empty());
    r
}

/// No temporary file is left in the folder.
fn no_part_files(cli: &Cli) {
    let parts: Vec<String> = cli.files().into_iter().filter(|f| f.ends_with(".part")).collect();
    assert!(parts.is_empty(), "left behind: {parts:?}");
}

/// One line on stderr, no Rust range syntax.
fn one_line(run: &Run) {
    assert_eq!(run.stderr.lines().count(), 1, "{run}");
    assert!(!run.stderr.contains("..="), "{run}");
}

#[test]
fn each_exit_code_comes_from_a_real_situation() {
    let cli = Cli::new();
    let b = ball(&cli);
    assert_eq!(cli.run(&with(&b, &["--iso", "0", "-o", "ok.stl"])).code, 0);
    std::fs::write(cli.path("junk.nii"), b"not a volume at all").unwrap();
    let input = cli.run(&["junk.nii", "--iso", "0", "-o", "junk.stl"]);
    assert_eq!(input.code, 1, "{input}");
    one_line(&input);
    let usage = cli.run(&with(&b, &["--iso", "0", "-o", "u.stl", "--series", "3"]));
    assert_eq!(usage.code, 2, "{usage}");
    let output = cli.run(&with(&b, &["--iso", "0", "-o", "missing/o.stl"]));
    assert_eq!(output.code, 4, "{output}");
    one_line(&output);
    let none = cli.run(&with(&b, &["--iso", "5000", "-o", "none.stl"]));
    assert_eq!(none.code, 5, "{none}");
    one_line(&none);
    assert!(none.stderr.contains("span -1000 to 1000"), "{none}");
    // An iso below every sample is no surface too; --allow-empty writes an empty mesh.
    assert_eq!(cli.run(&with(&b, &["--iso", "-2000", "-o", "low.stl"])).code, 5);
    let empty = cli.run(&with(&b, &["--iso", "-2000", "--allow-empty", "-o", "empty.stl"]));
    assert_eq!(empty.code, 0, "{empty}");
    assert_eq!(std::fs::metadata(cli.path("empty.stl")).unwrap().len(), 84, "an empty binary STL");
    assert!(!cli.path("junk.stl").exists() && !cli.path("none.stl").exists() && !cli.path("u.stl").exists());
    no_part_files(&cli);
}

/// Spacing of 1e-44 mm puts the vertices on a handful of subnormal f32 values: the check
/// finds coincident vertices and zero-area triangles, as it would on a broken mesh.
#[test]
fn a_failed_check_exits_3_even_under_quiet() {
    let cli = Cli::new();
    let b = ball(&cli);
    let tiny: Vec<&str> = b.iter().map(|&a| if a == "1,1,1" { "1e-44,1e-44,1e-44" } else { a }).collect();
    let quiet = cli.run(&with(&tiny, &["--iso", "0", "-q", "-o", "bad.stl", "--report", "bad.json"]));
    assert_eq!(quiet.code, 3, "{quiet}");
    one_line(&quiet);
    assert!(quiet.stderr.contains("failed its check") && quiet.stderr.contains("for inspection"), "{quiet}");
    assert!(cli.path("bad.stl").exists(), "without --strict the mesh is kept for inspection");
    let r = report(&cli, "bad.json");
    assert_eq!(r["status"], "check failed");
    assert_eq!(r["mesh"]["checks"]["passed"], false);
    // The summary line tells the verdict.
    let loud = cli.run(&with(&tiny, &["--iso", "0", "-o", "bad2.stl"]));
    assert_eq!(loud.code, 3);
    assert!(loud.stderr.contains("clean no") && loud.stderr.contains("check FAILED"), "{loud}");
    let strict = cli.run(&with(&tiny, &["--iso", "0", "-q", "--strict", "-o", "strict.stl"]));
    assert_eq!(strict.code, 3, "{strict}");
    assert!(!cli.path("strict.stl").exists());
    no_part_files(&cli);
}

/// A large input that is never read: every output-path error comes before it.
#[test]
fn output_paths_are_checked_before_the_input_is_read() {
    let cli = Cli::new();
    let missing =
        ["no-such-input.raw", "--dims", "512,512,512", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "0"];
    std::fs::create_dir(cli.path("folder")).unwrap();
    let cases: [(&[&str], i32, &str); 5] = [
        (&["-o", "missing/a.stl"], 4, "no such folder"),
        (&["-o", "folder"], 4, "is a folder"),
        (&["-o", "a.stl", "--report", "missing/r.json"], 4, "cannot write the report"),
        (&["-o", "x.stl", "--report", "x.stl"], 2, "both be written to x.stl"),
        (&["-o", "a.stl", "--report", "folder"], 4, "is a folder"),
    ];
    for (extra, code, needle) in cases {
        let started = Instant::now();
        let run = cli.run(&with(&missing, extra));
        assert!(started.elapsed() < Duration::from_secs(5), "{run}");
        assert_eq!(run.code, code, "{run}");
        one_line(&run);
        assert!(run.stderr.contains(needle) && !run.stderr.contains("no-such-input"), "{run}");
    }
    // With a usable report, the failure is reported before anything was opened.
    let run = cli.run(&with(&missing, &["-o", "missing/a.stl", "--report", "r.json"]));
    assert_eq!(run.code, 4);
    let r = assert_failed_report(&cli, "r.json", "output", "start");
    assert_eq!(r["input"]["format"], Value::Null);
    // The input itself is never the output.
    let b = ball(&cli);
    let before = std::fs::read(cli.path("ball.raw")).unwrap();
    let run = cli.run(&with(&b, &["--iso", "0", "-o", "ball.raw", "--format", "stl"]));
    assert_eq!(run.code, 2, "{run}");
    assert!(run.stderr.contains("is the input file"), "{run}");
    assert_eq!(std::fs::read(cli.path("ball.raw")).unwrap(), before);
    no_part_files(&cli);
}

#[test]
fn every_outcome_writes_its_report() {
    let cli = Cli::new();
    let b = ball(&cli);
    let none = cli.run(&with(&b, &["--iso", "5000", "-o", "n.stl", "--report", "n.json"]));
    assert_eq!(none.code, 5);
    let r = assert_failed_report(&cli, "n.json", "no surface", "extract");
    assert_eq!(r["volume"]["dims"], serde_json::json!([24, 24, 24]));
    assert_eq!(r["volume"]["value_range"], serde_json::json!([-1000.0, 1000.0]));
    assert_eq!(r["iso"], 5000.0);
    std::fs::write(cli.path("junk.nii"), b"not a volume").unwrap();
    assert_eq!(cli.run(&["junk.nii", "--iso", "1", "-o", "j.stl", "--report", "j.json"]).code, 1);
    assert_failed_report(&cli, "j.json", "input", "load");
    // --estimate puts the sizes in the report; --report - works with it.
    let est = cli.run(&with(&b, &["--iso", "0", "--estimate", "--report", "e.json"]));
    assert_eq!(est.code, 0, "{est}");
    let r = report(&cli, "e.json");
    assert_eq!(r["status"], "ok");
    assert_eq!(r["output"], Value::Null);
    assert_eq!(r["estimate"][0]["format"], "binary STL");
    assert_eq!(
        r["estimate"][0]["bytes"].as_u64().unwrap(),
        84 + 50 * r["mesh"]["triangles"].as_u64().unwrap()
    );
    let stream = cli.run(&with(&b, &["--iso", "0", "--estimate", "--report", "-"]));
    assert_eq!(stream.code, 0, "{stream}");
    let text = String::from_utf8(stream.stdout).unwrap();
    let json_start = text.find('{').unwrap();
    // The report comes first, then the estimate's lines.
    let r: Value =
        serde_json::Deserializer::from_str(&text[json_start..]).into_iter().next().unwrap().unwrap();
    assert!(r["estimate"].is_array());
    // A run that worked: both files, the report says ok.
    assert_eq!(cli.run(&with(&b, &["--iso", "0", "-o", "ok.stl", "--report", "ok.json"])).code, 0);
    assert_eq!(report(&cli, "ok.json")["status"], "ok");
    assert_eq!(report(&cli, "ok.json")["error"], Value::Null);
}

/// A large ASCII write, stopped by a signal: exit 128 + the signal, no mesh, no temporary
/// file, and a report that says so.
fn interrupted_by(signal: &str, code: i32) {
    let cli = Cli::new();
    let n = 64;
    let mut rng = Rng(11);
    let noise: Vec<i16> = (0..n * n * n).map(|_| (rng.next_u64() % 3) as i16).collect();
    write_raw_i16(&cli.path("noise.raw"), &noise);
    let mut child = Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(["noise.raw", "--dims", "64,64,64", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "1"])
        .args(["--ascii", "-o", "big.stl", "--report", "big.json", "-j", "1"])
        .current_dir(cli.dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the writer has put a few MB into its temporary file.
    let started = Instant::now();
    let writing = loop {
        let part = cli.files().into_iter().find(|f| f.ends_with(".part") && f.starts_with(".big.stl.mcube-"));
        let size = part.as_ref().and_then(|p| std::fs::metadata(cli.path(p)).ok()).map_or(0, |m| m.len());
        if size > 4 << 20 {
            break true;
        }
        if started.elapsed() > Duration::from_secs(60) || child.try_wait().unwrap().is_some() {
            break false;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(writing, "the write never got under way");
    let killed = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert_eq!(status.code(), Some(code), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(!cli.path("big.stl").exists());
    no_part_files(&cli);
    assert_failed_report(&cli, "big.json", "interrupted", "write");
}

#[test]
fn sigint_during_a_write_leaves_nothing() {
    interrupted_by("-INT", 130);
}

#[test]
fn sigterm_during_a_write_leaves_nothing() {
    interrupted_by("-TERM", 143);
}

#[test]
fn a_closed_pipe_exits_4_with_a_report() {
    let cli = Cli::new();
    let b = ball(&cli);
    let mut child = Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(with(&b, &["--iso", "0", "--ascii", "-o", "-", "--report", "p.json"]))
        .current_dir(cli.dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 10];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    // The pipe closes here, as `| head -c 10` closes it.
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert_eq!(status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("standard output closed after"), "{stderr}");
    assert_failed_report(&cli, "p.json", "output", "write");
}

#[test]
fn label_runs_refuse_too_many_labels_and_mesh_each_once() {
    let cli = Cli::new();
    // 64 labels in 4^3 blocks, and the same signed with negative values.
    let n = 16;
    let block = |i: usize| (i / 4) as i16;
    let labels: Vec<i16> =
        (0..n * n * n).map(|i| 1 + block(i % n) + 4 * block(i / n % n) + 16 * block(i / (n * n))).collect();
    write_raw_i16(&cli.path("labels.raw"), &labels);
    let signed: Vec<i16> = labels.iter().map(|v| v - 40).collect();
    write_raw_i16(&cli.path("signed.raw"), &signed);
    let raw = ["--dims", "16,16,16", "--dtype", "i16", "--spacing", "1,1,1", "--labels"];
    let many = cli.run(&with(&["labels.raw"], &with(&raw, &["--max-labels", "10", "-o", "out"])));
    assert_eq!(many.code, 1, "{many}");
    one_line(&many);
    assert!(many.stderr.contains("64 labels, more than the limit of 10"), "{many}");
    assert_eq!(many.stderr.matches("labels.raw").count(), 1, "the path once: {many}");
    assert!(!many.stderr.contains("intensity"), "{many}");
    assert!(!cli.path("out").exists(), "nothing written");
    let signed = cli.run(&with(&["signed.raw"], &with(&raw, &["--max-labels", "10", "-o", "out2"])));
    assert_eq!(signed.code, 1, "{signed}");
    assert!(signed.stderr.contains("looks like an intensity image"), "{signed}");
    let twice = cli.run(
        &["labels.raw", "--dims", "16,16,16", "--dtype", "i16", "--spacing", "1,1,1"]
            .into_iter()
            .chain(["--label", "1,1,1", "-o", "once", "--report", "once.json"])
            .collect::<Vec<_>>(),
    );
    assert_eq!(twice.code, 0, "{twice}");
    assert_eq!(report(&cli, "once.json")["labels"].as_array().unwrap().len(), 1);
    assert_eq!(std::fs::read_dir(cli.path("once")).unwrap().count(), 1);
}

#[test]
fn messages_are_one_line_with_plurals_right() {
    let cli = Cli::new();
    let b = ball(&cli);
    let ok = cli.run(&with(&b, &["--iso", "0", "-o", "one.stl"]));
    assert!(ok.stderr.contains(" 1 component, "), "{ok}");
    // A clap usage error is one line and a hint.
    for args in [
        &["ball.raw", "--isoo", "3"][..],
        &["--iso", "3"][..],
        &["ball.raw", "-q", "-v", "--iso", "0", "-o", "a.stl"][..],
    ] {
        let run = cli.run(args);
        assert_eq!(run.code, 2, "{run}");
        one_line(&run);
        assert!(run.stderr.contains("mcube --help"), "{run}");
        assert!(!run.stderr.contains("Usage:"), "{run}");
    }
    assert!(cli.run(&["ball.raw", "--isoo", "3"]).stderr.contains("'--iso'"));
}

#[test]
fn an_ambiguous_series_prefix_lists_the_series() {
    use crate::dicom_fixtures::{write_slice, Slice};
    let cli = Cli::new();
    for (series, uid) in [(3, "1.2.826.0.1.3680043.10.1041.31"), (4, "1.2.826.0.1.3680043.10.1041.32")] {
        for k in 0..3 {
            let s = Slice {
                series_uid: uid.into(),
                series_number: series,
                instance: k + 1,
                ..Slice::axial(f64::from(k) * 2.0)
            };
            write_slice(&cli.path(&format!("s{series}_{k}.dcm")), &s);
        }
    }
    let run = cli.run(&[".", "--series", "1.2.826.0.1.3680043.10.1041.3", "--iso", "0", "-o", "a.stl"]);
    assert_eq!(run.code, 1, "{run}");
    one_line(&run);
    assert!(run.stderr.contains("ambiguous: it matches 2 series"), "{run}");
    assert!(run.stderr.contains("1041.31") && run.stderr.contains("1041.32"), "{run}");
    let info = cli.run(&["info", ".", "-v"]);
    assert_eq!(info.code, 0, "{info}");
    let table = String::from_utf8(info.stdout).unwrap();
    assert!(table.contains("series instance UID") && table.contains("1041.31"), "{table}");
    assert!(table.contains("6 files, 2 candidate volumes"), "{table}");
}

#[test]
fn a_wildcard_says_what_it_matched() {
    let cli = Cli::new();
    std::fs::create_dir(cli.path("w")).unwrap();
    std::fs::write(cli.path("w/a.txt"), "a").unwrap();
    std::fs::write(cli.path("w/b.txt"), "b").unwrap();
    let run = cli.run(&["w/*.txt", "--iso", "1", "-o", "a.stl"]);
    assert_eq!(run.code, 1, "{run}");
    one_line(&run);
    assert!(run.stderr.contains("the pattern matches 2 other files: a.txt, b.txt"), "{run}");
    let run = cli.run(&["w/*.png", "--iso", "1", "-o", "a.stl"]);
    assert!(run.stderr.contains("the pattern matches no file"), "{run}");
}

/// A hollow ball (a shell with its cavity) and a small ball: --keep-largest 1 keeps one part,
/// its outer surface and its cavity wall, and says so; -v times every stage.
#[test]
fn kept_components_say_what_they_are_and_verbose_times_every_stage() {
    let cli = Cli::new();
    let n = 40;
    let values = sample([n, n, n], |[x, y, z]| {
        let d = |c: [f64; 3]| {
            ((x as f64 - c[0]).powi(2) + (y as f64 - c[1]).powi(2) + (z as f64 - c[2]).powi(2)).sqrt()
        };
        let shell = d([15.0, 20.0, 20.0]);
        let small = d([33.0, 20.0, 20.0]);
        if (shell > 5.0 && shell < 11.0) || small < 3.0 {
            100.0
        } else {
            0.0
        }
    });
    let samples: Vec<i16> = values.iter().map(|&v| v as i16).collect();
    write_raw_i16(&cli.path("parts.raw"), &samples);
    let args = ["parts.raw", "--dims", "40,40,40", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "50"];
    let run = cli.run(&with(&args, &["--keep-largest", "1", "--smooth", "3", "-v", "-o", "k.stl"]));
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("kept 2 of 3 (1 part: 1 outer surface and 1 cavity wall;"), "{run}");
    let times = run.stderr.lines().find(|l| l.contains("load ") && l.contains(" s, extract ")).unwrap();
    for stage in ["components", "smooth", "check", "write"] {
        assert!(times.contains(&format!("{stage} ")), "{times}");
    }
}

/// Binary output to a terminal is refused unless forced; `script` (util-linux) gives the run
/// a terminal as its standard output.
#[test]
fn binary_output_to_a_terminal_is_refused() {
    if Command::new("script").arg("--version").output().is_err() {
        skip("`script` (util-linux) is not installed, so no terminal can be given to the run");
        return;
    }
    let cli = Cli::new();
    let b = ball(&cli);
    let mcube = env!("CARGO_BIN_EXE_mcube");
    let line =
        |extra: &str| format!("{mcube} {} --iso 0 -o - {extra} > /dev/null 2>&1; echo rc=$?", b.join(" "));
    let in_terminal = |extra: &str| {
        let out = Command::new("script")
            .args(["-qec", &format!("{mcube} {} --iso 0 -o - {extra}; echo rc=$?", b.join(" ")), "/dev/null"])
            .current_dir(cli.dir.path())
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let refused = in_terminal("");
    assert!(
        refused.contains("would write binary STL to the terminal") && refused.contains("rc=2"),
        "{refused}"
    );
    assert!(in_terminal("--ascii").contains("rc=0"), "text goes to a terminal");
    assert!(in_terminal("--force").contains("rc=0"));
    // Redirected, it is not a terminal.
    let out = Command::new("sh").args(["-c", &line("")]).current_dir(cli.dir.path()).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("rc=0"));
}

#[test]
fn info_uses_the_same_exit_codes() {
    let cli = Cli::new();
    let missing = cli.run(&["info", "no-such-folder"]);
    assert_eq!(missing.code, 1, "{missing}");
    one_line(&missing);
    assert_eq!(missing.stderr.matches("no-such-folder").count(), 1, "the path once: {missing}");
    assert_eq!(cli.run(&["info"]).code, 2);
}
