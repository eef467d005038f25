//! Print preparation: component selection, smoothing that does not shrink, decimation that
//! keeps the topology and an error budget, and the pipeline that runs them in order.

use crate::util::*;
use mcube::mc33::{extract, ExtractOptions};
use mcube::mesh::{
    check, components, decimate, deviation, select_components, smooth, DecimateOptions, Mesh, SelectOptions,
    SmoothOptions, SurfaceIndex, Verdict, DEFAULT_PASS_BAND,
};
use mcube::volume::{Geometry, Rescale, Samples, Volume};

/// A volume of f32 samples with the given spacing, from a function of the position in mm.
fn mm_volume(dims: [usize; 3], spacing: [f64; 3], f: impl Fn([f64; 3]) -> f32 + Sync) -> Volume {
    let mut v = vec![0f32; dims[0] * dims[1] * dims[2]];
    use rayon::prelude::*;
    v.par_chunks_mut(dims[0] * dims[1]).enumerate().for_each(|(z, slab)| {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                slab[y * dims[0] + x] =
                    f([x as f64 * spacing[0], y as f64 * spacing[1], z as f64 * spacing[2]]);
            }
        }
    });
    Volume::new(dims, Samples::F32(v), Geometry::scaled(spacing), Rescale::IDENTITY).unwrap()
}

fn patient_mesh(volume: &Volume, iso: f64) -> Mesh {
    extract(volume, &ExtractOptions::new().iso(iso)).unwrap()
}

/// Largest distance of a vertex from the sphere of radius `r` about `c`.
fn sphere_error(mesh: &Mesh, c: [f64; 3], r: f64) -> f64 {
    mesh.positions
        .iter()
        .map(|p| {
            let d = [0, 1, 2].map(|k| f64::from(p[k]) - c[k]);
            ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - r).abs()
        })
        .fold(0.0, f64::max)
}

/// Component count and the sorted genera of a closed, manifold mesh.
fn genera(mesh: &Mesh) -> Vec<i64> {
    let mut g: Vec<i64> = components(mesh, true).iter().map(|c| c.genus.unwrap()).collect();
    g.sort_unstable();
    g
}

/// The mask of a ball of radius 80 mm in 0.8 mm voxels: a staircase surface, as a
/// segmentation gives.
fn staircase_ball() -> (Volume, [f64; 3]) {
    let c = [84.3, 83.9, 84.1];
    let volume = mm_volume([212, 212, 212], [0.8; 3], |p| {
        let d = [0, 1, 2].map(|k| p[k] - c[k]);
        f32::from((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < 80.0)
    });
    (volume, c)
}

/// A CT-like ball of radius `r` mm in 0.8 mm voxels: 1000 tanh((r - d) / 2 mm) HU with
/// 20 HU of Gaussian noise, rounded to integers, so the surface at 0 HU is bumpy by about
/// 0.04 mm, as a scan's is. Returns the volume and the centre.
fn noisy_ball(r: f64) -> (Volume, [f64; 3]) {
    let n = ((2.0 * r + 10.0) / 0.8) as usize;
    let c = [r + 4.3, r + 3.9, r + 4.1];
    let mut rng = Rng(99);
    let noise: Vec<f64> = (0..n * n * n)
        .map(|_| {
            let (u, v) = (rng.unit().max(1e-12), rng.unit());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        })
        .collect();
    let volume = mm_volume([n, n, n], [0.8; 3], |p| {
        let d = [0, 1, 2].map(|k| p[k] - c[k]);
        let i = [0, 1, 2].map(|k| (p[k] / 0.8).round() as usize);
        let hu = 1000.0 * ((r - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()) / 2.0).tanh();
        (hu + 20.0 * noise[(i[2] * n + i[1]) * n + i[0]]).round() as f32
    });
    (volume, c)
}

/// Triangles of `smoothed` whose normal points more than 90 degrees away from the same
/// triangle's normal in `start` (the two share their connectivity).
fn flipped_triangles(start: &Mesh, smoothed: &Mesh) -> usize {
    let normal = |m: &Mesh, t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| m.positions[i as usize].map(f64::from));
        let (u, w) = ([0, 1, 2].map(|k| b[k] - a[k]), [0, 1, 2].map(|k| c[k] - a[k]));
        [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
    };
    start
        .triangles
        .iter()
        .filter(|t| {
            let (p, q) = (normal(start, t), normal(smoothed, t));
            p[0] * q[0] + p[1] * q[1] + p[2] * q[2] < 0.0
        })
        .count()
}

