//! One DICOM file: the header pass, the series choice, and the pixel decoding.
#![no_main]
#[path = "common.rs"]
mod common;

use mcube::io::dicom;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (_dir, paths) = common::folder(&[("x.dcm", data)]);
    let Ok(scan) = dicom::scan(&paths[0], &|_, _| {}) else { return };
    for c in &scan.candidates {
        let _ = dicom::decode_all(c);
    }
    if let Ok(k) = dicom::choose(&scan, None) {
        if let Ok(volume) = dicom::read_candidate(&scan.candidates[k], true, &|_, _| {}) {
            common::mesh(&volume);
        }
    }
});
