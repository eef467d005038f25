//! Writes a tree of generated patient folders (tests/patients.rs) for the batch benchmark
//! and the Slurm test:
//!
//!     cargo run --release --example make_patients -- ROOT PATIENTS [SIZE MIN_SLICES MAX_SLICES]
//!
//! Prints the number of jobs a default `mcube batch ROOT` finds.

#[path = "../tests/dicom_fixtures.rs"]
mod dicom_fixtures;
#[path = "../tests/patients.rs"]
mod patients;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: make_patients ROOT PATIENTS [SIZE MIN_SLICES MAX_SLICES]";
    let root = std::path::PathBuf::from(args.first().expect(usage));
    let number = |i: usize, default: usize| args.get(i).map_or(default, |a| a.parse().expect(usage));
    let spec = patients::TreeSpec {
        patients: number(1, 3),
        size: number(2, 24) as u16,
        slices: (number(3, 12), number(4, 16)),
        ..patients::TreeSpec::default()
    };
    std::fs::create_dir_all(&root).expect("the root folder can be made");
    println!("{}", patients::write_tree(&root, &spec));
}