/// Taubin and a plain Laplacian (the same lambda steps without the inflating mu steps) on a
/// noisy ball: (volume change %, largest distance from the sphere before and after) for each.
fn smooth_both(r: f64) -> [(f64, f64, f64); 2] {
    let (volume, c) = noisy_ball(r);
    let raw = patient_mesh(&volume, 0.0);
    let (_, v0) = mcube::mesh::area_and_volume(&raw);
    let analytic = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!((v0 / analytic - 1.0).abs() < 0.01, "the ball holds {v0} mm^3, the sphere {analytic}");
    let e0 = sphere_error(&raw, c, r);
    let run = |options: SmoothOptions| {
        let mut m = raw.clone();
        let stats = smooth(&mut m, &options);
        assert_eq!(flipped_triangles(&raw, &m), 0, "a triangle faces away from its start");
        assert_eq!(stats.held_vertices == 0, stats.flips_repaired == 0, "{stats:?}");
        assert_watertight(&m);
        assert_eq!(m.triangles, raw.triangles, "smoothing changed the connectivity");
        (100.0 * (mcube::mesh::area_and_volume(&m).1 / v0 - 1.0), e0, sphere_error(&m, c, r))
    };
    let all = [run(SmoothOptions::taubin(20, DEFAULT_PASS_BAND)), run(SmoothOptions::laplacian(20))];
    eprintln!(
        "radius {r} mm: (volume %, max error before, after) Taubin {:?}, Laplacian {:?}",
        all[0], all[1]
    );
    all
}

#[test]
fn taubin_smoothing_keeps_the_volume_where_a_laplacian_shrinks_it() {
    // Radius 80 mm: Taubin keeps the volume (measured +0.006 %) and halves the largest
    // distance from the sphere (0.18 -> 0.09 mm). A Laplacian of the same 20 steps shrinks
    // this large ball by only about 0.13 % (the shrinkage goes as 1/radius^2), still twenty
    // times Taubin's change.
    let [(taubin, e0, e1), (laplacian, _, _)] = smooth_both(80.0);
    assert!(taubin.abs() < 0.5, "Taubin changed the volume by {taubin} %");
    assert!(e1 < e0, "Taubin did not bring the surface closer to the sphere: {e1} vs {e0} mm");
    assert!(laplacian < -10.0 * taubin.abs(), "Laplacian {laplacian} %, Taubin {taubin} %");
    // Radius 8 mm (a small bone): the Laplacian shrinks it by several percent (measured
    // -11.8 %), Taubin changes it by well under one (+0.56 %).
    let [(taubin, _, _), (laplacian, _, _)] = smooth_both(8.0);
    assert!(taubin.abs() < 1.0, "Taubin changed the small ball by {taubin} %");
    assert!(laplacian < -3.0, "the Laplacian shrank the small ball by only {laplacian} %");
}

