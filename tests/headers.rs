//! NRRD, MetaImage and NIfTI-2: fixtures written here with a rotated, anisotropic, shifted
//! geometry load with the same samples and geometry as the same volume in NIfTI-1; the
//! shared files (HeadMRVolume.mhd, headsq's quarter.nhdr, nibabel's NIfTI-2 example) load
//! with the right dimensions, spacing and values; bad headers name the field.

use crate::util::{gzip, testdata, zlib};
use mcube::io::{
    read_metaimage, read_nifti, read_nifti_affine, read_nrrd, read_stack, DataFiles, Endian, NiftiOptions,
    RawSliceLayout, ReadError, SampleType, StackOptions,
};
use mcube::volume::{Samples, Volume};
use std::path::Path;

const DIMS: [usize; 3] = [7, 6, 5];

/// The fixture's RAS affine (columns per axis, origin), in f32 so NIfTI-1 holds it exactly:
/// a rotation by atan(3/4) about z and a flip of y, with spacings 0.5, 0.75 and 2.
fn ras_affine() -> ([[f64; 3]; 3], [f64; 3]) {
    let (c, s) = (0.8f32, 0.6f32);
    let axes = [[c * 0.5, s * 0.5, 0.0], [s * 0.75, -c * 0.75, 0.0], [0.0, 0.0, 2.0f32]];
    let origin = [-12.5f32, 30.25, -7.0];
    (axes.map(|a| a.map(f64::from)), origin.map(f64::from))
}

fn values() -> Vec<i16> {
    (0..DIMS.iter().product::<usize>()).map(|i| ((i * 37) % 1001) as i16 - 300).collect()
}

fn bytes(values: &[i16], endian: Endian) -> Vec<u8> {
    values
        .iter()
        .flat_map(|v| if endian == Endian::Big { v.to_be_bytes() } else { v.to_le_bytes() })
        .collect()
}

/// A NIfTI-1 file with the fixture's sform (RAS) and i16 samples.
fn write_nifti1(path: &Path) {
    let (axes, origin) = ras_affine();
    let mut h = vec![0u8; 352];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &348i32.to_le_bytes());
    for (i, d) in [3i16, DIMS[0] as i16, DIMS[1] as i16, DIMS[2] as i16, 1, 1, 1, 1].iter().enumerate() {
        put(&mut h, 40 + 2 * i, &d.to_le_bytes());
    }
    put(&mut h, 70, &4i16.to_le_bytes()); // datatype int16
    put(&mut h, 72, &16i16.to_le_bytes());
    for (i, p) in [1.0f32, 0.5, 0.75, 2.0, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
        put(&mut h, 76 + 4 * i, &p.to_le_bytes());
    }
    put(&mut h, 108, &352f32.to_le_bytes());
    put(&mut h, 254, &1i16.to_le_bytes()); // sform_code
    for row in 0..3 {
        let r = [axes[0][row], axes[1][row], axes[2][row], origin[row]];
        for (j, v) in r.iter().enumerate() {
            put(&mut h, 280 + 16 * row + 4 * j, &(*v as f32).to_le_bytes());
        }
    }
    put(&mut h, 344, b"n+1\0");
    h.extend(bytes(&values(), Endian::Little));
    std::fs::write(path, h).unwrap();
}

fn vector(v: [f64; 3]) -> String {
    format!("({:?},{:?},{:?})", v[0], v[1], v[2])
}

fn lps(v: [f64; 3]) -> [f64; 3] {
    [-v[0], -v[1], v[2]]
}

/// NRRD header lines for the fixture, in RAS or LPS.
fn nrrd_header(space_lps: bool, endian: &str, encoding: &str, extra: &str) -> String {
    let (axes, origin) = ras_affine();
    let (axes, origin, space) = if space_lps {
        (axes.map(lps), lps(origin), "left-posterior-superior")
    } else {
        (axes, origin, "RAS")
    };
    format!(
        "NRRD0004\n# written by mcube's tests\ntype: short\ndimension: 3\nspace: {space}\nsizes: {} {} {}\n\
         space directions: {} {} {}\nkinds: domain domain domain\nendian: {endian}\nencoding: {encoding}\n\
         space origin: {}\nkey:=value\n{extra}",
        DIMS[0],
        DIMS[1],
        DIMS[2],
        vector(axes[0]),
        vector(axes[1]),
        vector(axes[2]),
        vector(origin)
    )
}

