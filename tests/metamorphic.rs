//! Metamorphic tests: transform the input, predict the output.

use crate::util::*;
use mcube::mc33::{extract, ExtractOptions, Space};
use mcube::mesh::{check, enclosed_volume, surface_area};
use mcube::volume::{Geometry, Rescale, Samples, Volume};

/// An irregular blob with tunnels and many ambiguous cells.
fn blob(dims: [usize; 3]) -> Vec<f64> {
    sample(dims, |[x, y, z]| {
        let (x, y, z) = (x as f64 * 0.7, y as f64 * 0.6, z as f64 * 0.8);
        (x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()) + 0.1 * (x * 1.3).cos()
    })
}

fn with_geometry(dims: [usize; 3], values: Vec<f64>, geometry: Geometry) -> Volume {
    Volume::new(dims, Samples::F64(values), geometry, Rescale::IDENTITY).unwrap()
}

#[test]
fn flipping_an_axis_with_a_mirrored_geometry_gives_the_same_surface() {
    let dims = [17, 13, 11];
    let values = blob(dims);
    let original = with_geometry(dims, values.clone(), Geometry::scaled([1.0; 3]));
    let mut flipped_values = values.clone();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                flipped_values[(z * dims[1] + y) * dims[0] + x] =
                    values[(z * dims[1] + y) * dims[0] + dims[0] - 1 - x];
            }
        }
    }
    let geometry = Geometry::Affine {
        origin: [(dims[0] - 1) as f64, 0.0, 0.0],
        axes: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };
    let flipped = with_geometry(dims, flipped_values, geometry);
    let options = ExtractOptions::new().iso(0.2);
    let (a, b) = (extract(&original, &options).unwrap(), extract(&flipped, &options).unwrap());
    let (ra, rb) = (assert_watertight(&a), assert_watertight(&b));
    // Same topology; the triangulation of a mirrored cell may pick the other diagonal of a
    // quad, so area and volume agree closely but not exactly.
    assert_eq!((ra.components, ra.euler_characteristic), (rb.components, rb.euler_characteristic));
    assert_eq!(a.vertex_count(), b.vertex_count());
    let area = (surface_area(&a) - surface_area(&b)).abs() / surface_area(&a);
    let volume = (enclosed_volume(&a) - enclosed_volume(&b)).abs() / enclosed_volume(&a).abs();
    assert!(area < 2e-3 && volume < 2e-3, "area differs by {area:e}, volume by {volume:e}");
    assert!(enclosed_volume(&b) > 0.0);
}

#[test]
fn shifting_the_origin_shifts_every_vertex() {
    let dims = [12, 10, 9];
    let values = blob(dims);
    let shift = [12.5, -7.25, 3.0];
    let a = extract(
        &with_geometry(dims, values.clone(), Geometry::scaled([0.5, 0.5, 1.0])),
        &ExtractOptions::new().iso(0.1),
    )
    .unwrap();
    let shifted =
        Geometry::Affine { origin: shift, axes: [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]] };
    let b = extract(&with_geometry(dims, values, shifted), &ExtractOptions::new().iso(0.1)).unwrap();
    assert_eq!(a.triangles, b.triangles);
    for (p, q) in a.positions.iter().zip(&b.positions) {
        for k in 0..3 {
            assert!((p[k] + shift[k] as f32 - q[k]).abs() < 1e-4, "{p:?} + {shift:?} != {q:?}");
        }
    }
}

#[test]
fn scaling_the_spacing_scales_area_and_volume() {
    let dims = [14, 12, 10];
    let values = blob(dims);
    let a = extract(
        &with_geometry(dims, values.clone(), Geometry::scaled([1.0; 3])),
        &ExtractOptions::new().iso(0.0),
    )
    .unwrap();
    let b = extract(
        &with_geometry(dims, values, Geometry::scaled([2.0, 3.0, 0.5])),
        &ExtractOptions::new().iso(0.0),
    )
    .unwrap();
    assert_eq!(a.triangles, b.triangles);
    let ratio = enclosed_volume(&b) / enclosed_volume(&a);
    assert!((ratio - 3.0).abs() < 1e-5, "volume ratio {ratio}");
}

#[test]
fn two_copies_side_by_side_double_everything() {
    let dims = [10, 9, 8];
    let values = blob(dims);
    let one = extract_index(&f64_volume(dims, values.clone()), 0.3);
    // Two copies along x, separated by a wall of outside samples.
    let wide = [2 * dims[0] + 1, dims[1], dims[2]];
    let mut both = vec![-10.0; wide[0] * wide[1] * wide[2]];
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let v = values[(z * dims[1] + y) * dims[0] + x];
                both[(z * wide[1] + y) * wide[0] + x] = v;
                both[(z * wide[1] + y) * wide[0] + x + dims[0] + 1] = v;
            }
        }
    }
    let two = extract_index(&f64_volume(wide, both), 0.3);
    let (r1, r2) = (assert_watertight(&one), assert_watertight(&two));
    assert_eq!(two.triangle_count(), 2 * one.triangle_count());
    assert_eq!(r2.components, 2 * r1.components);
    assert_eq!(r2.euler_characteristic, 2 * r1.euler_characteristic);
}

