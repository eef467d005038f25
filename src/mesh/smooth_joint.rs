//! Joint smoothing: Taubin's lambda|mu filter (`smooth.rs`) on several parts at once, every
//! vertex the parts share moved once for all of them, so that touching parts (the labels of
//! one map) still meet exactly afterwards: neither a gap nor an overlap opens between them.
//!
//! The parts' vertices are numbered together (`joined.rs`) and filtered as one mesh of all
//! their triangles. A vertex of one part moves with that part's neighbours, exactly as
//! `smooth` would move it. A shared vertex inside an interface (its distinct triangles, each
//! shared one counted once, form one closed fan) moves with all its neighbours, the same
//! for every part. Every other shared vertex stays where it is: those on a junction curve,
//! where three surfaces or more meet (two labels and the outside, or three labels), where
//! curves meet, and where parts touch at a point. Smoothing the curves too, along
//! themselves (as VTK's windowed-sinc filter treats its feature edges, and 3D Slicer's joint
//! smoothing with it), was tried and measured: on the Slicer segmentation at `--smooth 20`
//! it moved vertices up to 11 mm (6.7 mm for labels smoothed one by one, 5.7 mm with the
//! curves held) and made ten times the flipped triangles for the pull-back to repair (the
//! reports' `max_moved` and `flips_repaired` of `mcube Segmentation.seg.nrrd --labels
//! --smooth 20 --report r.json`, with a build that smoothed the curves).
//!
//! The pull-back that keeps triangles from flipping or degenerating and vertices apart
//! (`smooth_pull::pull_back`) runs on all the triangles together: a shared vertex pulled back
//! is pulled back in every part. Every part's counts (flips, degenerate triangles, held and
//! clamped vertices, largest move) are its own. Connectivity never changes; positions are
//! written back into each part, so a shared vertex has the same bits in all of them. A
//! part that shares nothing comes out as `smooth` makes it alone, bit for bit. The result
//! does not depend on the thread count.
//!
//! Not done: the junction curves keep the staircase of the voxels (they are where the
//! parts meet the outside side by side), and parts that cross without sharing vertices
//! are not looked for.

use super::adjacency::Adjacency;
use super::joined::{shared_rings, Joined, TooManyVertices};
use super::smooth::{filter, moved_distance, SmoothOptions, SmoothStats};
use super::smooth_pull::{filter_damage, pull_back, Scope};
use super::{check, Mesh};
use rayon::prelude::*;

/// What touching parts share, and how joint smoothing moved it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sharing {
    /// Vertices in two parts or more (each counted once).
    pub shared_vertices: usize,
    /// Of those, the ones on a junction curve (held where they are).
    pub curve_vertices: usize,
    /// Of those, the others held where they are: where curves meet, or parts touch at a
    /// point.
    pub fixed_vertices: usize,
}

