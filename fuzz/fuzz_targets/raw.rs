//! Raw volumes: the first four bytes choose dims, sample type, byte order and header
//! size; the rest is the file.
#![no_main]
#[path = "common.rs"]
mod common;

use mcube::io::{read_raw, Endian, RawOptions};
use mcube::volume::SampleType;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((head, body)) = data.split_first_chunk::<4>() else { return };
    let dims = [2 + head[0] as usize % 15, 2 + head[1] as usize % 15, 2 + head[2] as usize % 15];
    let sample_type = SampleType::ALL[head[3] as usize % 8];
    let endian = if head[3] & 8 == 0 { Endian::Little } else { Endian::Big };
    let header_bytes = u64::from(head[3] >> 4);
    let (_dir, paths) = common::folder(&[("x.raw", body)]);
    let options = RawOptions { dims, sample_type, endian, spacing_mm: [0.5, 0.75, 1.25], header_bytes };
    if let Ok(volume) = read_raw(&paths[0], &options) {
        common::mesh(&volume);
    }
});
