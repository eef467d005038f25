//! Times extraction alone on a volume already in memory (the benchmark's part a).
//!
//! `extract_timing RAW X,Y,Z DTYPE SX,SY,SZ ISO RUNS` reads a little-endian raw volume, runs
//! `mc33::extract` RUNS times and prints one line: median seconds, all times, triangles and
//! vertices.
//! Built and run by `benches/compare.py`; not a test.

#[path = "raw_volume.rs"]
mod raw_volume;

use mcube::mc33::{extract, ExtractOptions};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    assert_eq!(a.len(), 7, "usage: extract_timing RAW X,Y,Z DTYPE SX,SY,SZ ISO RUNS");
    let volume = raw_volume::read(&a[1..5]);
    let iso: f64 = a[5].parse().unwrap();
    let runs: usize = a[6].parse().unwrap();
    let mut times = Vec::new();
    let (mut triangles, mut vertices) = (0, 0);
    for _ in 0..runs {
        let started = Instant::now();
        let mesh = extract(&volume, &ExtractOptions::new().iso(iso)).unwrap();
        times.push(started.elapsed().as_secs_f64());
        triangles = mesh.triangle_count();
        vertices = mesh.vertex_count();
    }
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let all: Vec<String> = times.iter().map(|t| format!("{t:.4}")).collect();
    println!("median {median:.4} times {} triangles {triangles} vertices {vertices}", all.join(","));
}