/// Smooths `parts` together, in place: each part's statistics and what they share.
///
/// # Errors
/// `TooManyVertices` when the parts hold 2^32 vertices or more together (nothing changed).
///
/// # Cost
/// `smooth`'s on all the parts as one mesh, plus a sort of every vertex's position and
/// one of the shared vertices' triangles.
pub fn smooth_parts(
    parts: &mut [Mesh],
    options: &SmoothOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Vec<SmoothStats>, Sharing), TooManyVertices> {
    if options.iterations == 0 || parts.iter().all(|p| p.positions.is_empty()) {
        return Ok((vec![SmoothStats::default(); parts.len()], Sharing::default()));
    }
    let mut joined = {
        let refs: Vec<&Mesh> = parts.iter().collect();
        Joined::of(&refs)?
    };
    let mut triangles = Vec::new();
    let mut ranges = Vec::with_capacity(parts.len());
    for (k, part) in parts.iter().enumerate() {
        let start = triangles.len();
        triangles.extend(joined.triangles(k, part));
        ranges.push(start..triangles.len());
    }
    let (rings, curve_vertices, fixed_vertices) = shared_rings(&joined, &triangles);
    let sharing = Sharing { shared_vertices: joined.shared_count(), curve_vertices, fixed_vertices };
    // Every shared vertex off an interface's inside stays where it is.
    let rings: Vec<(u32, Vec<u32>)> = rings.into_iter().map(|(v, _)| (v, Vec::new())).collect();
    // The joined positions become the filter's origin (the ids are all that is used after).
    let all = Mesh { positions: std::mem::take(&mut joined.positions), triangles };
    let adjacency = Adjacency::of(&all).with_rings(&rings);
    drop(rings);
    let Mesh { positions: origin, triangles } = all;
    let mut p = origin.clone();
    let mut next = origin.clone();
    filter(&adjacency, &origin, &mut p, &mut next, options, progress);
    drop((next, adjacency));
    let moved = |v: u32| p[v as usize].map(f32::to_bits) != origin[v as usize].map(f32::to_bits);
    // What the filter made in each part, before the pull-back: its flipped and zero-area
    // triangles, and its own vertices at one place (one per extra copy).
    let damage: Vec<(usize, usize, usize)> = ranges
        .par_iter()
        .enumerate()
        .map(|(k, range)| {
            let (flips, zero) = filter_damage(&triangles[range.clone()], &origin, &p, &|_| true);
            let ids = joined.ids(k);
            let own: Vec<[f32; 3]> = ids.iter().map(|&v| p[v as usize]).collect();
            let same = check::coincident(&own);
            let coincident: usize = same
                .chunk_by(|a, b| a.0 == b.0)
                .filter(|g| g.iter().any(|&(_, i)| moved(ids[i as usize])))
                .map(|g| g.len() - 1)
                .sum();
            (flips, zero, coincident)
        })
        .collect();
    let mut pulls = vec![0u8; origin.len()];
    let repairs = pull_back(&triangles, &origin, &mut p, &mut pulls, Scope::default(), &|_| true);
    debug_assert_eq!(repairs.stuck, 0, "every vertex that moved may move back");
    // Crossings are looked for among all the parts' triangles at once: a part smoothed into
    // another is pulled back too.
    let crossings = if options.keep_apart {
        super::smooth_apart::keep_apart(&triangles, &origin, &mut p, &mut pulls)
    } else {
        Vec::new()
    };
    let limit = options.max_displacement.map_or(f64::INFINITY, |d| d * (1.0 - 1e-5));
    let stats = parts
        .par_iter_mut()
        .zip(damage)
        .enumerate()
        .map(|(k, (part, (flips, zero, coincident)))| {
            let ids = joined.ids(k);
            let range = &ranges[k];
            let crossings_repaired =
                crossings.iter().filter(|pair| pair.iter().any(|&t| range.contains(&(t as usize)))).count();
            let (mut max_moved, mut clamped, mut held) = (0.0f64, 0, 0);
            for (q, &v) in part.positions.iter_mut().zip(ids) {
                let m = moved_distance(p[v as usize], origin[v as usize]);
                max_moved = max_moved.max(m);
                clamped += usize::from(m >= limit);
                held += usize::from(pulls[v as usize] > 0);
                *q = p[v as usize];
            }
            SmoothStats {
                iterations: options.iterations,
                flips_repaired: flips,
                degenerate_repaired: zero + coincident,
                held_vertices: held,
                clamped_vertices: clamped,
                crossings_repaired,
                max_moved,
            }
        })
        .collect();
    Ok((stats, sharing))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mesh::smooth;

    /// A closed box of unit cubes `[x0, x1) x [y0, y1) x [z0, z1)` as a surface with a vertex
    /// at every integer point of its faces.
    pub(crate) fn box_mesh(lo: [i32; 3], hi: [i32; 3]) -> Mesh {
        let mut positions = Vec::new();
        let mut index = std::collections::HashMap::new();
        let mut id = |p: [i32; 3], positions: &mut Vec<[f32; 3]>| -> u32 {
            *index.entry(p).or_insert_with(|| {
                positions.push(p.map(|c| c as f32));
                positions.len() as u32 - 1
            })
        };
        let mut triangles = Vec::new();
        for axis in 0..3 {
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            for (side, level) in [(false, lo[axis]), (true, hi[axis])] {
                for a in lo[u]..hi[u] {
                    for b in lo[w]..hi[w] {
                        let corner = |da: i32, db: i32| {
                            let mut p = [0; 3];
                            p[axis] = level;
                            p[u] = a + da;
                            p[w] = b + db;
                            p
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                            .map(|c| id(c, &mut positions));
                        // Outward: +axis on the high side, u x w = axis.
                        if side {
                            triangles.push([q[0], q[1], q[2]]);
                            triangles.push([q[0], q[2], q[3]]);
                        } else {
                            triangles.push([q[0], q[2], q[1]]);
                            triangles.push([q[0], q[3], q[2]]);
                        }
                    }
                }
            }
        }
        Mesh { positions, triangles }
    }

    #[test]
    fn a_lone_part_is_smoothed_as_alone() {
        let a = box_mesh([0; 3], [4, 5, 6]);
        let b = box_mesh([10, 0, 0], [13, 3, 3]);
        let options = SmoothOptions::taubin(10, 0.1);
        let mut parts = vec![a.clone(), b.clone()];
        let (stats, sharing) = smooth_parts(&mut parts, &options, &|_, _| {}).unwrap();
        assert_eq!(sharing, Sharing::default());
        let (mut a1, mut b1) = (a, b);
        let sa = smooth(&mut a1, &options);
        let sb = smooth(&mut b1, &options);
        assert_eq!(parts, [a1, b1]);
        assert_eq!(stats, [sa, sb]);
    }

    #[test]
    fn touching_boxes_keep_their_shared_face_exactly() {
        // a: x 0..4, b: x 4..8 (the face x = 4 shared), c: on top of both, z 4..6.
        let a = box_mesh([0, 0, 0], [4, 4, 4]);
        let b = box_mesh([4, 0, 0], [8, 4, 4]);
        let c = box_mesh([0, 0, 4], [8, 4, 6]);
        let mut parts = vec![a, b, c];
        let options = SmoothOptions::taubin(20, 0.1);
        let (_, sharing) = smooth_parts(&mut parts, &options, &|_, _| {}).unwrap();
        // The face a|b has 5 x 5 vertices, c's bottom 9 x 5 (on a and b), a line of 5 in both.
        assert_eq!(sharing.shared_vertices, 25 + 45 - 5);
        // Every vertex the parts shared before is at the same bits in each after.
        let before =
            [box_mesh([0, 0, 0], [4, 4, 4]), box_mesh([4, 0, 0], [8, 4, 4]), box_mesh([0, 0, 4], [8, 4, 6])];
        let mut at: std::collections::HashMap<[u32; 3], [u32; 3]> = Default::default();
        let mut matched = 0;
        for (old, new) in before.iter().zip(&parts) {
            for (p, q) in old.positions.iter().zip(&new.positions) {
                let (k, v) = (p.map(f32::to_bits), q.map(f32::to_bits));
                if let Some(w) = at.insert(k, v) {
                    assert_eq!(w, v, "the vertex at {p:?}");
                    matched += 1;
                }
            }
        }
        assert!(matched >= 60, "{matched}");
        // Each part stays closed and clean, and something moved.
        for (old, new) in before.iter().zip(&parts) {
            assert!(check::validate(new).is_watertight());
            assert_ne!(old.positions, new.positions);
        }
    }
}