/// MetaImage header lines for the fixture (LPS; unit directions and spacings).
fn metaimage_header(msb: bool, compressed: Option<usize>, data_file: &str) -> String {
    let (axes, origin) = ras_affine();
    let spacing = [0.5, 0.75, 2.0];
    let rows: Vec<String> =
        (0..3).flat_map(|i| lps(axes[i]).map(|c| c / spacing[i])).map(|c| format!("{c:?}")).collect();
    let o = lps(origin);
    let compression = match compressed {
        Some(n) => format!("CompressedData = True\nCompressedDataSize = {n}\n"),
        None => "CompressedData = False\n".into(),
    };
    format!(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = {}\n{compression}\
         TransformMatrix = {}\nOffset = {:?} {:?} {:?}\nCenterOfRotation = 0 0 0\nAnatomicalOrientation = RAI\n\
         ElementSpacing = 0.5 0.75 2\nDimSize = {} {} {}\nElementType = MET_SHORT\nElementDataFile = {data_file}\n",
        if msb { "True" } else { "False" },
        rows.join(" "),
        o[0],
        o[1],
        o[2],
        DIMS[0],
        DIMS[1],
        DIMS[2]
    )
}

#[track_caller]
fn assert_same_volume(found: &Volume, reference: &Volume, what: &str) {
    assert_eq!(found.dims(), reference.dims(), "{what}");
    assert_eq!(found.samples(), reference.samples(), "{what}");
    for corner in [
        [0.0, 0.0, 0.0],
        [6.0, 0.0, 0.0],
        [0.0, 5.0, 0.0],
        [0.0, 0.0, 4.0],
        [6.0, 5.0, 4.0],
        [2.5, 1.5, 3.25],
    ] {
        let (p, q) =
            (found.geometry().index_to_patient(corner), reference.geometry().index_to_patient(corner));
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() < 1e-9, "{what}: index {corner:?} at {p:?}, NIfTI-1 says {q:?}");
        }
    }
}

