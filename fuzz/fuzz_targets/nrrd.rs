//! NRRD: an attached file, or a detached header (first part) with a data file (second).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let parts = common::parts(data, 2);
    let data_file = parts.get(1).copied().unwrap_or(&[]);
    let (_dir, paths) =
        common::folder(&[("x.nrrd", parts[0]), ("x.raw", data_file), ("x.raw.gz", data_file)]);
    if let Ok(volume) = mcube::io::read_nrrd(&paths[0], mcube::io::DataFiles::BesideTheHeader) {
        common::mesh(&volume);
    }
});
