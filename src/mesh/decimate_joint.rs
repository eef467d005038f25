//! Joint decimation: the topology-safe edge collapse of `decimate/` on several parts at
//! once, every interface two parts share decimated once for both, so that touching parts
//! (the labels of one map) still meet exactly afterwards, face for face.
//!
//! Three steps, after numbering the parts' vertices together (`joined.rs`):
//! 0. The junction curves, where the interfaces meet a third surface, are thinned in every
//!    part at once (`decimate_curves.rs`), to the square root of the largest share of
//!    triangles any part keeps (a surface keeping a share s of its triangles keeps about
//!    sqrt(s) of its vertices along a line).
//! 1. Each interface, the triangles two parts share (the same three vertices, wound the
//!    opposite way), is decimated as an open mesh of its own, wound as the first part has
//!    it, in parallel over interfaces. Only the vertices whose every triangle, in every
//!    part, is in that interface may move; the rest (its border, which is where the two
//!    parts meet a third surface, and any vertex a part touches otherwise) never move.
//!    Such a vertex's neighbourhood is the same in both parts and in the interface, so a
//!    collapse the interface allows (link condition, valence, turning, budget) each part
//!    allows too. The interface's target is its share of the stricter part's target (the
//!    larger fraction of triangles kept), and its error budget is measured against the
//!    interface itself (nearer the input of both parts than the budget, since it is a part
//!    of each). Both parts take the result: the second reversed.
//! 2. Each part is then decimated on its own, in parallel over parts, with every vertex it
//!    shares held, to its own target and against its own input for the budget.
//!
//! A shared vertex keeps its bits throughout, or moves once in step 1 for both parts, so
//! every interface is the same triangles in both parts after. A part that shares nothing
//! comes out as `decimate` makes it alone. Each part's statistics add the collapses and
//! refusals of its interfaces to its own. The result does not depend on the thread count.
//!
//! Not done: the vertices where junction curves meet never move, nor do the curves'
//! remaining vertices, so where parts touch much the targets are not always met (the Slicer
//! segmentation at a quarter keeps 29 % of its triangles); nothing checks one part's
//! triangles against another part's surface away from the edges they share (step 0
//! refuses folds at those, `decimate_curves.rs`; steps 1 and 2 are not checked, and left
//! no vertex deeper than 0.001 mm inside another part on that segmentation, where step 0
//! without the check left 47, up to 0.72 mm deep); a face in three parts (not made by one
//! label map's closed meshes) is left as it is.

use super::decimate::{decimate_band, DecimateOptions, DecimateStats, Stop};
use super::decimate_curves::{thin_curves, Budget, Triangles};
use super::distance::SurfaceIndex;
use super::joined::{shared_faces, Joined, TooManyVertices};
use super::Mesh;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};

/// One part to decimate with the others: its mesh, how far, and the surface its error
/// budget is measured against (normally its input; unused without a budget).
pub struct JointPart<'a> {
    /// The part.
    pub mesh: &'a Mesh,
    /// How far to decimate it.
    pub options: DecimateOptions,
    /// Its budget's surface.
    pub surface: Option<&'a SurfaceIndex>,
}

/// What the parts share before and after joint decimation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SharedFaces {
    /// Interfaces: pairs of parts with a face in common.
    pub interfaces: usize,
    /// Triangles in two parts (each counted once), before.
    pub before: usize,
    /// The same, after.
    pub after: usize,
}

/// Marks a vertex that is in no interface, or in more than one, or in a triangle no other
/// part has.
const MIXED: u32 = u32::MAX - 1;
const UNSEEN: u32 = u32::MAX;

/// Triangles as vertex ids.
type Triangles3 = Vec<[u32; 3]>;

/// An interface's result: its triangles (joined ids, wound as its first part has them),
/// the vertices that moved with their new positions, and what it did.
struct Decimated {
    triangles: Vec<[u32; 3]>,
    moved: Vec<(u32, [f32; 3])>,
    stats: DecimateStats,
}

/// The share of a part's triangles its target keeps (0: as far as the limits allow).
fn kept_fraction(part: &JointPart<'_>) -> f64 {
    let n = part.mesh.triangles.len();
    if part.options.target_triangles == 0 || n == 0 {
        0.0
    } else {
        (part.options.target_triangles as f64 / n as f64).min(1.0)
    }
}

