//! Hostile and damaged inputs, built here: each must end with exit 1 and one clean line
//! that names the file (or load correctly, where the file is valid), within bounded memory
//! and time, leaving nothing in the output folder. The classes follow issue 14.

use crate::hostile::*;
use crate::util::*;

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

/// A 4x4 RGB TIFF of 16-bit samples.
fn rgb_tiff() -> Vec<u8> {
    use tiff::encoder::{colortype::RGB16, TiffEncoder};
    let mut bytes = std::io::Cursor::new(Vec::new());
    TiffEncoder::new(&mut bytes).unwrap().write_image::<RGB16>(4, 4, &[300u16; 48]).unwrap();
    bytes.into_inner()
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
        // 2. Lying sizes (and tests/regression.rs, for what the fuzzers found).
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
        // Header values out of range.
        case(
            "nrrd dimension 0",
            vec![("d0.nrrd", b"NRRD0004\ntype: short\ndimension: 0\nsizes: \nencoding: raw\n\n".to_vec())],
            &["d0.nrrd", "--iso", "1"],
            "dimension is 0, expected 3",
        ),
        case(
            "metaimage NDims 9",
            vec![("n9.mha", b"ObjectType = Image\nNDims = 9\nDimSize = 2 2 2 2 2 2 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n".to_vec())],
            &["n9.mha", "--iso", "1"],
            "NDims is 9, expected 3",
        ),
        case(
            "metaimage data file is a folder",
            vec![
                ("dir.mhd", b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = sub\n".to_vec()),
                ("sub/keep", Vec::new()),
            ],
            &["dir.mhd", "--iso", "1"],
            "sub is a folder",
        ),
        // 3. The memory limit: a volume over it is streamed instead, whatever the options
        // (tests/stream.rs), so none is refused here.
        // 4. Stack depth: 2000 nested sequences (75 KB) overflowed dicom-rs's parser.
        case(
            "dicom sequences nested 2000 deep",
            dicom_series(3, |_| {})
                .into_iter()
                .map(|(n, b)| (n, before_pixels(b, &nested_sequences(2000))))
                .collect(),
            &["scan", "--iso", "100"],
            "sequences nest more than 32 deep",
        ),
        // 9. Sample layouts mcube would misread.
        case(
            "dicom bits allocated 12",
            dicom_series(3, |_| {})
                .into_iter()
                .map(|(n, b)| {
                    (
                        n,
                        b.replace_first(
                            &[0x28, 0, 0, 1, b'U', b'S', 2, 0, 16, 0],
                            &[0x28, 0, 0, 1, b'U', b'S', 2, 0, 12, 0],
                        ),
                    )
                })
                .collect(),
            &["scan", "--iso", "100"],
            "BitsAllocated 12",
        ),
        case(
            "dicom bits stored beyond bits allocated",
            dicom_series(3, |s| s.bits_stored = 17),
            &["scan", "--iso", "100"],
            "BitsStored 17 with BitsAllocated 16",
        ),
        case(
            "dicom high bit not bits stored - 1",
            dicom_series(3, |s| s.bits_stored = 12)
                .into_iter()
                .map(|(n, b)| {
                    (
                        n,
                        b.replace_first(
                            &[0x28, 0, 2, 1, b'U', b'S', 2, 0, 11, 0],
                            &[0x28, 0, 2, 1, b'U', b'S', 2, 0, 15, 0],
                        ),
                    )
                })
                .collect(),
            &["scan", "--iso", "100"],
            "HighBit 15 with BitsStored 12",
        ),
        case(
            "dicom rescale slope 1e308",
            dicom_series(3, |s| s.slope = 1e308),
            &["scan", "--iso", "100"],
            "beyond single precision",
        ),
        // 10. A third-party decoder's chatter (OpenJPEG logs on a damaged codestream) is
        // not printed: one line.
        case(
            "dicom garbage jpeg 2000 frame",
            dicom_series_encoded(3, |_| {}, |_| Some(("1.2.840.10008.1.2.4.90", vec![0xFF, 0x4F, 0xFF, 0x51, 0, 0x29, 7, 7]))),
            &["scan", "--iso", "100"],
            "scan/s0.dcm",
        ),
        // 11. Messages that misled.
        case(
            "dicom unknown transfer syntax",
            // Written as JPEG 2000, then renamed in the meta group (same length).
            dicom_series_encoded(3, |_| {}, |_| Some(("1.2.840.10008.1.2.4.91", vec![0; 24])))
                .into_iter()
                .map(|(n, b)| (n, b.replace_first(b"1.2.840.10008.1.2.4.91", b"1.2.840.99999.1.2.4.91")))
                .collect(),
            &["scan", "--iso", "100"],
            "1.2.840.99999.1.2.4.91",
        ),
        case(
            "nifti dim[0] 9 named as stored",
            vec![("d.nii", nifti([4, 4, 4, 1], |h| put_i16(h, 40, 9)))],
            &["d.nii", "--iso", "1"],
            "dim[0] is 9, expected 1 to 7",
        ),
        case(
            "tiff rgb named by its tags",
            vec![("rgb/s1.tif", rgb_tiff()), ("rgb/s2.tif", rgb_tiff()), ("rgb/s3.tif", rgb_tiff())],
            &["rgb", "--iso", "1"],
            "3 samples per pixel of 16 bits, RGB",
        ),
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

#[test]
fn hostile_inputs_are_refused_in_one_clean_line() {
    run_cases(cases());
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
    // No surface (exit 5), refused like a bad input otherwise.
    assert_eq!(run.code, 5, "{run}");
    let run = Run { code: 1, ..run };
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
