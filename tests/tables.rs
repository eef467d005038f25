//! The committed case tables are exactly what the generator derives.

#[test]
fn tables_match_the_generator() {
    let committed = include_str!("../src/mc33/tables.rs");
    let generated = gen_tables::generate();
    if std::env::var_os("MCUBE_BLESS").is_some() && committed != generated {
        std::fs::write(concat!(env!("CARGO_MANIFEST_DIR"), "/src/mc33/tables.rs"), &generated).unwrap();
        return;
    }
    assert!(
        committed == generated,
        "src/mc33/tables.rs is stale or edited by hand: run `cargo run -p gen-tables`"
    );
}

/// Every triangle of every variant uses only crossed edges of its sign pattern (or
/// interior vertices), and every crossed edge is used.
#[test]
fn variants_use_exactly_the_crossed_edges() {
    use mcube::mc33::cube::edge_corners;
    for (config, case) in gen_tables::build_cases().iter().enumerate() {
        let crossed: Vec<u8> = (0..12u8)
            .filter(|&e| {
                let [a, b] = edge_corners(e as usize);
                ((config >> a) & 1) != ((config >> b) & 1)
            })
            .collect();
        for sub in &case.subcases {
            for v in &sub.variants {
                let mut used: Vec<u8> = v.triangles.iter().flatten().copied().filter(|&id| id < 12).collect();
                used.sort();
                used.dedup();
                assert_eq!(used, crossed, "pattern {config:#010b}");
                let interior = v.triangles.iter().flatten().filter(|&&id| id >= 12).map(|&id| id - 12).max();
                assert_eq!(interior.map_or(0, |m| m as usize + 1), v.interior_vertices.len());
            }
        }
    }
}
