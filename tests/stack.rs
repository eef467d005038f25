//! Slice stacks: raw slices (CThead, headsq), PNG and TIFF slices, multi-page TIFF, the
//! slice order, the file selection and the bad inputs.

use crate::util::{assert_watertight, extract_index, testdata, Cli};
use mcube::io::{read_stack, Endian, RawSliceLayout, ReadError, SampleType, StackOptions};
use mcube::volume::{Samples, Volume};
use std::path::Path;

fn raw_layout(dims: [usize; 2], sample_type: SampleType, endian: Endian) -> RawSliceLayout {
    RawSliceLayout { dims, sample_type, endian, header_bytes: 0 }
}

fn i16_samples(v: &Volume) -> &[i16] {
    match v.samples() {
        Samples::I16(s) => s,
        other => panic!("expected i16 samples, found {}", other.sample_type().name()),
    }
}

/// Slice `z` of the volume as bytes in the given byte order, to compare with a file.
fn slice_bytes(v: &Volume, z: usize, big: bool) -> Vec<u8> {
    let [x, y, _] = v.dims();
    let plane = x * y;
    match v.samples() {
        Samples::I16(s) => s[z * plane..(z + 1) * plane]
            .iter()
            .flat_map(|&s| if big { s.to_be_bytes() } else { s.to_le_bytes() })
            .collect(),
        Samples::U16(s) => s[z * plane..(z + 1) * plane]
            .iter()
            .flat_map(|&s| if big { s.to_be_bytes() } else { s.to_le_bytes() })
            .collect(),
        other => panic!("unexpected {}", other.sample_type().name()),
    }
}

/// Loads a shared raw stack, checks every slice against its file in numeric order (and that
/// the lexicographic order would put another file there), and meshes it at 1150.
fn check_raw_stack(
    folder: &Path,
    name: &str,
    layout: RawSliceLayout,
    spacing: [f64; 3],
    slices: usize,
    skipped: &str,
) {
    let big = layout.endian == Endian::Big;
    let options = StackOptions { spacing_mm: Some(spacing), raw: Some(layout.clone()) };
    let (volume, info) = read_stack(folder, &options).unwrap();
    assert_eq!(volume.dims(), [layout.dims[0], layout.dims[1], slices]);
    assert_eq!(volume.spacing_mm(), spacing);
    assert_eq!(info.slices, slices);
    assert_eq!(info.pattern, format!("{name}.<n>"));
    assert_eq!(info.skipped, [skipped]);
    for z in 0..slices {
        let file = std::fs::read(folder.join(format!("{name}.{}", z + 1))).unwrap();
        assert_eq!(slice_bytes(&volume, z, big), file, "slice {z} is not {name}.{}", z + 1);
    }
    // In lexicographic order the second slice would be NAME.10, which differs from NAME.2.
    let lexicographic_second = std::fs::read(folder.join(format!("{name}.10"))).unwrap();
    assert_ne!(slice_bytes(&volume, 1, big), lexicographic_second);
    let mesh = extract_index(&volume, 1150.0);
    assert!(mesh.triangle_count() > 10_000, "{} triangles", mesh.triangle_count());
    assert_watertight(&mesh);
}

#[test]
fn cthead_raw_slices_load_in_numeric_order_and_mesh_closed() {
    let Some(folder) = testdata("stanford-cthead/CThead") else { return };
    let layout = raw_layout([256, 256], SampleType::I16, Endian::Big);
    check_raw_stack(&folder, "CThead", layout, [1.0, 1.0, 2.0], 113, "desc.txt");
}

#[test]
fn headsq_raw_slices_load_in_numeric_order_and_mesh_closed() {
    let Some(folder) = testdata("vtk-data/Data/headsq") else { return };
    let layout = raw_layout([64, 64], SampleType::U16, Endian::Little);
    check_raw_stack(&folder, "quarter", layout, [3.2, 3.2, 1.5], 93, "quarter.nhdr");
}

#[test]
fn cthead_through_the_command_is_closed_and_reports_the_skipped_file() {
    let Some(folder) = testdata("stanford-cthead/CThead") else { return };
    let cli = Cli::new();
    let folder = folder.to_str().unwrap();
    let run = cli.run(&[
        folder,
        "--dims",
        "256,256",
        "--dtype",
        "i16",
        "--endian",
        "big",
        "--spacing",
        "1,1,2",
        "--iso",
        "1150",
        "-o",
        "head.stl",
        "--report",
        "r.json",
    ]);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("skipped (not slices of the stack): desc.txt"), "{run}");
    assert!(run.stderr.contains("closed yes, manifold yes, oriented yes"), "{run}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
    assert_eq!(report["input"]["format"], "stack");
    assert_eq!(report["input"]["stack"]["kind"], "raw");
    assert_eq!(report["input"]["stack"]["slices"], 113);
    assert_eq!(report["input"]["stack"]["skipped"][0], "desc.txt");
    assert_eq!(report["volume"]["dims"], serde_json::json!([256, 256, 113]));
}

