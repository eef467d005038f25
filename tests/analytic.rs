//! Analytic ground truth: area, volume and genus of shapes with known answers.

use crate::util::*;
use mcube::mc33::{extract, ExtractOptions};
use mcube::mesh::{enclosed_volume, surface_area};
use mcube::volume::{Geometry, Rescale, Samples, Volume};
use std::f64::consts::PI;

/// The int16 ball of the issue: 256^3 samples at 0.8 x 0.8 x 1.0 mm, radius 80 mm, a tanh
/// profile 2 mm wide from -1000 to 1000, iso 0 (the middle of the profile).
fn tanh_ball(axes: [[f64; 3]; 3]) -> Volume {
    let n = 256;
    let spacing = [0.8, 0.8, 1.0];
    let centre = [102.3, 101.7, 128.4];
    let mut v = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let d = [x, y, z].map(|c| c as f64);
                let r = ((d[0] * spacing[0] - centre[0]).powi(2)
                    + (d[1] * spacing[1] - centre[1]).powi(2)
                    + (d[2] * spacing[2] - centre[2]).powi(2))
                .sqrt();
                v.push((1000.0 * ((80.0 - r) / 2.0).tanh()).round() as i16);
            }
        }
    }
    Volume::new(
        [n; 3],
        Samples::I16(v),
        Geometry::Affine { origin: [10.0, -20.0, 30.0], axes },
        Rescale::IDENTITY,
    )
    .unwrap()
}

const BALL_AREA: f64 = 4.0 * PI * 80.0 * 80.0;
const BALL_VOLUME: f64 = 4.0 / 3.0 * PI * 80.0 * 80.0 * 80.0;

#[test]
fn int16_ball_area_and_volume_within_3e_4() {
    let volume = tanh_ball([[0.8, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 1.0]]);
    let mesh = extract(&volume, &ExtractOptions::new().iso(0.0)).unwrap();
    let r = assert_watertight(&mesh);
    assert_eq!((r.components, r.genus()), (1, 0));
    let area_error = (surface_area(&mesh) - BALL_AREA) / BALL_AREA;
    let volume_error = (enclosed_volume(&mesh) - BALL_VOLUME) / BALL_VOLUME;
    eprintln!(
        "ball: area error {area_error:.2e}, volume error {volume_error:.2e}, {} triangles",
        mesh.triangle_count()
    );
    assert!(area_error.abs() < 3e-4, "area error {area_error}");
    assert!(volume_error.abs() < 3e-4, "volume error {volume_error}");
}

/// A mirroring geometry (x axis reversed): the mesh must still face outward.
#[test]
fn mirrored_affine_keeps_normals_outward() {
    let volume = tanh_ball([[-0.8, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 1.0]]);
    assert!(volume.geometry().is_mirroring());
    let mesh = extract(&volume, &ExtractOptions::new().iso(0.0)).unwrap();
    assert_watertight(&mesh);
    let volume_error = (enclosed_volume(&mesh) - BALL_VOLUME) / BALL_VOLUME;
    assert!(volume_error.abs() < 3e-4, "volume error {volume_error} (negative: inverted normals)");
}

#[test]
fn torus_has_genus_one() {
    let (big, small) = (14.0, 5.0);
    let dims = [44, 44, 20];
    let values = sample(dims, |[x, y, z]| {
        let (px, py, pz) = (x as f64 - 21.5, y as f64 - 21.5, z as f64 - 9.5);
        let q = (px * px + py * py).sqrt() - big;
        small - (q * q + pz * pz).sqrt()
    });
    let mesh = extract_index(&f64_volume(dims, values), 0.0);
    let r = assert_watertight(&mesh);
    assert_eq!((r.components, r.genus()), (1, 1));
    let exact = 2.0 * PI * PI * big * small * small;
    let error = (enclosed_volume(&mesh) - exact) / exact;
    assert!(error.abs() < 0.01, "torus volume error {error}");
    // Linear interpolation of a distance field under-estimates a convex shape's volume.
    assert!(error < 0.0);
}

/// Anisotropic spacing: an ellipsoid sampled on a grid with different steps per axis.
#[test]
fn ellipsoid_on_anisotropic_grid() {
    let dims = [40, 30, 24];
    let spacing = [0.5, 0.9, 1.7];
    let semi = [8.0, 10.0, 15.0];
    let values = sample(dims, |[x, y, z]| {
        let p = [x as f64 * spacing[0] - 9.8, y as f64 * spacing[1] - 13.1, z as f64 * spacing[2] - 19.2];
        1.0 - ((p[0] / semi[0]).powi(2) + (p[1] / semi[1]).powi(2) + (p[2] / semi[2]).powi(2))
    });
    let volume =
        Volume::new(dims, Samples::F64(values), Geometry::scaled(spacing), Rescale::IDENTITY).unwrap();
    let mesh = extract(&volume, &ExtractOptions::new().iso(0.0)).unwrap();
    let r = assert_watertight(&mesh);
    assert_eq!(r.genus(), 0);
    let exact = 4.0 / 3.0 * PI * semi[0] * semi[1] * semi[2];
    let error = (enclosed_volume(&mesh) - exact) / exact;
    assert!(error.abs() < 0.01, "ellipsoid volume error {error}");
}

/// A block touching every border is capped into a closed box; without capping it is open.
#[test]
fn capping_closes_objects_at_the_border() {
    let dims = [5, 6, 7];
    let volume = f64_volume(dims, vec![1.0; 5 * 6 * 7]);
    let capped = extract(&volume, &ExtractOptions::new().iso(0.5)).unwrap();
    let r = assert_watertight(&capped);
    assert_eq!(r.genus(), 0);
    // The cap lies MIN_EDGE_FRACTION outside the border samples.
    let grow = 2.0 * mcube::mc33::MIN_EDGE_FRACTION;
    let exact = (4.0 + grow) * (5.0 + grow) * (6.0 + grow);
    assert!((enclosed_volume(&capped) - exact).abs() < 1e-3, "{}", enclosed_volume(&capped));
    let open = extract(&volume, &ExtractOptions::new().iso(0.5).cap(false)).unwrap();
    assert!(open.is_empty());
}
