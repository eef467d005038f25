//! Parts that touch: the vertices and faces several meshes share, found by position.
//!
//! The meshes of the labels of one map (`mc33::extract_label`) meet exactly: a vertex on a
//! grid edge between two labels has the same f32 position in both meshes, and a triangle of
//! their interface is in both, wound the opposite way. `Joined` numbers the vertices of all
//! the parts together: vertices of different parts at the same position (the same bits) are
//! one joined vertex, shared; two of one part stay two (a defect the checker reports, not a
//! contact). Joined ids go part by part, each part's vertices in their order, so a part that
//! shares nothing keeps its order (its ids are its own plus an offset) and the joint stages
//! do to it exactly what the single-mesh stages do. `shared_faces` finds the shared
//! triangles (the same three joined vertices in two parts), and `shared_rings` where each
//! shared vertex is: inside an interface, on a junction curve (where three surfaces or more
//! meet along an edge; the classification VTK's windowed-sinc filter documents for its
//! feature edges), or elsewhere. `smooth_joint.rs`, `decimate_curves.rs` and
//! `decimate_joint.rs` use them to move every shared vertex once, for all its parts.
//!
//! It does not look for parts that cross each other without sharing vertices (that is a
//! self-intersection test), and it merges any vertices that coincide, whether or not their
//! parts share a face there.

use super::Mesh;
use rayon::prelude::*;

/// The parts' vertices numbered together, shared ones once.
pub(crate) struct Joined {
    /// The joined vertices' positions.
    pub(crate) positions: Vec<[f32; 3]>,
    /// Where each part's vertices start in `ids`.
    offsets: Vec<usize>,
    /// The joined id of every vertex of every part, part after part.
    ids: Vec<u32>,
    /// Whether each joined vertex is in two parts or more.
    pub(crate) shared: Vec<bool>,
}

/// More vertices than 32-bit ids can number, all parts together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyVertices(pub u64);

impl Joined {
    /// The joined vertices of `parts`.
    ///
    /// # Errors
    /// `TooManyVertices` when the parts hold 2^32 vertices or more together.
    ///
    /// # Cost
    /// One parallel sort of every vertex's position bits (20 bytes per vertex), then a pass.
    pub(crate) fn of(parts: &[&Mesh]) -> Result<Joined, TooManyVertices> {
        let mut offsets = Vec::with_capacity(parts.len() + 1);
        let mut total = 0usize;
        for p in parts {
            offsets.push(total);
            total += p.positions.len();
        }
        offsets.push(total);
        if total as u64 >= u64::from(u32::MAX) {
            return Err(TooManyVertices(total as u64));
        }
        // Every vertex with its bits and its place in the parts' order: equal positions
        // end side by side, each run in that order.
        let mut all: Vec<([u32; 3], u32)> = parts
            .par_iter()
            .enumerate()
            .flat_map_iter(|(k, p)| {
                let base = offsets[k] as u32;
                p.positions.iter().enumerate().map(move |(i, q)| (q.map(f32::to_bits), base + i as u32))
            })
            .collect();
        all.par_sort_unstable();
        let part_of = |g: u32| offsets.partition_point(|&o| o <= g as usize) - 1;
        // The earlier vertex each one joins (itself when none): the first of its run, for
        // the first vertex of every other part in the run.
        let mut joins: Vec<u32> = (0..total as u32).collect();
        for run in all.chunk_by(|a, b| a.0 == b.0).filter(|r| r.len() > 1) {
            let first = run[0].1;
            let mut last_part = part_of(first);
            for &(_, g) in &run[1..] {
                let part = part_of(g);
                if part != last_part {
                    joins[g as usize] = first;
                    last_part = part;
                }
            }
        }
        drop(all);
        let mut ids = vec![0u32; total];
        let mut positions = Vec::with_capacity(total);
        let mut shared = Vec::with_capacity(total);
        let mut at = parts.iter().flat_map(|p| p.positions.iter());
        for g in 0..total {
            let p = at.next().copied().unwrap_or_default();
            let j = joins[g] as usize;
            if j == g {
                ids[g] = positions.len() as u32;
                positions.push(p);
                shared.push(false);
            } else {
                ids[g] = ids[j];
                shared[ids[j] as usize] = true;
            }
        }
        Ok(Joined { positions, offsets, ids, shared })
    }

    /// The joined ids of part `k`'s vertices.
    pub(crate) fn ids(&self, k: usize) -> &[u32] {
        &self.ids[self.offsets[k]..self.offsets[k + 1]]
    }

