//! Single cells against an independent evaluation of the trilinear interpolant.
//!
//! For each of the 256 sign patterns and many random magnitudes, the cell is meshed alone
//! (a 2x2x2 volume, no capping) and compared with dense sampling of the trilinear function:
//! the inside and outside regions are flood-filled on a fine grid, each crossed edge is
//! labelled by the (inside component, outside component) pair it separates, and the mesh
//! must group the crossed edges into surface pieces exactly the same way. Orientation is
//! checked against the gradient. Samples whose sampled topology changes with the sampling
//! resolution (a saddle too close to the iso value to resolve) are skipped, and counted.
//! Every checked cell is meshed again with capping, which must close each piece: closed,
//! manifold, oriented, positive volume.

use crate::util::*;
use mcube::mc33::cube::{corner_offset, edge_corners, face_corners, CORNER_COUNT};
use mcube::mc33::{extract, face_joins_inside, interior_bits, ExtractOptions, Space};
use mcube::mesh::{check, Mesh};
use std::collections::{BTreeMap, BTreeSet};

fn trilinear(f: &[f64; 8], p: [f64; 3]) -> f64 {
    (0..CORNER_COUNT)
        .map(|c| {
            let o = corner_offset(c);
            let w: f64 = (0..3).map(|a| if o[a] == 1 { p[a] } else { 1.0 - p[a] }).product();
            w * f[c]
        })
        .sum()
}

fn gradient(f: &[f64; 8], p: [f64; 3]) -> [f64; 3] {
    let h = 1e-6;
    [0, 1, 2].map(|a| {
        let (mut lo, mut hi) = (p, p);
        lo[a] -= h;
        hi[a] += h;
        (trilinear(f, hi) - trilinear(f, lo)) / (2.0 * h)
    })
}

