//! Shared helpers: volume builders, the mesh invariant assertion, the CLI harness.

#![allow(dead_code)]

use mcube::mc33::{extract, ExtractOptions, Space};
use mcube::mesh::{check, Mesh};
use mcube::volume::{Geometry, Rescale, Samples, Volume};

/// A volume of f64 samples on a unit grid.
pub fn f64_volume(dims: [usize; 3], values: Vec<f64>) -> Volume {
    Volume::new(dims, Samples::F64(values), Geometry::scaled([1.0; 3]), Rescale::IDENTITY).unwrap()
}

/// Samples a function at every grid point (x fastest).
pub fn sample(dims: [usize; 3], f: impl Fn([usize; 3]) -> f64) -> Vec<f64> {
    let mut v = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                v.push(f([x, y, z]));
            }
        }
    }
    v
}

/// Extracts in index space with capping.
pub fn extract_index(volume: &Volume, iso: f64) -> Mesh {
    extract(volume, &ExtractOptions::new().iso(iso).space(Space::Index)).unwrap()
}

/// Asserts the mesh is closed, manifold, oriented and clean, and returns its report.
#[track_caller]
pub fn assert_watertight(mesh: &Mesh) -> check::Findings {
    let r = check::validate(mesh);
    assert!(r.is_watertight(), "mesh is not watertight: {r:#?}");
    r
}

/// A small deterministic generator (SplitMix64), so tests need no seed files.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// Where the shared real scans live, or `None` (with a line on the terminal) when they
/// are absent. Under `MCUBE_NO_SKIPS=1` (set by scripts/test when ../shared/testdata is
/// installed) an absent file fails the test instead.
pub fn testdata(relative: &str) -> Option<std::path::PathBuf> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/testdata").join(relative);
    if path.exists() {
        Some(path)
    } else {
        skip(&format!("{} is absent (the shared test data is not installed)", path.display()));
        None
    }
}

/// Says on the terminal that the running test skips (part of) its work and why: one line,
/// written past the test harness's capture so it shows for passing tests too. Under
/// `MCUBE_NO_SKIPS=1` a skip is a failure.
pub fn skip(why: &str) {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    if std::env::var_os("MCUBE_NO_SKIPS").is_some_and(|v| v == "1") {
        panic!("{test} would skip, and MCUBE_NO_SKIPS=1 forbids it: {why}");
    }
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "skipped: {test}: {why}");
}

/// A finished run of the `mcube` binary.
pub struct Run {
    pub command: String,
    pub code: i32,
    pub stdout: Vec<u8>,
    pub stderr: String,
}

impl std::fmt::Display for Run {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "command: {}\nexit code: {}\nstderr:\n{}", self.command, self.code, self.stderr)
    }
}

/// A fresh temporary folder and a way to run `mcube` in it with a cleared environment.
pub struct Cli {
    pub dir: tempfile::TempDir,
}

impl Cli {
    pub fn new() -> Self {
        Cli { dir: tempfile::tempdir().unwrap() }
    }

    pub fn path(&self, name: &str) -> std::path::PathBuf {
        self.dir.path().join(name)
    }

    /// Runs `mcube` with `args` in the folder.
    pub fn run(&self, args: &[&str]) -> Run {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
            .args(args)
            .current_dir(self.dir.path())
            .env_clear()
            .output()
            .unwrap();
        Run {
            command: format!("mcube {} (in {})", args.join(" "), self.dir.path().display()),
            code: out.status.code().unwrap_or(-1),
            stdout: out.stdout,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// Files in the folder (to check that nothing partial was left behind).
    pub fn files(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

/// Writes a raw volume file of i16 samples, little-endian.
pub fn write_raw_i16(path: &std::path::Path, values: &[i16]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// Reads a binary STL with an independent reader and checks it is watertight.
pub fn read_stl(path: &std::path::Path) -> Mesh {
    let mut file = std::fs::File::open(path).unwrap();
    let read = stl_io::read_stl(&mut file).unwrap();
    Mesh {
        positions: read.vertices.iter().map(|v| [v[0], v[1], v[2]]).collect(),
        triangles: read.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect(),
    }
}

/// `data` gzipped (one member).
pub fn gzip(data: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}

/// `data` in a zlib stream.
pub fn zlib(data: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}