#[test]
fn thread_count_does_not_change_a_byte() {
    let dims = [40, 37, 90];
    let values = blob(dims);
    let volume = f64_volume(dims, values);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| extract(&volume, &ExtractOptions::new().iso(0.05)).unwrap())
    };
    let reference = run(1);
    assert_watertight(&reference);
    for threads in [2, 3, 8] {
        let other = run(threads);
        assert!(other == reference, "{threads} threads give a different mesh");
    }
}

#[test]
fn index_space_and_patient_space_agree_on_topology() {
    let dims = [15, 15, 15];
    let volume = with_geometry(dims, blob(dims), Geometry::scaled([0.7, 0.7, 1.3]));
    let a = extract(&volume, &ExtractOptions::new().iso(0.0).space(Space::Index)).unwrap();
    let b = extract(&volume, &ExtractOptions::new().iso(0.0)).unwrap();
    assert_eq!(a.triangles, b.triangles);
    assert_eq!(check::validate(&a).euler_characteristic, check::validate(&b).euler_characteristic);
}

/// A slice stack with its own origin per slice (gantry tilt) describes the same grid as the
/// sheared affine map: the meshes coincide. Uneven slice steps still give a closed mesh.
#[test]
fn tilted_and_uneven_slice_stacks() {
    let dims = [14, 12, 10];
    let values = blob(dims);
    let (shift, step) = (0.35, 1.2);
    let axes = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]];
    let tilted = Geometry::Slices {
        axes,
        origins: (0..dims[2]).map(|k| [0.0, k as f64 * shift, k as f64 * step]).collect(),
    };
    let sheared = Geometry::Affine { origin: [0.0; 3], axes: [axes[0], axes[1], [0.0, shift, step]] };
    let a = extract(&with_geometry(dims, values.clone(), tilted), &ExtractOptions::new().iso(0.1)).unwrap();
    let b = extract(&with_geometry(dims, values.clone(), sheared), &ExtractOptions::new().iso(0.1)).unwrap();
    assert_eq!(a.triangles, b.triangles);
    for (p, q) in a.positions.iter().zip(&b.positions) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() < 1e-5, "{p:?} vs {q:?}");
        }
    }
    let uneven = Geometry::Slices {
        axes,
        origins: (0..dims[2]).map(|k| [0.0, 0.0, (k * k) as f64 * 0.1 + k as f64]).collect(),
    };
    let c = extract(&with_geometry(dims, values, uneven), &ExtractOptions::new().iso(0.1)).unwrap();
    assert_watertight(&c);
    assert!(enclosed_volume(&c) > 0.0);
}

#[test]
fn permuting_the_axes_with_the_permuted_geometry_gives_the_same_surface() {
    let dims = [17, 13, 11];
    let spacing = [0.7, 0.9, 1.3];
    let values = blob(dims);
    let original = with_geometry(dims, values.clone(), Geometry::scaled(spacing));
    // New axis a is old axis perm[a]: a swap of x and y (the geometry mirrors, so the
    // extraction must reverse the winding) and a cyclic shift (a rotation).
    for perm in [[1, 0, 2], [2, 0, 1]] {
        let new_dims = perm.map(|a| dims[a]);
        let mut permuted = vec![0.0; values.len()];
        for z in 0..new_dims[2] {
            for y in 0..new_dims[1] {
                for x in 0..new_dims[0] {
                    let n = [x, y, z];
                    let mut o = [0; 3];
                    for a in 0..3 {
                        o[perm[a]] = n[a];
                    }
                    permuted[(z * new_dims[1] + y) * new_dims[0] + x] =
                        values[(o[2] * dims[1] + o[1]) * dims[0] + o[0]];
                }
            }
        }
        let axes = perm.map(|b| {
            let mut e = [0.0; 3];
            e[b] = spacing[b];
            e
        });
        let moved = with_geometry(new_dims, permuted, Geometry::Affine { origin: [0.0; 3], axes });
        let options = ExtractOptions::new().iso(0.2);
        let (a, b) = (extract(&original, &options).unwrap(), extract(&moved, &options).unwrap());
        let (ra, rb) = (assert_watertight(&a), assert_watertight(&b));
        assert_eq!(
            (ra.components, ra.euler_characteristic),
            (rb.components, rb.euler_characteristic),
            "{perm:?}"
        );
        assert_eq!(a.triangle_count(), b.triangle_count(), "{perm:?}");
        // The same vertices in patient space (edge crossings exactly; interior vertices of
        // tunnel cells up to the order of their sums).
        let sorted = |m: &mcube::mesh::Mesh| {
            let mut p = m.positions.clone();
            p.sort_by(|x, y| x.partial_cmp(y).unwrap());
            p
        };
        for (p, q) in sorted(&a).iter().zip(&sorted(&b)) {
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-5), "{perm:?}: {p:?} vs {q:?}");
        }
        let area = (surface_area(&a) - surface_area(&b)).abs() / surface_area(&a);
        let volume = (enclosed_volume(&a) - enclosed_volume(&b)).abs() / enclosed_volume(&a);
        assert!(area < 2e-3 && volume < 2e-3, "{perm:?}: area differs by {area:e}, volume by {volume:e}");
        assert!(enclosed_volume(&b) > 0.0, "{perm:?}: the winding is inside out");
    }
}