/// Labels of inside and outside components on an n^3 sampling grid, 6-connected.
fn components(f: &[f64; 8], n: usize) -> Vec<u32> {
    let idx = |x: usize, y: usize, z: usize| (z * n + y) * n + x;
    let s = (n - 1) as f64;
    let mut inside = vec![false; n * n * n];
    for z in 0..n {
        for y in 0..n {
            // Along x the interpolant is linear between its values on faces x=0 and x=1.
            let (pz, py) = (z as f64 / s, y as f64 / s);
            let bilinear = |c0: usize| {
                let v00 = f[c0];
                let v10 = f[c0 + 2];
                let v01 = f[c0 + 4];
                let v11 = f[c0 + 6];
                v00 * (1.0 - py) * (1.0 - pz) + v10 * py * (1.0 - pz) + v01 * (1.0 - py) * pz + v11 * py * pz
            };
            let (l0, l1) = (bilinear(0), bilinear(1));
            for x in 0..n {
                let px = x as f64 / s;
                inside[idx(x, y, z)] = l0 + (l1 - l0) * px > 0.0;
            }
        }
    }
    let mut label = vec![u32::MAX; n * n * n];
    let mut next = 0;
    for start in 0..n * n * n {
        if label[start] != u32::MAX {
            continue;
        }
        label[start] = next;
        let mut stack = vec![start];
        while let Some(i) = stack.pop() {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let mut visit = |j: usize| {
                if label[j] == u32::MAX && inside[j] == inside[i] {
                    label[j] = next;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(idx(x - 1, y, z));
            }
            if x + 1 < n {
                visit(idx(x + 1, y, z));
            }
            if y > 0 {
                visit(idx(x, y - 1, z));
            }
            if y + 1 < n {
                visit(idx(x, y + 1, z));
            }
            if z > 0 {
                visit(idx(x, y, z - 1));
            }
            if z + 1 < n {
                visit(idx(x, y, z + 1));
            }
        }
        next += 1;
    }
    label
}

/// The expected grouping of crossed edges: edges separating the same pair of components.
fn sampled_grouping(f: &[f64; 8], n: usize) -> BTreeSet<BTreeSet<usize>> {
    let label = components(f, n);
    let corner_label = |c: usize| {
        let o = corner_offset(c).map(|v| v * (n - 1));
        label[(o[2] * n + o[1]) * n + o[0]]
    };
    let mut groups: BTreeMap<(u32, u32), BTreeSet<usize>> = BTreeMap::new();
    for e in 0..12 {
        let [a, b] = edge_corners(e);
        if (f[a] > 0.0) != (f[b] > 0.0) {
            let (i, o) = if f[a] > 0.0 { (a, b) } else { (b, a) };
            groups.entry((corner_label(i), corner_label(o))).or_default().insert(e);
        }
    }
    groups.into_values().collect()
}

/// The cell edge a vertex lies on (index space), or None for an interior vertex.
fn vertex_edge(p: [f32; 3]) -> Option<usize> {
    let on_grid: Vec<bool> = p.iter().map(|&c| c == 0.0 || c == 1.0).collect();
    let axis = (0..3).find(|&a| !on_grid[a])?;
    if on_grid.iter().filter(|&&g| g).count() != 2 {
        return None;
    }
    let (u, v) = match axis {
        0 => (p[1], p[2]),
        1 => (p[0], p[2]),
        _ => (p[0], p[1]),
    };
    Some(axis * 4 + u as usize + 2 * v as usize)
}

/// The cell meshed alone with capping: every piece of the surface closed by the caps on
/// the cube's faces. Asserts it is closed, manifold, oriented and clean, that each part
/// encloses positive volume within the capped cube, and that the Euler characteristic is that of
/// closed orientable parts (even, at most 2 per part: case 7.4 joins three corners through
/// three faces into a ring, a part with one handle).
#[track_caller]
fn assert_capped_cell_is_closed(f: &[f64; 8], config: usize) {
    let volume = f64_volume([2, 2, 2], f.to_vec());
    let mesh = extract(&volume, &ExtractOptions::new().iso(0.0).space(Space::Index)).unwrap();
    if config == 0 {
        assert!(mesh.triangles.is_empty(), "pattern 0 gave triangles");
        return;
    }
    let r = check::validate(&mesh);
    assert!(r.is_watertight(), "capped cell {f:?} (pattern {config:#010b}) is not watertight: {r:#?}");
    let chi = r.euler_characteristic;
    assert!(
        chi % 2 == 0 && chi <= 2 * r.components as i64,
        "capped cell {f:?} (pattern {config:#010b}): {r:#?}"
    );
    let enclosed = mcube::mesh::enclosed_volume(&mesh);
    // The caps lie 1/256 of an edge outside the cube (docs/mc33.md, "Capping").
    let most = (1.0f64 + 2.0 / 256.0).powi(3);
    assert!(enclosed > 0.0 && enclosed <= most + 1e-6, "capped cell {f:?} encloses {enclosed}");
}

fn mesh_cell(f: &[f64; 8]) -> Mesh {
    let volume = f64_volume([2, 2, 2], f.to_vec());
    extract(&volume, &ExtractOptions::new().iso(0.0).cap(false).space(Space::Index)).unwrap()
}

/// For every vertex, a representative of its connected piece of the mesh.
fn piece_of_vertex(mesh: &Mesh) -> Vec<usize> {
    let n = mesh.positions.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut v: usize) -> usize {
        while p[v] != v {
            v = p[v];
        }
        v
    }
    for t in &mesh.triangles {
        for k in 0..2 {
            let (a, b) = (find(&mut parent, t[k] as usize), find(&mut parent, t[k + 1] as usize));
            parent[a] = b;
        }
    }
    (0..n).map(|v| find(&mut parent, v)).collect()
}

/// The grouping of crossed edges into connected pieces of the mesh.
fn mesh_grouping(mesh: &Mesh) -> BTreeSet<BTreeSet<usize>> {
    let piece = piece_of_vertex(mesh);
    let mut groups: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    for (v, &p) in piece.iter().enumerate() {
        if let Some(e) = vertex_edge(mesh.positions[v]) {
            groups.entry(p).or_default().insert(e);
        }
    }
    groups.into_values().collect()
}

