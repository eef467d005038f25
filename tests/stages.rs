//! Every mesh stage hands a clean mesh to the next: over a matrix of volumes (a real head CT,
//! a high-genus gyroid, tie-heavy integer noise) and print-preparation options (extreme
//! iteration counts and ratios included), the validation gate passes after extraction and
//! after every stage (closed, manifold, oriented, no zero-area triangle, no coincident
//! vertex), and an independent check of the final mesh agrees.

use crate::util::*;
use mcube::mesh::{check, SelectOptions, SmoothOptions, DEFAULT_PASS_BAND};
use mcube::pipeline::{self, Decimation, Prep, Settings, Silent};
use mcube::volume::{Geometry, Rescale, Samples, Volume};
use std::path::Path;

/// `--smooth N`, with `--smooth-max-mm D` when given.
fn smooth(iterations: u32, max_mm: Option<f64>) -> Option<SmoothOptions> {
    Some(SmoothOptions { max_displacement: max_mm, ..SmoothOptions::taubin(iterations, DEFAULT_PASS_BAND) })
}

fn ratio(r: f64) -> Option<Decimation> {
    Some(Decimation { ratio: Some(r), ..Decimation::default() })
}

/// The option sets: the ones that gave defective meshes before smoothing was made safe,
/// and the extremes around them.
fn matrix() -> Vec<(&'static str, Prep)> {
    let largest = |n| SelectOptions { keep_largest: Some(n), ..SelectOptions::default() };
    vec![
        ("--smooth 100", Prep { smooth: smooth(100, None), ..Prep::default() }),
        ("--smooth 50 --smooth-max-mm 0.3", Prep { smooth: smooth(50, Some(0.3)), ..Prep::default() }),
        (
            "--smooth 30 --decimate 0.03",
            Prep { smooth: smooth(30, None), decimate: ratio(0.03), ..Prep::default() },
        ),
        (
            "--keep-largest 2 --smooth 40 --decimate 0.1",
            Prep { select: largest(2), smooth: smooth(40, None), decimate: ratio(0.1) },
        ),
        ("--smooth 400", Prep { smooth: smooth(400, None), ..Prep::default() }),
        ("--decimate 0.005", Prep { decimate: ratio(0.005), ..Prep::default() }),
        (
            "--preset print",
            Prep {
                select: SelectOptions { keep_largest: Some(1), drop_inner: true, ..SelectOptions::default() },
                smooth: smooth(20, None),
                decimate: Some(Decimation { max_error_mm: Some(0.1), ..Decimation::default() }),
            },
        ),
        (
            "--min-volume 5 --smooth 200 --smooth-max-mm 2 --target-triangles 500",
            Prep {
                select: SelectOptions { min_volume: Some(5.0), ..SelectOptions::default() },
                smooth: smooth(200, Some(2.0)),
                decimate: Some(Decimation { target_triangles: Some(500), ..Decimation::default() }),
            },
        ),
    ]
}

/// Extracts `volume` at `iso` and runs every option set of the matrix on it, asserting the
/// gate after each stage and an independent check at the end.
fn every_stage_is_clean(name: &str, volume: &Volume, iso: f64) {
    for (options, prep) in matrix() {
        let settings = Settings { prep, ..Settings::at_iso(iso) };
        let (mut mesh, mut summary) =
            pipeline::extract(&settings, Path::new(name), volume, &Silent).expect("extraction");
        let extracted = check::validate(&mesh);
        assert!(extracted.defects(true).is_empty(), "{name}: extraction: {:?}", extracted.defects(true));
        pipeline::prepare(&settings, &mut mesh, &mut summary, &Silent).expect("not strict, so no error");
        for stage in &summary.prep {
            assert!(
                stage.defects.is_empty(),
                "{name} {options}: after {}: {}",
                stage.kind.describe(),
                stage.defects.join(", ")
            );
        }
        let last = check::validate(&mesh);
        assert!(last.is_watertight() && last.is_clean(), "{name} {options}: {:?}", last.defects(true));
        assert!(mcube::mesh::area_and_volume(&mesh).1 > 0.0, "{name} {options}: inward normals");
        eprintln!("{name} {options}: {} triangles, clean after every stage", mesh.triangle_count());
    }
}

/// A gyroid in a 64^3 box at 0.5 mm: many tunnels, thin walls at the caps.
fn gyroid() -> Volume {
    let n = 64;
    let t = 2.0 * std::f64::consts::PI / 16.0;
    let values = sample([n, n, n], |[x, y, z]| {
        let [x, y, z] = [x, y, z].map(|c| c as f64 * t);
        x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()
    });
    let values = values.into_iter().map(|v| v as f32).collect();
    Volume::new([n, n, n], Samples::F32(values), Geometry::scaled([0.5; 3]), Rescale::IDENTITY).unwrap()
}

/// Integers 0..=2 at random in 40^3 voxels of 1 mm, meshed at 1: a sample equal to the iso
/// everywhere, and a froth of thin parts that heavy smoothing collapses.
fn integer_noise() -> Volume {
    let n = 40;
    let mut rng = Rng(7);
    let values = (0..n * n * n).map(|_| (rng.next_u64() % 3) as i16).collect();
    Volume::new([n, n, n], Samples::I16(values), Geometry::scaled([1.0; 3]), Rescale::IDENTITY).unwrap()
}

#[test]
fn every_stage_hands_a_clean_mesh_on_a_gyroid() {
    every_stage_is_clean("gyroid", &gyroid(), 0.0);
}

#[test]
fn every_stage_hands_a_clean_mesh_on_integer_noise() {
    every_stage_is_clean("integer noise", &integer_noise(), 1.0);
}

#[test]
fn every_stage_hands_a_clean_mesh_on_the_ge_head() {
    let Some(ge) = testdata("dcm_qa_ct/In/GE") else { return };
    let settings = Settings::at_iso(300.0);
    let (volume, _) = pipeline::load(&settings, &ge, &Silent).expect("the GE head loads");
    every_stage_is_clean("GE head CT", &volume, 300.0);
}
