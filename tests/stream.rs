//! Volumes read in windows of slices (`--stream`, or a raw volume larger than
//! `--max-memory`): the same files and reports as in memory, for every sample type, byte
//! order, frame and format, with windows of two slices up to the whole volume; refusals of
//! what cannot be streamed; and a volume larger than the address space the run may use.

use crate::util::*;
use serde_json::Value;

/// A field with many components, tunnels, thin parts and objects cut by every border side:
/// a sum of waves in `dims` samples, scaled to about -1000..1000.
fn waves(dims: [usize; 3]) -> Vec<f64> {
    sample(dims, |[x, y, z]| {
        let (x, y, z) = (x as f64, y as f64, z as f64);
        let v = (0.55 * x).sin() * (0.43 * y + 0.3).cos()
            + (0.37 * z + 0.21 * x).sin()
            + 0.6 * (0.29 * (x + y - z)).cos();
        (400.0 * v).round()
    })
}

/// The bytes of `values` as samples of `dtype` ("u8", "i16", "u16", "f32", "f64") in the
/// byte order `endian` ("little" or "big").
fn encode(values: &[f64], dtype: &str, endian: &str) -> Vec<u8> {
    let big = endian == "big";
    let mut out = Vec::new();
    for &v in values {
        let bytes: Vec<u8> = match dtype {
            "u8" => vec![((v + 1000.0) / 8.0).clamp(0.0, 255.0) as u8],
            "i16" => {
                if big {
                    (v as i16).to_be_bytes().to_vec()
                } else {
                    (v as i16).to_le_bytes().to_vec()
                }
            }
            "u16" => {
                let u = (v + 1000.0) as u16;
                if big {
                    u.to_be_bytes().to_vec()
                } else {
                    u.to_le_bytes().to_vec()
                }
            }
            "f32" => {
                if big {
                    (v as f32 / 7.0).to_be_bytes().to_vec()
                } else {
                    (v as f32 / 7.0).to_le_bytes().to_vec()
                }
            }
            "f64" => {
                if big {
                    (v / 7.0).to_be_bytes().to_vec()
                } else {
                    (v / 7.0).to_le_bytes().to_vec()
                }
            }
            _ => unreachable!("a dtype of the test"),
        };
        out.extend(bytes);
    }
    out
}

/// The report without what differs between two runs of the same mesh: times, paths, the
/// command line and how the input was read.
fn comparable(mut r: Value) -> Value {
    r["mcube"]["command_line"] = Value::Null;
    r["input"]["path"] = Value::Null;
    r["input"]["streamed"] = Value::Null;
    r["output"]["path"] = Value::Null;
    for stage in r["stages"].as_array_mut().unwrap() {
        stage["seconds"] = Value::Null;
    }
    r
}

fn report(cli: &Cli, name: &str) -> Value {
    serde_json::from_slice(&std::fs::read(cli.path(name)).unwrap()).unwrap()
}

/// Runs the volume in `raw` whole and streamed with each `--max-memory` of `limits`, and
/// asserts the same bytes and reports; returns the streamed reports.
#[track_caller]
fn assert_streams_alike(cli: &Cli, args: &[&str], out: &str, limits: &[&str]) -> Vec<Value> {
    let whole = cli.run(&[args, &["-q", "-o", out, "--report", "whole.json"]].concat());
    assert_eq!(whole.code, 0, "{whole}");
    let expected = std::fs::read(cli.path(out)).unwrap();
    let expected_report = report(cli, "whole.json");
    assert!(expected_report["input"]["streamed"].is_null(), "{expected_report}");
    let mut reports = Vec::new();
    for limit in limits {
        let streamed_out = format!("streamed-{out}");
        let run = cli.run(
            &[
                args,
                &["--stream", "--max-memory", limit, "-q", "-o", &streamed_out, "--report", "streamed.json"],
            ]
            .concat(),
        );
        assert_eq!(run.code, 0, "{run}");
        let got = std::fs::read(cli.path(&streamed_out)).unwrap();
        assert!(got == expected, "{:?} with --max-memory {limit}: the streamed file differs", args);
        let r = report(cli, "streamed.json");
        assert!(r["input"]["streamed"]["windows"].as_u64().unwrap() >= 1, "{r}");
        assert_eq!(
            comparable(r.clone()),
            comparable(expected_report.clone()),
            "{args:?} --max-memory {limit}"
        );
        reports.push(r);
    }
    reports
}

#[test]
fn streamed_meshes_are_the_meshes_made_in_memory() {
    let cli = Cli::new();
    let dims = [37, 29, 23];
    let values = waves(dims);
    let cases: [(&str, &str, &str, &[&str]); 20] = [
        ("i16", "little", "0", &["--iso", "100"]),
        // Centred: written from a copy on disk once the bounding box is known.
        ("i16", "big", "0", &["--iso", "-250", "--frame", "ras", "--center"]),
        ("u16", "little", "0", &["--iso", "1100", "--center", "--format", "ply"]),
        ("f32", "big", "0", &["--iso", "10.5", "--center", "--format", "obj", "--frame", "voxel"]),
        ("i16", "little", "0", &["--iso", "100", "--center", "--keep-largest", "2", "--smooth", "4"]),
        // Normals of the final mesh (area-weighted), handed on a chunk late.
        ("i16", "little", "0", &["--iso", "100", "--normals", "--smooth", "3", "--format", "ply"]),
        ("u16", "big", "0", &["--iso", "1100", "--normals", "--keep-largest", "1", "--format", "obj"]),
        (
            "i16",
            "big",
            "0",
            &["--iso", "-250", "--normals", "--decimate", "0.5", "--center", "--format", "ply", "--ascii"],
        ),
        // Normals from the field, made window by window (centred: kept in the copy).
        ("i16", "little", "0", &["--iso", "100", "--normals", "--format", "ply"]),
        ("u16", "big", "0", &["--iso", "1100", "--normals", "--format", "obj", "--frame", "ras", "--center"]),
        (
            "f32",
            "little",
            "0",
            &["--iso", "10.5", "--normals", "--format", "ply", "--ascii", "--frame", "voxel"],
        ),
        ("i16", "big", "0", &["--iso", "5000", "--allow-empty", "--normals", "--format", "ply"]),
        ("u8", "little", "0", &["--iso", "140", "--no-cap"]),
        ("u16", "big", "64", &["--iso", "1100", "--format", "ply"]),
        ("u16", "little", "0", &["--iso", "900", "--format", "ply", "--ascii", "--no-cap"]),
        ("f32", "little", "0", &["--iso", "10.5", "--format", "obj", "--frame", "voxel"]),
        ("f64", "big", "16", &["--iso", "-20", "--format", "stl", "--ascii"]),
        ("i16", "little", "0", &["--iso", "100", "--smooth", "5", "--decimate", "0.5"]),
        // Above every sample: an empty mesh, though the capped sweep made none either.
        ("i16", "little", "0", &["--iso", "5000", "--allow-empty"]),
        // Below every sample: the capped sweep makes the box, and the empty mesh replaces it.
        ("u8", "little", "0", &["--iso", "-5", "--allow-empty", "--frame", "ras"]),
    ];
    for (dtype, endian, header, extra) in cases {
        let name = format!("v-{dtype}-{endian}-{header}.raw");
        let mut bytes = vec![7u8; header.parse().unwrap()];
        bytes.extend(encode(&values, dtype, endian));
        std::fs::write(cli.path(&name), bytes).unwrap();
        let mut args =
            vec![name.as_str(), "--dims", "37,29,23", "--dtype", dtype, "--spacing", "0.7,0.8,1.3"];
        args.extend(["--endian", endian, "--header-bytes", header]);
        args.extend(extra);
        let plane = 37 * 29 * encode(&[0.0], dtype, endian).len();
        // Windows of two slices (the least), of three, of seven, and the whole volume.
        let limits: Vec<String> =
            [1, 4 * 3 * plane, 4 * 7 * plane, 1 << 30].iter().map(|b| b.to_string()).collect();
        let limits: Vec<&str> = limits.iter().map(String::as_str).collect();
        let out = ["ply", "obj"].iter().find(|f| extra.contains(f)).map_or("mesh.stl", |f| {
            if *f == "ply" {
                "mesh.ply"
            } else {
                "mesh.obj"
            }
        });
        let reports = assert_streams_alike(&cli, &args, out, &limits);
        let windows: Vec<u64> =
            reports.iter().map(|r| r["input"]["streamed"]["window_planes"].as_u64().unwrap()).collect();
        // Streamed smoothing reads windows of 17 slices at most.
        let whole = if extra.contains(&"--smooth") { 17 } else { 23 };
        assert_eq!(windows, [2, 3, 7, whole], "{args:?}");
        // The mesh goes to its file as it is made, centred too (here the decimation's band
        // holds the whole mesh, so it decimates as in memory).
        let as_made = !extra.contains(&"--allow-empty");
        for r in &reports {
            assert_eq!(r["input"]["streamed"]["mesh_streamed"], as_made, "{args:?}");
        }
    }
}

#[test]
fn a_raw_volume_larger_than_the_limit_streams_without_asking() {
    let cli = Cli::new();
    let dims = [40, 40, 40];
    write_raw_i16(&cli.path("w.raw"), &waves(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let args = ["w.raw", "--dims", "40,40,40", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "0"];
    let whole = cli.run(&[&args[..], &["-q", "-o", "a.stl", "--report", "a.json"]].concat());
    assert_eq!(whole.code, 0, "{whole}");
    // 128 000 bytes of samples against a limit of 100 000.
    let small = cli
        .run(&[&args[..], &["-v", "--max-memory", "100000", "-o", "b.stl", "--report", "b.json"]].concat());
    assert_eq!(small.code, 0, "{small}");
    assert!(small.stderr.contains("streamed in"), "{small}");
    assert_eq!(std::fs::read(cli.path("a.stl")).unwrap(), std::fs::read(cli.path("b.stl")).unwrap());
    let r = report(&cli, "b.json");
    assert_eq!(r["input"]["streamed"]["window_planes"], 7, "{r}");
    assert_eq!(comparable(r), comparable(report(&cli, "a.json")));
    // Normals from the field stream too: the same file as in memory.
    let normals = ["--normals", "--format", "ply", "-q"];
    let whole = cli.run(&[&args[..], &normals, &["-o", "c.ply"]].concat());
    let small = cli.run(
        &[&args[..], &normals, &["--max-memory", "100000", "-o", "d.ply", "--report", "d.json"]].concat(),
    );
    assert_eq!((whole.code, small.code), (0, 0), "{whole}\n{small}");
    assert_eq!(std::fs::read(cli.path("c.ply")).unwrap(), std::fs::read(cli.path("d.ply")).unwrap());
    assert_eq!(report(&cli, "d.json")["input"]["streamed"]["mesh_streamed"], true);
    // To standard output the mesh is held whole, with the same normals.
    let piped = cli.run(&[&args[..], &normals, &["--max-memory", "100000", "-o", "-"]].concat());
    assert_eq!(piped.code, 0, "{piped}");
    assert!(piped.stdout == std::fs::read(cli.path("c.ply")).unwrap(), "the piped mesh differs");
}

#[test]
fn an_iso_outside_the_values_is_refused_alike_when_streaming_is_asked_for() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("w.raw"), &waves([20, 20, 20]).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let raw = ["w.raw", "--dims", "20,20,20", "--dtype", "i16", "--spacing", "1,1,1", "--stream"];
    for extra in [&["-o", "x.stl"][..], &["--normals", "--format", "ply", "-o", "n.ply"]] {
        let run = cli.run(&[&raw[..], &["--iso", "5000"], extra].concat());
        assert_eq!(run.code, 5, "{run}");
        assert_eq!(run.stderr.lines().count(), 1, "{run}");
        assert!(run.stderr.contains("no surface at iso 5000"), "{run}");
        assert!(cli.files().iter().all(|f| f == "w.raw"), "{:?}", cli.files());
    }
    // An iso above every sample: the same refusal whole and streamed, and with
    // --allow-empty the same empty mesh.
    let whole = cli.run(&[&raw[..8], &["--iso", "5000", "-o", "x.stl"]].concat());
    let streamed = cli.run(&[&raw[..], &["--iso", "5000", "-o", "x.stl"]].concat());
    assert_eq!((whole.code, whole.stderr.clone()), (streamed.code, streamed.stderr.clone()));
    let a = cli.run(&[&raw[..8], &["--iso", "5000", "--allow-empty", "-q", "-o", "a.stl"]].concat());
    let b = cli.run(&[&raw[..], &["--iso", "5000", "--allow-empty", "-q", "-o", "b.stl"]].concat());
    assert_eq!((a.code, b.code), (0, 0), "{a}\n{b}");
    assert_eq!(std::fs::read(cli.path("a.stl")).unwrap(), std::fs::read(cli.path("b.stl")).unwrap());
}

/// A NIfTI-1 file of `frames` volumes of `dims` samples (`datatype` 4: int16, 16: float32),
/// an oblique sform, scl_slope 2 and scl_inter -100, and the samples `data`.
fn nifti1(dims: [i16; 3], frames: i16, datatype: i16, data: &[u8]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &348i32.to_le_bytes());
    let ndim = if frames > 1 { 4i16 } else { 3 };
    for (i, d) in [ndim, dims[0], dims[1], dims[2], frames, 1, 1, 1].iter().enumerate() {
        put(&mut h, 40 + 2 * i, &d.to_le_bytes());
    }
    put(&mut h, 70, &datatype.to_le_bytes());
    put(&mut h, 72, &(if datatype == 4 { 16i16 } else { 32 }).to_le_bytes());
    for (i, p) in [1.0f32, 0.9, 0.8, 1.7, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
        put(&mut h, 76 + 4 * i, &p.to_le_bytes());
    }
    put(&mut h, 108, &352f32.to_le_bytes());
    put(&mut h, 112, &2f32.to_le_bytes());
    put(&mut h, 116, &(-100f32).to_le_bytes());
    put(&mut h, 254, &1i16.to_le_bytes());
    let rows = [[0.87f32, -0.2, 0.1, -30.0], [0.25, 0.78, -0.3, 12.5], [-0.05, 0.33, 1.6, 4.0]];
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            put(&mut h, 280 + 16 * r + 4 * c, &v.to_le_bytes());
        }
    }
    put(&mut h, 344, b"n+1\0");
    h.extend_from_slice(data);
    h
}

