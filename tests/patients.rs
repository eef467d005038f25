//! Patient folders as a PACS export holds them, written in code: one folder per patient
//! and study, one per series, CT series of a sampled ball (`dicom_fixtures::ball_hu`),
//! some patients with a second series and a localizer, a damaged series on request, and a
//! NIfTI file beside them. Used by tests/batch.rs, by the Slurm test and by the batch
//! benchmark (benches/make_patients.rs).

#![allow(dead_code)]

use crate::dicom_fixtures::{ball_hu, write_slice, Slice};
use std::path::Path;

/// What to put in a tree.
#[derive(Clone, Debug)]
pub struct TreeSpec {
    /// Patients (P0001, P0002, ...).
    pub patients: usize,
    /// Pixels per slice side.
    pub size: u16,
    /// Slices of the first series: from `slices.0` to `slices.1`, varying by patient.
    pub slices: (usize, usize),
    /// Every `second`-th patient also has a second CT series (and a localizer).
    pub second: usize,
    /// The last patient's series has a damaged slice (pixel data cut short).
    pub broken: bool,
    /// A NIfTI-1 file of a ball at the root.
    pub nifti: bool,
}

impl Default for TreeSpec {
    fn default() -> Self {
        TreeSpec { patients: 3, size: 24, slices: (12, 16), second: 2, broken: true, nifti: true }
    }
}

/// Writes the tree under `root`; returns the number of jobs a default batch finds (one per
/// study, plus the NIfTI file).
pub fn write_tree(root: &Path, spec: &TreeSpec) -> usize {
    for p in 1..=spec.patients {
        let span = spec.slices.1.saturating_sub(spec.slices.0) + 1;
        let slices = spec.slices.0 + (p * 37) % span;
        let patient = format!("P{p:04}");
        let study = format!("1.2.826.0.1.3680043.10.1041.200.{p}");
        let folder = root.join(&patient).join("study1");
        let broken = spec.broken && p == spec.patients;
        write_series(&folder.join("ct"), &patient, &study, 2, "CT ball", slices, spec.size, 9.0, broken);
        if spec.second > 0 && p % spec.second == 0 {
            write_series(
                &folder.join("ct_thin"),
                &patient,
                &study,
                3,
                "CT small ball",
                slices / 2 + 2,
                spec.size,
                6.0,
                false,
            );
            write_series(&folder.join("scout"), &patient, &study, 1, "Scout", 1, spec.size, 9.0, false);
        }
    }
    if spec.nifti {
        write_nifti_ball(&root.join("phantom.nii"), 20, 7.0);
    }
    std::fs::write(root.join("README.txt"), b"an export\n").unwrap();
    spec.patients + usize::from(spec.nifti)
}

/// One CT series of a ball of `radius` mm: `count` axial slices 1.5 mm apart, `size` x
/// `size` pixels of 1 mm, stored as u16 with intercept -1024; `broken` cuts one slice's
/// pixel data short.
#[allow(clippy::too_many_arguments)]
pub fn write_series(
    dir: &Path,
    patient: &str,
    study: &str,
    number: i32,
    description: &str,
    count: usize,
    size: u16,
    radius: f64,
    broken: bool,
) {
    std::fs::create_dir_all(dir).unwrap();
    let centre = [f64::from(size) / 2.0 - 0.5, f64::from(size) / 2.0 - 0.5, 1.5 * (count as f64 - 1.0) / 2.0];
    for k in 0..count {
        let z = 1.5 * k as f64;
        let mut stored = Vec::with_capacity(usize::from(size) * usize::from(size));
        for y in 0..size {
            for x in 0..size {
                stored
                    .push((ball_hu([f64::from(x), f64::from(y), z], centre, radius).round() + 1024.0) as i32);
            }
        }
        let slice = Slice {
            series_uid: format!("{study}.{number}"),
            series_number: number,
            instance: k as i32 + 1,
            position: [0.0, 0.0, z],
            pixel_spacing: [1.0, 1.0],
            rows: size,
            columns: size,
            stored,
            signed: false,
            intercept: -1024.0,
            description: description.to_string(),
            study: Some([patient.to_string(), study.to_string(), "20260102".into(), format!("A{patient}")]),
            ..Slice::axial(0.0)
        };
        let path = dir.join(format!("IM{:04}.dcm", k + 1));
        write_slice(&path, &slice);
        if broken && k == count / 2 {
            let bytes = std::fs::read(&path).unwrap();
            std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
        }
    }
}

/// A NIfTI-1 file (int16, 1 mm voxels, sform identity) of `n`^3 samples: a ball of
/// `radius` voxels, 1000 inside and -1000 outside with a smooth edge; iso 0 is the sphere.
pub fn write_nifti_ball(path: &Path, n: usize, radius: f64) {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in [3i16, n as i16, n as i16, n as i16, 1, 1, 1, 1].iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&4i16.to_le_bytes()); // int16
    h[72..74].copy_from_slice(&16i16.to_le_bytes());
    for (i, p) in [1f32, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0].iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&1f32.to_le_bytes());
    h[254..256].copy_from_slice(&1i16.to_le_bytes()); // sform: scanner
    for (row, at) in [(0usize, 280usize), (1, 296), (2, 312)] {
        for c in 0..4 {
            let v: f32 = if c == row { 1.0 } else { 0.0 };
            h[at + 4 * c..at + 4 * c + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    let c = (n as f64 - 1.0) / 2.0;
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let d = ((x as f64 - c).powi(2) + (y as f64 - c).powi(2) + (z as f64 - c).powi(2)).sqrt();
                let v = (-1000.0 * ((d - radius) / 1.5).tanh()).round() as i16;
                h.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(path, h).unwrap();
}
