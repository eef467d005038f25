//! NIfTI-1/2 header and data, plain or gzipped (the reader tells them by the magic bytes).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (_dir, paths) = common::folder(&[("x.nii", data)]);
    if let Ok(volume) = mcube::io::read_nifti(&paths[0], &mcube::io::NiftiOptions::default()) {
        common::mesh(&volume);
    }
});
