//! Property tests: small random volumes with few distinct levels, so that ties (samples
//! equal to the iso value) and ambiguous cells are everywhere.

use crate::util::*;
use mcube::io::{write_mesh, Frame, Placement};
use mcube::mc33::{extract, ExtractOptions, Space};
use mcube::volume::{Geometry, Rescale, Samples, Volume};
use proptest::prelude::*;

fn level_volume() -> impl Strategy<Value = (Volume, f64)> {
    ((2usize..7, 2usize..7, 2usize..7), 2i16..5).prop_flat_map(|((x, y, z), levels)| {
        (proptest::collection::vec(0..levels, x * y * z), 0..levels - 1, any::<bool>()).prop_map(
            move |(values, iso, half)| {
                let volume = Volume::new(
                    [x, y, z],
                    Samples::I16(values),
                    Geometry::scaled([1.0, 1.5, 0.5]),
                    Rescale::IDENTITY,
                )
                .unwrap();
                (volume, f64::from(iso) + if half { 0.5 } else { 0.0 })
            },
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn meshes_are_watertight_and_clean((volume, iso) in level_volume(), cap in any::<bool>()) {
        let mesh = extract(&volume, &ExtractOptions::new().iso(iso).cap(cap)).unwrap();
        let r = mcube::mesh::check::validate(&mesh);
        prop_assert!(r.is_manifold() && r.is_oriented() && r.is_clean(), "{r:?}");
        if cap {
            prop_assert!(r.is_closed(), "{r:?}");
            // Closed orientable surfaces: euler = 2 (components - genus), genus >= 0.
            prop_assert_eq!(r.euler_characteristic % 2, 0);
            prop_assert!(r.euler_characteristic <= 2 * r.components as i64);
        }
    }

    #[test]
    fn binary_stl_reads_back_unchanged((volume, iso) in level_volume()) {
        let mesh = extract(&volume, &ExtractOptions::new().iso(iso).space(Space::Patient)).unwrap();
        let mut bytes = Vec::new();
        write_mesh(&mesh, mcube::io::stl::BINARY, &Placement::new(Frame::Lps), &mut bytes).unwrap();
        prop_assert_eq!(bytes.len(), 84 + 50 * mesh.triangle_count());
        let read = stl_io::read_stl(&mut std::io::Cursor::new(&bytes)).unwrap();
        prop_assert_eq!(read.faces.len(), mesh.triangle_count());
        // No coincident vertices: the reader's deduplication keeps every vertex.
        prop_assert_eq!(read.vertices.len(), mesh.vertex_count());
        for (face, t) in read.faces.iter().zip(&mesh.triangles) {
            for k in 0..3 {
                let p = read.vertices[face.vertices[k]];
                prop_assert_eq!([p[0], p[1], p[2]], mesh.positions[t[k] as usize]);
            }
        }
    }
}

#[test]
fn tie_heavy_integer_volume_is_clean() {
    // Every other sample equals the iso value exactly.
    let dims = [9, 8, 7];
    let values = sample(dims, |[x, y, z]| ((x + 2 * y + 3 * z) % 3) as f64);
    let mesh = extract_index(&f64_volume(dims, values), 1.0);
    assert_watertight(&mesh);
}
