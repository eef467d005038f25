//! Vertex normals from the field's gradient point outward, along the analytic normal of a
//! ball, through anisotropic, mirrored and per-slice (tilted) geometries and every frame.

use crate::util::*;
use mcube::io::Frame;
use mcube::mc33::{extract, ExtractOptions};
use mcube::mesh::{Chunk, Mesh};
use mcube::pipeline::{field_normals, Settings};
use mcube::volume::{Geometry, Rescale, Samples, Volume};

fn settings(frame: Frame) -> Settings {
    Settings { frame, format: mcube::io::ply::BINARY, normals: true, ..Settings::default() }
}

/// A ball of radius 7 mm at `centre` (patient space), sampled through `geometry`.
fn ball(geometry: Geometry, dims: [usize; 3], centre: [f64; 3]) -> Volume {
    let values = sample(dims, |[x, y, z]| {
        let p = geometry.index_to_patient([x as f64, y as f64, z as f64]);
        let d = ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2)).sqrt();
        1000.0 * ((7.0 - d) / 2.0).tanh()
    });
    Volume::new(dims, Samples::F64(values), geometry, Rescale::IDENTITY).unwrap()
}

fn assert_radial(volume: &Volume, centre: [f64; 3]) {
    let mesh = extract(volume, &ExtractOptions::new()).unwrap();
    let normals = field_normals(&settings(Frame::Lps), volume, &mesh).unwrap();
    assert_eq!(normals.len(), mesh.positions.len());
    let mut worst: f64 = 1.0;
    for (p, n) in mesh.positions.iter().zip(&normals) {
        let r = [0, 1, 2].map(|k| f64::from(p[k]) - centre[k]);
        let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let cos = (0..3).map(|k| r[k] / len * f64::from(n[k])).sum::<f64>();
        worst = worst.min(cos);
    }
    // Measured 1.8 to 2.6 degrees at worst over the three geometries.
    assert!(
        worst > 3f64.to_radians().cos(),
        "a normal is {:.2} deg from the radial direction",
        worst.acos().to_degrees()
    );
}

/// An anisotropic axis-aligned geometry, a mirrored rotated one with `centre` at index
/// (17, 17, 12), and per-slice origins with a 20 degree tilt and uneven steps whose slices'
/// pixel (17, 20) lies on the vertical through `centre` (24 slices).
fn geometries(centre: [f64; 3]) -> [Geometry; 3] {
    let affine = Geometry::Affine {
        origin: [-10.0, -16.0, -8.0],
        axes: [[0.8, 0.0, 0.0], [0.0, 0.9, 0.0], [0.0, 0.0, 1.2]],
    };
    let (c, s) = (0.6f64, 0.8f64);
    let axes = [[-0.8 * c, 0.8 * s, 0.0], [0.9 * s, 0.9 * c, 0.0], [0.0, 0.0, 1.2]];
    let origin = [0, 1, 2].map(|k| centre[k] - 17.0 * axes[0][k] - 17.0 * axes[1][k] - 12.0 * axes[2][k]);
    let mirrored = Geometry::Affine { origin, axes };
    let t = 20f64.to_radians();
    let (ax, ay) = ([0.8, 0.0, 0.0], [0.0, 0.9 * t.cos(), -0.9 * t.sin()]);
    let mut origins = Vec::new();
    let mut z = -12.0;
    for k in 0..24 {
        origins
            .push([0, 1, 2].map(|i| centre[i] - 17.0 * ax[i] - 20.0 * ay[i] + if i == 2 { z } else { 0.0 }));
        z += [0.9, 1.3, 1.1][k % 3];
    }
    [affine, mirrored, Geometry::Slices { axes: [ax, ay], origins }]
}

#[test]
fn normals_follow_the_ball_through_every_geometry() {
    let centre = [3.1, -2.4, 5.3];
    let [affine, mirrored, tilted] = geometries(centre);
    assert_radial(&ball(affine, [34, 32, 24], centre), centre);
    assert!(mirrored.is_mirroring());
    assert_radial(&ball(mirrored, [34, 34, 24], centre), centre);
    assert_radial(&ball(tilted, [34, 40, 24], centre), centre);
}