/// A known i16 volume: a ball of values up to 1000 over a background of -200, with a ramp so
/// every slice differs.
fn known_volume(dims: [usize; 3]) -> Vec<i16> {
    let c = dims.map(|d| (d as f64 - 1.0) / 2.0);
    let mut v = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let p = [x, y, z].map(|i| i as f64);
                let r = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
                v.push((1000.0 - 120.0 * r + 3.0 * z as f64).max(-200.0) as i16);
            }
        }
    }
    v
}

fn plane<T: Copy>(all: &[T], dims: [usize; 3], z: usize) -> &[T] {
    let n = dims[0] * dims[1];
    &all[z * n..(z + 1) * n]
}

pub(crate) fn write_png(path: &Path, width: usize, height: usize, sixteen: bool, data: &[u16]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut encoder = png::Encoder::new(file, width as u32, height as u32);
    encoder.set_color(png::ColorType::Grayscale);
    let bytes: Vec<u8> = if sixteen {
        encoder.set_depth(png::BitDepth::Sixteen);
        data.iter().flat_map(|v| v.to_be_bytes()).collect()
    } else {
        encoder.set_depth(png::BitDepth::Eight);
        data.iter().map(|&v| v as u8).collect()
    };
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&bytes).unwrap();
}

pub(crate) fn write_tiff_i16(
    path: &Path,
    width: usize,
    height: usize,
    pages: &[&[i16]],
    description: Option<&str>,
) {
    use tiff::encoder::{colortype::GrayI16, TiffEncoder};
    let mut encoder = TiffEncoder::new(std::fs::File::create(path).unwrap()).unwrap();
    for page in pages {
        let mut image = encoder.new_image::<GrayI16>(width as u32, height as u32).unwrap();
        if let Some(d) = description {
            image.encoder().write_tag(tiff::tags::Tag::ImageDescription, d).unwrap();
            image.resolution(tiff::tags::ResolutionUnit::None, tiff::encoder::Rational { n: 2, d: 1 });
        }
        image.write_data(page).unwrap();
    }
}

/// The same volume read raw (from its i16 samples) and meshed, for comparison.
fn raw_mesh(dims: [usize; 3], values: Vec<i16>, spacing: [f64; 3], iso: f64) -> mcube::mesh::Mesh {
    let geometry = mcube::volume::Geometry::scaled(spacing);
    let volume = Volume::new(dims, Samples::I16(values), geometry, mcube::volume::Rescale::IDENTITY).unwrap();
    mcube::mc33::extract(&volume, &mcube::mc33::ExtractOptions::new().iso(iso)).unwrap()
}

fn patient_mesh(volume: &Volume, iso: f64) -> mcube::mesh::Mesh {
    mcube::mc33::extract(volume, &mcube::mc33::ExtractOptions::new().iso(iso)).unwrap()
}

