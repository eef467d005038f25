//! Real NIfTI files from ../shared/testdata against what nibabel 5 reports for them
//! (affines, shapes, scaled values; recorded here, computed with nibabel once).

use crate::util::*;
use mcube::io::{read_nifti, read_nifti_affine, NiftiOptions};
use mcube::volume::{Sample, Samples, Volume};
use std::io::Read;

struct Expected {
    file: &'static str,
    dims: [usize; 3],
    sample_type: &'static str,
    affine: [[f64; 4]; 3],
    voxel: [usize; 3],
    value: f64,
    range: (f64, f64),
}

const FILES: &[Expected] = &[
    Expected {
        file: "nibabel/anatomical.nii",
        dims: [33, 41, 25],
        sample_type: "i16",
        affine: [[-2.0, 0.0, 0.0, 32.0], [0.0, 2.0, 0.0, -40.0], [0.0, 0.0, 2.0, -16.0]],
        voxel: [16, 20, 12],
        value: 11881.0,
        range: (-610.0, 30393.0),
    },
    Expected {
        file: "nibabel/example4d.nii.gz",
        dims: [128, 96, 24],
        sample_type: "i16",
        affine: [
            [-2.0, 0.0, 0.0, 117.8551025390625],
            [0.0, 1.9737114906311035, -0.35552823543548584, -35.72294235229492],
            [0.0, 0.3232076168060303, 2.171081781387329, -7.248798370361328],
        ],
        voxel: [64, 48, 12],
        value: 265.0,
        range: (0.0, 1162.0),
    },
    Expected {
        file: "nibabel/functional.nii",
        dims: [17, 21, 3],
        sample_type: "i16",
        affine: [[-4.0, 0.0, 0.0, 32.0], [0.0, 4.0, 0.0, -40.0], [0.0, 0.0, 8.0, 0.0]],
        voxel: [8, 10, 1],
        value: 3865.7654151320457,
        range: (762.5424365997314, 5538.065757632256),
    },
    Expected {
        file: "nibabel/reoriented_anat_moved.nii",
        dims: [21, 26, 22],
        sample_type: "f32",
        affine: [
            [4.0, 0.0, 0.0, -35.29789733886719],
            [0.0, 4.0, 0.0, -47.97758483886719],
            [0.0, 0.0, 4.0, -27.599409103393555],
        ],
        voxel: [10, 13, 11],
        value: 8117.22021484375,
        range: (0.0, 21199.935546875),
    },
    Expected {
        file: "nibabel/standard.nii.gz",
        dims: [4, 5, 7],
        sample_type: "u8",
        affine: [[1.0, 0.0, 0.0, 0.0], [0.0, 3.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]],
        voxel: [2, 2, 3],
        value: 0.0,
        range: (0.0, 255.0),
    },
    Expected {
        file: "niivue-demo-images/CT_pitch.nii.gz",
        dims: [175, 248, 58],
        sample_type: "u8",
        affine: [
            [0.8125, 0.0, 0.0, -69.02075958251953],
            [0.0, 0.779041051864624, 0.6807987689971924, -134.38560485839844],
            [0.0, -0.23076248168945312, 2.2983384132385254, -13.56882095336914],
        ],
        voxel: [87, 124, 29],
        value: 156.0,
        range: (0.0, 255.0),
    },
    Expected {
        file: "niivue-demo-images/CT_AVM.nii.gz",
        dims: [256, 242, 154],
        sample_type: "u8",
        affine: [
            [0.719942569732666, 0.0, 0.0, -73.39768981933594],
            [0.0, 0.7209135890007019, 0.0, -69.69419860839844],
            [0.0, 0.0, 1.0, -64.11000061035156],
        ],
        voxel: [128, 121, 77],
        value: 0.0,
        range: (0.0, 563.2000029087067),
    },
    Expected {
        file: "niivue-demo-images/MR_Gd.nii.gz",
        dims: [176, 188, 144],
        sample_type: "u8",
        affine: [
            [0.976284384727478, 0.022005438804626465, -0.007811427116394043, -85.712646484375],
            [-0.02101755142211914, 0.9702104330062866, 0.1121056079864502, -112.45329284667969],
            [0.01001960039138794, -0.10899937152862549, 0.9962821006774902, -56.81804656982422],
        ],
        voxel: [88, 94, 72],
        value: 518.5882186889648,
        range: (0.0, 1652.9999470710754),
    },
];

/// nibabel's `get_qform()` for files whose sform we switch off.
const QFORMS: &[(&str, [[f64; 4]; 3])] = &[
    (
        "nibabel/example4d.nii.gz",
        [
            [-2.0, 0.0, 0.0, 117.8551025390625],
            [0.0, 1.9737114380100416, -0.3555282251099068, -35.72294235229492],
            [0.0, 0.3232076104740321, 2.1710816877290404, -7.248798370361328],
        ],
    ),
    (
        "niivue-demo-images/CT_pitch.nii.gz",
        [
            [0.8125, 0.0, 0.0, -69.02075958251953],
            [0.0, 0.7790410405164548, 0.680798760169364, -134.38560485839844],
            [0.0, -0.230762447532174, 2.2983383136058437, -13.56882095336914],
        ],
    ),
    (
        "niivue-demo-images/MR_Gd.nii.gz",
        [
            [0.9762844131535859, 0.02200544469681977, -0.007811421591296472, -85.712646484375],
            [-0.021017545479609923, 0.9702104313035114, 0.11210559874231851, -112.45329284667969],
            [0.010019605744416762, -0.10899937833516452, 0.996282081238794, -56.81804656982422],
        ],
    ),
];

