//! Hostile and damaged inputs, built here: each must end with exit 1 and one clean line
//! that names the file (or load correctly, where the file is valid), within bounded memory
//! and time, leaving nothing in the output folder. The classes follow issue 14.

use crate::dicom_fixtures::*;
use crate::util::*;

/// Address space a hostile run may use: enough for the small real work, far below what a
/// lying header asks for.
const MEMORY_LIMIT: &str = "--as=3221225472";
/// Seconds a run may take.
const TIME_LIMIT: u64 = 60;

/// A run of `mcube` under the memory and time limits.
fn run_limited(cli: &Cli, args: &[&str]) -> Run {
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
fn assert_refused(cli: &Cli, inputs: &[String], run: &Run, needle: &str) {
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
struct Case {
    name: &'static str,
    files: Vec<(String, Vec<u8>)>,
    args: Vec<String>,
    needle: String,
}

fn case<N: ToString>(name: &'static str, files: Vec<(N, Vec<u8>)>, args: &[&str], needle: &str) -> Case {
    Case {
        name,
        files: files.into_iter().map(|(n, b)| (n.to_string(), b)).collect(),
        args: args.iter().map(|s| s.to_string()).collect(),
        needle: needle.to_string(),
    }
}

fn run_case(c: &Case) {
    let cli = Cli::new();
    for (name, bytes) in &c.files {
        let path = cli.path(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let inputs: Vec<String> = cli.files();
    // Quiet: notes and warnings before the failure (the series chosen, a 4-D file) are not
    // the error line this checks.
    let mut args: Vec<&str> = c.args.iter().map(String::as_str).collect();
    args.extend(["-q", "-o", "out.stl"]);
    let run = run_limited(&cli, &args);
    eprintln!("{}: {}", c.name, run.stderr.trim_end());
    assert_refused(&cli, &inputs, &run, &c.needle);
}

/// A NIfTI-1 header (352 bytes, vox_offset 352) for `dims` of int16, spacing 1, scaled
/// 1, and `set` applied last; then the samples (a ball of those dims, if not absurd).
fn nifti(dims: [i16; 4], set: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &348i32.to_le_bytes());
    let ndim = if dims[3] > 1 { 4i16 } else { 3 };
    for (i, d) in [ndim, dims[0], dims[1], dims[2], dims[3], 1, 1, 1].iter().enumerate() {
        put(&mut h, 40 + 2 * i, &d.to_le_bytes());
    }
    put(&mut h, 70, &4i16.to_le_bytes());
    put(&mut h, 72, &16i16.to_le_bytes());
    for (i, p) in [1.0f32, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
        put(&mut h, 76 + 4 * i, &p.to_le_bytes());
    }
    put(&mut h, 108, &352f32.to_le_bytes());
    put(&mut h, 112, &1f32.to_le_bytes()); // scl_slope
    put(&mut h, 252, &1i16.to_le_bytes()); // qform_code, identity quaternion
    put(&mut h, 344, b"n+1\0");
    // A lying header (more than a million samples) gets a small ball after it.
    let n = [dims[0], dims[1], dims[2]].map(|d| d.max(0) as usize);
    let ball = crate::cli::ball(if n.iter().product::<usize>() > 1_000_000 { [4; 3] } else { n });
    set(&mut h);
    h.extend(ball.iter().flat_map(|v| v.to_le_bytes()));
    h
}

fn put_f32(h: &mut [u8], at: usize, v: f32) {
    h[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_i16(h: &mut [u8], at: usize, v: i16) {
    h[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

/// An attached NRRD of `sizes` int16 (raw) with `extra` header lines, and `data` after it.
fn nrrd(sizes: &str, extra: &str, data: &[u8]) -> Vec<u8> {
    let extra = if extra.is_empty() { String::new() } else { format!("{extra}\n") };
    let mut text = format!(
        "NRRD0004\ntype: short\ndimension: 3\nspace: LPS\nsizes: {sizes}\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: raw\n{extra}\n"
    )
    .into_bytes();
    text.extend_from_slice(data);
    text
}

/// A detached NRRD header for 4x4x4 int16 with the data file named `file`.
fn nhdr(file: &str) -> Vec<u8> {
    format!("NRRD0004\ntype: short\ndimension: 3\nspace: LPS\nsizes: 4 4 4\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: raw\ndata file: {file}\n\n").into_bytes()
}

/// A MetaImage header for 4x4x4 int16 with `extra` lines and the data file `file`.
fn mhd(extra: &str, file: &str) -> Vec<u8> {
    format!("ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n{extra}ElementSpacing = 1 1 1\nDimSize = 4 4 4\nElementType = MET_SHORT\nElementDataFile = {file}\n").into_bytes()
}

fn ball_bytes(n: usize) -> Vec<u8> {
    crate::cli::ball([n, n, n]).iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// A DICOM series of `count` slices with `edit` applied to each slice before it is written.
fn dicom_series(count: usize, edit: impl Fn(&mut Slice)) -> Vec<(String, Vec<u8>)> {
    let dir = tempfile::tempdir().unwrap();
    (0..count)
        .map(|k| {
            let mut s = Slice::axial(1.5 * k as f64);
            s.instance = k as i32 + 1;
            s.stored = (0..12).map(|i| if i % 5 == 0 { 400 } else { 0 }).collect();
            edit(&mut s);
            let path = dir.path().join(format!("s{k}.dcm"));
            write_slice(&path, &s);
            (format!("scan/s{k}.dcm"), std::fs::read(&path).unwrap())
        })
        .collect()
}

/// A 4x4 grayscale PNG whose IHDR then claims `width` x `height` (its CRC fixed up).
fn lying_png(width: u32, height: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    {
        let mut e = png::Encoder::new(&mut bytes, 4, 4);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Eight);
        e.write_header().unwrap().write_image_data(&[7; 16]).unwrap();
    }
    // Signature (8), IHDR length (4), "IHDR" at 12, width at 16, height at 20, CRC at 29.
    bytes[16..20].copy_from_slice(&width.to_be_bytes());
    bytes[20..24].copy_from_slice(&height.to_be_bytes());
    let mut crc = flate2::Crc::new();
    crc.update(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.sum().to_be_bytes());
    bytes
}

fn gz_nifti() -> Vec<u8> {
    gzip(&nifti([12, 11, 10, 1], |_| {}))
}

fn cases() -> Vec<Case> {
    let raw = ["--dims", "4,4,4", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "100"];
    let with_raw =
        |extra: &[&'static str]| -> Vec<&'static str> { raw.iter().chain(extra).copied().collect() };
    let mut v = vec![
        // 1. Panics.
        case(
            "nrrd pattern of huge width",
            vec![("p.nhdr", nhdr("s%0999999999d.raw 1 42 1"))],
            &["p.nhdr", "--iso", "1"],
            "p.nhdr",
        ),
        case(
            "mhd pattern of huge width",
            vec![("p.mhd", mhd("", "s%0999999999d.raw 1 42 1"))],
            &["p.mhd", "--iso", "1"],
            "p.mhd",
        ),
        case(
            "nrrd range overflow",
            vec![("p.nhdr", nhdr("s%d.raw -9223372036854775808 9223372036854775807 1"))],
            &["p.nhdr", "--iso", "1"],
            "p.nhdr",
        ),
        case(
            "nrrd range overflow downwards",
            vec![("p.nhdr", nhdr("s%d.raw 9223372036854775807 -9223372036854775808 -1"))],
            &["p.nhdr", "--iso", "1"],
            "p.nhdr",
        ),
        case(
            "nrrd step overflow",
            vec![("p.nhdr", nhdr("s%d.raw -9223372036854775808 -9223372036854775808 -1"))],
            &["p.nhdr", "--iso", "1"],
            "s-9223372036854775808.raw",
        ),
        case(
            "mhd range overflow",
            vec![("p.mhd", mhd("", "s%d.raw -9223372036854775808 9223372036854775807 1"))],
            &["p.mhd", "--iso", "1"],
            "p.mhd",
        ),
        case(
            "dicom rows 0",
            dicom_series(3, |s| {
                s.rows = 0;
                s.stored = Vec::new();
            }),
            &["scan", "--iso", "100"],
            "scan",
        ),
        case(
            "dicom columns 0",
            dicom_series(3, |s| {
                s.columns = 0;
                s.stored = Vec::new();
            }),
            &["scan", "--iso", "100"],
            "scan",
        ),
        // 2. Lying sizes. An element after the pixels that declares 3.5 GB in a small file
        // (found by the dicom_file fuzzer: dicom-rs reserves and fills what is declared).
        case(
            "dicom element longer than the file",
            dicom_series(3, |_| {})
                .into_iter()
                .map(|(name, mut bytes)| {
                    bytes.extend_from_slice(&[0x09, 0x00, 0x10, 0x00, b'O', b'B', 0, 0]);
                    bytes.extend_from_slice(&0xD500_0000u32.to_le_bytes());
                    bytes.extend_from_slice(&[0; 64]);
                    (name, bytes)
                })
                .collect(),
            &["scan", "--iso", "100"],
            "declares 3573547008 bytes",
        ),
        case(
            "dicom rows and columns 60000 on small files",
            dicom_series(8, |s| {
                s.rows = 60000;
                s.columns = 60000;
            }),
            &["scan", "--iso", "100"],
            "scan",
        ),
        case(
            "nrrd sizes far beyond the data",
            vec![("big.nrrd", nrrd("2000 2000 2000", "", &[0; 100]))],
            &["big.nrrd", "--iso", "1"],
            "big.nrrd",
        ),
        case(
            "nrrd gzip sizes far beyond the data",
            vec![("big.nrrd", {
                let mut h = b"NRRD0004\ntype: short\ndimension: 3\nspace: LPS\nsizes: 2000 2000 2000\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: gzip\n\n".to_vec();
                h.extend(gzip(&[0; 1000]));
                h
            })],
            &["big.nrrd", "--iso", "1"],
            "big.nrrd",
        ),
        case(
            "nifti dims far beyond the data",
            vec![("big.nii", nifti([30000, 30000, 100, 1], |_| {}))],
            &["big.nii", "--iso", "1"],
            "big.nii",
        ),
        case(
            "png stack whose header claims 30000x30000",
            vec![
                ("st/s1.png", lying_png(30000, 30000)),
                ("st/s2.png", lying_png(30000, 30000)),
                ("st/s3.png", lying_png(30000, 30000)),
            ],
            &["st", "--spacing", "1,1,1", "--iso", "1"],
            "s1.png",
        ),
        // 3. Decompression bombs: data past what the header declares.
        case(
            "nii.gz bomb",
            vec![("bomb.nii.gz", {
                let mut body = nifti([12, 11, 10, 1], |_| {});
                body.resize(body.len() + (64 << 20), 0);
                gzip(&body)
            })],
            &["bomb.nii.gz", "--iso", "100"],
            "bomb.nii.gz",
        ),
        case(
            "mha zlib bomb",
            vec![("bomb.mha", {
                let mut data = ball_bytes(4);
                data.resize(data.len() + (64 << 20), 0);
                let z = zlib(&data);
                let mut h =
                    mhd(&format!("CompressedData = True\nCompressedDataSize = {}\n", z.len()), "LOCAL");
                h.extend(z);
                h
            })],
            &["bomb.mha", "--iso", "100"],
            "bomb.mha",
        ),
        // 5. Runaway reads.
        case(
            "nrrd line skip past the end",
            vec![("skip.nrrd", nrrd("4 4 4", "line skip: 99999999999999", &ball_bytes(4)))],
            &["skip.nrrd", "--iso", "100"],
            "skip.nrrd",
        ),
        case(
            "nrrd data file is a device",
            vec![("dev.nhdr", nhdr("/dev/zero"))],
            &["dev.nhdr", "--iso", "1"],
            "/dev/zero",
        ),
        // 6. Corrupt compressed data.
        case(
            "nii.gz with a bad CRC",
            vec![("crc.nii.gz", {
                let mut g = gz_nifti();
                let n = g.len();
                g[n - 8] ^= 0xff;
                g
            })],
            &["crc.nii.gz", "--iso", "100"],
            "crc.nii.gz",
        ),
        case(
            "nii.gz with a wrong ISIZE",
            vec![("isize.nii.gz", {
                let mut g = gz_nifti();
                let n = g.len();
                g[n - 4] ^= 0x01;
                g
            })],
            &["isize.nii.gz", "--iso", "100"],
            "isize.nii.gz",
        ),
        case(
            "nii.gz without its trailer",
            vec![("short.nii.gz", {
                let mut g = gz_nifti();
                g.truncate(g.len() - 8);
                g
            })],
            &["short.nii.gz", "--iso", "100"],
            "short.nii.gz",
        ),
        case(
            "nrrd gzip with a bad CRC",
            vec![("crc.nrrd", {
                let mut h = b"NRRD0004\ntype: short\ndimension: 3\nspace: LPS\nsizes: 4 4 4\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: gzip\n\n".to_vec();
                let mut g = gzip(&ball_bytes(4));
                let n = g.len();
                g[n - 6] ^= 0x5a;
                h.extend(g);
                h
            })],
            &["crc.nrrd", "--iso", "100"],
            "crc.nrrd",
        ),
        // 7. Absurd geometry.
        case(
            "raw spacing 1e38",
            vec![("v.raw", ball_bytes(4))],
            &["v.raw", "--dims", "4,4,4", "--dtype", "i16", "--spacing", "1e38,1,1", "--iso", "100"],
            "v.raw",
        ),
        case(
            "nifti pixdim 1e38",
            vec![("p.nii", nifti([12, 11, 10, 1], |h| put_f32(h, 80, 1e38)))],
            &["p.nii", "--iso", "100"],
            "p.nii",
        ),
        case(
            "mhd spacing 1e38",
            vec![
                (
                    "s.mhd",
                    mhd("", "s.raw").replace_first(b"ElementSpacing = 1 1 1", b"ElementSpacing = 1e38 1 1"),
                ),
                ("s.raw", ball_bytes(4)),
            ],
            &["s.mhd", "--iso", "100"],
            "s.mhd",
        ),
        case(
            "dicom position step 1e38",
            dicom_series(3, |s| s.position[2] *= 1e37),
            &["scan", "--iso", "100"],
            "scan",
        ),
        // 8. Data files outside the header's folder.
        case(
            "nrrd data file outside the folder",
            vec![("h/x.nhdr", nhdr("../secret.raw")), ("secret.raw", ball_bytes(4))],
            &["h/x.nhdr", "--iso", "100"],
            "secret.raw",
        ),
        case(
            "nrrd data file absolute",
            vec![("x.nhdr", nhdr("/etc/passwd"))],
            &["x.nhdr", "--iso", "100"],
            "/etc/passwd",
        ),
        case(
            "mhd data file outside the folder",
            vec![("h/x.mhd", mhd("", "../secret.raw")), ("secret.raw", ball_bytes(4))],
            &["h/x.mhd", "--iso", "100"],
            "secret.raw",
        ),
        // 9. Nonsense values.
        case(
            "nifti scl_slope NaN",
            vec![("n.nii", nifti([12, 11, 10, 1], |h| put_f32(h, 112, f32::NAN)))],
            &["n.nii", "--iso", "100"],
            "n.nii",
        ),
        case(
            "nifti scl_slope infinite",
            vec![("n.nii", nifti([12, 11, 10, 1], |h| put_f32(h, 112, f32::INFINITY)))],
            &["n.nii", "--iso", "100"],
            "n.nii",
        ),
        case(
            "nifti dim1 negative",
            vec![("n.nii", nifti([12, 11, 10, 1], |h| put_i16(h, 42, -16)))],
            &["n.nii", "--iso", "100"],
            "n.nii",
        ),
        case(
            "nifti dim4 beyond the frames stored",
            vec![(
                "n.nii",
                nifti([12, 11, 10, 1], |h| {
                    put_i16(h, 40, 4);
                    put_i16(h, 48, 5);
                }),
            )],
            &["n.nii", "--iso", "100"],
            "n.nii",
        ),
        // 10. Terminal safety: control bytes from a header are escaped.
        case(
            "nrrd header with escape bytes",
            vec![(
                "esc.nrrd",
                nrrd("4 4 4", "", &[]).into_iter().map(|b| if b == b'r' { 0x1b } else { b }).collect(),
            )],
            &["esc.nrrd", "--iso", "1"],
            "esc.nrrd",
        ),
        // Cases that already worked: truncated, zero and bad sizes, unknown types.
        case("raw file shorter than its dims", vec![("v.raw", vec![0; 100])], &with_raw(&["v.raw"]), "v.raw"),
        case(
            "nifti truncated",
            vec![("t.nii", nifti([12, 11, 10, 1], |_| {})[..600].to_vec())],
            &["t.nii", "--iso", "100"],
            "t.nii",
        ),
        case(
            "nifti unknown datatype",
            vec![("t.nii", nifti([12, 11, 10, 1], |h| put_i16(h, 70, 1234)))],
            &["t.nii", "--iso", "100"],
            "t.nii",
        ),
        case("nrrd zero size", vec![("z.nrrd", nrrd("4 0 4", "", &[]))], &["z.nrrd", "--iso", "1"], "z.nrrd"),
        case(
            "nrrd unknown type",
            vec![("u.nrrd", nrrd("4 4 4", "", &ball_bytes(4)).replace_first(b"short", b"quux!"))],
            &["u.nrrd", "--iso", "1"],
            "u.nrrd",
        ),
        case("empty file", vec![("e.nii", Vec::new())], &["e.nii", "--iso", "1"], "e.nii"),
    ];
    // Raw samples read as the first element of arrays: every raw dtype with a short file.
    for dtype in ["u8", "i8", "u16", "i16", "u32", "i32", "f32", "f64"] {
        let name: &'static str = Box::leak(format!("raw {dtype} truncated").into_boxed_str());
        let dtype: &'static str = Box::leak(dtype.to_string().into_boxed_str());
        v.push(case(
            name,
            vec![("v.raw", vec![7; 63])],
            &["v.raw", "--dims", "4,4,4", "--dtype", dtype, "--spacing", "1,1,1", "--iso", "1"],
            "v.raw",
        ));
    }
    v
}

/// `replace_first` for byte vectors.
trait ReplaceFirst {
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

#[test]
fn hostile_inputs_are_refused_in_one_clean_line() {
    let mut failed = Vec::new();
    for c in cases() {
        if let Err(e) = std::panic::catch_unwind(|| run_case(&c)) {
            let why = e.downcast_ref::<String>().cloned().unwrap_or_default();
            failed.push(format!("{}: {}", c.name, why.lines().take(6).collect::<Vec<_>>().join(" | ")));
        }
    }
    assert!(failed.is_empty(), "{} cases failed:\n{}", failed.len(), failed.join("\n"));
}

#[test]
fn a_valid_multi_member_nii_gz_loads() {
    let cli = Cli::new();
    let body = nifti([12, 11, 10, 1], |_| {});
    let (a, b) = body.split_at(500);
    let mut two = gzip(a);
    two.extend(gzip(b));
    std::fs::write(cli.path("two.nii.gz"), two).unwrap();
    std::fs::write(cli.path("one.nii"), &body).unwrap();
    let run = run_limited(&cli, &["two.nii.gz", "--iso", "100", "-o", "two.stl"]);
    assert_eq!(run.code, 0, "{run}");
    let run = run_limited(&cli, &["one.nii", "--iso", "100", "-o", "one.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert_eq!(std::fs::read(cli.path("two.stl")).unwrap(), std::fs::read(cli.path("one.stl")).unwrap());
}

#[test]
fn a_fifo_or_a_device_as_input_is_refused_at_once() {
    let cli = Cli::new();
    let fifo = cli.path("pipe.nii");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
    let inputs = cli.files();
    if made {
        let run = run_limited(&cli, &["pipe.nii", "--iso", "1", "-o", "out.stl"]);
        assert_refused(&cli, &inputs, &run, "pipe.nii");
    } else {
        skip("mkfifo is not available");
    }
    let run = run_limited(
        &cli,
        &[
            "/dev/zero",
            "--dims",
            "4,4,4",
            "--dtype",
            "i16",
            "--spacing",
            "1,1,1",
            "--iso",
            "1",
            "-o",
            "out.stl",
        ],
    );
    assert_refused(&cli, &inputs, &run, "/dev/zero");
}

#[test]
fn symbolic_link_loops_in_a_dicom_folder_are_walked_once() {
    let cli = Cli::new();
    let files = dicom_series(4, |_| {});
    for (name, bytes) in &files {
        let path = cli.path(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let plain = run_limited(&cli, &["scan", "--iso", "100", "-o", "plain.stl"]);
    assert_eq!(plain.code, 0, "{plain}");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(".", cli.path("scan/loop")).unwrap();
        std::os::unix::fs::symlink("../scan", cli.path("scan/up")).unwrap();
    }
    let looped = run_limited(&cli, &["scan", "--iso", "100", "-o", "looped.stl"]);
    assert_eq!(looped.code, 0, "{looped}");
    assert!(!looped.stderr.contains("time points"), "{looped}");
    assert_eq!(std::fs::read(cli.path("plain.stl")).unwrap(), std::fs::read(cli.path("looped.stl")).unwrap());
}

#[test]
fn an_absurd_iso_prints_a_short_number() {
    let cli = Cli::new();
    std::fs::write(cli.path("v.raw"), ball_bytes(4)).unwrap();
    let inputs = cli.files();
    let run = run_limited(
        &cli,
        &[
            "v.raw",
            "--dims",
            "4,4,4",
            "--dtype",
            "i16",
            "--spacing",
            "1,1,1",
            "--iso",
            "1e308",
            "-o",
            "out.stl",
        ],
    );
    assert_refused(&cli, &inputs, &run, "v.raw");
    assert!(run.stderr.len() < 400 && run.stderr.contains("1e308"), "{run}");
}

#[test]
fn nan_samples_count_as_outside_with_a_warning() {
    let cli = Cli::new();
    let n = 12;
    let mut values: Vec<f32> = crate::cli::ball([n, n, n]).iter().map(|&v| f32::from(v)).collect();
    for k in (0..values.len()).step_by(97) {
        values[k] = f32::NAN;
    }
    let nan = values.iter().filter(|v| v.is_nan()).count();
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(cli.path("v.raw"), bytes).unwrap();
    let run = run_limited(
        &cli,
        &[
            "v.raw",
            "--dims",
            "12,12,12",
            "--dtype",
            "f32",
            "--spacing",
            "1,1,1",
            "--iso",
            "100",
            "-o",
            "v.stl",
        ],
    );
    assert_eq!(run.code, 0, "{run}");
    assert!(
        run.stderr.contains(&format!("warning: v.raw: {nan} samples are NaN; they count as outside")),
        "{run}"
    );
    assert_watertight(&read_stl(&cli.path("v.stl")));
}