#[test]
fn nrrd_and_metaimage_fixtures_match_nifti() {
    let dir = tempfile::tempdir().unwrap();
    let at = |name: &str| dir.path().join(name);
    write_nifti1(&at("ref.nii"));
    let reference = read_nifti(&at("ref.nii"), &NiftiOptions::default()).unwrap();
    // The reference itself: sample [1, 0, 0] is the first axis away from the origin, in LPS.
    let (axes, origin) = ras_affine();
    let expected = lps([origin[0] + axes[0][0], origin[1] + axes[0][1], origin[2] + axes[0][2]]);
    assert_eq!(reference.geometry().index_to_patient([1.0, 0.0, 0.0]), expected);

    let le = bytes(&values(), Endian::Little);
    let be = bytes(&values(), Endian::Big);

    // Attached raw, RAS.
    let mut f = nrrd_header(false, "little", "raw", "\n").into_bytes();
    f.extend(&le);
    std::fs::write(at("a.nrrd"), f).unwrap();
    assert_same_volume(
        &read_nrrd(&at("a.nrrd"), DataFiles::default()).unwrap(),
        &reference,
        "attached raw RAS NRRD",
    );

    // Attached gzip, LPS, big endian.
    let mut f = nrrd_header(true, "big", "gzip", "\n").into_bytes();
    f.extend(gzip(&be));
    std::fs::write(at("b.nrrd"), f).unwrap();
    assert_same_volume(
        &read_nrrd(&at("b.nrrd"), DataFiles::default()).unwrap(),
        &reference,
        "attached gzip LPS NRRD",
    );

    // Detached raw with two skipped lines and five skipped bytes.
    std::fs::write(
        at("c.nhdr"),
        nrrd_header(false, "little", "raw", "data file: c.data\nline skip: 2\nbyte skip: 5\n"),
    )
    .unwrap();
    let mut data = b"first line\nsecond line\n12345".to_vec();
    data.extend(&le);
    std::fs::write(at("c.data"), data).unwrap();
    assert_same_volume(
        &read_nrrd(&at("c.nhdr"), DataFiles::default()).unwrap(),
        &reference,
        "detached NRRD with skips",
    );

    // Detached gzip, one file per slice by a %d pattern, and byte skip -1 (raw) by LIST.
    let plane = DIMS[0] * DIMS[1] * 2;
    for z in 0..DIMS[2] {
        std::fs::write(at(&format!("s{:02}.gz", z + 1)), gzip(&le[z * plane..(z + 1) * plane])).unwrap();
        let mut raw = vec![0xAB; 17];
        raw.extend(&le[z * plane..(z + 1) * plane]);
        std::fs::write(at(&format!("r{z}.raw")), raw).unwrap();
    }
    std::fs::write(at("d.nhdr"), nrrd_header(false, "little", "gz", "data file: s%02d.gz 1 5 1\n")).unwrap();
    assert_same_volume(
        &read_nrrd(&at("d.nhdr"), DataFiles::default()).unwrap(),
        &reference,
        "NRRD with a data-file pattern",
    );
    let list: String = (0..DIMS[2]).map(|z| format!("r{z}.raw\n")).collect();
    std::fs::write(
        at("e.nhdr"),
        nrrd_header(true, "little", "raw", &format!("byte skip: -1\ndata file: LIST\n{list}")),
    )
    .unwrap();
    assert_same_volume(
        &read_nrrd(&at("e.nhdr"), DataFiles::default()).unwrap(),
        &reference,
        "NRRD with a LIST of files",
    );

    // MetaImage: .mha with the data after the header, big endian.
    let mut f = metaimage_header(true, None, "LOCAL").into_bytes();
    f.extend(&be);
    std::fs::write(at("f.mha"), f).unwrap();
    assert_same_volume(
        &read_metaimage(&at("f.mha"), DataFiles::default()).unwrap(),
        &reference,
        "MetaImage .mha",
    );

    // .mhd with a zlib-compressed data file.
    let packed = zlib(&le);
    std::fs::write(at("g.mhd"), metaimage_header(false, Some(packed.len()), "g.zraw")).unwrap();
    std::fs::write(at("g.zraw"), packed).unwrap();
    assert_same_volume(
        &read_metaimage(&at("g.mhd"), DataFiles::default()).unwrap(),
        &reference,
        "compressed MetaImage .mhd",
    );

    // The command detects each by its content.
    let cli = crate::util::Cli::new();
    for name in ["a.nrrd", "c.nhdr", "f.mha", "g.mhd"] {
        let path = at(name);
        let run = cli.run(&[path.to_str().unwrap(), "--iso", "100", "-o", "out.stl", "--report", "r.json"]);
        assert_eq!(run.code, 0, "{run}");
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
        let format = if name.contains(".nrrd") || name.contains(".nhdr") { "NRRD" } else { "MetaImage" };
        assert_eq!(report["input"]["format"], format, "{name}");
    }
}

#[test]
fn headmr_metaimage_loads_with_its_dims_spacing_and_values() {
    let Some(path) = testdata("vtk-data/Data/HeadMRVolume.mhd") else { return };
    let volume = read_metaimage(&path, DataFiles::default()).unwrap();
    assert_eq!(volume.dims(), [48, 62, 42]);
    assert_eq!(volume.spacing_mm(), [4.0, 4.0, 4.0]);
    let raw = std::fs::read(path.with_file_name("HeadMRVolume.raw")).unwrap();
    assert_eq!(volume.samples(), &Samples::U8(raw.clone()));
    let (lo, hi) = (*raw.iter().min().unwrap(), *raw.iter().max().unwrap());
    assert_eq!(volume.value_range(), Some((lo as f64, hi as f64)));
    assert!(hi > 100, "an MR head has bright tissue, max {hi}");
    assert_eq!(volume.geometry().index_to_patient([1.0, 2.0, 3.0]), [4.0, 8.0, 12.0]);
}

