//! Writes `src/mc33/tables.rs` (run from the repository root: `cargo run -p gen-tables`).
//! `cargo run -p gen-tables -- show PATTERN` prints the variants of one sign pattern.

use std::path::Path;

fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 3 && args[1] == "show" {
        let config: usize = args[2].parse().expect("a sign pattern 0..=255");
        let case = &gen_tables::build_cases()[config];
        println!("pattern {config:#010b}: ambiguous faces {:#08b}", case.ambiguous_faces);
        for (i, sub) in case.subcases.iter().enumerate() {
            let faces = gen_tables::unpack_bits(i, case.ambiguous_faces);
            for (j, v) in sub.variants.iter().enumerate() {
                let interior = gen_tables::unpack_bits(j, sub.interior_mask);
                println!("  faces {faces:#08b} interior {interior:#06b}: {v:?}");
            }
        }
        return Ok(());
    }
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../src/mc33/tables.rs");
    std::fs::write(&target, gen_tables::generate())?;
    eprintln!("wrote {}", target.display());
    Ok(())
}