#[test]
fn png_and_tiff_stacks_mesh_like_the_raw_volume() {
    let dims = [20, 17, 14];
    let spacing = [0.5, 0.6, 1.25];
    let values = known_volume(dims);
    let options = StackOptions { spacing_mm: Some(spacing), raw: None };
    let dir = tempfile::tempdir().unwrap();

    // 16-bit PNG (unsigned: shift by 200 so the background is 0); names 1..14 with no padding.
    let png16 = dir.path().join("png16");
    std::fs::create_dir(&png16).unwrap();
    let shifted: Vec<u16> = values.iter().map(|&v| (v as i32 + 200) as u16).collect();
    for z in 0..dims[2] {
        write_png(
            &png16.join(format!("slice{}.png", z + 1)),
            dims[0],
            dims[1],
            true,
            plane(&shifted, dims, z),
        );
    }
    std::fs::write(png16.join("notes.txt"), "not a slice").unwrap();
    let (volume, info) = read_stack(&png16, &options).unwrap();
    assert_eq!(
        (info.kind, info.slices, info.skipped.as_slice()),
        ("PNG", 14, &["notes.txt".to_string()][..])
    );
    assert_eq!(volume.samples(), &Samples::U16(shifted.clone()));
    let expected = raw_mesh(dims, values.clone(), spacing, 300.0);
    let from_png = patient_mesh(&volume, 500.0);
    assert_eq!(from_png.positions, expected.positions);
    assert_eq!(from_png.triangles, expected.triangles);

    // 8-bit PNG (values / 8, so 0..150), meshed against the same data read raw.
    let png8 = dir.path().join("png8");
    std::fs::create_dir(&png8).unwrap();
    let small: Vec<u16> = shifted.iter().map(|&v| v / 8).collect();
    for z in 0..dims[2] {
        write_png(&png8.join(format!("img_{:03}.png", z)), dims[0], dims[1], false, plane(&small, dims, z));
    }
    let (volume, _) = read_stack(&png8, &options).unwrap();
    assert_eq!(volume.samples(), &Samples::U8(small.iter().map(|&v| v as u8).collect()));
    let small_i16: Vec<i16> = small.iter().map(|&v| v as i16).collect();
    assert_eq!(patient_mesh(&volume, 60.0).triangles, raw_mesh(dims, small_i16, spacing, 60.0).triangles);

    // Signed 16-bit TIFF slices keep their negative values.
    let tif = dir.path().join("tif");
    std::fs::create_dir(&tif).unwrap();
    for z in 0..dims[2] {
        write_tiff_i16(
            &tif.join(format!("s{}.tif", z + 1)),
            dims[0],
            dims[1],
            &[plane(&values, dims, z)],
            None,
        );
    }
    let (volume, info) = read_stack(&tif, &options).unwrap();
    assert_eq!(info.kind, "TIFF");
    assert_eq!(i16_samples(&volume), values.as_slice());
    let from_tiff = patient_mesh(&volume, 300.0);
    assert_eq!(from_tiff.positions, expected.positions);
    assert_eq!(from_tiff.triangles, expected.triangles);

    // One multi-page TIFF with ImageJ's spacing (unit mm, 2 pixels per mm, slices 1.25 mm).
    let pages: Vec<&[i16]> = (0..dims[2]).map(|z| plane(&values, dims, z)).collect();
    let multi = dir.path().join("volume.tif");
    write_tiff_i16(
        &multi,
        dims[0],
        dims[1],
        &pages,
        Some("ImageJ=1.54f\nimages=14\nslices=14\nunit=mm\nspacing=1.25\n"),
    );
    let (volume, info) = read_stack(&multi, &StackOptions::default()).unwrap();
    assert_eq!(info.kind, "multi-page TIFF");
    assert!(info.spacing_source.contains("ImageJ"), "{}", info.spacing_source);
    assert_eq!(volume.spacing_mm(), [0.5, 0.5, 1.25]);
    assert_eq!(i16_samples(&volume), values.as_slice());
    let expected = raw_mesh(dims, values.clone(), [0.5, 0.5, 1.25], 300.0);
    assert_eq!(patient_mesh(&volume, 300.0).positions, expected.positions);
}

#[test]
fn slices_are_ordered_by_number_not_by_text() {
    // slice1 .. slice12 hold their own number; text order would put slice10 second.
    let dir = tempfile::tempdir().unwrap();
    for k in 1..=12u16 {
        write_png(&dir.path().join(format!("slice{k}.png")), 3, 2, false, &[k; 6]);
    }
    let options = StackOptions { spacing_mm: Some([1.0; 3]), raw: None };
    let (volume, info) = read_stack(dir.path(), &options).unwrap();
    assert_eq!(info.pattern, "slice<n>.png");
    let firsts: Vec<u8> = match volume.samples() {
        Samples::U8(s) => s.chunks(6).map(|c| c[0]).collect(),
        _ => unreachable!(),
    };
    assert_eq!(firsts, (1..=12).collect::<Vec<u8>>());
    // A quoted wildcard takes only the files it matches.
    let pattern = dir.path().join("slice1*.png");
    let (volume, info) = read_stack(&pattern, &options).unwrap();
    assert_eq!(info.slices, 4, "slice1, slice10, slice11, slice12");
    assert_eq!(volume.dims(), [3, 2, 4]);
}