#[test]
fn uncompressed_nifti_streams_alike_with_its_rescale_affine_and_frames() {
    let cli = Cli::new();
    let dims = [31, 26, 19];
    let a = waves(dims);
    let b: Vec<f64> = a.iter().map(|v| -0.8 * v + 50.0).collect();
    let cases: [(&str, i16, &str); 2] = [("i16", 4, "i16"), ("f32", 16, "f32")];
    for (name, datatype, dtype) in cases {
        let mut data = encode(&a, dtype, "little");
        data.extend(encode(&b, dtype, "little"));
        let file = format!("{name}.nii");
        std::fs::write(cli.path(&file), nifti1([31, 26, 19], 2, datatype, &data)).unwrap();
        for frame in ["0", "1"] {
            let args = [file.as_str(), "--iso", "60", "--frame-index", frame];
            let plane = 31 * 26 * encode(&[0.0], dtype, "little").len();
            let limits: Vec<String> = [1, 4 * 4 * plane, 1 << 30].iter().map(|b| b.to_string()).collect();
            let limits: Vec<&str> = limits.iter().map(String::as_str).collect();
            let reports = assert_streams_alike(&cli, &args, "n.stl", &limits);
            assert_eq!(reports[0]["input"]["format"], "NIfTI-1");
            assert_eq!(reports[1]["input"]["streamed"]["window_planes"], 4);
        }
    }
}

/// A 1 GiB volume meshed under an address-space limit of 640 MiB (the allocator's
/// per-thread arenas reserve much of it): possible only when the samples are read in
/// windows and dropped.
#[test]
fn a_volume_larger_than_the_address_space_allowed_is_meshed() {
    let cli = Cli::new();
    let (nx, ny, nz) = (1024usize, 1024usize, 1024usize);
    let path = cli.path("big.raw");
    {
        // Zeros (sparse), and a ball of 200 around a point near the middle.
        use std::io::{Seek, SeekFrom, Write};
        let mut f = std::fs::File::create(&path).unwrap();
        f.set_len((nx * ny * nz) as u64).unwrap();
        let (c, r) = ([500.0, 520.0, 260.0], 9.5f64);
        for z in 245..276 {
            for y in 505..536 {
                let row: Vec<u8> = (485..516)
                    .map(|x| {
                        let d = ((x as f64 - c[0]).powi(2)
                            + (y as f64 - c[1]).powi(2)
                            + (z as f64 - c[2]).powi(2))
                        .sqrt();
                        if d < r {
                            200
                        } else {
                            0
                        }
                    })
                    .collect();
                f.seek(SeekFrom::Start(((z * ny + y) * nx + 485) as u64)).unwrap();
                f.write_all(&row).unwrap();
            }
        }
    }
    let args = [
        "--as=671088640",
        env!("CARGO_BIN_EXE_mcube"),
        "big.raw",
        "--dims",
        "1024,1024,1024",
        "--dtype",
        "u8",
        "--spacing",
        "0.1,0.1,0.1",
        "--iso",
        "100",
        "--threads",
        "2",
    ];
    let limited = |extra: &[&str]| {
        std::process::Command::new("prlimit")
            .args(args)
            .args(extra)
            .current_dir(cli.dir.path())
            .env_clear()
            .output()
            .expect("prlimit (util-linux) runs")
    };
    let streamed = limited(&["--max-memory", "64M", "--report", "s.json", "-q", "-o", "s.stl"]);
    assert!(streamed.status.success(), "{}", String::from_utf8_lossy(&streamed.stderr));
    let r = report(&cli, "s.json");
    assert_eq!(r["input"]["streamed"]["window_planes"], 16, "{r}");
    assert_eq!(r["mesh"]["checks"]["passed"], true, "{r}");
    assert_eq!(r["mesh"]["components"], 1, "{r}");
    // Whole, it does not fit (the samples alone are 1 GiB).
    let whole = limited(&["--max-memory", "2G", "-q", "-o", "w.stl"]);
    assert_eq!(whole.status.code(), Some(1), "{}", String::from_utf8_lossy(&whole.stderr));
}

#[test]
fn slice_stacks_stream_alike_and_name_the_same_bad_slice() {
    use crate::stack::{write_png, write_tiff_i16};
    let cli = Cli::new();
    let dims = [23, 19, 17];
    let values = waves(dims);
    let plane = |z: usize| &values[z * 23 * 19..(z + 1) * 23 * 19];
    for dir in ["png", "tif", "raw"] {
        std::fs::create_dir(cli.path(dir)).unwrap();
    }
    for z in 0..17 {
        let u: Vec<u16> = plane(z).iter().map(|v| (v + 1000.0) as u16).collect();
        write_png(&cli.path(&format!("png/s{z}.png")), 23, 19, true, &u);
        let i: Vec<i16> = plane(z).iter().map(|&v| v as i16).collect();
        write_tiff_i16(&cli.path(&format!("tif/s{z}.tif")), 23, 19, &[&i], None);
        std::fs::write(cli.path(&format!("raw/s{z}.raw")), encode(plane(z), "i16", "big")).unwrap();
    }
    let pages: Vec<Vec<i16>> = (0..17).map(|z| plane(z).iter().map(|&v| v as i16).collect()).collect();
    let pages: Vec<&[i16]> = pages.iter().map(Vec::as_slice).collect();
    write_tiff_i16(&cli.path("pages.tif"), 23, 19, &pages, None);
    let spacing = ["--spacing", "0.5,0.6,1.1"];
    let cases: [&[&str]; 4] = [
        &["png", "--iso", "1000"],
        &["tif", "--iso", "-30", "--frame", "ras"],
        &["raw", "--dims", "23,19", "--dtype", "i16", "--endian", "big", "--iso", "250"],
        &["pages.tif", "--iso", "-30"],
    ];
    for case in cases {
        let args = [case, &spacing[..]].concat();
        let plane_bytes = 23 * 19 * 2;
        let limits: Vec<String> = [1, 4 * 5 * plane_bytes, 1 << 30].iter().map(|b| b.to_string()).collect();
        let limits: Vec<&str> = limits.iter().map(String::as_str).collect();
        let reports = assert_streams_alike(&cli, &args, "k.stl", &limits);
        assert_eq!(reports[0]["input"]["format"], "stack");
        assert_eq!(reports[0]["input"]["stack"]["slices"], 17);
        assert_eq!(reports[1]["input"]["streamed"]["window_planes"], 5);
    }
    // A slice of another size deep in the stack: the same one-line refusal either way.
    write_png(&cli.path("png/s11.png"), 22, 19, true, &vec![5u16; 22 * 19]);
    let args = ["png", "--spacing", "0.5,0.6,1.1", "--iso", "1000", "-o", "bad.stl"];
    let whole = cli.run(&args);
    let streamed = cli.run(&[&args[..], &["--stream", "--max-memory", "1"]].concat());
    assert_eq!(whole.code, 1, "{whole}");
    assert!(whole.stderr.contains("s11.png") && whole.stderr.contains("22x19"), "{whole}");
    assert_eq!((whole.code, &whole.stderr), (streamed.code, &streamed.stderr));
    assert!(!cli.files().iter().any(|f| f.starts_with("bad") || f.ends_with(".part")), "{:?}", cli.files());
    // A page of another size deep in a multi-page TIFF: the same.
    {
        use tiff::encoder::{colortype::GrayI16, TiffEncoder};
        let mut encoder = TiffEncoder::new(std::fs::File::create(cli.path("bad.tif")).unwrap()).unwrap();
        for (z, page) in pages.iter().enumerate() {
            match z {
                11 => encoder.write_image::<GrayI16>(22, 19, &page[..22 * 19]).unwrap(),
                _ => encoder.write_image::<GrayI16>(23, 19, page).unwrap(),
            }
        }
    }
    let args = ["bad.tif", "--spacing", "0.5,0.6,1.1", "--iso", "-30", "-o", "bad.stl"];
    let whole = cli.run(&args);
    let streamed = cli.run(&[&args[..], &["--stream", "--max-memory", "1"]].concat());
    assert_eq!(whole.code, 1, "{whole}");
    assert!(whole.stderr.contains("page 12: 22x19"), "{whole}");
    assert_eq!((whole.code, &whole.stderr), (streamed.code, &streamed.stderr));
    assert!(!cli.files().iter().any(|f| f == "bad.stl" || f.ends_with(".part")), "{:?}", cli.files());
}

