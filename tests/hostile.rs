//! The harness of the hostile-input tests (`malformed.rs`, `regression.rs`,
//! `damaged_dicom.rs`): runs of the command under a memory and time limit, and the
//! assertion that a refusal is one clean line that leaves nothing behind.

use crate::dicom_fixtures::*;
use crate::util::*;

/// Address space a hostile run may use: enough for the small real work, far below what a
/// lying header asks for.
pub const MEMORY_LIMIT: &str = "--as=3221225472";
/// Seconds a run may take.
pub const TIME_LIMIT: u64 = 60;

/// A run of `mcube` under the memory and time limits.
pub fn run_limited(cli: &Cli, args: &[&str]) -> Run {
    let mut child = std::process::Command::new("prlimit")
        .arg(MEMORY_LIMIT)
        .arg(env!("CARGO_BIN_EXE_mcube"))
        .args(args)
        .current_dir(cli.dir.path())
        .env_clear()
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("prlimit (util-linux) runs");
    let started = std::time::Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed().as_secs() > TIME_LIMIT {
            let _ = child.kill();
            panic!("mcube {} ran for more than {TIME_LIMIT} s", args.join(" "));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    Run {
        command: format!("mcube {} (in {})", args.join(" "), cli.dir.path().display()),
        code: out.status.code().unwrap_or(-1),
        stdout: out.stdout,
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Asserts a refusal: exit 1, exactly one line on stderr, no control characters, the
/// `needle` (the file, usually) in it, and no file left but the inputs.
#[track_caller]
pub fn assert_refused(cli: &Cli, inputs: &[String], run: &Run, needle: &str) {
    assert_eq!(run.code, 1, "{run}");
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line:\n{run}");
    assert!(lines[0].starts_with("mcube: "), "{run}");
    assert!(!lines[0].chars().any(char::is_control), "control characters in: {:?}", lines[0]);
    assert!(run.stderr.contains(needle), "expected {needle:?} in:\n{run}");
    let left: Vec<String> = cli.files().into_iter().filter(|f| !inputs.contains(f)).collect();
    assert!(left.is_empty(), "files left: {left:?}\n{run}");
}

/// One hostile case: files to write, the arguments (with `-q -o out.stl` added), and what the
/// error line must contain.
pub struct Case {
    pub name: &'static str,
    pub files: Vec<(String, Vec<u8>)>,
    pub args: Vec<String>,
    pub needle: String,
}

pub fn case<N: ToString>(name: &'static str, files: Vec<(N, Vec<u8>)>, args: &[&str], needle: &str) -> Case {
    Case {
        name,
        files: files.into_iter().map(|(n, b)| (n.to_string(), b)).collect(),
        args: args.iter().map(|s| s.to_string()).collect(),
        needle: needle.to_string(),
    }
}

pub fn run_case(c: &Case) {
    let cli = Cli::new();
    put(&cli, &c.files);
    let inputs: Vec<String> = cli.files();
    // Quiet: notes and warnings before the failure (the series chosen, a 4-D file) are not
    // the error line this checks.
    let mut args: Vec<&str> = c.args.iter().map(String::as_str).collect();
    args.extend(["-q", "-o", "out.stl"]);
    let run = run_limited(&cli, &args);
    eprintln!("{}: {}", c.name, run.stderr.trim_end());
    assert_refused(&cli, &inputs, &run, &c.needle);
}

/// A DICOM series of `count` slices with `edit` applied to each slice before it is written.
pub fn dicom_series(count: usize, edit: impl Fn(&mut Slice)) -> Vec<(String, Vec<u8>)> {
    dicom_series_encoded(count, edit, |_| None)
}

/// As `dicom_series`, with each slice's pixels as `encode` gives them (transfer syntax UID,
/// one frame) when it gives them.
pub fn dicom_series_encoded(
    count: usize,
    edit: impl Fn(&mut Slice),
    encode: impl Fn(&Slice) -> Option<(&'static str, Vec<u8>)>,
) -> Vec<(String, Vec<u8>)> {
    let dir = tempfile::tempdir().unwrap();
    (0..count)
        .map(|k| {
            let mut s = Slice::axial(1.5 * k as f64);
            s.instance = k as i32 + 1;
            s.stored = (0..12).map(|i| if i % 5 == 0 { 400 } else { 0 }).collect();
            edit(&mut s);
            let path = dir.path().join(format!("s{k}.dcm"));
            write_slice_encoded(&path, &s, encode(&s));
            (format!("scan/s{k}.dcm"), std::fs::read(&path).unwrap())
        })
        .collect()
}

/// (7FE0,0010) OW: where the fixtures' native pixel data element starts.
const PIXELS_OW: [u8; 6] = [0xE0, 0x7F, 0x10, 0x00, b'O', b'W'];

/// `bytes` (a fixture's file) with `extra` inserted just before its pixel data element.
pub fn before_pixels(mut bytes: Vec<u8>, extra: &[u8]) -> Vec<u8> {
    let at = bytes.windows(6).rposition(|w| w == PIXELS_OW).expect("native pixel data");
    bytes.splice(at..at, extra.iter().copied());
    bytes
}

/// `depth` sequences of undefined length, each in an item of the one before, closed.
pub fn nested_sequences(depth: usize) -> Vec<u8> {
    let open = [
        0x40, 0x00, 0x30, 0xA7, b'S', b'Q', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFE, 0xFF, 0x00, 0xE0, 0xFF, 0xFF,
        0xFF, 0xFF,
    ];
    let close = [0xFE, 0xFF, 0x0D, 0xE0, 0, 0, 0, 0, 0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0];
    let mut b = open.repeat(depth);
    b.extend(close.repeat(depth));
    b
}

/// Writes `files` (name, bytes) into the test folder.
pub fn put(cli: &Cli, files: &[(String, Vec<u8>)]) {
    for (name, bytes) in files {
        let path = cli.path(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
}

/// `replace_first` for byte vectors.
pub trait ReplaceFirst {
    fn replace_first(self, from: &[u8], to: &[u8]) -> Vec<u8>;
}

impl ReplaceFirst for Vec<u8> {
    fn replace_first(mut self, from: &[u8], to: &[u8]) -> Vec<u8> {
        if let Some(i) = self.windows(from.len()).position(|w| w == from) {
            self.splice(i..i + from.len(), to.iter().copied());
        }
        self
    }
}

/// Runs every case, then fails listing every case that failed.
pub fn run_cases(cases: Vec<Case>) {
    let mut failed = Vec::new();
    for c in cases {
        if let Err(e) = std::panic::catch_unwind(|| run_case(&c)) {
            let why = e.downcast_ref::<String>().cloned().unwrap_or_default();
            failed.push(format!("{}: {}", c.name, why.lines().take(6).collect::<Vec<_>>().join(" | ")));
        }
    }
    assert!(failed.is_empty(), "{} cases failed:\n{}", failed.len(), failed.join("\n"));
}