#[test]
fn the_command_writes_normals_in_the_output_frame() {
    let cli = Cli::new();
    write_raw_i16(&cli.path("ball.raw"), &crate::cli::ball([20, 18, 16]));
    let raw = [
        "ball.raw",
        "--dims",
        "20,18,16",
        "--dtype",
        "i16",
        "--spacing",
        "0.5,0.5,1",
        "--iso",
        "0",
        "--normals",
    ];
    let run = |extra: &[&str]| {
        let mut args = raw.to_vec();
        args.extend_from_slice(extra);
        cli.run(&args)
    };
    assert_eq!(run(&["-o", "lps.ply", "--ascii"]).code, 0);
    assert_eq!(run(&["-o", "ras.obj", "--frame", "ras"]).code, 0);
    let stl = run(&["-o", "x.stl"]);
    assert_eq!(stl.code, 2, "{stl}");
    assert!(stl.stderr.contains("STL stores no vertex normals"), "{stl}");
    // ASCII PLY: x y z nx ny nz per vertex line.
    let ply = std::fs::read_to_string(cli.path("lps.ply")).unwrap();
    assert!(ply.contains("property float nx\nproperty float ny\nproperty float nz\n"));
    let body = ply.split("end_header\n").nth(1).unwrap();
    let lps: Vec<[f32; 6]> = body
        .lines()
        .filter(|l| !l.starts_with("3 "))
        .map(|l| {
            let v: Vec<f32> = l.split(' ').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3], v[4], v[5]]
        })
        .collect();
    let obj = std::fs::read_to_string(cli.path("ras.obj")).unwrap();
    let vn: Vec<[f32; 3]> = obj
        .lines()
        .filter(|l| l.starts_with("vn "))
        .map(|l| {
            let v: Vec<f32> = l[3..].split(' ').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(vn.len(), lps.len());
    for (a, b) in lps.iter().zip(&vn) {
        assert_eq!([-a[3], -a[4], a[5]], *b);
        assert!(((a[3] * a[3] + a[4] * a[4] + a[5] * a[5]) - 1.0).abs() < 1e-5);
    }
    assert!(obj.lines().any(|l| l.starts_with("f ") && l.contains("//")));
    // To standard output too.
    let piped = run(&["-o", "-", "--format", "obj", "--frame", "ras", "-q"]);
    assert_eq!(piped.code, 0, "{piped}");
    assert_eq!(String::from_utf8(piped.stdout).unwrap(), obj);
}

/// The mesh and normals of `volume` extracted in windows of `window` planes by
/// `extract_planes_with_normals_to` in `space`, gathered from the chunks.
fn streamed_with_normals(
    volume: &Volume,
    window: usize,
    cap: bool,
    space: mcube::mc33::Space,
) -> (Mesh, Vec<[f32; 3]>) {
    let dims = volume.dims();
    let plane = dims[0] * dims[1];
    let mut read = |z: std::ops::Range<usize>, spare: Option<Samples>| -> Result<Samples, ()> {
        let mut out = spare.map_or_else(
            || Samples::empty(volume.samples().sample_type()),
            |mut s| {
                s.clear();
                s
            },
        );
        assert!(out.extend_from(volume.samples(), z.start * plane..z.end * plane));
        Ok(out)
    };
    let (mut mesh, mut normals) = (Mesh::default(), Vec::new());
    let mut consume = |chunk: Chunk<'_>, n: &[[f32; 3]]| -> Result<(), ()> {
        assert_eq!(n.len(), chunk.new_positions().len());
        assert_eq!(chunk.new_from as usize, mesh.positions.len());
        mesh.positions.extend_from_slice(chunk.new_positions());
        mesh.triangles.extend_from_slice(chunk.triangles);
        normals.extend_from_slice(n);
        Ok(())
    };
    let options = ExtractOptions::new().iso(0.0).cap(cap).space(space);
    let extract = mcube::mc33::extract_planes_with_normals_to;
    let geometry = volume.geometry();
    extract(dims, geometry, volume.rescale(), &options, window, &mut read, &mut consume, &|_, _| {}).unwrap();
    (mesh, normals)
}

#[test]
fn normals_of_a_volume_read_in_windows_are_those_of_the_whole_volume_to_the_bit() {
    use mcube::mc33::Space;
    let centre = [3.1, -2.4, 5.3];
    let [affine, mirrored, tilted] = geometries(centre);
    // The ball cut by the volume's first and last planes (so the caps have normals), as
    // f64 and as i16 with a negative slope (which flips the gradient).
    let mut volumes = Vec::new();
    for (geometry, dims) in [(affine, [34, 32, 9]), (mirrored, [34, 34, 24]), (tilted, [34, 40, 24])] {
        let ball = ball(geometry.clone(), dims, centre);
        let Samples::F64(values) = ball.samples() else { unreachable!() };
        let flipped: Vec<i16> = values.iter().map(|v| (-v / 2.0).round() as i16).collect();
        let rescale = Rescale { slope: -2.0, intercept: 0.0 };
        volumes.push(Volume::new(dims, Samples::I16(flipped), geometry, rescale).unwrap());
        volumes.push(ball);
    }
    for volume in &volumes {
        let depth = volume.dims()[2];
        for cap in [true, false] {
            for (space, frame) in [(Space::Patient, Frame::Lps), (Space::Index, Frame::Voxel)] {
                let options = ExtractOptions::new().iso(0.0).cap(cap).space(space);
                let whole = extract(volume, &options).unwrap();
                let settings = Settings { cap, ..settings(frame) };
                let want = field_normals(&settings, volume, &whole).unwrap();
                assert!(!whole.is_empty());
                for window in [2, 3, 5, depth, depth + 3] {
                    let (mesh, normals) = streamed_with_normals(volume, window, cap, space);
                    let at = format!("window {window}, cap {cap}, {space:?}, {:?}", volume.geometry());
                    assert_eq!(mesh.positions, whole.positions, "{at}");
                    assert_eq!(mesh.triangles, whole.triangles, "{at}");
                    let bits = |n: &[[f32; 3]]| n.iter().map(|v| v.map(f32::to_bits)).collect::<Vec<_>>();
                    assert_eq!(bits(&normals), bits(&want), "{at}");
                }
            }
        }
    }
}