/// Decimates `faces` (joined ids) as an open mesh of its own; only vertices whose `home`
/// is `interface` may move.
fn decimate_interface(
    joined: &Joined,
    home: &[u32],
    interface: u32,
    faces: &[[u32; 3]],
    options: DecimateOptions,
) -> Decimated {
    let mut ids: Vec<u32> = faces.iter().flatten().copied().collect();
    ids.sort_unstable();
    ids.dedup();
    let local = |v: u32| ids.binary_search(&v).unwrap_or(0) as u32;
    let mesh = Mesh {
        positions: ids.iter().map(|&v| joined.positions[v as usize]).collect(),
        triangles: faces.iter().map(|t| t.map(local)).collect(),
    };
    let fixed: Vec<bool> = ids.iter().map(|&v| home[v as usize] != interface).collect();
    let index = options.max_error.map(|_| SurfaceIndex::new(&mesh));
    let band = decimate_band(&mesh, &options, index.as_ref(), &fixed);
    let moved = band
        .ids
        .iter()
        .zip(&band.mesh.positions)
        .filter(|(&i, q)| q.map(f32::to_bits) != mesh.positions[i as usize].map(f32::to_bits))
        .map(|(&i, &q)| (ids[i as usize], q))
        .collect();
    let triangles =
        band.mesh.triangles.iter().map(|t| t.map(|i| ids[band.ids[i as usize] as usize])).collect();
    Decimated { triangles, moved, stats: band.stats }
}