/// Each piece's area-weighted normal must point down the gradient (inside to outside).
fn assert_oriented_outward(f: &[f64; 8], mesh: &Mesh) {
    let piece = piece_of_vertex(mesh);
    let mut flux: BTreeMap<usize, f64> = BTreeMap::new();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let nrm = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let centre = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
        let g = gradient(f, centre);
        let gl = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt().max(1e-12);
        *flux.entry(piece[t[0] as usize]).or_default() +=
            (nrm[0] * g[0] + nrm[1] * g[1] + nrm[2] * g[2]) / gl;
    }
    for (piece, value) in flux {
        assert!(
            value < 0.0,
            "cell {f:?}: piece at vertex {piece} faces from outside to inside (flux {value})"
        );
    }
}

/// The sampled grouping when it is the same at two resolutions and with the iso moved
/// down and up by 0.5% of the largest value; `None` for a saddle too close to the iso.
fn stable_grouping(f: &[f64; 8]) -> Option<BTreeSet<BTreeSet<usize>>> {
    let eps = 5e-3 * f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let shifted = |d: f64| f.map(|v| v + d);
    let reference = sampled_grouping(&shifted(-eps), 25);
    for (d, n) in [(eps, 25), (-eps, 41), (eps, 41)] {
        if sampled_grouping(&shifted(d), n) != reference {
            return None;
        }
    }
    Some(reference)
}

/// Applies symmetry `k` of the cube (axis permutation k / 8, axis flips k % 8) and,
/// optionally, the complement (f -> -f), returning the image cell and the edge map.
fn transform(f: &[f64; 8], k: usize, complement: bool) -> ([f64; 8], [usize; 12]) {
    const PERMUTATIONS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let perm = PERMUTATIONS[k / 8];
    let flips = k % 8;
    let map_corner = |c: usize| {
        let o = corner_offset(c);
        let mut q = [0; 3];
        for a in 0..3 {
            q[perm[a]] = o[a] ^ ((flips >> a) & 1);
        }
        q[0] + 2 * q[1] + 4 * q[2]
    };
    let mut image = [0.0; 8];
    for c in 0..8 {
        image[map_corner(c)] = if complement { -f[c] } else { f[c] };
    }
    let edge_map = std::array::from_fn(|e| {
        let [a, b] = edge_corners(e).map(map_corner);
        (0..12)
            .find(|&g| {
                let [x, y] = edge_corners(g);
                (x == a && y == b) || (x == b && y == a)
            })
            .unwrap()
    });
    (image, edge_map)
}

fn random_cell(config: usize, rng: &mut Rng) -> [f64; 8] {
    std::array::from_fn(|c| {
        let magnitude = 10f64.powf(-1.5 * rng.unit());
        if (config >> c) & 1 == 1 {
            magnitude
        } else {
            -magnitude
        }
    })
}

/// Outcomes of every test for one cell: (face bits of ambiguous faces, interior bits).
fn outcomes(f: &[f64; 8]) -> (u8, u8) {
    let mut faces = 0;
    for face in 0..6 {
        let [a, b, c, d] = face_corners(face);
        let v = [f[a], f[b], f[c], f[d]];
        let ambiguous =
            (v[0] > 0.0) == (v[3] > 0.0) && (v[1] > 0.0) == (v[2] > 0.0) && (v[0] > 0.0) != (v[1] > 0.0);
        if ambiguous && face_joins_inside(v) {
            faces |= 1 << face;
        }
    }
    (faces, interior_bits(f, 0b1111))
}