/// A signal during a long streamed extraction stops it at the next window: exit 130, no
/// mesh and no temporary file, and a report that says it stopped in the extraction.
#[test]
fn a_streamed_extraction_stops_on_a_signal() {
    let cli = Cli::new();
    // 2 GiB of zeros (sparse), read in windows of 16 MiB: seconds of work; PLY, whose
    // section files beside the output must go too.
    std::fs::File::create(cli.path("zeros.raw")).unwrap().set_len(2048 * 2048 * 512).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mcube"))
        .args(["zeros.raw", "--dims", "2048,2048,512", "--dtype", "u8", "--spacing", "1,1,1", "--iso", "0.5"])
        .args(["--allow-empty", "--stream", "--max-memory", "64M", "-o", "z.ply", "--report", "z.json"])
        .current_dir(cli.dir.path())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(child.try_wait().unwrap().is_none(), "the run ended before the signal");
    assert!(std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    let r = report(&cli, "z.json");
    assert_eq!(r["error"]["kind"], "interrupted", "{r}");
    assert_eq!(r["error"]["stage"], "extract", "{r}");
    assert_eq!(cli.files(), ["z.json", "zeros.raw"]);
}

/// The mesh of `waves` streamed through `extract_planes_to` in windows of `window` planes,
/// with defects put in chunk by chunk when `defects` (flipped, duplicated, missing and
/// invalid triangles, vertices moved onto their neighbours): the checker, components and
/// measures gathered from the chunks, and the whole mesh they make.
fn gathered(
    window: usize,
    cap: bool,
    defects: bool,
) -> (mcube::mesh::check::Findings, Vec<mcube::mesh::Component>, (f64, f64), mcube::mesh::Mesh) {
    use mcube::mesh::{Chunk, Mesh, StreamedCheck, StreamedComponents, StreamedMeasures};
    use mcube::volume::{Geometry, Rescale, Samples};
    let dims = [37, 29, 23];
    let values = waves(dims);
    let geometry = Geometry::scaled([0.7, 0.8, 1.3]);
    let options = mcube::mc33::ExtractOptions::new().iso(650.0).cap(cap);
    let plane = dims[0] * dims[1];
    let mut read = |z: std::ops::Range<usize>, _: Option<Samples>| -> Result<Samples, ()> {
        Ok(Samples::F64(values[z.start * plane..z.end * plane].to_vec()))
    };
    let (mut check, mut sets, mut measures) =
        (StreamedCheck::new(), StreamedComponents::new(), StreamedMeasures::new());
    let mut whole = Mesh::default();
    let mut made = 0usize;
    let mut consume = |chunk: Chunk<'_>| -> Result<(), ()> {
        for (k, p) in chunk.new_positions().iter().enumerate() {
            let v = chunk.new_from as usize + k;
            // A vertex on its predecessor's position (a coincident pair in one chunk).
            let moved = defects && v % 97 == 5 && v > chunk.base as usize;
            whole.positions.push(if moved { whole.positions[v - 1] } else { *p });
        }
        let mut triangles = Vec::new();
        for t in chunk.triangles {
            made += 1;
            match made % 211 {
                _ if !defects => triangles.push(*t),
                50 => triangles.push([t[0], t[2], t[1]]),
                71 => triangles.extend([*t, *t]),
                89 => {}
                113 => triangles.push([t[0], t[0], t[1]]),
                _ => triangles.push(*t),
            }
        }
        whole.triangles.extend(&triangles);
        let chunk = Chunk {
            base: chunk.base,
            positions: &whole.positions[chunk.base as usize..],
            new_from: chunk.new_from,
            triangles: &triangles,
        };
        check.add(chunk);
        sets.add(chunk);
        measures.add(chunk);
        Ok(())
    };
    mcube::mc33::extract_planes_to(
        dims,
        &geometry,
        Rescale::IDENTITY,
        &options,
        window,
        &mut read,
        &mut consume,
        &|_, _| {},
    )
    .unwrap();
    let findings = check.finish(sets.count());
    let closed_manifold = findings.is_closed() && findings.is_manifold();
    (findings, sets.finish(closed_manifold), measures.value(), whole)
}

#[test]
fn checks_components_and_measures_gathered_chunk_by_chunk_are_those_of_the_whole_mesh() {
    for defects in [false, true] {
        for cap in [true, false] {
            for window in [2, 3, 7, 30] {
                let (findings, components, measures, whole) = gathered(window, cap, defects);
                let expected = mcube::mesh::check::validate(&whole);
                assert_eq!(findings, expected, "window {window}, cap {cap}, defects {defects}");
                let closed_manifold = expected.is_closed() && expected.is_manifold();
                assert!(components == mcube::mesh::components(&whole, closed_manifold), "window {window}");
                let (area, volume) = mcube::mesh::area_and_volume(&whole);
                assert_eq!(measures.0.to_bits(), area.to_bits());
                assert_eq!(measures.1.to_bits(), volume.to_bits());
                assert!(expected.components > 5, "{expected:?}");
                if defects {
                    // Every kind of defect put in was seen.
                    let f = &expected;
                    for (what, n) in [
                        ("boundary", f.boundary_edges),
                        ("misoriented", f.misoriented_edges),
                        ("duplicate", f.duplicate_triangles),
                        ("invalid", f.invalid_triangles),
                        ("coincident", f.coincident_vertices),
                    ] {
                        assert!(n > 0, "no {what}: {f:?}");
                    }
                } else {
                    assert_eq!(expected.is_watertight(), cap, "{expected:?}");
                }
            }
        }
    }
}

#[test]
fn slices_closer_than_f32_can_tell_apart_are_held_whole_and_refused_alike() {
    let cli = Cli::new();
    let dims = [23, 19, 17];
    std::fs::write(cli.path("w.raw"), encode(&waves(dims), "i16", "little")).unwrap();
    // At 1e-43 mm the positions are subnormal f32 values a few units apart: zero-area
    // triangles and coincident vertices, found alike whole and streamed (the streamed
    // mesh is then held whole: its coincident vertices may lie windows apart).
    let args =
        ["w.raw", "--dims", "23,19,17", "--dtype", "i16", "--spacing", "1e-43,1e-43,1e-43", "--iso", "100"];
    let mut reports = Vec::new();
    for (out, extra) in [("a.stl", &[][..]), ("b.stl", &["--stream", "--max-memory", "1"][..])] {
        let json = format!("{out}.json");
        let run = cli.run(&[&args[..], extra, &["--strict", "-q", "-o", out, "--report", &json]].concat());
        assert_eq!(run.code, 3, "{run}");
        assert!(!cli.path(out).exists(), "{out} was kept");
        reports.push(report(&cli, &json));
    }
    let defects = &reports[0]["mesh"]["checks"]["defects"];
    assert!(defects.as_array().unwrap().len() >= 2, "{defects}");
    assert_eq!(reports[1]["input"]["streamed"]["mesh_streamed"], false, "{}", reports[1]);
    let [a, b] = [&reports[0], &reports[1]].map(|r| {
        let mut r = comparable(r.clone());
        r["output"]["path"] = Value::Null;
        r
    });
    assert_eq!(a, b);
}

/// An NRRD header for a 33 x 27 x 21 volume of `ty` in `endian` order, oblique, with
/// `more` fields (encoding, skips, data file) before the end.
fn nrrd_header(ty: &str, endian: &str, more: &str) -> String {
    format!(
        "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: 33 27 21\nendian: {endian}\n\
         space: right-anterior-superior\nspace directions: (0.7,0.1,0) (0,0.8,0) (0.05,0,1.3)\n\
         space origin: (10,-20,30)\n{more}"
    )
}

/// A MetaImage header for the same volume, with `more` fields, ending with the data file.
fn metaimage_header(ty: &str, msb: bool, more: &str) -> String {
    format!(
        "ObjectType = Image\nNDims = 3\nDimSize = 33 27 21\nElementType = {ty}\n\
         ElementSpacing = 0.7 0.8 1.3\nOffset = 1 -2 3\nTransformMatrix = 1 0 0 0 0.8 0.6 0 -0.6 0.8\n\
         ElementByteOrderMSB = {}\n{more}",
        if msb { "True" } else { "False" }
    )
}

#[test]
fn nrrd_metaimage_and_gzipped_nifti_stream_alike_in_every_layout() {
    let cli = Cli::new();
    let values = waves([33, 27, 21]);
    let (i16le, u16be, f32le) =
        (encode(&values, "i16", "little"), encode(&values, "u16", "big"), encode(&values, "f32", "little"));
    let write = |name: &str, bytes: &[u8]| std::fs::write(cli.path(name), bytes).unwrap();
    let cat = |a: &[u8], b: &[u8]| [a, b].concat();
    // Nine data files of 2079 samples each: the files' ends fall inside planes.
    let ninths = |bytes: &[u8]| bytes.chunks(bytes.len() / 9).map(<[u8]>::to_vec).collect::<Vec<_>>();
    // NRRD: raw attached after a byte skip; gzip attached; raw detached, ending the file;
    // gzip detached over nine files, each after a line that is skipped.
    let skip = nrrd_header("short", "little", "encoding: raw\nbyte skip: 5\n\n");
    write("a.nrrd", &cat(skip.as_bytes(), &cat(b"12345", &i16le)));
    let gz = nrrd_header("ushort", "big", "encoding: gzip\n\n");
    write("b.nrrd", &cat(gz.as_bytes(), &gzip(&u16be)));
    write(
        "c.nhdr",
        nrrd_header("float", "little", "encoding: raw\nbyte skip: -1\ndata file: c.raw\n").as_bytes(),
    );
    write("c.raw", &cat(&[9u8; 100], &f32le));
    let list = "encoding: gzip\nline skip: 1\ndata file: d.%02d.gz 1 9 1\n";
    write("d.nhdr", nrrd_header("short", "little", list).as_bytes());
    for (k, part) in ninths(&i16le).iter().enumerate() {
        write(&format!("d.{:02}.gz", k + 1), &cat(b"a line to skip\n", &gzip(part)));
    }
    // MetaImage: raw after HeaderSize bytes; zlib attached; raw over a LIST of nine files.
    let local = metaimage_header("MET_FLOAT", false, "HeaderSize = 3\nElementDataFile = LOCAL\n");
    write("e.mha", &cat(local.as_bytes(), &cat(b"xyz", &f32le)));
    let zipped = metaimage_header("MET_USHORT", true, "CompressedData = True\nElementDataFile = LOCAL\n");
    write("f.mha", &cat(zipped.as_bytes(), &zlib(&u16be)));
    let names: Vec<String> = (0..9).map(|k| format!("g{k}.raw")).collect();
    let listed = format!("ElementDataFile = LIST\n{}\n", names.join("\n"));
    write("g.mhd", metaimage_header("MET_SHORT", false, &listed).as_bytes());
    for (name, part) in names.iter().zip(ninths(&i16le)) {
        write(name, &part);
    }
    // Gzipped NIfTI-1 of two frames, the second meshed.
    let b: Vec<f64> = values.iter().map(|v| -0.8 * v + 50.0).collect();
    let frames = cat(&i16le, &encode(&b, "i16", "little"));
    write("h.nii.gz", &gzip(&nifti1([33, 27, 21], 2, 4, &frames)));
    let cases = [
        ("a.nrrd", "100", 2, "NRRD"),
        ("b.nrrd", "1100", 2, "NRRD"),
        ("c.nhdr", "10.5", 4, "NRRD"),
        ("d.nhdr", "-250", 2, "NRRD"),
        ("e.mha", "-20", 4, "MetaImage"),
        ("f.mha", "900", 2, "MetaImage"),
        ("g.mhd", "100", 2, "MetaImage"),
        ("h.nii.gz", "60", 2, "NIfTI-1"),
    ];
    for (file, iso, width, format) in cases {
        let mut args = vec![file, "--iso", iso];
        if file == "h.nii.gz" {
            args.extend(["--frame-index", "1"]);
        }
        let plane = 33 * 27 * width;
        let limits: Vec<String> = [1, 4 * 5 * plane, 1 << 30].iter().map(|b| b.to_string()).collect();
        let limits: Vec<&str> = limits.iter().map(String::as_str).collect();
        let reports = assert_streams_alike(&cli, &args, "m.stl", &limits);
        assert_eq!(reports[0]["input"]["format"], format, "{file}");
        assert_eq!(reports[0]["input"]["streamed"]["window_planes"], 2, "{file}");
        assert_eq!(reports[1]["input"]["streamed"]["window_planes"], 5, "{file}");
    }
    // The frames warning is given once, streamed as whole.
    for stream in [false, true] {
        let mut args = vec!["h.nii.gz", "--iso", "60", "-o", "w.stl"];
        if stream {
            args.extend(["--stream", "--max-memory", "1"]);
        }
        let run = cli.run(&args);
        assert_eq!(run.code, 0, "{run}");
        assert_eq!(run.stderr.matches("2 volumes in the file; meshing the first").count(), 1, "{run}");
    }
}

