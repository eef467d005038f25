//! What the fuzzers found (`fuzz/`, docs/reliability.md), one test per class, each input
//! rebuilt here from what the crash showed: every one must be refused in one clean line
//! (or load, where the damage is harmless), never panic, abort or exhaust memory.

use crate::dicom_fixtures::*;
use crate::hostile::*;
use crate::util::*;

/// An OB element (0009,0010) that declares 0xD5000000 bytes, with 64 bytes behind it.
fn lying_element() -> Vec<u8> {
    let mut e = vec![0x09, 0x00, 0x10, 0x00, b'O', b'B', 0, 0];
    e.extend_from_slice(&0xD500_0000u32.to_le_bytes());
    e.extend_from_slice(&[0; 64]);
    e
}

/// One RLE Lossless frame (PS3.5 Annex G) of the given PackBits segments.
pub fn rle_frame(segments: &[Vec<u8>]) -> Vec<u8> {
    let mut frame = vec![0u8; 64];
    frame[0..4].copy_from_slice(&(segments.len() as u32).to_le_bytes());
    let mut at = 64u32;
    for (k, s) in segments.iter().enumerate() {
        frame[4 + 4 * k..8 + 4 * k].copy_from_slice(&at.to_le_bytes());
        at += s.len() as u32;
    }
    frame.extend(segments.concat());
    if frame.len() % 2 == 1 {
        frame.push(0);
    }
    frame
}

/// The slice's 16-bit stored values as RLE: a literal run of the high bytes, then of the
/// low bytes (12 samples: one run each).
pub fn rle_of(s: &Slice) -> Vec<u8> {
    let run = |bytes: Vec<u8>| -> Vec<u8> { std::iter::once(bytes.len() as u8 - 1).chain(bytes).collect() };
    let high = run(s.stored.iter().map(|&v| (v as u16 >> 8) as u8).collect());
    let low = run(s.stored.iter().map(|&v| v as u16 as u8).collect());
    rle_frame(&[high, low])
}

const RLE: &str = "1.2.840.10008.1.2.5";

#[test]
fn dicom_element_longer_than_the_file() {
    // dicom-rs reserves and fills what an element declares: a 10 KB file asked for 3.5 GB.
    let files =
        dicom_series(3, |_| {}).into_iter().map(|(n, b)| (n, before_pixels(b, &lying_element()))).collect();
    run_cases(vec![case(
        "dicom element longer than the file",
        files,
        &["scan", "--iso", "100"],
        "declares 3573547008 bytes",
    )]);
    // The same element in a deflated data set (a 4 KB file that inflated to 3.6 GB) is
    // the unit test of io/dicom/lengths.rs: the fixtures cannot write a deflated file.
}

#[test]
fn dicom_meta_group_length_covering_another_group() {
    // The dicom_file fuzzer: a deflated file whose (0002,0016) had lost its group. dicom-rs
    // ends the meta group where (0002,0000) says, so that element is meta to it and the
    // data set starts after it; the length scan ended the group at it and scanned a
    // different stream, so a lying element in the real one cost 3.1 GB from a 1.9 KB file.
    let explicit = |group: u16, element: u16, vr: &[u8; 2], value: &[u8]| {
        let mut b = [group.to_le_bytes(), element.to_le_bytes()].concat();
        b.extend_from_slice(vr);
        b.extend_from_slice(&(value.len() as u16).to_le_bytes());
        b.extend_from_slice(value);
        b
    };
    let mut meta = explicit(0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1.99");
    meta.extend(explicit(0x0C02, 0x0000, b"AE", b"CLUNIE1 "));
    let mut file = vec![0u8; 128];
    file.extend_from_slice(b"DICM");
    file.extend(explicit(0x0002, 0x0000, b"UL", &(meta.len() as u32).to_le_bytes()));
    file.extend(&meta);
    let mut deflate = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut deflate, &lying_element()).unwrap();
    file.extend(deflate.finish().unwrap());
    let files = (0..3).map(|k| (format!("scan/s{k}.dcm"), file.clone())).collect();
    run_cases(vec![case(
        "dicom meta group length covering another group",
        files,
        &["scan", "--iso", "100"],
        "declares 3573547008 bytes",
    )]);
}

#[test]
fn dicom_unknown_vr_with_a_long_length() {
    // dicom-rs reads an unknown VR code as UN, with a 4-byte length: a 73 KB file made it
    // allocate 4.2 GB while the length scan read a 2-byte length.
    let mut element = vec![0x09, 0x00, 0x11, 0x00, b'Z', b'Z', 0, 0];
    element.extend_from_slice(&0xFD0B_170Bu32.to_le_bytes());
    element.extend_from_slice(&[0; 32]);
    let files = dicom_series(3, |_| {}).into_iter().map(|(n, b)| (n, before_pixels(b, &element))).collect();
    run_cases(vec![case(
        "dicom unknown vr with a long length",
        files,
        &["scan", "--iso", "100"],
        "declares 4245362443 bytes",
    )]);
}