#[test]
fn every_sign_pattern_matches_the_trilinear_topology() {
    let mut rng = Rng(2024);
    let mut skipped = 0;
    let mut checked = 0;
    // Per sign pattern: the face and interior outcomes seen among checked cells.
    let mut seen: BTreeMap<usize, BTreeSet<(u8, u8)>> = BTreeMap::new();
    let mut built: BTreeMap<(usize, u8, u8), bool> = BTreeMap::new();
    for config in 0..256 {
        let samples = if gen_tables::ambiguous_faces(config) != 0
            || [3, 5].contains(&config.count_ones())
            || config.count_ones() == 2
        {
            80
        } else {
            6
        };
        for _ in 0..samples {
            let f = random_cell(config, &mut rng);
            let Some(fine) = stable_grouping(&f) else {
                skipped += 1;
                continue;
            };
            let mesh = mesh_cell(&f);
            let got = mesh_grouping(&mesh);
            assert_eq!(got, fine, "cell {f:?} (pattern {config:#010b}, outcomes {:?}) groups crossed edges differently from the trilinear function (sampled at 81: {:?})", outcomes(&f), sampled_grouping(&f, 81));
            if !mesh.triangles.is_empty() {
                assert_oriented_outward(&f, &mesh);
            }
            let variant_faces = gen_tables::ambiguous_faces(config);
            let (faces, interior) = outcomes(&f);
            let mask = gen_tables::interior_mask(config, faces & variant_faces);
            let fell_back = *built
                .entry((config, faces, interior & mask))
                .or_insert_with(|| gen_tables::build_variant(config, faces, interior & mask).fell_back);
            assert!(
                !fell_back,
                "cell {f:?}: a trilinear cell produced contradictory interior outcomes {interior:#06b}"
            );
            seen.entry(config).or_default().insert((faces, interior & mask));
            assert_capped_cell_is_closed(&f, config);
            checked += 1;
            // The 47 other symmetries of the cube and the complement of each: the image of
            // the cell must give the image of the grouping. This reaches every sign
            // pattern of the class with the same subcase.
            if variant_faces != 0 || mask != 0 {
                for symmetry in 0..48 {
                    for complement in [false, true] {
                        let (image, edge_map) = transform(&f, symmetry, complement);
                        let want: BTreeSet<BTreeSet<usize>> =
                            fine.iter().map(|g| g.iter().map(|&e| edge_map[e]).collect()).collect();
                        assert_eq!(
                            mesh_grouping(&mesh_cell(&image)),
                            want,
                            "image {symmetry}/{complement} of cell {f:?}"
                        );
                        let image_config = (0..8).filter(|&c| image[c] > 0.0).fold(0, |m, c| m | (1 << c));
                        let (faces, interior) = outcomes(&image);
                        let mask = gen_tables::interior_mask(image_config, faces);
                        seen.entry(image_config).or_default().insert((faces, interior & mask));
                    }
                }
            }
        }
    }
    assert!(skipped * 10 < checked, "{skipped} cells skipped as unresolved, {checked} checked");
    // Both outcomes of every face test and of every relevant interior test occur.
    // Chernyaev's interior ambiguity exists in cases 4, 6, 7, 10, 12 and 13: 8 + 48 + 16 +
    // 6 + 24 + 2 = 104 sign patterns. Each must have shown both interior outcomes within
    // one face subcase, and no other pattern may show two.
    let both: Vec<usize> = (0..256usize)
        .filter(|c| {
            let outs = seen.get(c).cloned().unwrap_or_default();
            outs.iter().any(|&(f, i)| outs.iter().any(|&(g, j)| g == f && j != i))
        })
        .collect();
    assert_eq!(both.len(), 104, "patterns with both interior outcomes: {both:?}");
    for config in 0..256usize {
        let ambiguous = gen_tables::ambiguous_faces(config);
        let outcomes = seen.get(&config).cloned().unwrap_or_default();
        for face in 0..6 {
            if ambiguous & (1 << face) != 0 {
                for want in [0, 1 << face] {
                    assert!(
                        outcomes.iter().any(|(f, _)| f & (1 << face) == want),
                        "pattern {config:#010b}: face {face} outcome {want} never tested"
                    );
                }
            }
        }
    }
}

/// Chernyaev's case 4 (two corners on a body diagonal): both outcomes, exactly.
#[test]
fn case_4_tunnel_and_separate_corners() {
    let mut f = [-1.0; 8];
    f[0] = 4.0;
    f[7] = 4.0;
    let tunnel = mesh_cell(&f);
    assert_eq!(mesh_grouping(&tunnel).len(), 1, "strong corners join through a tunnel");
    f[0] = 0.5;
    f[7] = 0.5;
    assert_eq!(mesh_grouping(&mesh_cell(&f)).len(), 2, "weak corners stay apart");
}