fn assert_affine(found: [[f64; 4]; 3], expected: [[f64; 4]; 3], what: &str) {
    for i in 0..3 {
        for j in 0..4 {
            assert!(
                (found[i][j] - expected[i][j]).abs() < 2e-6,
                "{what}: affine[{i}][{j}] is {}, nibabel says {}",
                found[i][j],
                expected[i][j]
            );
        }
    }
}

fn value_at(volume: &Volume, voxel: [usize; 3]) -> f64 {
    let i = volume.index(voxel);
    let raw = match volume.samples() {
        Samples::U8(v) => v[i].to_f64(),
        Samples::I16(v) => v[i].to_f64(),
        Samples::F32(v) => v[i].to_f64(),
        other => panic!("unexpected sample type {}", other.sample_type().name()),
    };
    volume.rescale().apply(raw)
}

#[test]
fn real_nifti_files_match_nibabel() {
    for e in FILES {
        let Some(path) = testdata(e.file) else { continue };
        let volume =
            read_nifti(&path, &NiftiOptions::default()).unwrap_or_else(|err| panic!("{}: {err}", e.file));
        assert_eq!(volume.dims(), e.dims, "{}", e.file);
        assert_eq!(volume.samples().sample_type().name(), e.sample_type, "{}", e.file);
        assert_affine(read_nifti_affine(&path).unwrap(), e.affine, e.file);
        let v = value_at(&volume, e.voxel);
        assert!(
            (v - e.value).abs() < 1e-3 * e.value.abs().max(1.0),
            "{}: value {v}, nibabel {}",
            e.file,
            e.value
        );
        let (lo, hi) = volume.value_range().unwrap();
        assert!(
            (lo - e.range.0).abs() < 1e-3 && (hi - e.range.1).abs() < 1e-3 * e.range.1.abs(),
            "{}: range {lo}..{hi}",
            e.file
        );
        // The volume's geometry is the same map in LPS (x and y negated).
        let ijk = [3.0, 2.0, 1.0];
        let lps = volume.geometry().index_to_patient(ijk);
        for (axis, sign) in [(0, -1.0), (1, -1.0), (2, 1.0)] {
            let a = e.affine[axis];
            let ras = a[0] * ijk[0] + a[1] * ijk[1] + a[2] * ijk[2] + a[3];
            assert!((lps[axis] - sign * ras).abs() < 1e-4, "{}: LPS {lps:?}", e.file);
        }
    }
}

/// The qform path, with our own quaternion code: copy a file with `sform_code = 0`.
#[test]
fn qform_matches_nibabel_when_sform_is_off() {
    for (file, expected) in QFORMS {
        let Some(path) = testdata(file) else { continue };
        let mut bytes = Vec::new();
        flate2::read::GzDecoder::new(std::fs::File::open(&path).unwrap()).read_to_end(&mut bytes).unwrap();
        // sform_code is the i16 at byte 254; these files are little-endian.
        bytes[254..256].copy_from_slice(&0i16.to_le_bytes());
        let dir = tempfile::tempdir().unwrap();
        let copy = dir.path().join("qform.nii");
        std::fs::write(&copy, &bytes).unwrap();
        assert_affine(read_nifti_affine(&copy).unwrap(), *expected, file);
    }
}

#[test]
fn four_d_frames_are_selectable() {
    let Some(path) = testdata("nibabel/functional.nii") else { return };
    let first = read_nifti(&path, &NiftiOptions { frame_index: Some(0) }).unwrap();
    let last = read_nifti(&path, &NiftiOptions { frame_index: Some(19) }).unwrap();
    assert_ne!(first.samples(), last.samples());
    let err = read_nifti(&path, &NiftiOptions { frame_index: Some(20) }).unwrap_err();
    assert!(err.to_string().contains("20 volumes"), "{err}");
}

/// A real CT (uint8 windowed) meshes into a closed, manifold, clean surface.
#[test]
fn real_ct_meshes_watertight() {
    let Some(path) = testdata("niivue-demo-images/CT_AVM.nii.gz") else { return };
    let volume = read_nifti(&path, &NiftiOptions::default()).unwrap();
    let mesh = mcube::mc33::extract(&volume, &mcube::mc33::ExtractOptions::new().iso(300.0)).unwrap();
    assert_watertight(&mesh);
    assert!(mesh.triangle_count() > 100_000, "{}", mesh.triangle_count());
    assert!(mcube::mesh::enclosed_volume(&mesh) > 0.0);
}
