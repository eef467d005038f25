//! MetaImage: a .mha, or a header (first part) with a data file (second) named x.raw.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let parts = common::parts(data, 2);
    let data_file = parts.get(1).copied().unwrap_or(&[]);
    let (_dir, paths) = common::folder(&[("x.mha", parts[0]), ("x.raw", data_file)]);
    if let Ok(volume) = mcube::io::read_metaimage(&paths[0], mcube::io::DataFiles::BesideTheHeader) {
        common::mesh(&volume);
    }
});