/// Every triangle of every variant lies off the cell faces (no two cells overlap on a face).
#[test]
fn no_triangle_lies_in_a_cell_face() {
    let mut rng = Rng(5);
    for config in 1..255 {
        for _ in 0..20 {
            let f = random_cell(config, &mut rng);
            let mesh = mesh_cell(&f);
            for t in &mesh.triangles {
                let p = t.map(|i| mesh.positions[i as usize]);
                for axis in 0..3 {
                    for side in [0.0, 1.0] {
                        assert!(
                            !p.iter().all(|q| q[axis] == side),
                            "cell {f:?}: triangle {p:?} lies in a face"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn random_level_volumes_are_watertight() {
    let mut rng = Rng(7);
    for round in 0..400 {
        let dims = [2 + rng.below(5) as usize, 2 + rng.below(5) as usize, 2 + rng.below(5) as usize];
        let levels = 2 + rng.below(4);
        let values = (0..dims[0] * dims[1] * dims[2]).map(|_| rng.below(levels) as f64).collect();
        let volume = f64_volume(dims, values);
        let iso = rng.below(levels - 1) as f64 + if round % 2 == 0 { 0.0 } else { 0.5 };
        let mesh = extract_index(&volume, iso);
        let r = assert_watertight(&mesh);
        assert_eq!(r.euler_characteristic % 2, 0);
    }
}

/// No cell's surface crosses itself: random magnitudes of every sign pattern, each cell
/// meshed alone and checked with exact predicates. (With the table's placement of interior
/// vertices alone, about 0.6 % of the cells with a ring of three interior vertices fold;
/// `src/mc33/untangle.rs` moves them.)
#[test]
fn no_cell_surface_crosses_itself() {
    let mut rng = Rng(33);
    let (mut folded, mut cells) = (Vec::new(), 0);
    for config in 1..255 {
        for _ in 0..400 {
            let f = random_cell(config, &mut rng);
            cells += 1;
            let mesh = mesh_cell(&f);
            let found = mcube::mesh::self_intersections(&mesh.positions, &mesh.triangles, 1);
            if found.pairs > 0 {
                folded.push((f, found.first));
            }
        }
    }
    assert!(folded.is_empty(), "{} of {cells} cells fold: {folded:?}", folded.len());
}

/// Cells whose table placement folds (found by the sweep above with more samples): the
/// harmonic placement leaves them folded and only the search untangles them.
#[test]
fn cells_the_harmonic_placement_leaves_folded_are_untangled() {
    let cells = [
        [
            0.20969447556222084,
            -0.038622303545625375,
            -0.2054898815052642,
            0.13623148819747868,
            -0.08609133311264014,
            0.04460133236748094,
            -0.8608077098609281,
            -0.14636153026914797,
        ],
        [
            0.04910226723429584,
            -0.08502527803754174,
            0.9336443911190618,
            -0.1413874673291842,
            -0.20257383237358925,
            0.22436658894260572,
            0.2784404620267298,
            -0.4252005952622082,
        ],
        [
            0.48847079559274686,
            0.041315741781053926,
            0.07354479081066642,
            -0.0787335784066317,
            -0.03946491612948508,
            -0.1433848688118835,
            -0.15508040679350776,
            0.15652448073293632,
        ],
        [
            0.42923907505241965,
            -0.10986160626896652,
            -0.7466877141102923,
            0.1023157631265126,
            -0.6529662285494036,
            0.03496809530850918,
            0.9274947381928497,
            0.8358495078844237,
        ],
    ];
    for f in cells {
        let mesh = mesh_cell(&f);
        let found = mcube::mesh::self_intersections(&mesh.positions, &mesh.triangles, 1);
        assert_eq!(found.pairs, 0, "cell {f:?} folds: {:?}", found.first);
        let findings = check::validate(&mesh);
        assert!(findings.is_clean(), "cell {f:?}: {findings:?}");
        if let Some(fine) = stable_grouping(&f) {
            assert_eq!(mesh_grouping(&mesh), fine, "cell {f:?}");
        }
        assert_oriented_outward(&f, &mesh);
        for p in &mesh.positions {
            let on_faces = p.iter().filter(|&&c| c == 0.0 || c == 1.0).count();
            let inside = p.iter().all(|&c| (0.0..=1.0).contains(&c));
            assert!(inside && (on_faces == 2 || on_faces == 0), "cell {f:?}: vertex {p:?}");
        }
    }
}