    /// Part `k`'s triangles (of `mesh`, that part) in joined ids, those with an index out of
    /// range left out.
    pub(crate) fn triangles(&self, k: usize, mesh: &Mesh) -> Vec<[u32; 3]> {
        let ids = self.ids(k);
        mesh.triangles
            .iter()
            .filter(|t| t.iter().all(|&i| (i as usize) < ids.len()))
            .map(|t| t.map(|i| ids[i as usize]))
            .collect()
    }

    /// How many joined vertices are shared.
    pub(crate) fn shared_count(&self) -> usize {
        self.shared.iter().filter(|&&s| s).count()
    }
}

/// A triangle's vertices sorted: the same face in either winding.
#[inline]
pub(crate) fn face_key(t: &[u32; 3]) -> [u32; 3] {
    let mut k = *t;
    k.sort_unstable();
    k
}

/// A face in two parts: the parts (`a < b`) and the triangle's index in each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct SharedFace {
    pub(crate) a: u32,
    pub(crate) b: u32,
    pub(crate) in_a: u32,
    pub(crate) in_b: u32,
}

/// The faces of `triangles` (each part's, in joined ids) that are in two parts, in the
/// order of the first part's triangles; and how many faces are in three parts or more
/// (never in meshes of one label map whose parts are closed: two labels' regions do not
/// overlap), which are left out.
///
/// Only triangles whose three vertices are shared can be.
pub(crate) fn shared_faces(joined: &Joined, triangles: &[Vec<[u32; 3]>]) -> (Vec<SharedFace>, usize) {
    let shared = &joined.shared;
    let mut candidates: Vec<([u32; 3], u32, u32)> = triangles
        .par_iter()
        .enumerate()
        .flat_map_iter(|(k, tris)| {
            tris.iter()
                .enumerate()
                .filter(|(_, t)| t.iter().all(|&v| shared[v as usize]))
                .map(move |(i, t)| (face_key(t), k as u32, i as u32))
        })
        .collect();
    candidates.par_sort_unstable();
    let mut faces = Vec::new();
    let mut more = 0;
    for run in candidates.chunk_by(|x, y| x.0 == y.0) {
        let mut parts: Vec<u32> = run.iter().map(|r| r.1).collect();
        parts.dedup();
        match parts.len() {
            1 => {}
            2 if run.len() == 2 => {
                faces.push(SharedFace { a: run[0].1, b: run[1].1, in_a: run[0].2, in_b: run[1].2 })
            }
            _ => more += 1,
        }
    }
    faces.sort_unstable_by_key(|f| (f.a, f.in_a));
    (faces, more)
}

/// Where a shared vertex `v` is, from its distinct triangles `faces` (each shared one
/// once): `None` inside an interface (they form one closed fan); else its two neighbours
/// along the junction curve it is on (an edge of three distinct triangles or more, or of
/// one, is on a curve), when it has exactly two such edges; else none (where curves meet
/// or end, or where parts touch at a point).
pub(crate) fn ring_of(v: u32, faces: &[[u32; 3]]) -> Option<Vec<u32>> {
    let mut edges: Vec<[u32; 2]> = Vec::with_capacity(faces.len());
    for f in faces {
        if f[0] == f[1] || f[1] == f[2] {
            return Some(Vec::new());
        }
        let mut others = f.iter().copied().filter(|&w| w != v);
        let (Some(x), Some(y)) = (others.next(), others.next()) else { return Some(Vec::new()) };
        edges.push([x, y]);
    }
    // How many distinct triangles each edge (v, w) has.
    let mut count: Vec<(u32, u32)> = Vec::with_capacity(edges.len() + 2);
    for &w in edges.iter().flatten() {
        match count.iter_mut().find(|(u, _)| *u == w) {
            Some(c) => c.1 += 1,
            None => count.push((w, 1)),
        }
    }
    let mut curve: Vec<u32> = count.iter().filter(|c| c.1 != 2).map(|c| c.0).collect();
    curve.sort_unstable();
    match curve.len() {
        0 if one_cycle(&edges) => None,
        2 => Some(curve),
        _ => Some(Vec::new()),
    }
}

/// Whether `edges` (each neighbour in exactly two) form a single cycle.
fn one_cycle(edges: &[[u32; 2]]) -> bool {
    let Some(&[start, mut at]) = edges.first() else { return false };
    let mut came = 0;
    let mut walked = 1;
    while at != start {
        let Some(next) = (0..edges.len()).find(|&e| e != came && edges[e].contains(&at)) else {
            return false;
        };
        at = if edges[next][0] == at { edges[next][1] } else { edges[next][0] };
        came = next;
        walked += 1;
        if walked > edges.len() {
            return false;
        }
    }
    walked == edges.len()
}

