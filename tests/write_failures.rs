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
    // /dev/full fails every write with "no space left": the error is reported, exit 4.
    let a = args(48, "/dev/full");
    let run = cli.run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, 4, "{run}");
    assert!(run.stderr.contains("/dev/full") && run.stderr.to_lowercase().contains("space"), "{run}");
    // A real file system that fills up: a 256 KiB tmpfs, when this process may mount one.
    let small = cli.path("small");
    std::fs::create_dir(&small).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs", small.to_str().unwrap()])
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        skip("the tmpfs half: cannot mount a tmpfs here (not root?)");
        return;
    }
    let a = args(48, "small/mesh.stl");
    let run = cli.run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let left: Vec<_> = std::fs::read_dir(&small).unwrap().map(|e| e.unwrap().file_name()).collect();
    let _ = std::process::Command::new("umount").arg(&small).status();
    assert_eq!(run.code, 4, "{run}");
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
    // Kill it once the temporary file holds data: the write is under way.
    let started = std::time::Instant::now();
    let writing = |cli: &Cli| {
        cli.files().iter().any(|f| {
            f.starts_with(".mesh.stl.mcube-") && std::fs::metadata(cli.path(f)).is_ok_and(|m| m.len() > 0)
        })
    };
    while !writing(&cli) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its temporary file held data; mesh a larger volume");
        }
        assert!(started.elapsed().as_secs() < 120, "no temporary file after two minutes");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(9), "the kill did not end the run: {status}");
    }
    assert!(!cli.path("mesh.stl").exists(), "a partial mesh.stl");
    let left: Vec<String> = cli.files().into_iter().filter(|f| f != "gyroid.raw").collect();
    assert!(
        left.len() == 1 && left[0].starts_with(".mesh.stl.mcube-") && left[0].ends_with(".part"),
        "{left:?}"
    );
}