#[test]
fn dicom_compressed_frames_far_beyond_the_file() {
    // The dicom_folder fuzzer: a few small files whose compressed frames declared GBs, which
    // mcube allocated (and zeroed) before dicom-rs refused to decode them.
    run_cases(vec![case(
        "dicom compressed frames of 60000x60000 from small files",
        dicom_series_encoded(
            4,
            |s| {
                s.rows = 60000;
                s.columns = 60000;
            },
            |_| Some(("1.2.840.10008.1.2.4.90", vec![0; 24])),
        ),
        &["scan", "--iso", "100"],
        "more than 64 times",
    )]);
}

/// A JPEG 2000 codestream's SOC and SIZ for `width` x `height` of one 16-bit component,
/// then EOC: enough for the size check, not for a decoder.
fn j2k_header(width: u32, height: u32) -> Vec<u8> {
    let mut b = vec![0xFF, 0x4F, 0xFF, 0x51, 0, 41, 0, 0];
    for v in [width, height, 0, 0, width, height, 0, 0] {
        b.extend_from_slice(&v.to_be_bytes());
    }
    b.extend_from_slice(&[0, 1, 15, 1, 1, 0xFF, 0xD9]);
    b
}

#[test]
fn dicom_jpeg_2000_frame_larger_than_the_image() {
    // dicom-rs's JPEG 2000 adapter copied a 64x72 codestream into a 64x64 buffer and
    // panicked; the fixtures' images are 4x3.
    let files = dicom_series_encoded(3, |_| {}, |_| Some(("1.2.840.10008.1.2.4.90", j2k_header(4, 5))));
    run_cases(vec![case(
        "dicom jpeg 2000 frame larger than the image",
        files,
        &["scan", "--iso", "100"],
        "the JPEG 2000 frame holds 4x5 pixels of 1 component; the header declares 4x3 of 1 component",
    )]);
}

#[test]
fn dicom_rle_frames_that_would_panic_the_decoder() {
    let damaged = |name: &'static str, frame: fn(&Slice) -> Vec<u8>, needle: &str| {
        case(
            name,
            dicom_series_encoded(3, |_| {}, |s| Some((RLE, frame(s)))),
            &["scan", "--iso", "100"],
            needle,
        )
    };
    run_cases(vec![
        // A literal run of 12 bytes, then a replicate run of 5: 4x3 pixels need 12.
        damaged(
            "rle segment shorter than the frame",
            |_| rle_frame(&[vec![11u8; 13], vec![(-4i8) as u8, 7]]),
            "RLE segment 2 decodes to 5 bytes",
        ),
        damaged(
            "rle header of 200 segments",
            |s| {
                let mut f = rle_of(s);
                f[0] = 200;
                f
            },
            "declares 200 segments",
        ),
        damaged(
            "rle frame shorter than its header",
            |_| vec![2, 0, 0, 0, 64, 0],
            "shorter than its 64-byte header",
        ),
        damaged(
            "rle segment offsets beyond the frame",
            |s| {
                let mut f = rle_of(s);
                f[8..12].copy_from_slice(&60_000u32.to_le_bytes());
                f
            },
            "runs from byte",
        ),
    ]);
}

#[test]
fn dicom_rle_frames_that_are_well_formed_decode_as_native() {
    let cli = Cli::new();
    let edit = |s: &mut Slice| s.stored = (0..12).map(|i| if i % 3 == 0 { 900 } else { -200 }).collect();
    let mut files = dicom_series(4, edit);
    for (name, _) in &mut files {
        *name = name.replace("scan/", "native/");
    }
    files.extend(dicom_series_encoded(4, edit, |s| Some((RLE, rle_of(s)))));
    put(&cli, &files);
    let native = run_limited(&cli, &["native", "--iso", "100", "-o", "native.stl"]);
    assert_eq!(native.code, 0, "{native}");
    let rle = run_limited(&cli, &["scan", "--iso", "100", "-o", "rle.stl"]);
    assert_eq!(rle.code, 0, "{rle}");
    assert_eq!(std::fs::read(cli.path("native.stl")).unwrap(), std::fs::read(cli.path("rle.stl")).unwrap());
}

#[test]
fn nifti_2_frame_count_overflow() {
    // The nifti fuzzer: a NIfTI-2 header whose dim[4..7] multiply past 2^64 (each may be
    // up to 2^40); the product wrapped in the release build.
    let mut h = vec![0u8; 544];
    h[0..4].copy_from_slice(&540i32.to_le_bytes());
    h[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    h[12..14].copy_from_slice(&4i16.to_le_bytes()); // int16
    h[14..16].copy_from_slice(&16i16.to_le_bytes());
    let dims: [i64; 8] = [7, 2, 2, 2, 1 << 40, 1 << 40, 1 << 40, 1 << 40];
    for (i, d) in dims.iter().enumerate() {
        h[16 + 8 * i..24 + 8 * i].copy_from_slice(&d.to_le_bytes());
    }
    for i in 0..8 {
        h[104 + 8 * i..112 + 8 * i].copy_from_slice(&1f64.to_le_bytes());
    }
    h[168..176].copy_from_slice(&544i64.to_le_bytes());
    run_cases(vec![case(
        "nifti-2 frame count overflow",
        vec![("big.nii", h)],
        &["big.nii", "--iso", "1"],
        "expected a number of volumes that can exist",
    )]);
}
