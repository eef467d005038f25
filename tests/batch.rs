//! `mcube batch`: jobs found in generated patient folders, names, the results file,
//! resuming (after a kill -9 too), manifests, shards and Slurm's variables, and outputs
//! that do not depend on --jobs or --threads.

use crate::patients::{write_series, write_tree, TreeSpec};
use crate::util::*;
use serde_json::Value;
use std::path::Path;

/// The results lines of `out` (every results file), as JSON.
fn results(dir: &Path) -> Vec<Value> {
    let mut lines = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("mcube-results"))
        .collect();
    files.sort();
    for f in files {
        for line in std::fs::read_to_string(f).unwrap().lines() {
            lines.push(serde_json::from_str(line).expect("every results line parses"));
        }
    }
    lines
}

fn plan(cli: &Cli, args: &[&str]) -> Value {
    let mut all = vec!["batch", "--plan", "--json"];
    all.extend(args);
    let run = cli.run(&all);
    assert_eq!(run.code, 0, "{run}");
    serde_json::from_slice(&run.stdout).unwrap()
}

fn keys(plan: &Value) -> Vec<String> {
    plan["jobs"].as_array().unwrap().iter().map(|j| j["key"].as_str().unwrap().to_string()).collect()
}

fn run_with_env(cli: &Cli, args: &[&str], env: &[(&str, &str)]) -> Run {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(args)
        .current_dir(cli.dir.path())
        .env_clear()
        .envs(env.iter().copied())
        .output()
        .unwrap();
    Run {
        command: format!("mcube {}", args.join(" ")),
        code: out.status.code().unwrap_or(-1),
        stdout: out.stdout,
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

#[test]
fn a_tree_becomes_one_checked_mesh_per_study_and_a_results_line_per_job() {
    let cli = Cli::new();
    let jobs = write_tree(&cli.path("pacs"), &TreeSpec::default());
    let run = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out"]);
    // The last patient's series is damaged: the batch goes on and exits 1.
    assert_eq!(run.code, 1, "{run}");
    let lines = results(&cli.path("out"));
    assert_eq!(lines.len(), jobs, "{run}");
    let mut ok = 0;
    for l in &lines {
        match l["status"].as_str().unwrap() {
            "ok" => {
                ok += 1;
                assert_eq!(l["exit_code"], 0);
                assert_eq!(l["closed"], true);
                assert_eq!(l["manifold"], true);
                let output = l["outputs"][0].as_str().unwrap();
                let mesh = read_stl(&cli.path(output));
                assert_watertight(&mesh);
                assert_eq!(mesh.triangle_count() as u64, l["triangles"].as_u64().unwrap());
                for field in ["settings_hash", "input_fingerprint", "mcube_version", "key", "input"] {
                    assert!(l[field].is_string(), "{field} in {l}");
                }
                assert!(l["stage_seconds"]["extract"].is_number());
                assert!(l["peak_memory_mb"].as_f64().unwrap() > 0.0);
            }
            "input" => {
                assert_eq!(l["exit_code"], 1);
                assert!(l["input"].as_str().unwrap().contains(&format!("P{:04}", 3)), "{l}");
                assert!(l["message"].as_str().unwrap().contains("IM0"), "the message names the file: {l}");
                assert!(l["outputs"].as_array().unwrap().is_empty());
            }
            other => panic!("unexpected status {other}: {l}"),
        }
    }
    assert_eq!(ok, jobs - 1);
    // The ball of radius 9 mm: 3.05 mL, to the extraction's accuracy.
    let ball = lines.iter().find(|l| l["key"].as_str().unwrap().contains("P0001")).unwrap();
    let ml = ball["volume_ml"].as_f64().unwrap();
    assert!((ml - 4.0 / 3.0 * std::f64::consts::PI * 729.0 / 1000.0).abs() < 0.1, "{ml}");
    // The default names mirror the tree; no patient attribute is in them.
    assert!(cli.path("out/P0001/study1/ct.stl").is_file());
    assert!(cli.path("out/phantom.stl").is_file());
    assert!(run.stderr.contains("FAILED (input)"), "{run}");
    let summary = cli.run(&["batch", "--summary", "out"]);
    assert_eq!(summary.code, 1);
    let text = String::from_utf8_lossy(&summary.stdout);
    assert!(text.contains(&format!("{jobs} jobs: {} ok, 1 input", jobs - 1)), "{text}");
}

#[test]
fn the_plan_lists_what_was_not_taken_and_writes_nothing() {
    let cli = Cli::new();
    write_tree(&cli.path("pacs"), &TreeSpec::default());
    let p = plan(&cli, &["pacs", "--iso", "0", "-o", "out"]);
    assert!(!cli.path("out").exists(), "--plan wrote something");
    let reasons: Vec<String> =
        p["not_taken"].as_array().unwrap().iter().map(|n| format!("{} {}", n["what"], n["reason"])).collect();
    let text = reasons.join("\n");
    assert!(text.contains("Scout") && text.contains("not its study's default choice"), "{text}");
    assert!(text.contains("CT small ball"), "{text}");
    assert!(text.contains("not DICOM"), "README.txt: {text}");
    let all = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--all-series"]);
    assert_eq!(keys(&all).len(), keys(&p).len() + 1, "the second series is a job too");
    let ct = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--series-description", "(?i)small"]);
    assert_eq!(keys(&ct).len(), 2, "the small ball, and the NIfTI file: {ct}");
    let many = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--min-slices", "13", "--modality", "ct"]);
    assert!(keys(&many).iter().all(|k| !k.contains("ct_thin")));
    // A root inside another finds its jobs once.
    let twice = plan(&cli, &["pacs", "pacs/P0001", "--iso", "0", "-o", "out"]);
    assert_eq!(keys(&twice), keys(&p));
    let bad = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--series-description", "(unclosed"]);
    assert_eq!(bad.code, 2, "{bad}");
    assert_eq!(bad.stderr.lines().count(), 1, "{bad}");
}

#[test]
fn a_rerun_skips_what_is_done_and_reruns_what_changed() {
    let cli = Cli::new();
    write_tree(&cli.path("pacs"), &TreeSpec::default());
    let args = ["batch", "pacs", "--iso", "0", "-o", "out"];
    cli.run(&args);
    let first = results(&cli.path("out")).len();
    let stl = std::fs::read(cli.path("out/P0001/study1/ct.stl")).unwrap();
    // Nothing changed: nothing runs (the failed job is not retried), nothing is appended.
    let again = cli.run(&args);
    assert_eq!(again.code, 1, "{again}");
    assert_eq!(results(&cli.path("out")).len(), first, "{again}");
    assert!(again.stderr.contains("done before"), "{again}");
    // --retry-failed runs only the failure.
    cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--retry-failed"]);
    let lines = results(&cli.path("out"));
    assert_eq!(lines.len(), first + 1);
    assert_eq!(lines.last().unwrap()["status"], "input");
    // A changed input reruns its job only.
    let slice = cli.path("pacs/P0001/study1/ct/IM0001.dcm");
    let bytes = std::fs::read(&slice).unwrap();
    std::fs::write(&slice, &bytes).unwrap();
    let f = std::fs::File::options().write(true).open(&slice).unwrap();
    f.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(5)).unwrap();
    let p = plan(&cli, &["pacs", "--iso", "0", "-o", "out"]);
    let runs: Vec<&Value> = p["jobs"].as_array().unwrap().iter().filter(|j| j["action"] == "run").collect();
    assert_eq!(runs.len(), 1, "{p}");
    assert_eq!(runs[0]["reason"], "input changed");
    cli.run(&args);
    assert_eq!(
        std::fs::read(cli.path("out/P0001/study1/ct.stl")).unwrap(),
        stl,
        "same input bytes, same mesh"
    );
    // Other settings rerun every job; --force too.
    let p = plan(&cli, &["pacs", "--iso", "100", "-o", "out"]);
    assert!(p["jobs"].as_array().unwrap().iter().all(|j| j["reason"] == "settings changed"), "{p}");
    let p = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--force"]);
    assert!(p["jobs"].as_array().unwrap().iter().all(|j| j["action"] == "run"), "{p}");
    // A missing output reruns its job.
    std::fs::remove_file(cli.path("out/phantom.stl")).unwrap();
    let p = plan(&cli, &["pacs", "--iso", "0", "-o", "out"]);
    let reasons: Vec<&str> =
        p["jobs"].as_array().unwrap().iter().filter_map(|j| j["reason"].as_str()).collect();
    assert!(reasons.contains(&"output missing"), "{p}");
}

#[test]
fn names_from_hostile_tags_stay_inside_the_output_folder_and_collisions_are_told_apart() {
    let cli = Cli::new();
    let root = cli.path("pacs");
    let long = "x".repeat(300);
    for (i, (patient, description)) in
        [("../../escape", "CON"), ("a/b\u{0}c", long.as_str()), ("P3", "same"), ("P3", "same")]
            .iter()
            .enumerate()
    {
        let study = format!("1.2.826.0.1.3680043.10.1041.300.{i}");
        write_series(&root.join(format!("s{i}")), patient, &study, 2, description, 8, 12, 3.0, false);
    }
    let run =
        cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--name", "{PatientID}/{SeriesDescription}"]);
    assert_eq!(run.code, 0, "{run}");
    let out = std::fs::canonicalize(cli.path("out")).unwrap();
    let mut names = Vec::new();
    for l in results(&cli.path("out")) {
        let path = std::fs::canonicalize(cli.path(l["outputs"][0].as_str().unwrap())).unwrap();
        assert!(path.starts_with(&out), "{} escapes", path.display());
        for c in path.strip_prefix(&out).unwrap().components() {
            let c = c.as_os_str().to_string_lossy();
            assert!(c.len() <= 130, "{c}");
            assert!(!c.chars().any(char::is_control), "{c:?}");
            assert_ne!(c.to_ascii_uppercase(), "CON.STL");
            assert!(!c.starts_with("CON."), "{c}");
        }
        names.push(path.strip_prefix(&out).unwrap().to_string_lossy().into_owned());
    }
    names.sort();
    assert_eq!(names.len(), 4);
    // "../../escape": the separators become _, the leading dots go.
    assert!(names.iter().any(|n| n == "_.._escape/_CON.stl"), "{names:?}");
    // The two P3/same jobs are told apart by a hash of their keys.
    let p3: Vec<&String> = names.iter().filter(|n| n.starts_with("P3/same-")).collect();
    assert_eq!(p3.len(), 2, "{names:?}");
    let bad = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--name", "{PatientName}"]);
    assert_eq!(bad.code, 2, "{bad}");
    assert!(bad.stderr.contains("{PatientName} is not a field"), "{bad}");
}

#[test]
fn shards_split_the_jobs_once_and_slurm_variables_pick_the_shard() {
    let cli = Cli::new();
    write_tree(&cli.path("pacs"), &TreeSpec { patients: 9, second: 3, ..TreeSpec::default() });
    let all = keys(&plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--all-series"]));
    for n in 1..=7 {
        let mut union: Vec<String> = Vec::new();
        for k in 1..=n {
            let shard = format!("{k}/{n}");
            let p = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--all-series", "--shard", &shard]);
            assert_eq!(p["total"].as_u64().unwrap() as usize, all.len());
            union.extend(keys(&p));
        }
        let count = union.len();
        union.sort();
        union.dedup();
        assert_eq!(count, union.len(), "shards of {n} overlap");
        let mut expected = all.clone();
        expected.sort();
        assert_eq!(union, expected, "shards of {n} miss jobs");
    }
    let args = ["batch", "pacs", "--iso", "0", "-o", "out", "--plan", "--json"];
    let slurm = run_with_env(
        &cli,
        &args,
        &[("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_MIN", "4"), ("SLURM_ARRAY_TASK_COUNT", "3")],
    );
    assert_eq!(slurm.code, 0, "{slurm}");
    let slurm: Value = serde_json::from_slice(&slurm.stdout).unwrap();
    assert_eq!(slurm["shard"], "2/3");
    assert_eq!(keys(&slurm), keys(&plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--shard", "2/3"])));
    assert!(slurm["results"].as_str().unwrap().ends_with("mcube-results.2.jsonl"));
    let off = run_with_env(
        &cli,
        &args,
        &[("SLURM_ARRAY_TASK_ID", "9"), ("SLURM_ARRAY_TASK_MIN", "0"), ("SLURM_ARRAY_TASK_COUNT", "3")],
    );
    assert_eq!(off.code, 2, "{off}");
}

#[test]
fn a_manifest_gives_each_row_its_input_name_iso_and_stages() {
    let cli = Cli::new();
    std::fs::create_dir(cli.path("in")).unwrap();
    crate::patients::write_nifti_ball(&cli.path("in/ball.nii"), 20, 7.0);
    std::fs::write(
        cli.path("in/jobs.csv"),
        "input,iso,name,smooth,keep_largest\nball.nii,,plain,,\nball.nii,500,small,10,1\n",
    )
    .unwrap();
    let run = cli.run(&["batch", "--manifest", "in/jobs.csv", "--iso", "0", "-o", "out"]);
    assert_eq!(run.code, 0, "{run}");
    let lines = results(&cli.path("out"));
    assert_eq!(lines.len(), 2);
    let plain = read_stl(&cli.path("out/plain.stl"));
    let small = read_stl(&cli.path("out/small.stl"));
    assert_watertight(&plain);
    assert_watertight(&small);
    let volume = |m| mcube::mesh::area_and_volume(m).1;
    assert!(volume(&small) < volume(&plain), "iso 500 lies inside iso 0");
    let row = lines.iter().find(|l| l["outputs"][0].as_str().unwrap().ends_with("small.stl")).unwrap();
    assert!(row["stage_seconds"]["smooth"].is_number(), "{row}");
    let bad = cli.run(&["batch", "--manifest", "in/jobs.csv", "-o", "out"]);
    assert_eq!(bad.code, 2, "no iso for row 2: {bad}");
    assert!(bad.stderr.contains("line 2"), "{bad}");
}

#[test]
fn outputs_do_not_depend_on_jobs_or_threads() {
    let cli = Cli::new();
    write_tree(&cli.path("pacs"), &TreeSpec { patients: 4, broken: false, ..TreeSpec::default() });
    let a = cli.run(&[
        "batch",
        "pacs",
        "--iso",
        "0",
        "-o",
        "one",
        "--jobs",
        "1",
        "--threads",
        "1",
        "--all-series",
    ]);
    let b = cli.run(&[
        "batch",
        "pacs",
        "--iso",
        "0",
        "-o",
        "two",
        "--jobs",
        "2",
        "--threads",
        "2",
        "--all-series",
    ]);
    assert_eq!((a.code, b.code), (0, 0), "{a}\n{b}");
    let mut checked = 0;
    for l in results(&cli.path("one")) {
        let one = l["outputs"][0].as_str().unwrap();
        let two = one.replacen("one/", "two/", 1);
        assert_eq!(std::fs::read(cli.path(one)).unwrap(), std::fs::read(cli.path(&two)).unwrap(), "{one}");
        checked += 1;
    }
    assert_eq!(checked, 7);
    // Each job's mesh is the single command's, byte for byte (the batch hands the run the
    // headers its discovery read; the command reads them itself).
    for l in results(&cli.path("one")).iter().filter(|l| l["kind"] == "DICOM") {
        let input = l["input"].as_str().unwrap();
        let single = cli.run(&[input, "--iso", "0", "-o", "single.stl", "-q"]);
        assert_eq!(single.code, 0, "{single}");
        let batch = std::fs::read(cli.path(l["outputs"][0].as_str().unwrap())).unwrap();
        assert_eq!(std::fs::read(cli.path("single.stl")).unwrap(), batch, "{input}");
    }
}

#[test]
fn a_batch_killed_mid_run_resumes_without_losing_or_repeating_a_job() {
    let cli = Cli::new();
    let jobs = write_tree(
        &cli.path("pacs"),
        &TreeSpec { patients: 12, size: 48, slices: (40, 60), broken: false, ..TreeSpec::default() },
    );
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(["batch", "pacs", "--iso", "0", "-o", "out", "--jobs", "1", "--smooth", "30", "-q"])
        .current_dir(cli.dir.path())
        .env_clear()
        .spawn()
        .unwrap();
    let path = cli.path("out/mcube-results.jsonl");
    let started = std::time::Instant::now();
    while std::fs::read_to_string(&path).map_or(0, |t| t.lines().count()) < 3 {
        assert!(started.elapsed().as_secs() < 120, "the batch made no progress");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = results(&cli.path("out")).len();
    assert!(before < jobs, "the batch ended before it was killed");
    let run = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--jobs", "1", "--smooth", "30"]);
    assert_eq!(run.code, 0, "{run}");
    let lines = results(&cli.path("out"));
    let mut keys: Vec<&str> = lines.iter().map(|l| l["key"].as_str().unwrap()).collect();
    assert_eq!(keys.len(), jobs, "every job once: {} lines before the restart", before);
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), jobs, "no job twice");
    let leftovers: Vec<_> =
        walk(&cli.path("out")).into_iter().filter(|p| p.to_string_lossy().ends_with(".part")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn jobs_wait_for_memory_and_fail_fast_stops_the_batch() {
    let cli = Cli::new();
    write_tree(&cli.path("pacs"), &TreeSpec { patients: 4, broken: false, ..TreeSpec::default() });
    // Each job is estimated at 64 MiB and more: under a 100 MiB budget no two run at once.
    let run = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--jobs", "2", "--max-memory", "100M"]);
    assert_eq!(run.code, 0, "{run}");
    let mut spans: Vec<(f64, f64)> = results(&cli.path("out"))
        .iter()
        .map(|l| (l["started"].as_f64().unwrap(), l["ended"].as_f64().unwrap()))
        .collect();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in spans.windows(2) {
        assert!(w[1].0 >= w[0].1, "two jobs ran at once under the budget: {w:?}");
    }
    // The damaged series (the last patient) stops a --fail-fast batch: what comes after it
    // does not run, and the exit code says so.
    let cli = Cli::new();
    let jobs = write_tree(&cli.path("pacs"), &TreeSpec::default());
    let run = cli.run(&["batch", "pacs", "--iso", "0", "-o", "out", "--fail-fast"]);
    assert_eq!(run.code, 1, "{run}");
    let lines = results(&cli.path("out"));
    assert_eq!(lines.len(), jobs - 1, "the NIfTI file after the failure did not run: {run}");
    assert!(run.stderr.contains("1 not run (--fail-fast)"), "{run}");
}

#[test]
fn a_closed_standard_output_does_not_stop_the_batch() {
    let cli = Cli::new();
    let jobs = write_tree(&cli.path("pacs"), &TreeSpec { broken: false, ..TreeSpec::default() });
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(["batch", "pacs", "--iso", "0", "-o", "out", "--json"])
        .current_dir(cli.dir.path())
        .env_clear()
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("standard output closed"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(results(&cli.path("out")).len(), jobs, "every job ran and was recorded");
}

/// Chromium as Debian installs it, or `None` (a skip) when it is not installed.
fn chromium() -> Option<&'static str> {
    let found = ["chromium", "chromium-browser"].into_iter().find(|name| {
        std::process::Command::new(name).arg("--version").output().is_ok_and(|o| o.status.success())
    });
    if found.is_none() {
        skip("chromium is not installed (scripts/setup installs Debian's chromium)");
    }
    found
}

/// Loads `page` in headless Chromium with `extra` options: the DOM after the scripts ran,
/// and what Chromium logged (console messages and failed loads among it).
fn headless(browser: &str, profile: &Path, page: &str, extra: &[String]) -> (String, String) {
    let out = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-default-apps",
            "--disable-extensions",
            "--disable-sync",
            "--no-first-run",
            "--no-default-browser-check",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(page)
        .output()
        .unwrap();
    assert!(out.status.success(), "chromium failed: {}", String::from_utf8_lossy(&out.stderr));
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn previews_give_every_job_a_picture_and_a_contact_sheet_that_loads_in_chromium() {
    let cli = Cli::new();
    let jobs = write_tree(&cli.path("pacs"), &TreeSpec::default());
    let args = ["batch", "pacs", "--iso", "0", "-o", "out", "--preview", "--preview-size", "600x200"];
    let run = cli.run(&args);
    assert_eq!(run.code, 1, "the damaged series fails: {run}");
    assert!(run.stderr.contains(&format!("contact sheet of {jobs} jobs")), "{run}");
    let lines = results(&cli.path("out"));
    assert_eq!(lines.len(), jobs);
    for l in &lines {
        if l["status"] == "ok" {
            let file = l["preview"]["file"].as_str().expect("a picture for every mesh");
            assert_eq!(
                (l["preview"]["width"].as_u64(), l["preview"]["height"].as_u64()),
                (Some(600), Some(200))
            );
            let picture = cli.path("out").join(file);
            let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&picture).unwrap()));
            let info = decoder.read_info().unwrap().info().clone();
            assert_eq!((info.width, info.height), (600, 200));
            let mesh = l["outputs"][0].as_str().unwrap();
            assert_eq!(Path::new(mesh).with_extension("png"), Path::new("out").join(file), "beside its mesh");
            assert!(l["outputs"]
                .as_array()
                .unwrap()
                .iter()
                .any(|o| o.as_str() == Some(&*format!("out/{file}"))));
        } else {
            assert!(l["preview"].is_null(), "a job that read nothing has no picture: {l}");
        }
    }
    // Done is done: again with pictures, nothing runs; without, nothing either (pictures
    // are not settings); another size or a lost picture reruns the jobs it concerns.
    let actions = |p: &Value| -> Vec<String> {
        p["jobs"].as_array().unwrap().iter().map(|j| j["reason"].as_str().unwrap().to_string()).collect()
    };
    let skipped = |p: &Value| p["jobs"].as_array().unwrap().iter().all(|j| j["action"] == "skip");
    assert!(skipped(&plan(&cli, &args[1..])), "{}", plan(&cli, &args[1..]));
    assert!(skipped(&plan(&cli, &["pacs", "--iso", "0", "-o", "out"])));
    let bigger = plan(&cli, &["pacs", "--iso", "0", "-o", "out", "--preview", "--preview-size", "900x300"]);
    assert_eq!(
        actions(&bigger).iter().filter(|a| *a == "preview size changed").count(),
        jobs - 1,
        "{bigger}"
    );
    std::fs::remove_file(cli.path("out/phantom.png")).unwrap();
    let lost = plan(&cli, &args[1..]);
    assert_eq!(actions(&lost).iter().filter(|a| *a == "output missing").count(), 1, "{lost}");
    let again = cli.run(&args);
    assert!(cli.path("out/phantom.png").is_file(), "{again}");

    // The page: a row per job, every key on it.
    let page = std::fs::read_to_string(cli.path("out/index.html")).unwrap();
    assert_eq!(page.matches("<tr data-i=").count(), jobs);
    for l in &lines {
        assert!(page.contains(l["key"].as_str().unwrap()), "{}", l["key"]);
    }
    let Some(browser) = chromium() else { return };
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}#sort=-triangles", cli.path("out/index.html").display());
    let (dom, log) = headless(browser, profile.path(), &url, &["--dump-dom".to_string()]);
    // The script ran and sorted: the most triangles first, the job without a mesh last.
    assert!(dom.contains("data-sorted=\"-triangles\""), "{dom}");
    let triangles: Vec<Option<u64>> = dom
        .split("<tr data-i=")
        .skip(1)
        .map(|row| row.split("data-v=\"").nth(3).and_then(|v| v.split('"').next()).unwrap().parse().ok())
        .collect();
    assert_eq!(triangles.len(), jobs, "{dom}");
    let counts: Vec<u64> = triangles.iter().flatten().copied().collect();
    assert!(counts.windows(2).all(|w| w[0] >= w[1]), "{triangles:?}");
    assert_eq!(triangles.last(), Some(&None), "{triangles:?}");
    // No console message (no script error), and every picture loaded.
    for line in log.lines() {
        assert!(!line.contains("CONSOLE"), "{line}\n{log}");
    }
    assert!(!dom.contains("class=\"missing\""), "{dom}");
    // A screenshot for the test's artefacts, and it shows something.
    let artefacts = Path::new(env!("CARGO_TARGET_TMPDIR")).join("artefacts");
    std::fs::create_dir_all(&artefacts).unwrap();
    let shot = artefacts.join("batch-contact-sheet.png");
    let _ = std::fs::remove_file(&shot);
    let options = [format!("--screenshot={}", shot.display()), "--window-size=1400,1000".to_string()];
    headless(browser, profile.path(), &url, &options);
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut pixels).unwrap();
    let step = frame.color_type.samples();
    let distinct: std::collections::HashSet<&[u8]> = pixels[..frame.buffer_size()].chunks(step).collect();
    assert!(distinct.len() > 50, "the screenshot is nearly blank: {} colours", distinct.len());
    eprintln!("contact sheet screenshot: {}", shot.display());
    // A picture lost since the page was written is marked, not a broken image.
    std::fs::remove_file(cli.path("out/phantom.png")).unwrap();
    let (dom, log) = headless(browser, profile.path(), &url, &["--dump-dom".to_string()]);
    assert_eq!(dom.matches("class=\"missing\"").count(), 1, "{dom}\n{log}");
}