/// Every shared vertex not inside an interface (sorted): its two neighbours along its
/// junction curve, or none; and how many are on curves and how many are not.
pub(crate) fn shared_rings(joined: &Joined, triangles: &[[u32; 3]]) -> (Vec<(u32, Vec<u32>)>, usize, usize) {
    let shared = &joined.shared;
    let mut around: Vec<(u32, [u32; 3])> = triangles
        .par_iter()
        .flat_map_iter(|t| {
            let key = face_key(t);
            t.iter().copied().filter(|&v| shared[v as usize]).map(move |v| (v, key))
        })
        .collect();
    around.par_sort_unstable();
    around.dedup();
    let rings: Vec<(u32, Vec<u32>)> = around
        .par_chunk_by(|a, b| a.0 == b.0)
        .filter_map(|run| {
            let faces: Vec<[u32; 3]> = run.iter().map(|r| r.1).collect();
            ring_of(run[0].0, &faces).map(|ring| (run[0].0, ring))
        })
        .collect();
    let curve = rings.iter().filter(|r| !r.1.is_empty()).count();
    let fixed = rings.len() - curve;
    (rings, curve, fixed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two unit squares side by side (sharing the edge x = 1) and one far away.
    fn squares() -> [Mesh; 3] {
        let square = |x: f32| Mesh {
            positions: vec![[x, 0.0, 0.0], [x + 1.0, 0.0, 0.0], [x + 1.0, 1.0, 0.0], [x, 1.0, 0.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        [square(0.0), square(1.0), square(5.0)]
    }

    #[test]
    fn shared_vertices_are_joined_once_and_a_lone_part_keeps_its_order() {
        let [a, b, c] = squares();
        let joined = Joined::of(&[&a, &b, &c]).unwrap();
        assert_eq!(joined.positions.len(), 10);
        assert_eq!(joined.ids(0), &[0, 1, 2, 3]);
        // b's left edge is a's right edge.
        assert_eq!(joined.ids(1), &[1, 4, 5, 2]);
        assert_eq!(joined.ids(2), &[6, 7, 8, 9]);
        assert_eq!(joined.shared_count(), 2);
        assert!(joined.shared[1] && joined.shared[2] && !joined.shared[0]);
        for k in 0..3 {
            let mesh = [&a, &b, &c][k];
            for (i, &j) in joined.ids(k).iter().enumerate() {
                assert_eq!(joined.positions[j as usize], mesh.positions[i]);
            }
        }
    }

    #[test]
    fn two_vertices_of_one_part_at_one_place_stay_two() {
        let mut a = squares()[0].clone();
        a.positions.push([1.0, 0.0, 0.0]);
        let b = squares()[1].clone();
        let joined = Joined::of(&[&a, &b]).unwrap();
        assert_eq!(joined.ids(0), &[0, 1, 2, 3, 4]);
        // b's vertex joins the first of them.
        assert_eq!(joined.ids(1)[0], 1);
    }

    #[test]
    fn a_face_in_two_parts_is_shared_whatever_its_winding() {
        let a = Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            triangles: vec![[0, 2, 1], [0, 1, 3]],
        };
        let b = Mesh {
            positions: vec![[0.0, 1.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
            triangles: vec![[1, 0, 3], [1, 2, 0]],
        };
        let joined = Joined::of(&[&a, &b]).unwrap();
        let tris = vec![joined.triangles(0, &a), joined.triangles(1, &b)];
        let (faces, more) = shared_faces(&joined, &tris);
        assert_eq!(faces, [SharedFace { a: 0, b: 1, in_a: 0, in_b: 1 }]);
        assert_eq!(more, 0);
    }

    #[test]
    fn shared_vertices_are_classified_by_their_triangles() {
        // Inside a fan of four: keeps all.
        let fan = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]];
        assert_eq!(ring_of(0, &fan), None);
        // An edge of three triangles (0, 1) and one of one (0, 3): along the curve 1 .. 3.
        let curve = [[0, 1, 2], [0, 2, 3], [0, 1, 4], [0, 4, 5], [0, 5, 1]];
        assert_eq!(ring_of(0, &curve), Some(vec![1, 3]));
        // Two fans at one point: stays.
        let two = [[0, 1, 2], [0, 2, 3], [0, 3, 1], [0, 5, 6], [0, 6, 7], [0, 7, 5]];
        assert_eq!(ring_of(0, &two), Some(Vec::new()));
    }
}
