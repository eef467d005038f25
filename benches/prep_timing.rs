//! Times the print-preparation stages alone on a mesh already in memory (the benchmark's
//! mcube side), and writes each input and output mesh as binary PLY so that
//! `benches/prep.py` runs VTK and fast-simplification on exactly the same mesh and measures
//! every output the same way.
//!
//! `prep_timing RAW X,Y,Z DTYPE SX,SY,SZ ISO RUNS OUT_PREFIX` extracts the surface (LPS mm),
//! then times RUNS times each: 20 Taubin iterations, decimation to 10 %, and decimation to
//! 10 % within 0.1 mm. Prints one JSON object of medians and counts; writes
//! OUT_PREFIX.{mesh,smooth,decimate,budget}.ply. Not a test.

#[path = "raw_volume.rs"]
mod raw_volume;

use mcube::io::{write_mesh_to, Frame, OutputFile, Placement};
use mcube::mc33::{extract, ExtractOptions};
use mcube::mesh::{decimate, smooth, DecimateOptions, Mesh, SmoothOptions, SurfaceIndex, DEFAULT_PASS_BAND};
use std::time::Instant;

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn timed<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::new();
    let mut out = None;
    for _ in 0..runs {
        let started = Instant::now();
        out = Some(f());
        times.push(started.elapsed().as_secs_f64());
    }
    (median(times), out.expect("at least one run"))
}

fn write(mesh: &Mesh, path: String) {
    let file = OutputFile::prepare(path.as_ref()).expect("a writable folder");
    write_mesh_to(mesh, mcube::io::ply::BINARY, &Placement::new(Frame::Lps), file, &|_, _| {})
        .and_then(|pending| pending.commit())
        .expect("writable output");
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    assert_eq!(a.len(), 8, "usage: prep_timing RAW X,Y,Z DTYPE SX,SY,SZ ISO RUNS OUT_PREFIX");
    let volume = raw_volume::read(&a[1..5]);
    let iso: f64 = a[5].parse().unwrap();
    let runs: usize = a[6].parse().unwrap();
    let prefix = &a[7];
    let mesh = extract(&volume, &ExtractOptions::new().iso(iso)).unwrap();
    drop(volume);
    write(&mesh, format!("{prefix}.mesh.ply"));
    let (smooth_s, smoothed) = timed(runs, || {
        let mut m = mesh.clone();
        smooth(&mut m, &SmoothOptions::taubin(20, DEFAULT_PASS_BAND));
        m
    });
    write(&smoothed, format!("{prefix}.smooth.ply"));
    let target = mesh.triangle_count() / 10;
    let (decimate_s, (decimated, _)) = timed(runs, || {
        decimate(
            &mesh,
            &DecimateOptions { target_triangles: target, max_error: None, keep_apart: false },
            None,
        )
    });
    write(&decimated, format!("{prefix}.decimate.ply"));
    let (index_s, index) = timed(runs, || SurfaceIndex::new(&mesh));
    let (budget_s, (budgeted, _)) = timed(runs, || {
        decimate(
            &mesh,
            &DecimateOptions { target_triangles: target, max_error: Some(0.1), keep_apart: false },
            Some(&index),
        )
    });
    write(&budgeted, format!("{prefix}.budget.ply"));
    println!(
        "{{\"triangles\": {}, \"smooth_s\": {smooth_s:.4}, \"decimate_s\": {decimate_s:.4}, \"decimated\": {}, \
         \"index_s\": {index_s:.4}, \"budget_s\": {budget_s:.4}, \"budgeted\": {}}}",
        mesh.triangle_count(),
        decimated.triangle_count(),
        budgeted.triangle_count()
    );
}
