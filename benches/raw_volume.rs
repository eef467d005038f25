//! The benchmark examples' shared first arguments: `RAW X,Y,Z DTYPE SX,SY,SZ`, a
//! little-endian raw volume and its layout.

use mcube::io::{read_raw, Endian, RawOptions, SampleType};
use mcube::volume::Volume;

fn triple<T: std::str::FromStr>(s: &str) -> [T; 3] {
    let v: Vec<T> = s.split(',').map(|p| p.parse().ok().expect("a number")).collect();
    v.try_into().ok().expect("three values")
}

/// Reads the volume that `args[0..4]` (path, dims, dtype, spacing) describe.
pub fn read(args: &[String]) -> Volume {
    let sample_type = match args[2].as_str() {
        "u8" => SampleType::U8,
        "i16" => SampleType::I16,
        "u16" => SampleType::U16,
        "f32" => SampleType::F32,
        other => panic!("unsupported dtype {other}"),
    };
    let options = RawOptions {
        dims: triple(&args[1]),
        sample_type,
        endian: Endian::Little,
        spacing_mm: triple(&args[3]),
        header_bytes: 0,
    };
    read_raw(std::path::Path::new(&args[0]), &options).expect("readable raw volume")
}
