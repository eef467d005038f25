//! A DICOM folder of up to four files (the input's parts): grouping into series, ordering,
//! gaps and duplicates, and the volume built from them.
#![no_main]
#[path = "common.rs"]
mod common;

use mcube::io::dicom;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let parts = common::parts(data, 4);
    let names = ["a.dcm", "b.dcm", "c.dcm", "d.dcm"];
    let files: Vec<(&str, &[u8])> = names.iter().copied().zip(parts.iter().copied()).collect();
    let (dir, _) = common::folder(&files);
    let Ok(scan) = dicom::scan(dir.path(), &|_, _| {}) else { return };
    if let Ok(k) = dicom::choose(&scan, None) {
        for allow_gaps in [false, true] {
            if let Ok(volume) = dicom::read_candidate(&scan.candidates[k], allow_gaps, &|_, _| {}) {
                common::mesh(&volume);
            }
        }
    }
});
