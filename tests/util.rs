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
    extract(volume, &ExtractOptions::new().iso(iso).space(Space::Index))
}

/// Asserts the mesh is closed, manifold, oriented and clean, and returns its report.
#[track_caller]
pub fn assert_watertight(mesh: &Mesh) -> check::Report {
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
