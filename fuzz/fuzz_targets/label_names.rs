//! The label names file, and the file stem each name becomes (never a path separator,
//! never empty, never a control character).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (_dir, paths) = common::folder(&[("names.txt", data)]);
    if let Ok(names) = mcube::io::read_label_names(&paths[0]) {
        for (&label, name) in &names {
            let stem = mcube::io::label_file_stem(label, Some(name));
            assert!(
                !stem.is_empty() && !stem.contains(['/', '\\']) && !stem.chars().any(char::is_control),
                "{stem:?}"
            );
            assert!(stem != "." && stem != "..", "{stem:?}");
        }
    }
});