#[test]
fn smoothing_respects_its_displacement_limit() {
    let (volume, _) = staircase_ball();
    let raw = patient_mesh(&volume, 0.5);
    let mut limited = raw.clone();
    let options =
        SmoothOptions { max_displacement: Some(0.05), ..SmoothOptions::taubin(20, DEFAULT_PASS_BAND) };
    let stats = smooth(&mut limited, &options);
    let worst = raw
        .positions
        .iter()
        .zip(&limited.positions)
        .map(|(a, b)| (0..3).map(|k| (f64::from(a[k]) - f64::from(b[k])).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    assert!(worst <= 0.05 + 1e-4, "a vertex moved {worst} mm, more than 0.05");
    assert!(stats.clamped_vertices > 0 && worst > 0.04, "the limit never bit: worst {worst}");
}

/// A CT-like phantom, 512 x 512 x `nz` at 0.7 x 0.7 x 1 mm (the benchmark's structures:
/// body, a pelvis-like ring, vertebrae, ribs, plates, rods, noise), in HU.
fn ct_phantom(nz: usize) -> Volume {
    let sp = [0.7, 0.7, 1.0];
    let (nx, ny) = (512usize, 512usize);
    let mut samples = vec![0i16; nx * ny * nz];
    use rayon::prelude::*;
    samples.par_chunks_mut(nx * ny).enumerate().for_each(|(k, slab)| {
        let mut rng = Rng(0x5eed_0000 + k as u64);
        let pz = (k as f64 - (nz as f64 - 1.0) / 2.0) * sp[2];
        for j in 0..ny {
            for i in 0..nx {
                let (px, py) = ((i as f64 - 255.5) * sp[0], (j as f64 - 255.5) * sp[1]);
                let mut s = -1000.0;
                if (px / 160.0).powi(2) + (py / 120.0).powi(2) < 1.0 {
                    s = 40.0;
                }
                let ring = ((px / 110.0).powi(2) + ((py - 10.0) / 80.0).powi(2)).sqrt();
                if ring > 0.86 && ring < 0.93 {
                    s = 1200.0 + 300.0 * (pz / 17.0).sin();
                }
                let d = px.hypot(py - 70.0);
                if pz.rem_euclid(30.0) < 24.0 {
                    if d < 18.0 && d > 14.5 {
                        s = 1400.0;
                    } else if d <= 14.5 {
                        s = 250.0;
                    }
                }
                for r in 0..6 {
                    let a = (px * (0.3 * r as f64).cos() + py * (0.3 * r as f64).sin()) / 130.0;
                    let rib = ((px / 150.0).hypot(py / 112.0) - 0.95 + 0.02 * r as f64).abs() < 0.012;
                    if rib && (((pz + 40.0 * a).rem_euclid(45.0)) - 22.0).abs() < 6.0 {
                        s = 700.0 + 100.0 * r as f64;
                    }
                }
                if ((px + pz).rem_euclid(23.0) - 11.5).abs() < 0.5
                    && px.abs() < 60.0
                    && (py + 40.0).abs() < 30.0
                {
                    s = 800.0;
                }
                let rod =
                    ((px - 40.0).rem_euclid(9.0) - 4.5).hypot((py + 20.0 + pz * 0.3).rem_euclid(9.0) - 4.5);
                if rod < 0.75 && (px - 40.0).abs() < 30.0 && (py + 20.0).abs() < 30.0 {
                    s = 900.0;
                }
                // Gaussian noise of 20 HU (Box-Muller).
                let (u, v) = (rng.unit().max(1e-12), rng.unit());
                s += 20.0 * (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos();
                slab[j * nx + i] = s.round().clamp(-1024.0, 3071.0) as i16;
            }
        }
    });
    Volume::new([nx, ny, nz], Samples::I16(samples), Geometry::scaled(sp), Rescale::IDENTITY).unwrap()
}

/// A gyroid in a 160^3 box at 0.5 mm: many tunnels (high genus), capped at the border.
fn gyroid() -> Volume {
    let t = 2.0 * std::f64::consts::PI / 16.0;
    mm_volume([160, 160, 160], [0.5; 3], |p| {
        let [x, y, z] = p.map(|c| c / 0.5 * t);
        (x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()) as f32
    })
}

/// Decimates `mesh` to 10 % alone and within a 0.1 mm budget; both keep every component
/// closed, manifold, oriented and of its genus, the budget holds, and without it the largest
/// deviation (vertices and centroids) stays below `unbudgeted_max` mm.
fn decimation_keeps_topology_and_budget(name: &str, mesh: &Mesh, unbudgeted_max: f64) {
    let before = genera(mesh);
    let index = SurfaceIndex::new(mesh);
    let target = mesh.triangle_count() / 10;
    for budget in [None, Some(0.1)] {
        let options = DecimateOptions { target_triangles: target, max_error: budget, keep_apart: false };
        let started = std::time::Instant::now();
        let (out, stats) = decimate(mesh, &options, Some(&index));
        let seconds = started.elapsed().as_secs_f64();
        let d = deviation(&out, &index);
        eprintln!(
            "{name}, budget {budget:?}: {} -> {} triangles in {seconds:.2} s ({stats:?}); deviation mean {:.4} max {:.4} mm",
            mesh.triangle_count(),
            out.triangle_count(),
            d.mean,
            d.max
        );
        let report = check::validate(&out);
        assert!(report.is_watertight(), "{name}, budget {budget:?}: {report:?}");
        assert!(mcube::mesh::enclosed_volume(&out) > 0.0);
        assert_eq!(genera(&out), before, "{name}, budget {budget:?}: a component changed its genus");
        match budget {
            None => {
                assert!(out.triangle_count() <= target, "{name}: stopped at {}", out.triangle_count());
                assert!(d.max < unbudgeted_max, "{name}: {} mm from the input at 10 %", d.max);
            }
            Some(e) => {
                assert!(d.max <= e * (1.0 + 1e-6), "{name}: {} mm from the input, budget {e}", d.max);
                assert!(
                    out.triangle_count() < mesh.triangle_count() / 2,
                    "{name}: the budget left {}",
                    out.triangle_count()
                );
            }
        }
    }
}

#[test]
fn decimating_a_ct_phantom_keeps_topology_and_budget() {
    let mesh = patient_mesh(&ct_phantom(120), 300.0);
    assert!(mesh.triangle_count() > 1_800_000, "the phantom has {} triangles", mesh.triangle_count());
    decimation_keeps_topology_and_budget("CT phantom", &mesh, 0.6);
}

#[test]
fn decimation_kept_apart_makes_no_crossing_where_plain_decimation_does() {
    let mesh = patient_mesh(&ct_phantom(32), 300.0);
    let crossings = |m: &Mesh| mcube::mesh::self_intersections(&m.positions, &m.triangles, 0).pairs;
    assert_eq!(crossings(&mesh), 0, "the phantom crosses as extracted");
    let target = mesh.triangle_count() / 10;
    let plain = DecimateOptions { target_triangles: target, ..DecimateOptions::default() };
    let (out, stats) = decimate(&mesh, &plain, None);
    // Without the guard the phantom's thin plates cross (so the test below can fail).
    assert!(crossings(&out) > 0 && stats.refused_crossing == 0, "{stats:?}");
    let apart = DecimateOptions { keep_apart: true, ..plain };
    let (out, stats) = decimate(&mesh, &apart, None);
    assert_eq!(crossings(&out), 0, "{stats:?}");
    assert!(stats.refused_crossing > 0 && out.triangle_count() <= target + 2, "{stats:?}");
    assert!(mcube::mesh::check::validate(&out).is_watertight());
    // The result does not depend on the thread count.
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let (again, _) = one.install(|| decimate(&mesh, &apart, None));
    assert_eq!(again, out);
}

#[test]
fn decimating_a_gyroid_keeps_every_tunnel() {
    let mesh = patient_mesh(&gyroid(), 0.0);
    assert!(genera(&mesh).iter().any(|&g| g > 20), "the gyroid is not many-handled: {:?}", genera(&mesh));
    decimation_keeps_topology_and_budget("gyroid", &mesh, 0.75);
}

#[test]
fn decimation_is_safe_whatever_the_vertex_order() {
    // The parallel choice splits candidates by vertex index; with the vertices shuffled,
    // nearly every neighbourhood crosses the parts and must be caught and chosen in sequence.
    let volume = mm_volume([48, 48, 48], [1.0; 3], |p| {
        let (x, y, z) = (p[0] / 6.0, p[1] / 6.0, p[2] / 6.0);
        (x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()) as f32
    });
    let mesh = patient_mesh(&volume, 0.0);
    let n = mesh.positions.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut x = 7u64;
    for i in (1..n).rev() {
        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        order.swap(i, (x >> 33) as usize % (i + 1));
    }
    let mut shuffled = Mesh { positions: vec![[0.0; 3]; n], triangles: Vec::new() };
    for (old, &new) in order.iter().enumerate() {
        shuffled.positions[new as usize] = mesh.positions[old];
    }
    shuffled.triangles = mesh.triangles.iter().map(|t| t.map(|i| order[i as usize])).collect();
    let before = genera(&shuffled);
    assert!(before.iter().any(|&g| g > 2), "not many-handled: {before:?}");
    let target = shuffled.triangle_count() / 10;
    let options = DecimateOptions { target_triangles: target, ..DecimateOptions::default() };
    let (out, _) = decimate(&shuffled, &options, None);
    assert!(check::validate(&out).is_watertight());
    assert_eq!(genera(&out), before);
    assert!(out.triangle_count() <= target, "stopped at {}", out.triangle_count());
}

/// A big ball, a hollow shell with a small ball floating in its cavity, and a speck.
fn scene() -> Mesh {
    let volume = mm_volume([120, 80, 80], [1.0; 3], |p| {
        let dist =
            |c: [f64; 3]| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
        let big = 28.0 - dist([33.0, 40.0, 40.0]);
        let shell = dist([90.0, 40.0, 40.0]);
        let wall = (shell - 15.0).min(24.0 - shell);
        let small = 6.0 - dist([90.0, 40.0, 40.0]);
        let speck = 1.6 - dist([90.0, 8.0, 8.0]);
        big.max(wall).max(small).max(speck) as f32
    });
    patient_mesh(&volume, 0.0)
}

#[test]
fn components_are_kept_and_dropped_by_rule() {
    let mesh = scene();
    let kept = |options: SelectOptions| {
        let (out, list) = select_components(&mesh, &options);
        assert_watertight(&out);
        let mut v: Vec<(i64, Verdict)> =
            list.iter().map(|s| ((s.component.volume / 10.0).round() as i64, s.verdict)).collect();
        v.sort_by_key(|x| x.0);
        (out, list, v)
    };
    let vol = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    // Five components: big ball, outer shell, cavity wall (negative), small ball, speck.
    let (_, list, _) = kept(SelectOptions::default());
    assert_eq!(list.len(), 5);
    assert!(list.iter().all(|s| s.verdict == Verdict::Kept && s.closed));
    let expect = [vol(28.0), vol(24.0), vol(6.0), vol(1.6), -vol(15.0)];
    for (s, v) in list.iter().zip(expect) {
        // The speck is three voxels across: its volume is only roughly resolved.
        let tolerance = if v < 100.0 { 0.3 } else { 0.03 };
        assert!((s.component.volume / v - 1.0).abs() < tolerance, "{} vs {v}", s.component.volume);
    }
    // Nesting: the cavity wall is inside the shell, the small ball inside the cavity wall.
    let shell = 1;
    assert_eq!(list[4].inside, Some(shell));
    assert_eq!(list[2].inside, Some(4));
    assert_eq!((list[0].inside, list[1].inside, list[3].inside), (None, None, None));
    assert_eq!(list[4].part, shell, "the cavity wall belongs to the shell's part");

    // keep_largest 1: the big ball (92 mL) beats the shell's material (58 - 14 = 44 mL).
    let (out, list, _) = kept(SelectOptions { keep_largest: Some(1), ..Default::default() });
    let verdicts: Vec<Verdict> = list.iter().map(|s| s.verdict).collect();
    assert_eq!(
        verdicts,
        [Verdict::Kept, Verdict::NotLargest, Verdict::NotLargest, Verdict::NotLargest, Verdict::NotLargest]
    );
    assert_eq!(out.triangle_count(), list[0].component.triangles);
    // keep_largest 2: the shell comes with its cavity wall; the floating ball is a part.
    let (_, list, _) = kept(SelectOptions { keep_largest: Some(2), ..Default::default() });
    let verdicts: Vec<Verdict> = list.iter().map(|s| s.verdict).collect();
    assert_eq!(
        verdicts,
        [Verdict::Kept, Verdict::Kept, Verdict::NotLargest, Verdict::NotLargest, Verdict::Kept]
    );
    // drop_inner: the cavity wall and what floats in it go; the shell prints solid.
    let (out, list, _) = kept(SelectOptions { drop_inner: true, ..Default::default() });
    let verdicts: Vec<Verdict> = list.iter().map(|s| s.verdict).collect();
    assert_eq!(verdicts, [Verdict::Kept, Verdict::Kept, Verdict::Inner, Verdict::Kept, Verdict::Inner]);
    let solid = mcube::mesh::enclosed_volume(&out);
    assert!((solid / (vol(28.0) + vol(24.0) + vol(1.6)) - 1.0).abs() < 0.03);
    // min_volume 100 mm^3: only the speck (17 mm^3) goes.
    let (_, list, _) = kept(SelectOptions { min_volume: Some(100.0), ..Default::default() });
    let dropped: Vec<usize> = (0..5).filter(|&i| list[i].verdict == Verdict::BelowMinVolume).collect();
    assert_eq!(dropped, [3]);
    // All three rules: the speck and the cavity's contents go, then all but the biggest.
    let (out, list, _) =
        kept(SelectOptions { keep_largest: Some(1), min_volume: Some(100.0), drop_inner: true });
    assert_eq!(list.iter().filter(|s| s.verdict == Verdict::Kept).count(), 1);
    assert_eq!(out.triangle_count(), list[0].component.triangles);
}

#[test]
fn print_preset_on_the_ge_head_gives_one_closed_part() {
    let Some(ge) = testdata("dcm_qa_ct/In/GE") else { return };
    let cli = Cli::new();
    let ge = ge.display().to_string();
    let run = cli.run(&[&ge, "--iso", "300", "--preset", "print", "-o", "skull.stl", "--report", "r.json"]);
    assert_eq!(run.code, 0, "{run}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cli.path("r.json")).unwrap()).unwrap();
    let mesh = &report["mesh"];
    assert_eq!(mesh["components"], 1, "{}", mesh["component_list"]);
    assert_eq!(mesh["checks"]["passed"], true);
    let triangles = mesh["triangles"].as_u64().unwrap();
    assert!(triangles < 500_000, "{triangles} triangles");
    let stl = read_stl(&cli.path("skull.stl"));
    let check = assert_watertight(&stl);
    assert_eq!(check.components, 1);
    let names: Vec<&str> =
        report["stages"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["load", "extract", "components", "smooth", "decimate", "check", "write"]);
    let decimate = &report["stages"][4];
    assert!(decimate["deviation_from_input"]["max"].as_f64().unwrap() <= 0.1 * (1.0 + 1e-6));
    eprintln!("GE print preset: {triangles} triangles; {}", run.stderr);
}

#[test]
fn prepared_output_is_the_same_for_any_thread_count() {
    let cli = Cli::new();
    let (volume, _) = staircase_ball();
    let Samples::F32(v) = volume.samples() else { unreachable!() };
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(cli.path("ball.raw"), bytes).unwrap();
    let run = |threads: &str, out: &str| {
        let args = [
            "ball.raw",
            "--dims",
            "212,212,212",
            "--dtype",
            "f32",
            "--spacing",
            "0.8,0.8,0.8",
            "--iso",
            "0.5",
            "--keep-largest",
            "--drop-inner",
            "--smooth",
            "10",
            "--decimate",
            "0.3",
            "--max-error-mm",
            "0.1",
            "-j",
            threads,
            "-o",
            out,
        ];
        let r = cli.run(&args);
        assert_eq!(r.code, 0, "{r}");
        std::fs::read(cli.path(out)).unwrap()
    };
    let one = run("1", "one.stl");
    assert_eq!(one, run("2", "two.stl"), "1 and 2 threads differ");
    assert_eq!(one, run("3", "three.stl"), "1 and 3 threads differ");
}

#[test]
fn prep_flags_are_checked() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("b.raw"), &crate::cli::ball([16, 16, 16]));
    let base =
        ["b.raw", "--dims", "16,16,16", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "0", "-o", "o.stl"];
    let fails = |extra: &[&str], needle: &str| {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let r = cli.run(&args);
        assert_eq!(r.code, 2, "{r}");
        assert!(r.stderr.contains(needle), "{r}");
    };
    fails(&["--decimate", "1.5"], "at most 1");
    fails(&["--decimate", "0"], "above 0");
    fails(&["--smooth-max-mm", "0.2"], "give --smooth N");
    fails(&["--frame", "voxel", "--max-error-mm", "0.1"], "millimetres");
    fails(&["--frame", "voxel", "--preset", "print"], "millimetres");
    fails(&["--min-volume=-3"], "above 0");
    fails(&["--decimate", "0.5", "--target-triangles", "10"], "cannot be used with");
    fails(&["--target-triangles", "0"], "--target-triangles");
    fails(&["--keep-largest", "0"], "--keep-largest");
    // Each stage runs and is reported.
    let args: Vec<&str> = base.iter().chain(&["--preset", "print", "--report", "r.json"]).copied().collect();
    let r = cli.run(&args);
    assert_eq!(r.code, 0, "{r}");
    for stage in ["components:", "smooth:", "decimate:"] {
        assert!(r.stderr.contains(stage), "{r}");
    }
}

fn report(cli: &Cli, name: &str) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(cli.path(name)).unwrap()).unwrap()
}

