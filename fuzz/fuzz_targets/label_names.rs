//! The label names file (or Slicer colour table), and the file stem each name becomes (never
//! a path separator, never empty, never a control character); and the names of an NRRD's
//! segments.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (_dir, paths) = common::folder(&[("names.txt", data)]);
    if let Ok(names) = mcube::io::read_label_names(&paths[0]) {
        for (&label, entry) in &names {
            assert!(!entry.name.is_empty());
            let stem = mcube::io::label_file_stem(label, Some(&entry.name));
            assert!(
                !stem.is_empty() && !stem.contains(['/', '\\']) && !stem.chars().any(char::is_control),
                "{stem:?}"
            );
            assert!(stem != "." && stem != "..", "{stem:?}");
        }
    }
    let _ = mcube::io::read_nrrd_segments(&paths[0]);
});