#[test]
fn a_slice_of_another_size_is_named() {
    let dir = tempfile::tempdir().unwrap();
    for k in 1..=5 {
        let (w, h) = if k == 4 { (9, 8) } else { (8, 8) };
        write_png(&dir.path().join(format!("im{k}.png")), w, h, true, &vec![k as u16; w * h]);
    }
    let err = read_stack(dir.path(), &StackOptions { spacing_mm: Some([1.0; 3]), raw: None }).unwrap_err();
    assert!(matches!(&err, ReadError::SliceSize { path, .. } if path.ends_with("im4.png")), "{err}");
    assert!(err.to_string().contains("9x8 pixels"), "{err}");

    // A raw slice of another size.
    let raw = tempfile::tempdir().unwrap();
    for k in 1..=4 {
        let len = if k == 3 { 30 } else { 32 };
        std::fs::write(raw.path().join(format!("cut.{k}")), vec![0u8; len]).unwrap();
    }
    let options = StackOptions {
        spacing_mm: Some([1.0; 3]),
        raw: Some(raw_layout([4, 4], SampleType::U16, Endian::Little)),
    };
    let err = read_stack(raw.path(), &options).unwrap_err();
    assert!(matches!(&err, ReadError::SliceSize { path, .. } if path.ends_with("cut.3")), "{err}");
    assert!(err.to_string().contains("30 bytes"), "{err}");
}

#[test]
fn stacks_refuse_what_they_cannot_read() {
    let dir = tempfile::tempdir().unwrap();
    // No spacing for PNG slices.
    for k in 1..=3 {
        write_png(&dir.path().join(format!("a{k}.png")), 4, 4, false, &[1; 16]);
    }
    let err = read_stack(dir.path(), &StackOptions::default()).unwrap_err();
    assert!(matches!(err, ReadError::MissingSpacing { .. }), "{err}");
    // Two names with one number.
    write_png(&dir.path().join("a02.png"), 4, 4, false, &[1; 16]);
    let err = read_stack(dir.path(), &StackOptions { spacing_mm: Some([1.0; 3]), raw: None }).unwrap_err();
    assert!(matches!(err, ReadError::StackAmbiguousOrder { .. }), "{err}");
    // A colour PNG.
    let colour = tempfile::tempdir().unwrap();
    for k in 1..=2 {
        let file = std::fs::File::create(colour.path().join(format!("c{k}.png"))).unwrap();
        let mut e = png::Encoder::new(file, 2, 2);
        e.set_color(png::ColorType::Rgb);
        e.write_header().unwrap().write_image_data(&[0; 12]).unwrap();
    }
    let err = read_stack(colour.path(), &StackOptions { spacing_mm: Some([1.0; 3]), raw: None }).unwrap_err();
    assert!(matches!(err, ReadError::UnsupportedImage { .. }), "{err}");
    assert!(err.to_string().contains("grayscale"), "{err}");
    // An ImageJ hyperstack (two channels between the slices) is not one volume.
    let hyper = colour.path().join("hyper.tif");
    let description = "ImageJ=1.54f\nimages=4\nchannels=2\nslices=2\nhyperstack=true\nunit=mm\nspacing=1\n";
    write_tiff_i16(&hyper, 2, 2, &[&[1; 4], &[2; 4], &[3; 4], &[4; 4]], Some(description));
    let err = read_stack(&hyper, &StackOptions::default()).unwrap_err();
    assert!(err.to_string().contains("2 channels"), "{err}");
    // A single-page TIFF file is not a volume.
    let single = colour.path().join("one.tif");
    write_tiff_i16(&single, 2, 2, &[&[1, 2, 3, 4]], None);
    let err = read_stack(&single, &StackOptions { spacing_mm: Some([1.0; 3]), raw: None }).unwrap_err();
    assert!(matches!(err, ReadError::SingleImage { .. }), "{err}");
}

#[test]
fn the_command_detects_an_image_folder_and_needs_its_spacing() {
    let cli = Cli::new();
    let folder = cli.path("slices");
    std::fs::create_dir(&folder).unwrap();
    let dims = [12, 12, 10];
    let values: Vec<u16> = known_volume(dims).iter().map(|&v| (v as i32 + 200) as u16).collect();
    for z in 0..dims[2] {
        write_png(&folder.join(format!("{z:04}.png")), dims[0], dims[1], true, plane(&values, dims, z));
    }
    let run = cli.run(&["slices", "--iso", "500", "-o", "out.stl"]);
    assert_eq!(run.code, 1, "{run}");
    assert!(run.stderr.contains("--spacing X,Y,Z"), "{run}");
    assert_eq!(cli.files(), ["slices"]);
    let run = cli.run(&["slices", "--spacing", "1,1,1", "--iso", "500", "-o", "out.stl"]);
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("PNG stack of 10 slices"), "{run}");
    assert!(run.stderr.contains("closed yes, manifold yes, oriented yes"), "{run}");
    // --spacing on a NIfTI input is a usage error.
    let run =
        cli.run(&["x.nii", "--input-format", "nifti", "--spacing", "1,1,1", "--iso", "1", "-o", "o.stl"]);
    assert_eq!(run.code, 2, "{run}");
}