/// Decimates `parts` together: each part's result and statistics, and what they share.
///
/// # Errors
/// `TooManyVertices` when the parts hold 2^32 vertices or more together.
///
/// # Cost
/// `decimate`'s on every part and interface, plus a sort of every vertex's position and one
/// of the triangles whose vertices are all shared.
pub fn decimate_parts(
    parts: &[JointPart<'_>],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Vec<(Mesh, DecimateStats)>, SharedFaces), TooManyVertices> {
    let joined = {
        let meshes: Vec<&Mesh> = parts.iter().map(|p| p.mesh).collect();
        Joined::of(&meshes)?
    };
    // Each part's shared vertices' local ids.
    let locals: Vec<HashMap<u32, u32>> = (0..parts.len())
        .into_par_iter()
        .map(|k| {
            let ids = joined.ids(k);
            ids.iter()
                .enumerate()
                .filter(|(_, &v)| joined.shared[v as usize])
                .map(|(i, &v)| (v, i as u32))
                .collect()
        })
        .collect();
    // Step 0: the junction curves, thinned as far as the surfaces will be (a surface
    // keeping a share s of its triangles keeps about sqrt(s) of its vertices along a line).
    let original: Vec<Vec<[u32; 3]>> =
        parts.par_iter().enumerate().map(|(k, p)| joined.triangles(k, p.mesh)).collect();
    let before = shared_faces(&joined, &original).0.len();
    let keep = parts.iter().map(kept_fraction).fold(0.0, f64::max).sqrt();
    let budgets: Vec<Budget<'_>> =
        parts.iter().map(|p| p.options.max_error.and_then(|e| p.surface.map(|s| (s, e)))).collect();
    let mut thinned = Triangles {
        alive: original.iter().map(|t| vec![true; t.len()]).collect(),
        of_part: original.clone(),
    };
    let curve_stats = thin_curves(&joined, &mut thinned, keep, &budgets);
    // The triangles left, in joined ids and in each part's own: a vertex changed only where
    // a curve vertex merged into another, both shared.
    let (triangles, own): (Vec<Triangles3>, Vec<Triangles3>) = (0..parts.len())
        .into_par_iter()
        .map(|k| {
            let n = joined.ids(k).len();
            let valid = parts[k].mesh.triangles.iter().filter(|t| t.iter().all(|&i| (i as usize) < n));
            let mut joint = Vec::new();
            let mut local = Vec::new();
            for (((t, was), now), &alive) in
                valid.zip(&original[k]).zip(&thinned.of_part[k]).zip(&thinned.alive[k])
            {
                if alive {
                    joint.push(*now);
                    local.push([0, 1, 2].map(|c| if now[c] == was[c] { t[c] } else { locals[k][&now[c]] }));
                }
            }
            (joint, local)
        })
        .unzip();
    drop((original, thinned));
    let (faces, _) = shared_faces(&joined, &triangles);
    // The interfaces, in the order of their parts; each triangle's interface.
    let mut interfaces: BTreeMap<(u32, u32), u32> = BTreeMap::new();
    for f in &faces {
        let next = interfaces.len() as u32;
        interfaces.entry((f.a, f.b)).or_insert(next);
    }
    let mut order: Vec<((u32, u32), u32)> = interfaces.iter().map(|(&k, &v)| (k, v)).collect();
    order.sort_unstable_by_key(|&(_, id)| id);
    let mut tag: Vec<Vec<u32>> = triangles.iter().map(|t| vec![UNSEEN; t.len()]).collect();
    let mut members: Vec<Vec<[u32; 3]>> = vec![Vec::new(); interfaces.len()];
    for f in &faces {
        let id = interfaces[&(f.a, f.b)];
        tag[f.a as usize][f.in_a as usize] = id;
        tag[f.b as usize][f.in_b as usize] = id;
        members[id as usize].push(triangles[f.a as usize][f.in_a as usize]);
    }
    // Each vertex's interface when all its triangles, in every part, are in that one.
    let mut home = vec![UNSEEN; joined.positions.len()];
    for (tris, tags) in triangles.iter().zip(&tag) {
        for (t, &id) in tris.iter().zip(tags) {
            let id = if id == UNSEEN { MIXED } else { id };
            for &v in t {
                let h = &mut home[v as usize];
                *h = if *h == UNSEEN || *h == id { id } else { MIXED };
            }
        }
    }
    let steps = interfaces.len() + parts.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let tick = || progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, steps);
    let decimated: Vec<Decimated> = order
        .par_iter()
        .map(|&((a, b), id)| {
            let (pa, pb) = (&parts[a as usize], &parts[b as usize]);
            let keep = kept_fraction(pa).max(kept_fraction(pb));
            let n = members[id as usize].len();
            let target = if keep > 0.0 { (keep * n as f64).ceil() as usize } else { 0 };
            let max_error = match (pa.options.max_error, pb.options.max_error) {
                (Some(x), Some(y)) => Some(x.min(y)),
                (x, y) => x.or(y),
            };
            let keep_apart = pa.options.keep_apart || pb.options.keep_apart;
            let options = DecimateOptions { target_triangles: target, max_error, keep_apart };
            let result = decimate_interface(&joined, &home, id, &members[id as usize], options);
            tick();
            result
        })
        .collect();
    drop(members);
    let after: usize = decimated.iter().map(|d| d.triangles.len()).sum();
    let shared = SharedFaces { interfaces: interfaces.len(), before, after };
    drop(faces);
    // Interface results by part: (interface, whether this part is its second).
    let mut of_part: Vec<Vec<(usize, bool)>> = vec![Vec::new(); parts.len()];
    for &((a, b), id) in &order {
        of_part[a as usize].push((id as usize, false));
        of_part[b as usize].push((id as usize, true));
    }
    let results = parts
        .par_iter()
        .enumerate()
        .map(|(k, part)| {
            let ids = joined.ids(k);
            let local = &locals[k];
            let mut positions = part.mesh.positions.clone();
            let mut tris: Vec<[u32; 3]> =
                own[k].iter().zip(&tag[k]).filter(|(_, &id)| id == UNSEEN).map(|(t, _)| *t).collect();
            let curves = curve_stats[k];
            let mut stats = DecimateStats {
                collapses: curves.collapses,
                refused_topology: curves.refused_topology,
                refused_flip: curves.refused_flip,
                refused_error: curves.refused_error,
                refused_crossing: curves.refused_crossing,
                locked_vertices: 0,
                stop: Stop::NoCollapse,
            };
            for &(id, second) in &of_part[k] {
                let d = &decimated[id];
                for &(v, q) in &d.moved {
                    positions[local[&v] as usize] = q;
                }
                tris.extend(d.triangles.iter().map(|t| {
                    let t = t.map(|v| local[&v]);
                    if second {
                        [t[0], t[2], t[1]]
                    } else {
                        t
                    }
                }));
                stats.collapses += d.stats.collapses;
                stats.refused_topology += d.stats.refused_topology;
                stats.refused_flip += d.stats.refused_flip;
                stats.refused_error += d.stats.refused_error;
            }
            // Only the vertices still used, in their order; the shared ones held.
            let mut used = vec![false; positions.len()];
            for t in &tris {
                for &i in t {
                    used[i as usize] = true;
                }
            }
            let fixed: Vec<bool> =
                (0..positions.len()).filter(|&i| used[i]).map(|i| joined.shared[ids[i] as usize]).collect();
            let mesh = Mesh::with_used_vertices(&positions, tris);
            let band = decimate_band(&mesh, &part.options, part.surface, &fixed);
            stats.collapses += band.stats.collapses;
            stats.refused_topology += band.stats.refused_topology;
            stats.refused_flip += band.stats.refused_flip;
            stats.refused_error += band.stats.refused_error;
            stats.locked_vertices = band.stats.locked_vertices;
            stats.stop = if band.mesh.triangles.len() <= part.options.target_triangles {
                Stop::Target
            } else {
                Stop::NoCollapse
            };
            tick();
            (band.mesh, stats)
        })
        .collect();
    Ok((results, shared))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{check, decimate};

    /// A closed box `[lo, hi)` of unit squares, two triangles each, outward.
    fn box_mesh(lo: [i32; 3], hi: [i32; 3]) -> Mesh {
        crate::mesh::smooth_joint::tests::box_mesh(lo, hi)
    }

    fn options(target: usize) -> DecimateOptions {
        DecimateOptions { target_triangles: target, max_error: None, keep_apart: false }
    }

    #[test]
    fn a_lone_part_is_decimated_as_alone() {
        let a = box_mesh([0; 3], [6, 6, 6]);
        let b = box_mesh([10, 0, 0], [14, 5, 5]);
        let parts = [
            JointPart { mesh: &a, options: options(40), surface: None },
            JointPart { mesh: &b, options: options(30), surface: None },
        ];
        let (out, shared) = decimate_parts(&parts, &|_, _| {}).unwrap();
        assert_eq!(shared, SharedFaces::default());
        assert_eq!(out[0], decimate(&a, &options(40), None));
        assert_eq!(out[1], decimate(&b, &options(30), None));
    }

    #[test]
    fn touching_boxes_decimate_their_shared_face_once() {
        let meshes =
            [box_mesh([0; 3], [6, 6, 6]), box_mesh([6, 0, 0], [12, 6, 6]), box_mesh([0, 0, 6], [12, 6, 9])];
        let parts: Vec<JointPart<'_>> = meshes
            .iter()
            .map(|m| JointPart { mesh: m, options: options(m.triangles.len() / 5), surface: None })
            .collect();
        let (out, shared) = decimate_parts(&parts, &|_, _| {}).unwrap();
        // a|b (6 x 6 squares), a|c and b|c (6 x 6 each).
        assert_eq!(shared.interfaces, 3);
        assert_eq!(shared.before, 3 * 72);
        assert!(shared.after < shared.before / 2, "{shared:?}");
        for ((mesh, stats), input) in out.iter().zip(&meshes) {
            let findings = check::validate(mesh);
            assert!(findings.is_watertight(), "{findings:?}");
            assert!(mesh.triangles.len() < input.triangles.len() / 2, "{stats:?}");
            let (area, volume) = crate::mesh::area_and_volume(mesh);
            let (area0, volume0) = crate::mesh::area_and_volume(input);
            assert!((volume - volume0).abs() < 1e-3 && (area - area0).abs() < 1e-3);
        }
        // The faces of a that lie on b (x = 6) are b's faces there, reversed, vertex for vertex.
        let on = |m: &Mesh, axis: usize, level: f32| -> Vec<[[u32; 3]; 3]> {
            let mut faces: Vec<[[u32; 3]; 3]> = m
                .triangles
                .iter()
                .filter(|t| t.iter().all(|&i| m.positions[i as usize][axis] == level))
                .map(|t| {
                    let mut f = t.map(|i| m.positions[i as usize].map(f32::to_bits));
                    f.sort_unstable();
                    f
                })
                .collect();
            faces.sort_unstable();
            faces
        };
        assert_eq!(on(&out[0].0, 0, 6.0), on(&out[1].0, 0, 6.0));
        let top = |m: &Mesh| on(m, 2, 6.0);
        let mut ab = [top(&out[0].0), top(&out[1].0)].concat();
        ab.sort_unstable();
        assert_eq!(ab, top(&out[2].0));
    }
}