#[test]
fn damaged_compressed_data_fails_streamed_as_in_memory_and_leaves_no_file() {
    let cli = Cli::new();
    let values = waves([33, 27, 21]);
    let packed = gzip(&encode(&values, "u16", "big"));
    // No space: the header's notes are said once, whole as streamed.
    let header = "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 33 27 21\nendian: big\nencoding: gzip\n\n";
    let n = packed.len();
    // Cut in the middle; the CRC-32 changed (every sample is there, the check fails at the
    // end); data past the samples.
    let mut crc = packed.clone();
    crc[n - 6] ^= 0x40;
    let extra = gzip(&[encode(&values, "u16", "big"), vec![0u8; 2 << 20]].concat());
    let cases: [(&str, Vec<u8>); 3] =
        [("cut.nrrd", packed[..n / 2].to_vec()), ("crc.nrrd", crc), ("extra.nrrd", extra)];
    for (name, data) in &cases {
        std::fs::write(cli.path(name), [header.as_bytes(), data].concat()).unwrap();
    }
    for (name, _) in &cases {
        let whole = cli.run(&[name, "--iso", "1100", "-o", "m.stl"]);
        let streamed = cli.run(&[name, "--iso", "1100", "--stream", "--max-memory", "1", "-o", "m.stl"]);
        assert_ne!(whole.code, 0, "{whole}");
        assert_eq!((whole.code, &whole.stderr), (streamed.code, &streamed.stderr), "{name}");
        assert_eq!(streamed.stderr.lines().count(), 3, "{streamed}");
        assert!(streamed.stderr.lines().last().unwrap().contains(name), "{streamed}");
        let files = cli.files();
        assert!(!files.iter().any(|f| f.ends_with(".stl") || f.contains(".mcube-")), "{files:?}");
    }
}

/// Writes a series of `waves` slices 24 x 20 into `dir`: slice k at an uneven height
/// (steps 0.9, 1.1 and 1.0 mm) and shifted along x (a tilted gantry), its stored values
/// `stored(value, k)`, and its layout set by `layout(slice, k)`.
fn write_wave_series(
    dir: &std::path::Path,
    stored: impl Fn(f64, usize) -> i32,
    layout: impl Fn(&mut crate::dicom_fixtures::Slice, usize),
) {
    use crate::dicom_fixtures::{write_slice, Slice};
    let dims = [24, 20, 15];
    let values = waves(dims);
    std::fs::create_dir_all(dir).unwrap();
    let mut z = 0.0;
    for k in 0..dims[2] {
        let plane = &values[k * 24 * 20..(k + 1) * 24 * 20];
        let mut slice = Slice {
            instance: k as i32 + 1,
            position: [-5.0 + 0.2 * k as f64, -8.0, z],
            pixel_spacing: [0.8, 0.7],
            rows: 20,
            columns: 24,
            stored: plane.iter().map(|&v| stored(v, k)).collect(),
            ..Slice::axial(0.0)
        };
        layout(&mut slice, k);
        write_slice(&dir.join(format!("s{:02}.dcm", (k * 7) % 15)), &slice);
        z += [0.9, 1.1, 1.0][k % 3];
    }
}

#[test]
fn dicom_series_stream_alike_whatever_decides_their_sample_type() {
    let cli = Cli::new();
    // 12-bit signed: the layouts prove int16, no padding (no pass before the windows).
    write_wave_series(&cli.path("a"), |v, _| v as i32 / 2, |s, _| s.bits_stored = 12);
    // 16-bit unsigned with intercepts -1124 and -1100 by slice, and padding in the corner
    // pixels: int16 and the floor known only from the pixels.
    write_wave_series(
        &cli.path("b"),
        |v, k| (v + if k % 2 == 0 { 1124.0 } else { 1100.0 }) as i32,
        |s, k| {
            s.signed = false;
            s.intercept = if k % 2 == 0 { -1124.0 } else { -1100.0 };
            s.padding = Some(0);
            s.stored[0] = 0;
            s.stored[23] = 0;
        },
    );
    // Slope 0.5 on every third slice and padding: float32, and its floor.
    write_wave_series(
        &cli.path("c"),
        |v, k| (v * if k % 3 == 0 { 2.0 } else { 1.0 }) as i32,
        |s, k| {
            s.slope = if k % 3 == 0 { 0.5 } else { 1.0 };
            s.padding = Some(-3000);
            s.stored[5] = -3000;
        },
    );
    // Values beyond int16 (slope 40): float32 from the layouts alone.
    write_wave_series(&cli.path("d"), |v, _| v as i32, |s, _| s.slope = 40.0);
    for (dir, iso, sample_type, width) in
        [("a", "60", "i16", 2), ("b", "120", "i16", 2), ("c", "-35", "f32", 4), ("d", "9000", "f32", 4)]
    {
        let plane = 24 * 20 * width;
        let limits: Vec<String> = [1, 4 * 5 * plane, 1 << 30].iter().map(|b| b.to_string()).collect();
        let limits: Vec<&str> = limits.iter().map(String::as_str).collect();
        let reports = assert_streams_alike(&cli, &[dir, "--iso", iso], "s.stl", &limits);
        let r = &reports[0];
        assert_eq!(r["input"]["format"], "DICOM", "{dir}");
        assert_eq!(r["volume"]["sample_type"], sample_type, "{dir}: {r}");
        assert_eq!(r["volume"]["geometry"], "per-slice", "{dir}: {r}");
        assert_eq!(reports[1]["input"]["streamed"]["window_planes"], 5, "{dir}");
        // Just above the smallest value: the padded pixels are outside only if they take
        // the series' smallest value, not a window's.
        if dir == "b" || dir == "c" {
            let low = r["volume"]["value_range"][0].as_f64().unwrap() + 0.5;
            let reports = assert_streams_alike(&cli, &[dir, "--iso", &low.to_string()], "s.stl", &limits);
            assert!(reports[0]["mesh"]["triangles"].as_u64().unwrap() > 0, "{dir}");
        }
    }
}

/// What an observer of a streamed run is told after each window.
#[derive(Default)]
struct Windows(std::sync::Mutex<Vec<(u64, u64, Option<u64>)>>);

impl mcube::pipeline::Observer for Windows {
    fn streamed(&self, read: u64, total: u64, triangles: Option<u64>) {
        self.0.lock().unwrap().push((read, total, triangles));
    }
}

/// What an observer of a streamed run's passes over its mesh is told: the stage, then the
/// triangles read back of the total.
#[derive(Default)]
struct Passes(std::sync::Mutex<Vec<(String, u64, u64)>>);

impl mcube::pipeline::Observer for Passes {
    fn stage(&self, name: &str) {
        self.0.lock().unwrap().push((name.to_string(), 0, 0));
    }
    fn replayed(&self, done: u64, total: u64) {
        let mut calls = self.0.lock().unwrap();
        let stage = calls.last().map_or_else(String::new, |c| c.0.clone());
        calls.push((stage, done, total));
    }
}

