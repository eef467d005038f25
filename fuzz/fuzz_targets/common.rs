//! What every fuzz target does with a volume a reader accepted: mesh it at a value inside
//! its range and check that the mesh is closed, manifold and finite. A reader may refuse
//! any input with an error; it may never panic, abort, hang or allocate what the input
//! does not hold, and a volume it accepts must mesh into finite positions.

#![allow(dead_code)]

use mcube::mc33::{extract, ExtractOptions};
use mcube::volume::Volume;
use std::path::PathBuf;

/// A temporary folder holding `files` (name, bytes).
pub fn folder(files: &[(&str, &[u8])]) -> (tempfile::TempDir, Vec<PathBuf>) {
    // The command always runs with a memory limit (the memory available); 1 GiB here keeps
    // a run within libFuzzer's RSS limit.
    mcube::io::set_memory_limit(1 << 30);
    let dir = tempfile::tempdir().expect("a temporary folder");
    let paths = files
        .iter()
        .map(|(name, bytes)| {
            let path = dir.path().join(name);
            std::fs::write(&path, bytes).expect("a temporary file");
            path
        })
        .collect();
    (dir, paths)
}

/// Meshes an accepted volume between its extremes and asserts the mesh is sound.
pub fn mesh(volume: &Volume) {
    let Some((lo, hi)) = volume.value_range() else { return };
    if !(lo < hi) {
        return;
    }
    let iso = lo + (hi - lo) * 0.37;
    let Ok(mesh) = extract(volume, &ExtractOptions::new().iso(iso)) else { return };
    assert!(
        mesh.positions.iter().all(|p| p.iter().all(|c| c.is_finite())),
        "a non-finite vertex from an accepted volume"
    );
    let findings = mcube::mesh::check::validate(&mesh);
    assert!(findings.is_closed() && findings.is_manifold(), "{findings:?}");
}

/// Splits `data` into up to `n` parts at the byte sequence `SPLIT` (so one input can hold
/// several files).
pub fn parts(data: &[u8], n: usize) -> Vec<&[u8]> {
    const SPLIT: &[u8] = b"\n--8<--\n";
    let mut out = Vec::new();
    let mut rest = data;
    while out.len() + 1 < n {
        match rest.windows(SPLIT.len()).position(|w| w == SPLIT) {
            Some(i) => {
                out.push(&rest[..i]);
                rest = &rest[i + SPLIT.len()..];
            }
            None => break,
        }
    }
    out.push(rest);
    out
}
