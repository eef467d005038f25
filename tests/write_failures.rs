//! Writing that fails part way (a full disk, a killed process) leaves nothing under the
//! final name, and no temporary file behind when mcube itself sees the failure.

use crate::util::*;

/// A float32 gyroid of `n`^3 samples: a large, many-handled surface.
fn gyroid(cli: &Cli, n: usize) {
    let t = |i: usize| i as f32 * (2.0 * std::f32::consts::PI / 16.0);
    let mut bytes = Vec::with_capacity(n * n * n * 4);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let v = t(x).sin() * t(y).cos() + t(y).sin() * t(z).cos() + t(z).sin() * t(x).cos();
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(cli.path("gyroid.raw"), bytes).unwrap();
}

fn args(n: usize, out: &str) -> Vec<String> {
    let dims = format!("{n},{n},{n}");
    [
        "gyroid.raw",
        "--dims",
        &dims,
        "--dtype",
        "f32",
        "--spacing",
        "1,1,1",
        "--iso",
        "0",
        "--ascii",
        "-o",
        out,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn a_full_disk_fails_cleanly() {
    let cli = Cli::new();
    gyroid(&cli, 48);
    // /dev/full fails every write with "no space left": the error is reported, exit 1.
    let a = args(48, "/dev/full");
    let run = cli.run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("/dev/full") && run.stderr.to_lowercase().contains("space"), "{run}");
    // A real file system that fills up: a 256 KiB tmpfs, when this process may mount one.
    let small = cli.path("small");
    std::fs::create_dir(&small).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs", small.to_str().unwrap()])
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        eprintln!("skipped the tmpfs half: cannot mount a tmpfs here (not root?)");
        return;
    }
    let a = args(48, "small/mesh.stl");
    let run = cli.run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let left: Vec<_> = std::fs::read_dir(&small).unwrap().map(|e| e.unwrap().file_name()).collect();
    let _ = std::process::Command::new("umount").arg(&small).status();
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("small/mesh.stl"), "{run}");
    assert!(left.is_empty(), "left behind on the full file system: {left:?}");
}

#[test]
fn a_killed_write_leaves_no_partial_file_under_the_final_name() {
    let cli = Cli::new();
    gyroid(&cli, 96);
    let a = args(96, "mesh.stl");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(&a)
        .current_dir(cli.dir.path())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    let _ = child.kill();
    let _ = child.wait();
    // Either the run finished first (then the file is whole) or nothing has the name.
    let path = cli.path("mesh.stl");
    if path.exists() {
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.trim_end().ends_with("endsolid mcube SPACE=LPS UNITS=mm"), "a partial mesh.stl");
        eprintln!("note: the run finished before it was killed");
    }
    assert!(cli.files().iter().all(|f| f == "gyroid.raw" || f == "mesh.stl" || f.starts_with(".mcube-")));
}