/// Each pass over a streamed mesh's copy tells its observer how far it has read, window by
/// window, up to every triangle extracted: the containers' pass (in `components`), and the
/// last one (in the first stage after the selection).
#[test]
fn the_passes_over_a_streamed_mesh_tell_their_progress() {
    use mcube::pipeline::{run, Job, Outcome, Output, Prep, Settings};
    let cli = Cli::new();
    let dims = [44, 36, 34];
    write_raw_i16(&cli.path("n.raw"), &nested(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let raw = mcube::io::RawOptions {
        dims,
        sample_type: mcube::io::SampleType::I16,
        endian: mcube::io::Endian::Little,
        spacing_mm: [0.5, 0.6, 0.7],
        header_bytes: 0,
    };
    let select = mcube::mesh::SelectOptions { keep_largest: Some(2), min_volume: None, drop_inner: true };
    let prep = Prep { select, smooth: Some(mcube::mesh::SmoothOptions::taubin(5, 0.1)), decimate: None };
    let settings =
        Settings { raw: Some(raw), iso: 0.0, stream: true, max_memory: Some(1), prep, ..Settings::default() };
    let passes = Passes::default();
    let job = Job::new(cli.path("n.raw"), Output::file(cli.path("n.stl")));
    let Outcome::Mesh(outcome) = run(&settings, job, &passes).unwrap() else { panic!("one mesh") };
    let extracted = outcome.summary.prep[0].triangles.0 as u64;
    let calls = passes.0.into_inner().unwrap();
    let read: Vec<&(String, u64, u64)> = calls.iter().filter(|c| c.2 > 0).collect();
    assert!(read.iter().all(|c| c.2 == extracted), "{calls:?}");
    for stage in ["components", "smooth"] {
        let steps: Vec<u64> = read.iter().filter(|c| c.0 == stage).map(|c| c.1).collect();
        assert!(steps.len() > 2, "{stage}: {calls:?}");
        // (A window with no triangles leaves the count where it was.)
        assert!(
            steps.windows(2).all(|w| w[0] <= w[1]) && steps.last() == Some(&extracted),
            "{stage}: {steps:?}"
        );
    }
}

/// A streamed run tells its observer, window by window, the bytes read of the volume and
/// the triangles made so far (not known while the mesh is held whole), which the command
/// shows with its progress bar. The windows are the default ones (a quarter of the memory
/// limit, at most 256 MiB: the limit is the whole process's, shared by the tests running
/// beside this one), so the volume is 520 MiB, sparse: zeros and a ball.
#[test]
fn a_streamed_run_tells_its_observer_what_it_has_read_and_made() {
    use mcube::pipeline::{run, Job, Outcome, Output, Settings};
    use std::io::{Seek, SeekFrom, Write};
    let cli = Cli::new();
    let (n, depth) = (2048usize, 130usize);
    let path = cli.path("sparse.raw");
    let mut f = std::fs::File::create(&path).unwrap();
    f.set_len((n * n * depth) as u64).unwrap();
    for z in 55..76usize {
        for y in 990..1060usize {
            let row: Vec<u8> = (990..1060usize)
                .map(|x| {
                    let d = [x as f64 - 1024.5, y as f64 - 1024.5, (z as f64 - 65.5) * 4.0];
                    if d.iter().map(|v| v * v).sum::<f64>() < 30.0f64.powi(2) {
                        200
                    } else {
                        0
                    }
                })
                .collect();
            f.seek(SeekFrom::Start(((z * n + y) * n + 990) as u64)).unwrap();
            f.write_all(&row).unwrap();
        }
    }
    drop(f);
    let raw = mcube::io::RawOptions {
        dims: [n, n, depth],
        sample_type: mcube::io::SampleType::U8,
        endian: mcube::io::Endian::Little,
        spacing_mm: [1.0, 1.0, 4.0],
        header_bytes: 0,
    };
    let total = (n * n * depth) as u64;
    for held in [false, true] {
        // A stream keeps the mesh whole (binary STL's count comes first).
        let settings = Settings { raw: Some(raw.clone()), iso: 100.0, stream: true, ..Settings::default() };
        let output =
            if held { Output::Stream(Box::new(std::io::sink())) } else { Output::file(cli.path("ball.stl")) };
        let windows = Windows::default();
        let outcome = run(&settings, Job::new(path.clone(), output), &windows).unwrap();
        let Outcome::Mesh(outcome) = outcome else { panic!("one mesh") };
        let triangles = outcome.summary.triangle_count as u64;
        assert!(triangles > 1000, "{triangles}");
        let calls = windows.0.into_inner().unwrap();
        assert!(calls.len() >= 3, "{calls:?}");
        assert!(calls.iter().all(|c| c.1 == total), "{calls:?}");
        assert!(calls.windows(2).all(|w| w[0].0 < w[1].0), "{calls:?}");
        assert_eq!(calls.last().unwrap().0, total, "{calls:?}");
        let made: Vec<Option<u64>> = calls.iter().map(|c| c.2).collect();
        if held {
            assert!(made.iter().all(Option::is_none), "{made:?}");
        } else {
            // Told when the next window is read: what the windows before it made.
            let made: Vec<u64> = made.into_iter().map(Option::unwrap).collect();
            assert!(made.windows(2).all(|w| w[0] <= w[1]) && made[0] == 0, "{made:?}");
            assert!(made.iter().any(|&t| t > 0) && *made.last().unwrap() <= triangles, "{made:?}");
        }
    }
}

#[test]
fn an_estimate_streams_the_volume_and_tells_both_peaks() {
    let cli = Cli::new();
    let dims = [48, 44, 40];
    write_raw_i16(&cli.path("w.raw"), &waves(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let args = ["w.raw", "--dims", "48,44,40", "--dtype", "i16", "--spacing", "0.7,0.8,1.3", "--iso", "50"];
    // Every format written, to set the estimate against.
    let mut written = Vec::new();
    for (out, extra) in [
        ("a.stl", &[][..]),
        ("a-ascii.stl", &["--ascii"]),
        ("a.ply", &[]),
        ("a-ascii.ply", &["--ascii"]),
        ("a.obj", &[]),
    ] {
        let run = cli.run(&[&args[..], extra, &["-q", "-o", out]].concat());
        assert_eq!(run.code, 0, "{run}");
        written.push(std::fs::metadata(cli.path(out)).unwrap().len());
    }
    // The sample volume fits: the estimate streams it anyway (windows of 7 planes under this
    // limit), and says the run would not.
    let limit = (4 * 7 * 48 * 44 * 2).to_string();
    let est = cli.run(&[&args[..], &["--estimate", "--max-memory", "1G", "--report", "e.json"]].concat());
    assert_eq!(est.code, 0, "{est}");
    let small = cli.run(&[&args[..], &["--estimate", "--max-memory", &limit, "--report", "s.json"]].concat());
    assert_eq!(small.code, 0, "{small}");
    assert!(String::from_utf8_lossy(&small.stdout).contains("the run streams"), "{small}");
    assert!(
        String::from_utf8_lossy(&est.stdout).contains("the run reads it whole (--stream streams it)"),
        "{est}"
    );
    for (name, windows) in [("e.json", 1), ("s.json", 7)] {
        let r = report(&cli, name);
        let streamed = &r["input"]["streamed"];
        assert_eq!(streamed["mesh_streamed"], true, "{r}");
        assert_eq!(streamed["window_planes"], if windows == 1 { 40 } else { windows }, "{r}");
        // Binary sizes exact, text within 2 % of the files written.
        let sizes = r["estimate"].as_array().unwrap();
        for (e, &bytes) in sizes.iter().zip(&written) {
            let got = e["bytes"].as_u64().unwrap();
            if e["exact"] == true {
                assert_eq!(got, bytes, "{e}");
            } else {
                assert!((got as f64 - bytes as f64).abs() < 0.02 * bytes as f64, "{e} against {bytes}");
            }
        }
        let peak = &r["estimated_peak_memory"];
        let (whole, streamed) =
            (peak["in_memory_bytes"].as_u64().unwrap(), peak["streamed_bytes"].as_u64().unwrap());
        // Read whole: more than the samples and the mesh; streamed: more than the windows
        // (two, or the whole volume in one).
        let mesh = 12 * (r["mesh"]["vertices"].as_u64().unwrap() + r["mesh"]["triangles"].as_u64().unwrap());
        let plane = 48 * 44 * 2;
        assert!(whole > 40 * plane + mesh, "{peak}");
        assert!(streamed > if windows == 1 { 40 * plane } else { 2 * 7 * plane }, "{peak}");
        assert_eq!(peak["run_streams"], name == "s.json", "{peak}");
    }
    // The counts of the estimate are the mesh's, and the same in any windows (the binary
    // sizes too; text is measured on a sample of each window's values).
    let (e, s) = (report(&cli, "e.json"), report(&cli, "s.json"));
    assert_eq!(e["mesh"], s["mesh"]);
    let exact = |r: &Value| -> Vec<Value> {
        r["estimate"].as_array().unwrap().iter().filter(|e| e["exact"] == true).cloned().collect()
    };
    assert_eq!(exact(&e), exact(&s));
    // With decimation the mesh is decimated in its passes, and still estimated both ways,
    // read whole with the whole mesh's decimation on top of the extraction (185 bytes per
    // triangle extracted, against about 22 for the mesh itself).
    let prep = cli.run(&[&args[..], &["--estimate", "--decimate", "0.5", "--report", "p.json"]].concat());
    assert_eq!(prep.code, 0, "{prep}");
    let p = report(&cli, "p.json");
    assert_eq!(p["input"]["streamed"]["mesh_streamed"], true, "{p}");
    assert!(p["estimated_peak_memory"]["streamed_bytes"].as_u64().is_some(), "{p}");
    let extracted = p["stages"][1]["triangles"].as_u64().unwrap();
    let read_whole = |r: &Value| r["estimated_peak_memory"]["in_memory_bytes"].as_u64().unwrap();
    assert!(read_whole(&p) > read_whole(&e) + 100 * extracted, "{p} against {e}");
    // With normals (from the field, or a smoothed mesh's own; centred, kept in the copy),
    // counted as made too: the sizes of the files written with them.
    for (name, extra) in [
        ("n", &[][..]),
        ("ns", &["--smooth", "2"]),
        ("nc", &["--center", "--max-memory", &limit]),
        ("nsc", &["--smooth", "2", "--center"]),
    ] {
        let mut files = Vec::new();
        for (out, ascii) in [("ply", &[][..]), ("ply", &["--ascii"]), ("obj", &[])] {
            let out = format!("{name}-{}.{out}", ascii.len());
            let run = cli.run(&[&args[..], extra, ascii, &["--normals", "-q", "-o", &out]].concat());
            assert_eq!(run.code, 0, "{run}");
            files.push(std::fs::metadata(cli.path(&out)).unwrap().len());
        }
        let json = format!("{name}.json");
        let run = cli.run(
            &[&args[..], extra, &["--estimate", "--normals", "--format", "ply", "--report", &json]].concat(),
        );
        assert_eq!(run.code, 0, "{run}");
        let n = report(&cli, &json);
        assert_eq!(n["input"]["streamed"]["mesh_streamed"], true, "{n}");
        assert!(n["estimated_peak_memory"]["streamed_bytes"].as_u64().is_some(), "{n}");
        let sizes = n["estimate"].as_array().unwrap();
        assert_eq!(sizes[2]["bytes"].as_u64().unwrap(), files[0], "{name}: {}", sizes[2]);
        for (k, &bytes) in [3, 4].iter().zip(&files[1..]) {
            let got = sizes[*k]["bytes"].as_u64().unwrap();
            assert!(
                (got as f64 - bytes as f64).abs() < 0.02 * bytes as f64,
                "{name}: {} against {bytes}",
                sizes[*k]
            );
        }
    }
    // Centred, counted as made too: the text sizes from a copy moved to the centre, against
    // the centred files (the uncentred ones differ by more than 4 %: their coordinates
    // have other digits); the exact figures are the estimate read whole's.
    let centred: Vec<u64> = [("c.stl", &[][..]), ("c.ply", &["--ascii"]), ("c.obj", &[])]
        .iter()
        .map(|(out, extra)| {
            let run = cli.run(&[&args[..], extra, &["--center", "-q", "-o", out]].concat());
            assert_eq!(run.code, 0, "{run}");
            std::fs::metadata(cli.path(out)).unwrap().len()
        })
        .collect();
    let run = cli.run(
        &[&args[..], &["--estimate", "--center", "--max-memory", &limit, "--report", "c.json"]].concat(),
    );
    assert_eq!(run.code, 0, "{run}");
    let c = report(&cli, "c.json");
    assert_eq!(c["input"]["streamed"]["mesh_streamed"], true, "{c}");
    let sizes = c["estimate"].as_array().unwrap();
    for (k, &bytes) in [0, 3, 4].iter().zip(&centred) {
        let got = sizes[*k]["bytes"].as_u64().unwrap();
        assert!((got as f64 - bytes as f64).abs() < 0.02 * bytes as f64, "{} against {bytes}", sizes[*k]);
    }
    let whole = cli
        .run(&[&args[..], &["--estimate", "--center", "--max-memory", "1G", "--report", "cw.json"]].concat());
    assert_eq!(whole.code, 0, "{whole}");
    assert_eq!(exact(&report(&cli, "cw.json")), exact(&c));
    // The test tells centred from uncentred sizes.
    for (uncentred, centred) in [(written[3], centred[1]), (written[4], centred[2])] {
        assert!((uncentred as f64 - centred as f64).abs() > 0.04 * centred as f64, "{uncentred} {centred}");
    }
}

/// Two hollow balls, each with a ball floating in its cavity, and small specks: components
/// inside others (cavity walls and what floats in them), of several sizes.
fn nested(dims: [usize; 3]) -> Vec<f64> {
    let balls = [([12.0, 14.0, 13.0], 10.0), ([30.0, 20.0, 17.0], 7.0)];
    sample(dims, |[x, y, z]| {
        let p = [x as f64, y as f64, z as f64];
        for (c, r) in balls {
            let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
            if d < r {
                // Shell, cavity, core.
                let v = if d > 0.7 * r || d < 0.35 * r { 900.0 } else { -900.0 };
                return v + 40.0 * (0.9 * p[0] + 0.4 * p[2]).sin();
            }
        }
        // Specks where the waves peak.
        let w = (0.8 * p[0]).sin() * (0.7 * p[1]).sin() * (0.9 * p[2] + 0.5).sin();
        if w > 0.8 {
            900.0 * w
        } else {
            -900.0
        }
    })
}

#[test]
fn component_selection_streams_in_passes_with_the_bytes_and_report_made_in_memory() {
    let cli = Cli::new();
    let dims = [44, 36, 34];
    write_raw_i16(&cli.path("n.raw"), &nested(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let args = ["n.raw", "--dims", "44,36,34", "--dtype", "i16", "--spacing", "0.5,0.6,0.7", "--iso", "0"];
    let plane = 44 * 36 * 2;
    let cases: [(&[&str], &str); 6] = [
        (&["--keep-largest", "1", "--format", "obj"], "a.obj"),
        (&["--drop-inner"], "b.stl"),
        (&["--min-volume", "40", "--frame", "ras"], "c.ply"),
        // Two parts kept into a file that keeps parts apart are held whole and written
        // apart (tests/prep.rs); into STL they stream.
        (&["--keep-largest", "2", "--drop-inner"], "d.stl"),
        (&["--keep-largest", "3", "--strict", "--ascii"], "e.stl"),
        // Nothing contains anything among the two largest: no container pass.
        (&["--keep-largest", "2", "--ascii"], "f.stl"),
    ];
    for (extra, out) in cases {
        let args = [&args[..], extra].concat();
        let reports = assert_streams_alike(&cli, &args, out, &["1", &(4 * 5 * plane).to_string(), "1G"]);
        for r in &reports {
            assert_eq!(r["input"]["streamed"]["mesh_streamed"], true, "{extra:?}: {r}");
            let stage = &r["stages"].as_array().unwrap().iter().find(|s| s["name"] == "components");
            assert!(stage.is_some(), "{extra:?}: {r}");
        }
    }
    // Two parts into OBJ: held whole (not streamed) and written apart, the same bytes as
    // in memory.
    for dir in ["w", "s"] {
        std::fs::create_dir(cli.path(dir)).unwrap();
    }
    let parts = [&args[..], &["--keep-largest", "2", "-q", "--report"]].concat();
    let whole = cli.run(&[&parts[..], &["w.json", "-o", "w/d.obj"]].concat());
    assert_eq!(whole.code, 0, "{whole}");
    let held = cli.run(&[&parts[..], &["s.json", "--stream", "--max-memory", "1", "-o", "s/d.obj"]].concat());
    assert_eq!(held.code, 0, "{held}");
    assert_eq!(report(&cli, "s.json")["input"]["streamed"]["mesh_streamed"], false);
    let obj = std::fs::read(cli.path("s/d.obj")).unwrap();
    assert!(obj == std::fs::read(cli.path("w/d.obj")).unwrap(), "the held mesh differs");
    assert_eq!(std::fs::read(cli.path("s/d.mtl")).unwrap(), std::fs::read(cli.path("w/d.mtl")).unwrap());
    let groups = String::from_utf8(obj).unwrap().lines().filter(|l| l.starts_with("g ")).count();
    assert_eq!(groups, 2);
    // The selection dropped what the rules say: inner components with --drop-inner.
    let r = report(&cli, "whole.json");
    assert!(r["mesh"]["components"].as_u64().unwrap() >= 1, "{r}");
    let run = cli.run(
        &[&args[..], &["--drop-inner", "--stream", "--max-memory", "1", "-o", "g.stl", "--report", "g.json"]]
            .concat(),
    );
    assert_eq!(run.code, 0, "{run}");
    let g = report(&cli, "g.json");
    let stage = g["stages"].as_array().unwrap().iter().find(|s| s["name"] == "components").unwrap().clone();
    let list = stage["component_list"].as_array().unwrap();
    let inner = list.iter().filter(|c| c["verdict"] == "inner").count();
    // Two cavity walls and two floating cores are inside something.
    assert!(inner >= 4, "{stage}");
    // An estimate with the selection runs its passes: the kept mesh's counts and exact
    // sizes, the selection's stage in its report.
    let est = cli.run(
        &[&args[..], &["--drop-inner", "--estimate", "--max-memory", "1", "--report", "ge.json"]].concat(),
    );
    assert_eq!(est.code, 0, "{est}");
    let e = report(&cli, "ge.json");
    assert_eq!(e["mesh"]["triangles"], g["mesh"]["triangles"], "{e}");
    assert_eq!(e["mesh"]["vertices"], g["mesh"]["vertices"], "{e}");
    assert_eq!(e["input"]["streamed"]["mesh_streamed"], true, "{e}");
    assert_eq!(e["estimate"][0]["bytes"].as_u64(), Some(std::fs::metadata(cli.path("g.stl")).unwrap().len()));
    let stage = e["stages"].as_array().unwrap().iter().find(|s| s["name"] == "components").unwrap().clone();
    assert_eq!(stage["component_list"].as_array().unwrap().len(), list.len(), "{stage}");
    assert!(e["estimated_peak_memory"]["streamed_bytes"].as_u64().is_some(), "{e}");
    // No spill is left beside the outputs.
    let left: Vec<_> = std::fs::read_dir(cli.path("."))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("mcube-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A chunk as made: its first vertex id, its first new vertex id, its triangles.
type MadeChunk = (u32, u32, Vec<[u32; 3]>);

/// The mesh of `waves` in chunks of `window` planes: the chunks as made, and the whole mesh.
fn chunks_of_waves(window: usize) -> (Vec<MadeChunk>, mcube::mesh::Mesh) {
    use mcube::mesh::{Chunk, Mesh};
    use mcube::volume::{Geometry, Rescale, Samples};
    let dims = [37, 29, 23];
    let values = waves(dims);
    let geometry = Geometry::scaled([0.7, 0.8, 1.3]);
    let options = mcube::mc33::ExtractOptions::new().iso(650.0);
    let plane = dims[0] * dims[1];
    let mut read = |z: std::ops::Range<usize>, _: Option<Samples>| -> Result<Samples, ()> {
        Ok(Samples::F64(values[z.start * plane..z.end * plane].to_vec()))
    };
    let mut whole = Mesh::default();
    let mut chunks = Vec::new();
    let mut consume = |chunk: Chunk<'_>| -> Result<(), ()> {
        whole.positions.extend_from_slice(chunk.new_positions());
        whole.triangles.extend_from_slice(chunk.triangles);
        chunks.push((chunk.base, chunk.new_from, chunk.triangles.to_vec()));
        Ok(())
    };
    let extract = mcube::mc33::extract_planes_to;
    extract(dims, &geometry, Rescale::IDENTITY, &options, window, &mut read, &mut consume, &|_, _| {})
        .unwrap();
    (chunks, whole)
}

#[test]
fn a_mesh_smoothed_band_by_band_is_the_mesh_smoothed_whole() {
    use mcube::mesh::{BandError, Chunk, Mesh, SmoothOptions, StreamedSmoothing, SurfaceIndex};
    let mut pulled = 0;
    let laplacian = SmoothOptions::laplacian;
    for (window, options, band) in [
        (2, SmoothOptions::taubin(20, 0.1), 400),
        (3, SmoothOptions::taubin(5, 0.1), 1),
        (7, SmoothOptions { max_displacement: Some(0.4), ..SmoothOptions::taubin(40, 0.1) }, 2000),
        (30, SmoothOptions::taubin(20, 0.1), 100),
        // Thin parts fold and meet under a plain Laplacian: the pull-back has work.
        (9, laplacian(30), 1500),
        (4, SmoothOptions { max_displacement: Some(1.6), ..laplacian(30) }, 700),
    ] {
        let iterations = options.iterations;
        let (chunks, whole) = chunks_of_waves(window);
        let mut expected = whole.clone();
        let stats = mcube::mesh::smooth(&mut expected, &options);
        let deviation = mcube::mesh::deviation(&expected, &SurfaceIndex::new(&whole));
        pulled += stats.held_vertices;
        let counts = (whole.positions.len(), whole.triangles.len());
        // The slices are 1.3 mm apart, and a window's chunk is its planes but one thick.
        let mut streamed = StreamedSmoothing::new(options, counts, (window - 1, 1.3), band);
        let mut got = Mesh::default();
        let mut handed = Vec::new();
        let mut out = |c: Chunk<'_>| -> Result<(), BandError> {
            assert_eq!(c.end() as usize, c.new_from as usize + c.new_positions().len());
            // Vertices already handed on come back as they were.
            for v in c.base..c.new_from {
                assert_eq!(got.positions[v as usize], c.position(v), "vertex {v}");
            }
            got.positions.extend_from_slice(c.new_positions());
            got.triangles.extend_from_slice(c.triangles);
            handed.push(c.new_from);
            Ok(())
        };
        for (i, (base, new_from, triangles)) in chunks.iter().enumerate() {
            // A chunk's vertices end where the next one's new ones start.
            let end = chunks.get(i + 1).map_or(whole.positions.len() as u32, |c| c.1);
            let c = Chunk {
                base: *base,
                positions: &whole.positions[*base as usize..end as usize],
                new_from: *new_from,
                triangles,
            };
            streamed.add(c, &mut out).unwrap();
        }
        let (got_stats, got_deviation) = streamed.finish(&mut out).unwrap();
        let what = format!("window {window}, {iterations} iterations, band {band}");
        assert_eq!(got.triangles, expected.triangles, "{what}");
        let bits = |m: &Mesh| m.positions.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
        assert!(bits(&got) == bits(&expected), "{what}: the positions differ");
        assert_eq!(got_stats, stats, "{what}");
        assert_eq!(got_deviation.max.to_bits(), deviation.max.to_bits(), "{what}");
        assert_eq!(got_deviation.mean.to_bits(), deviation.mean.to_bits(), "{what}");
        assert_eq!(got_deviation.samples, deviation.samples, "{what}");
        // Small bands hand on a few chunks at a time.
        assert!(handed.len() > 1 || chunks.len() == 1, "{what}");
    }
    assert!(pulled > 0, "no fold was repaired");
    // Bands that cannot look as far as a vertex moved stop rather than miss a vertex pair
    // or the deviation's nearest triangle.
    let (chunks, whole) = chunks_of_waves(2);
    let counts = (whole.positions.len(), whole.triangles.len());
    let mut streamed = StreamedSmoothing::new(SmoothOptions::taubin(20, 0.1), counts, (1, 0.05), 300);
    let mut out = |_: Chunk<'_>| -> Result<(), BandError> { Ok(()) };
    let mut stopped = None;
    for (i, (base, new_from, triangles)) in chunks.iter().enumerate() {
        let end = chunks.get(i + 1).map_or(whole.positions.len() as u32, |c| c.1);
        let positions = &whole.positions[*base as usize..end as usize];
        if let Err(e) =
            streamed.add(Chunk { base: *base, positions, new_from: *new_from, triangles }, &mut out)
        {
            stopped = Some(e);
            break;
        }
    }
    let stopped = match stopped {
        Some(e) => e,
        None => streamed.finish(&mut out).unwrap_err(),
    };
    assert!(matches!(stopped, BandError::TooFar { .. }), "{stopped:?}");
}

#[test]
fn smoothing_streams_in_bands_with_the_bytes_and_report_made_in_memory() {
    let cli = Cli::new();
    let dims = [44, 36, 34];
    write_raw_i16(&cli.path("n.raw"), &nested(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let args = ["n.raw", "--dims", "44,36,34", "--dtype", "i16", "--spacing", "0.5,0.6,0.7", "--iso", "0"];
    let plane = 44 * 36 * 2;
    let cases: [(&[&str], &str); 5] = [
        (&["--smooth", "20"], "a.stl"),
        (&["--smooth", "10", "--smooth-max-mm", "0.2", "--frame", "ras", "--format", "ply"], "b.ply"),
        // Print preparation but the decimation.
        (&["--keep-largest", "1", "--drop-inner", "--smooth", "20", "--format", "obj"], "c.obj"),
        (&["--keep-largest", "2", "--smooth", "5", "--strict"], "d.stl"),
        (&["--drop-inner", "--smooth", "40", "--ascii"], "e.stl"),
    ];
    for (extra, out) in cases {
        let args = [&args[..], extra].concat();
        let reports = assert_streams_alike(&cli, &args, out, &["1", &(4 * 5 * plane).to_string(), "1G"]);
        for r in &reports {
            assert_eq!(r["input"]["streamed"]["mesh_streamed"], true, "{extra:?}: {r}");
            let stage = r["stages"].as_array().unwrap().iter().find(|s| s["name"] == "smooth").cloned();
            let stage = stage.unwrap_or_else(|| panic!("{extra:?}: no smoothing in {r}"));
            assert!(stage["max_moved"].as_f64().unwrap() > 0.0, "{stage}");
        }
    }
    // An estimate with smoothing runs its passes: the counts and exact binary size, the
    // stages in its report.
    let run =
        cli.run(&[&args[..], &["--smooth", "20", "--stream", "--max-memory", "1", "-o", "g.stl"]].concat());
    assert_eq!(run.code, 0, "{run}");
    let est = cli.run(
        &[&args[..], &["--smooth", "20", "--estimate", "--max-memory", "1", "--report", "ge.json"]].concat(),
    );
    assert_eq!(est.code, 0, "{est}");
    let e = report(&cli, "ge.json");
    assert_eq!(e["input"]["streamed"]["mesh_streamed"], true, "{e}");
    assert_eq!(e["estimate"][0]["bytes"].as_u64(), Some(std::fs::metadata(cli.path("g.stl")).unwrap().len()));
    assert!(e["stages"].as_array().unwrap().iter().any(|s| s["name"] == "smooth"), "{e}");
    // No copy of the mesh is left beside the outputs.
    let left: Vec<_> = std::fs::read_dir(cli.path("."))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("mcube-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn a_mesh_decimated_band_by_band_keeps_its_topology_budget_and_target() {
    use mcube::mesh::{
        Chunk, Mesh, StreamedCheck, StreamedComponents, StreamedDecimation, StreamedTarget, SurfaceIndex,
    };
    // (slices per window, band vertices, budget, fraction of the triangles to keep)
    for (window, band, budget, ratio) in [
        (2, 300, Some(0.3), None),
        (3, 1, Some(0.2), None),
        (7, 600, Some(0.5), None),
        (30, 100, Some(0.3), None),
        (2, 300, None, Some(0.3)),
        (5, 50, None, Some(0.1)),
        (3, 400, Some(0.2), Some(0.5)),
        (30, 100, None, Some(0.2)),
        // Windows large against the band: each band a window and the one before.
        (8, 1, None, Some(0.2)),
        (6, 1, Some(0.3), Some(0.3)),
    ] {
        let (chunks, whole) = chunks_of_waves(window);
        let what = format!("window {window}, band {band}, budget {budget:?}, ratio {ratio:?}");
        let input = mcube::mesh::check::validate(&whole);
        assert!(input.is_watertight(), "{what}: {input:?}");
        let reference = SurfaceIndex::new(&whole);
        let of = whole.triangles.len();
        let target = ratio.map(|r| (of as f64 * r) as usize);
        let options = mcube::mesh::DecimateOptions {
            target_triangles: target.unwrap_or(0),
            max_error: budget,
            keep_apart: false,
        };
        let (in_memory, whole_stats) = mcube::mesh::decimate(&whole, &options, Some(&reference));
        let goal = target.map(|triangles| StreamedTarget { triangles, of });
        let mut streamed = StreamedDecimation::new(budget, goal, band);
        let mut got = Mesh::default();
        let (mut check, mut sets) = (StreamedCheck::new(), StreamedComponents::new());
        let mut handed = 0;
        let mut out = |c: Chunk<'_>| -> Result<(), ()> {
            for v in c.base..c.new_from {
                assert_eq!(got.positions[v as usize], c.position(v), "{what}: vertex {v} came back moved");
            }
            assert_eq!(c.new_from as usize, got.positions.len(), "{what}");
            got.positions.extend_from_slice(c.new_positions());
            got.triangles.extend_from_slice(c.triangles);
            check.add(c);
            sets.add(c);
            handed += 1;
            Ok(())
        };
        for (i, (base, new_from, triangles)) in chunks.iter().enumerate() {
            let end = chunks.get(i + 1).map_or(whole.positions.len() as u32, |c| c.1);
            let positions = &whole.positions[*base as usize..end as usize];
            streamed
                .add(Chunk { base: *base, positions, new_from: *new_from, triangles }, None, &mut out)
                .unwrap();
        }
        let done = streamed.finish(&mut out).unwrap();
        // The chunks kept their contract: the streamed check sees what the whole does.
        let findings = mcube::mesh::check::validate(&got);
        assert_eq!(check.finish(sets.count()), findings, "{what}");
        assert!(findings.is_watertight() && findings.is_clean(), "{what}: {findings:?}");
        assert_eq!(done.counts, (got.positions.len(), got.triangles.len()), "{what}");
        // The same components, each of the same genus.
        let genus = |m: &Mesh| {
            let mut g: Vec<_> = mcube::mesh::components(m, true).iter().map(|c| c.genus).collect();
            g.sort();
            g
        };
        assert_eq!(genus(&got), genus(&whole), "{what}");
        // Decimated about as far as the whole mesh, and within the budget.
        let (n, whole_n) = (got.triangles.len() as f64, in_memory.triangles.len() as f64);
        assert!(n < 0.8 * of as f64, "{what}: {n} of {of}");
        assert!((n - whole_n).abs() < 0.25 * whole_n, "{what}: {n} against {whole_n} in memory");
        if let Some(budget) = budget {
            let far = got.positions.iter().map(|p| reference.distance(p.map(f64::from))).fold(0.0, f64::max);
            assert!(far <= budget * (1.0 + 1e-6), "{what}: a vertex {far} from the input");
            assert!(done.deviation.max <= budget * (1.0 + 1e-6), "{what}");
        }
        assert!(done.deviation.samples > 0, "{what}");
        // As close to the input as the whole mesh's decimation, and of the same volume:
        // no band decimates its part further than the whole would to make up for another.
        let whole_deviation = mcube::mesh::deviation(&in_memory, &reference);
        let volume = |m: &Mesh| mcube::mesh::area_and_volume(m).1;
        let change = |m: &Mesh| (volume(m) / volume(&whole) - 1.0).abs();
        // (The first version locked the whole window before the newest: 4.6 and 6.7 times
        // the whole mesh's with windows of 8 slices.)
        let (far, whole_far) = (done.deviation.max, whole_deviation.max);
        assert!(far <= 2.5 * whole_far, "{what}: {far} from the input against {whole_far}");
        let (lost, whole_lost) = (change(&got), change(&in_memory));
        assert!(lost <= 1.5 * whole_lost + 0.01, "{what}: volume changed by {lost} against {whole_lost}");
        // A target the whole mesh reaches is reached, to the triangle pair (each collapse
        // takes two), and so reported.
        if let Some(target) = target {
            assert_eq!(whole_stats.stop, mcube::mesh::Stop::Target, "{what}");
            assert!(got.triangles.len() <= target && got.triangles.len() + 2 > target, "{what}: {n}");
            assert_eq!(done.stats.stop, mcube::mesh::Stop::Target, "{what}");
        }
        assert!(handed > 1 || chunks.len() == 1, "{what}");
    }
}

#[test]
fn print_preparation_streams_and_keeps_the_guarantees() {
    let cli = Cli::new();
    let dims = [44, 36, 34];
    write_raw_i16(&cli.path("n.raw"), &nested(dims).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let args = ["n.raw", "--dims", "44,36,34", "--dtype", "i16", "--spacing", "0.5,0.6,0.7", "--iso", "0"];
    for (extra, out) in [
        (&["--preset", "print"][..], "a.stl"),
        (&["--smooth", "10", "--max-error-mm", "0.05", "--format", "ply"][..], "b.ply"),
        (&["--max-error-mm", "0.2", "--keep-largest", "2"][..], "c.stl"),
        (&["--smooth", "5", "--decimate", "0.3", "--format", "obj"][..], "d.obj"),
        (&["--target-triangles", "2000", "--max-error-mm", "0.3", "--format", "ply"][..], "e.ply"),
    ] {
        let whole = cli.run(&[&args[..], extra, &["-q", "-o", out, "--report", "w.json"]].concat());
        assert_eq!(whole.code, 0, "{whole}");
        let w = report(&cli, "w.json");
        for limit in ["1", "1G"] {
            let s_out = format!("s-{out}");
            let run = cli.run(
                &[
                    &args[..],
                    extra,
                    &["--stream", "--max-memory", limit, "-q", "-o", &s_out, "--report", "s.json"],
                ]
                .concat(),
            );
            assert_eq!(run.code, 0, "{extra:?} {limit}: {run}");
            let s = report(&cli, "s.json");
            let what = format!("{extra:?} with --max-memory {limit}");
            assert_eq!(s["input"]["streamed"]["mesh_streamed"], true, "{what}: {s}");
            // The gate passed after every stage, as in memory, and the same stages ran.
            let names = |r: &Value| -> Vec<Value> {
                r["stages"].as_array().unwrap().iter().map(|s| s["name"].clone()).collect()
            };
            assert_eq!(names(&s), names(&w), "{what}");
            for stage in s["stages"].as_array().unwrap() {
                assert_eq!(stage["defects"].as_array().map_or(0, Vec::len), 0, "{what}: {stage}");
            }
            let m = &s["mesh"];
            let checks = &m["checks"];
            assert!(
                checks["passed"] == true && checks["closed"] == true && checks["manifold"] == true,
                "{what}: {m}"
            );
            assert_eq!(m["components"], w["mesh"]["components"], "{what}");
            // The same parts of the same genus, decimated about as far as in memory.
            let genus = |r: &Value| -> Vec<Value> {
                let mut g: Vec<Value> = r["mesh"]["component_list"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c["genus"].clone())
                    .collect();
                g.sort_by_key(|v| v.to_string());
                g
            };
            assert_eq!(genus(&s), genus(&w), "{what}");
            let (st, wt) = (m["triangles"].as_f64().unwrap(), w["mesh"]["triangles"].as_f64().unwrap());
            assert!((st - wt).abs() < 0.2 * wt, "{what}: {st} triangles against {wt} in memory");
            let stage = |r: &Value| -> Value {
                r["stages"].as_array().unwrap().iter().find(|s| s["name"] == "decimate").unwrap().clone()
            };
            let (stage, whole_stage) = (stage(&s), stage(&w));
            if let Some(budget) = stage["max_error"].as_f64() {
                let far = stage["deviation_from_input"]["max"].as_f64().unwrap();
                assert!(far <= budget * 1.000001, "{stage}");
            }
            // A target: the in-memory run's, reached as there.
            assert_eq!(stage["target_triangles"], whole_stage["target_triangles"], "{what}");
            assert_eq!(stage["stopped_by"], whole_stage["stopped_by"], "{what}: {stage}");
            assert!(
                whole_stage["stopped_by"] == "target" || !extra.contains(&"--decimate"),
                "{what}: {whole_stage}"
            );
            if whole_stage["stopped_by"] == "target" {
                let target = whole_stage["target_triangles"].as_f64().unwrap();
                assert!(st <= target && st + 2.0 > target, "{what}: {st} triangles for {target}");
            }
            // The file is what the report says, read back.
            let bytes = std::fs::metadata(cli.path(&s_out)).unwrap().len();
            assert_eq!(s["output"]["bytes"].as_u64(), Some(bytes), "{what}");
        }
    }
}

/// A label map with what label meshing meets: a ball (3) touching a box (7) along a face,
/// a label cut by the top border (12), a slab at a corner (1), a ring with a tunnel (5)
/// and a lone voxel (20), in `dims` samples.
fn label_map(dims: [usize; 3]) -> Vec<f64> {
    sample(dims, |[x, y, z]| {
        let (fx, fy, fz) = (x as f64, y as f64, z as f64);
        let ring = ((fx - 20.0).hypot(fy - 19.0) - 4.5).hypot(fz - 9.0);
        if (fx - 9.0).powi(2) + (fy - 12.0).powi(2) + (fz - 14.0).powi(2) < 30.0 {
            3.0
        } else if (14..24).contains(&x) && (4..14).contains(&y) && (8..24).contains(&z) {
            7.0
        } else if (fx - 22.0).powi(2) + (fy - 8.0).powi(2) + (fz - 33.0).powi(2) < 20.0 {
            12.0
        } else if z < 3 && x < 4 {
            1.0
        } else if ring < 1.8 {
            5.0
        } else if [x, y, z] == [3, 22, 27] {
            20.0
        } else {
            0.0
        }
    })
}

/// A label run's report without what differs between two runs of the same meshes.
fn comparable_labels(mut r: Value) -> Value {
    // Labels are prepared together in memory only (what they share is null in windows).
    r["joint"] = Value::Null;
    r["mcube"]["command_line"] = Value::Null;
    r["input"]["path"] = Value::Null;
    r["input"]["streamed"] = Value::Null;
    r["seconds"] = Value::Null;
    r["output"]["path"] = Value::Null;
    for label in r["labels"].as_array_mut().unwrap() {
        label["seconds"] = Value::Null;
        label["path"] = Value::Null;
        for stage in label["stages"].as_array_mut().unwrap() {
            stage["seconds"] = Value::Null;
        }
    }
    r
}

/// The files of `folder`, names and bytes, hidden ones too.
fn folder_files(folder: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    files.sort();
    files
}

#[test]
fn label_maps_stream_alike_in_every_format_stage_and_source() {
    let cli = Cli::new();
    let dims = [30usize, 26, 36];
    let values = label_map(dims);
    let u16s: Vec<u8> = values.iter().flat_map(|&v| (v as u16).to_le_bytes()).collect();
    std::fs::write(cli.path("l.raw"), &u16s).unwrap();
    // NIfTI (i16) with a tilted affine that mirrors (the x column negated: triangles are
    // flipped when placed), plain and gzipped (read in order: opened again for the second
    // pass); its rescale is not applied to labels.
    let i16s: Vec<u8> = values.iter().flat_map(|&v| (v as i16).to_le_bytes()).collect();
    let mut nii = nifti1([30, 26, 36], 1, 4, &i16s);
    for row in 0..3 {
        let at = 280 + 16 * row;
        let v = -f32::from_le_bytes(nii[at..at + 4].try_into().unwrap());
        nii[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }
    std::fs::write(cli.path("l.nii"), &nii).unwrap();
    std::fs::write(cli.path("l.nii.gz"), gzip(&nii)).unwrap();
    std::fs::write(cli.path("names.txt"), "3 ball\n7 box\n5 ring\n").unwrap();
    let raw = ["l.raw", "--dims", "30,26,36", "--dtype", "u16", "--spacing", "0.5,0.6,0.7"];
    // Labels that touch no other: smoothed alone in windows as they are together in memory
    // (touching ones are smoothed together only there; checked below).
    const APART: &str = "3,12,1,20";
    let cases: [(&[&str], &[&str]); 11] = [
        (&raw, &["--labels"]),
        (&raw, &["--labels", "--format", "ply", "--label-names", "names.txt"]),
        (&raw, &["--label", "7,3,5", "--format", "obj"]),
        (&raw, &["--label", APART, "--smooth", "8"]),
        (&raw, &["--label", APART, "--keep-largest", "1", "--smooth", "4", "--format", "ply"]),
        (&raw, &["--labels", "--frame", "voxel"]),
        (&["l.nii"], &["--label", APART, "--smooth", "6"]),
        (&["l.nii.gz"], &["--labels", "--format", "ply"]),
        (&["l.nii.gz"], &["--label", "12,20", "--frame", "ras"]),
        (&raw, &["--label", APART, "--normals", "--format", "obj", "--smooth", "3"]),
        (&["l.nii.gz"], &["--labels", "--normals", "--format", "ply"]),
    ];
    for (input, extra) in cases {
        let args = [input, extra].concat();
        let whole = cli.run(&[&args[..], &["-q", "-o", "whole", "--report", "whole.json"]].concat());
        assert_eq!(whole.code, 0, "{whole}");
        let expected = folder_files(&cli.path("whole"));
        assert!(expected.len() >= 2, "{args:?}: {:?}", expected.iter().map(|f| &f.0).collect::<Vec<_>>());
        let expected_report = report(&cli, "whole.json");
        assert!(expected_report["input"]["streamed"].is_null(), "{expected_report}");
        // Windows of two planes (labels' own windows of two too), then larger ones.
        for limit in ["8000", "200000"] {
            let run = cli.run(
                &[
                    &args[..],
                    &["--stream", "--max-memory", limit, "-q", "-o", "streamed", "--report", "s.json"],
                ]
                .concat(),
            );
            assert_eq!(run.code, 0, "{run}");
            let got = folder_files(&cli.path("streamed"));
            let names = |f: &[(String, Vec<u8>)]| f.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
            // The same files (and nothing left beside them), byte for byte.
            assert_eq!(names(&got), names(&expected), "{args:?} --max-memory {limit}");
            for (g, e) in got.iter().zip(&expected) {
                assert!(g.1 == e.1, "{args:?} --max-memory {limit}: {} differs", g.0);
            }
            let r = report(&cli, "s.json");
            let windows = r["input"]["streamed"]["windows"].as_u64().unwrap();
            assert!(if limit == "8000" { windows >= 10 } else { windows >= 1 }, "{}", r["input"]);
            assert_eq!(comparable_labels(r), comparable_labels(expected_report.clone()), "{args:?} {limit}");
            std::fs::remove_dir_all(cli.path("streamed")).unwrap();
        }
        std::fs::remove_dir_all(cli.path("whole")).unwrap();
    }
    // Touching labels (the ball 3 and the box 7, the ring 5 and the box) are smoothed
    // together in memory, and one by one in windows, which says so.
    let smooth = [&raw[..], &["--labels", "--smooth", "8", "-o", "t"]].concat();
    let whole = cli.run(&[&smooth[..], &["--report", "w.json"]].concat());
    assert_eq!(whole.code, 0, "{whole}");
    assert!(report(&cli, "w.json")["joint"]["smooth"]["shared_vertices"].as_u64().unwrap() > 20);
    let streamed =
        cli.run(&[&smooth[..], &["--stream", "--max-memory", "8000", "--report", "s.json"]].concat());
    assert_eq!(streamed.code, 0, "{streamed}");
    assert!(streamed.stderr.contains("smoothed and decimated label by label"), "{streamed}");
    assert!(report(&cli, "s.json")["joint"].is_null());
}

#[test]
fn streamed_label_maps_are_decimated_with_the_guarantees() {
    let cli = Cli::new();
    let dims = [30usize, 26, 36];
    let u16s: Vec<u8> = label_map(dims).iter().flat_map(|&v| (v as u16).to_le_bytes()).collect();
    std::fs::write(cli.path("l.raw"), &u16s).unwrap();
    let raw = ["l.raw", "--dims", "30,26,36", "--dtype", "u16", "--spacing", "0.5,0.6,0.7", "--labels"];
    // Decimation in bands is not the whole mesh's: its guarantees and target hold.
    let args = [
        &raw[..],
        &["--decimate", "0.5", "--stream", "--max-memory", "8000", "-o", "d", "--report", "d.json"],
    ]
    .concat();
    let run = cli.run(&args);
    assert_eq!(run.code, 0, "{run}");
    let r = report(&cli, "d.json");
    let labels = r["labels"].as_array().unwrap();
    assert_eq!(labels.len(), 6, "{r}");
    for label in labels {
        let checks = &label["checks"];
        assert_eq!(checks["passed"], true, "{label}");
        let extracted = label["extracted"]["triangles"].as_u64().unwrap();
        let stage = &label["stages"][0];
        assert_eq!(stage["name"], "decimate", "{label}");
        // The target is met, or the checks stopped it short (a lone voxel's octahedron).
        let target = stage["target_triangles"].as_u64().unwrap();
        let made = label["triangles"].as_u64().unwrap();
        assert!(made == target || (made > target && made <= extracted), "{label}");
        // Each decimated mesh is what the file holds, closed and oriented.
        let mesh = read_stl(&cli.path(label["path"].as_str().unwrap()));
        assert_eq!(mesh.triangles.len() as u64, made, "{label}");
    }
}

/// A label map of 1 GiB meshed within an address space of 640 MiB: possible only when the
/// map is read in windows and never whole (as for a single mesh above).
#[test]
fn a_label_map_larger_than_the_address_space_allowed_is_meshed() {
    let cli = Cli::new();
    let n = 1024usize;
    let path = cli.path("labels.raw");
    {
        // Zeros (sparse); label 4 a box and label 9 a box on top of it, touching.
        use std::io::{Seek, SeekFrom, Write};
        let mut f = std::fs::File::create(&path).unwrap();
        f.set_len((n * n * n) as u64).unwrap();
        for z in 300..340 {
            let label = if z < 320 { 4u8 } else { 9 };
            for y in 500..530 {
                f.seek(SeekFrom::Start(((z * n + y) * n + 480) as u64)).unwrap();
                f.write_all(&[label; 25]).unwrap();
            }
        }
    }
    let args = [
        "--as=671088640",
        env!("CARGO_BIN_EXE_mcube"),
        "labels.raw",
        "--dims",
        "1024,1024,1024",
        "--dtype",
        "u8",
        "--spacing",
        "0.1,0.1,0.1",
        "--labels",
        "--threads",
        "2",
    ];
    let limited = |extra: &[&str]| {
        std::process::Command::new("prlimit")
            .args(args)
            .args(extra)
            .current_dir(cli.dir.path())
            .env_clear()
            .output()
            .expect("prlimit (util-linux) runs")
    };
    let streamed = limited(&["--max-memory", "64M", "--report", "s.json", "-q", "-o", "out"]);
    assert!(streamed.status.success(), "{}", String::from_utf8_lossy(&streamed.stderr));
    let r = report(&cli, "s.json");
    assert_eq!(r["input"]["streamed"]["window_planes"], 16, "{r}");
    let labels = r["labels"].as_array().unwrap();
    assert_eq!(labels.iter().map(|l| l["label"].as_i64().unwrap()).collect::<Vec<_>>(), [4, 9], "{r}");
    for l in labels {
        assert_eq!(l["checks"]["passed"], true, "{l}");
        assert_eq!(l["checks"]["euler_characteristic"], 2, "{l}");
        // A box of 25 x 30 x 20 voxels of 0.1 mm, less its cut corners.
        let volume = l["volume"].as_f64().unwrap();
        assert!((14.0..15.0).contains(&volume), "{l}");
    }
    // Whole, it does not fit (the samples alone are 1 GiB).
    let whole = limited(&["--max-memory", "2G", "-q", "-o", "whole"]);
    assert_eq!(whole.status.code(), Some(1), "{}", String::from_utf8_lossy(&whole.stderr));
}

#[test]
fn normals_gathered_chunk_by_chunk_are_the_whole_meshs() {
    use mcube::mesh::{area_weighted_normals, Chunk, StreamedNormals};
    for window in [2, 3, 8, 40] {
        let (chunks, whole) = chunks_of_waves(window);
        assert!(chunks.len() >= if window == 40 { 1 } else { 3 });
        let expected = area_weighted_normals(&whole);
        let mut streamed = StreamedNormals::new();
        let mut got: Vec<[f32; 3]> = Vec::new();
        let mut handed = Vec::new();
        let mut take = |c: Chunk<'_>, n: &[[f32; 3]]| -> Result<(), ()> {
            assert_eq!(n.len(), c.new_positions().len());
            assert_eq!(c.new_from as usize, got.len());
            got.extend_from_slice(n);
            handed.push((c.base, c.new_from, c.triangles.to_vec()));
            Ok(())
        };
        for (k, (base, new_from, triangles)) in chunks.iter().enumerate() {
            // The new vertices end where the next chunk's begin.
            let end = chunks.get(k + 1).map_or(whole.positions.len(), |c| c.1 as usize);
            let positions = &whole.positions[*base as usize..end];
            let chunk = Chunk { base: *base, positions, new_from: *new_from, triangles };
            streamed.add(chunk, &mut take).unwrap();
        }
        streamed.finish(&mut take).unwrap();
        // Every chunk handed on once, in order, and the normals to the bit.
        assert_eq!(handed, chunks, "windows of {window}");
        assert_eq!(got, expected, "windows of {window}");
    }
}

/// The normals of a mesh decimated in bands, many windows long, are its own (what
/// `area_weighted_normals` gives the mesh in the file), to the bit: every window's vertices
/// were handed on with the last triangles that name them.
#[test]
fn a_streamed_decimated_meshs_normals_are_its_own() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("w.raw"), &waves([37, 29, 23]).iter().map(|&v| v as i16).collect::<Vec<_>>());
    let run = cli.run(&[
        "w.raw",
        "--dims",
        "37,29,23",
        "--dtype",
        "i16",
        "--spacing",
        "0.7,0.8,1.3",
        "--iso",
        "100",
        "--smooth",
        "3",
        "--decimate",
        "0.3",
        "--normals",
        "--format",
        "ply",
        "--ascii",
        "--stream",
        "--max-memory",
        "1",
        "-q",
        "-o",
        "d.ply",
        "--report",
        "d.json",
    ]);
    assert_eq!(run.code, 0, "{run}");
    let r = report(&cli, "d.json");
    assert_eq!(r["input"]["streamed"]["mesh_streamed"], true, "{r}");
    assert!(r["input"]["streamed"]["windows"].as_u64().unwrap() >= 10, "{r}");
    let text = std::fs::read_to_string(cli.path("d.ply")).unwrap();
    let (head, body) = text.split_once("end_header\n").unwrap();
    let count = |what: &str| -> usize {
        head.lines().find_map(|l| l.strip_prefix(what)).unwrap().trim().parse().unwrap()
    };
    let (vertices, faces) = (count("element vertex "), count("element face "));
    let lines: Vec<Vec<f32>> =
        body.lines().map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(lines.len(), vertices + faces);
    let mesh = mcube::mesh::Mesh {
        positions: lines[..vertices].iter().map(|v| [v[0], v[1], v[2]]).collect(),
        triangles: lines[vertices..].iter().map(|f| [f[1] as u32, f[2] as u32, f[3] as u32]).collect(),
    };
    let written: Vec<[f32; 3]> = lines[..vertices].iter().map(|v| [v[3], v[4], v[5]]).collect();
    assert_eq!(mesh.triangles.len() as u64, r["mesh"]["triangles"].as_u64().unwrap());
    assert_eq!(written, mcube::mesh::area_weighted_normals(&mesh));
}