#[test]
fn the_largest_parts_go_into_one_file_as_parts_largest_first() {
    // Three balls along x (radii 8, 6, 4 voxels), the largest with a cavity of radius 3.
    let cli = Cli::new();
    let (dims, centres) = ([60usize, 40, 40], [(10.0, 8.0), (30.0, 6.0), (50.0, 4.0)]);
    let mut values = vec![0i16; dims.iter().product()];
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let d = |cx: f64| {
                    ((x as f64 - cx).powi(2) + (y as f64 - 20.0).powi(2) + (z as f64 - 20.0).powi(2)).sqrt()
                };
                let solid = centres.iter().any(|&(cx, r)| d(cx) < r) && d(10.0) >= 3.0;
                values[(z * dims[1] + y) * dims[0] + x] = if solid { 1000 } else { 0 };
            }
        }
    }
    write_raw_i16(&cli.path("balls.raw"), &values);
    let args = ["balls.raw", "--dims", "60,40,40", "--dtype", "i16", "--spacing", "1,1,1", "--iso", "500"];
    let run = cli
        .run(&[&args[..], &["--keep-largest", "2", "-o", "two.ply", "-q", "--report", "ply.json"]].concat());
    assert_eq!(run.code, 0, "{run}");
    let run = cli
        .run(&[&args[..], &["--keep-largest", "2", "-o", "two.stl", "-q", "--report", "stl.json"]].concat());
    assert_eq!(run.code, 0, "{run}");
    // STL holds one part: the report lists none.
    let stl_report = report(&cli, "stl.json");
    assert!(stl_report["output"]["parts"].is_null(), "{stl_report}");
    let bytes = std::fs::read(cli.path("two.ply")).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8_lossy(&bytes[..end]).into_owned();
    let parts: Vec<Vec<usize>> = header
        .lines()
        .filter(|l| l.starts_with("comment part "))
        .map(|l| l.split(' ').filter_map(|w| w.parse().ok()).collect())
        .collect();
    // "comment part K part_K vertices A B faces C D"
    assert_eq!(parts.len(), 2, "{header}");
    assert_eq!((parts[0][0], parts[1][0]), (1, 2));
    assert_eq!((parts[0][1], parts[0][3]), (0, 0));
    assert_eq!((parts[0][2], parts[0][4]), (parts[1][1], parts[1][3]));
    // The same surface as the STL (one part there), split: the large ball with its cavity
    // first, then the middle ball.
    let stl = read_stl(&cli.path("two.stl"));
    assert_eq!(parts[1][4], stl.triangles.len());
    let faces = &bytes[end + 16 * parts[1][2]..];
    assert!(header.contains("property uchar alpha"), "coloured by part");
    let read_face = |f: usize| -> [u32; 3] {
        let r = &faces[13 * f + 1..13 * f + 13];
        [0, 1, 2].map(|k| u32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap()))
    };
    let position = |v: u32| -> [f32; 3] {
        let r = &bytes[end + 16 * v as usize..end + 16 * v as usize + 12];
        [0, 1, 2].map(|k| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap()))
    };
    let part_mesh = |p: &[usize]| Mesh {
        positions: (0..parts[1][2] as u32).map(position).collect(),
        triangles: (p[3]..p[4]).map(read_face).collect(),
    };
    let (first, second) = (part_mesh(&parts[0]), part_mesh(&parts[1]));
    let pi = std::f64::consts::PI;
    let v1 = mcube::mesh::enclosed_volume(&first);
    let v2 = mcube::mesh::enclosed_volume(&second);
    assert!((v1 / (4.0 / 3.0 * pi * (512.0 - 27.0)) - 1.0).abs() < 0.05, "{v1}");
    assert!((v2 / (4.0 / 3.0 * pi * 216.0) - 1.0).abs() < 0.05, "{v2}");
    assert_eq!(genera(&Mesh::with_used_vertices(&first.positions, first.triangles.clone())).len(), 2);
    for t in &first.triangles {
        assert!(t.iter().all(|&v| (v as usize) < parts[0][2]), "part 1's triangles use its vertices");
    }
    // The report names the parts as the file does, with their counts, colours and volumes.
    let listed = report(&cli, "ply.json")["output"]["parts"].as_array().unwrap().clone();
    assert_eq!(listed.len(), 2);
    for (k, (entry, (range, volume))) in listed.iter().zip([(&parts[0], v1), (&parts[1], v2)]).enumerate() {
        assert_eq!(entry["name"], format!("part {}", k + 1));
        assert_eq!(entry["vertices"].as_u64(), Some((range[2] - range[1]) as u64), "{entry}");
        assert_eq!(entry["triangles"].as_u64(), Some((range[4] - range[3]) as u64), "{entry}");
        assert!((entry["volume"].as_f64().unwrap() / volume - 1.0).abs() < 1e-9, "{entry} {volume}");
        // The colour in the report is the colour of the part's first vertex in the file.
        let v = &bytes[end + 16 * range[1] + 12..end + 16 * range[1] + 16];
        assert_eq!(entry["colour"], format!("#{:02X}{:02X}{:02X}{:02X}", v[0], v[1], v[2], v[3]));
    }
    // The estimate counts the parts as one coloured part: STL exact, PLY close but not
    // called exact (the part comments are not counted).
    let run =
        cli.run(&[&args[..], &["--keep-largest", "2", "--estimate", "-q", "--report", "e.json"]].concat());
    assert_eq!(run.code, 0, "{run}");
    let estimate = report(&cli, "e.json")["estimate"].as_array().unwrap().clone();
    let entry = |f: &str| estimate.iter().find(|e| e["format"] == f).unwrap().clone();
    let (ply, stl) = (entry("binary PLY"), entry("binary STL"));
    assert_eq!(
        (stl["exact"].as_bool(), stl["bytes"].as_u64()),
        (Some(true), Some(std::fs::metadata(cli.path("two.stl")).unwrap().len()))
    );
    assert_eq!(ply["exact"], false, "{ply}");
    let ratio = ply["bytes"].as_f64().unwrap() / bytes.len() as f64;
    assert!((ratio - 1.0).abs() < 0.01, "{ply} against {} bytes", bytes.len());
}