#[test]
fn headsq_nhdr_pattern_matches_the_raw_slices() {
    let Some(folder) = testdata("vtk-data/Data/headsq") else { return };
    let volume = read_nrrd(&folder.join("quarter.nhdr"), DataFiles::default()).unwrap();
    assert_eq!(volume.dims(), [64, 64, 93]);
    assert_eq!(volume.spacing_mm(), [3.2, 3.2, 1.5]);
    let layout = RawSliceLayout {
        dims: [64, 64],
        sample_type: SampleType::I16,
        endian: Endian::Little,
        header_bytes: 0,
    };
    let options = StackOptions { spacing_mm: Some([3.2, 3.2, 1.5]), raw: Some(layout) };
    let (stack, _) = read_stack(&folder, &options).unwrap();
    assert_eq!(volume.samples(), stack.samples());
}

#[test]
fn nifti2_example_loads() {
    let Some(path) = testdata("nibabel/example_nifti2.nii.gz") else { return };
    let (volume, version) = mcube::io::read_nifti_versioned(&path, &NiftiOptions::default()).unwrap();
    assert_eq!(version, "NIfTI-2");
    // dim = [4, 32, 20, 12, 2]: the first of two volumes, int16.
    assert_eq!(volume.dims(), [32, 20, 12]);
    assert!(matches!(volume.samples(), Samples::I16(_)));
    // The sform rows as the header stores them (f64), read here with Python's struct module.
    let expected = [
        [-2.0, 6.714715653593746e-19, 9.081024511081715e-18, 117.8551025390625],
        [-6.714715653593746e-19, 1.9737114906311035, -0.35552823543548584, -35.72294235229492],
        [8.25548088896093e-18, 0.3232076168060303, 2.171081781387329, -7.248798370361328],
    ];
    assert_eq!(read_nifti_affine(&path).unwrap(), expected);
    let second = read_nifti(&path, &NiftiOptions { frame_index: Some(1) }).unwrap();
    assert_ne!(second.samples(), volume.samples());
    let mesh = mcube::mc33::extract(&volume, &mcube::mc33::ExtractOptions::new().iso(100.0)).unwrap();
    crate::util::assert_watertight(&mesh);
}

#[test]
fn bad_headers_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let at = |name: &str| dir.path().join(name);
    let le = bytes(&values(), Endian::Little);
    let mut f = nrrd_header(false, "little", "lz4", "\n").into_bytes();
    f.extend(&le);
    std::fs::write(at("u.nrrd"), f).unwrap();
    let err = read_nrrd(&at("u.nrrd"), DataFiles::default()).unwrap_err();
    assert!(
        matches!(&err, ReadError::InvalidHeader { field: "encoding", found, .. } if found == "lz4"),
        "{err}"
    );
    assert!(err.to_string().contains("u.nrrd") && err.to_string().contains("raw or gzip"), "{err}");

    let header = nrrd_header(false, "little", "raw", "\n").replace("endian: little\n", "");
    std::fs::write(at("e.nrrd"), header).unwrap();
    let err = read_nrrd(&at("e.nrrd"), DataFiles::default()).unwrap_err();
    assert!(matches!(err, ReadError::InvalidHeader { field: "endian", .. }), "{err}");

    let mut f = nrrd_header(false, "little", "raw", "\n").into_bytes();
    f.extend(&le[..le.len() - 10]);
    std::fs::write(at("t.nrrd"), f).unwrap();
    let err = read_nrrd(&at("t.nrrd"), DataFiles::default()).unwrap_err();
    assert!(matches!(err, ReadError::Truncated { .. }), "{err}");

    let header = metaimage_header(false, None, "LOCAL")
        .replace("NDims = 3\n", "NDims = 3\nElementNumberOfChannels = 3\n");
    std::fs::write(at("c.mha"), header).unwrap();
    let err = read_metaimage(&at("c.mha"), DataFiles::default()).unwrap_err();
    assert!(
        matches!(&err, ReadError::InvalidHeader { field: "ElementNumberOfChannels", found, .. } if found == "3"),
        "{err}"
    );

    let header = metaimage_header(false, None, "missing.raw");
    std::fs::write(at("m.mhd"), header).unwrap();
    let err = read_metaimage(&at("m.mhd"), DataFiles::default()).unwrap_err();
    assert!(matches!(&err, ReadError::OpenFile { path, .. } if path.ends_with("missing.raw")), "{err}");
}
