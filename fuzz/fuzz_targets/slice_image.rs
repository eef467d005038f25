//! PNG and TIFF slices: the input as two slices of a stack (the first byte picks PNG or
//! TIFF) and as a multi-page TIFF file.
#![no_main]
#[path = "common.rs"]
mod common;

use mcube::io::{read_stack, StackOptions};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&pick, image)) = data.split_first() else { return };
    let ext = if pick & 1 == 0 { "png" } else { "tif" };
    let (a, b) = (format!("s1.{ext}"), format!("s2.{ext}"));
    let (dir, paths) = common::folder(&[(&a, image), (&b, image), ("m.tif", image)]);
    let options = StackOptions { spacing_mm: Some([1.0, 1.0, 1.0]), raw: None };
    std::fs::create_dir(dir.path().join("stack")).expect("a folder");
    for p in &paths[..2] {
        let _ = std::fs::rename(p, dir.path().join("stack").join(p.file_name().expect("a name")));
    }
    if let Ok((volume, _)) = read_stack(&dir.path().join("stack"), &options) {
        common::mesh(&volume);
    }
    if let Ok((volume, _)) = read_stack(&paths[2], &StackOptions { spacing_mm: None, raw: None }) {
        common::mesh(&volume);
    }
});
