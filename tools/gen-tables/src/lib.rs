//! Derives mcube's Marching Cubes 33 case tables from the topology of the trilinear
//! interpolant, instead of transcribing a published table.
//!
//! For every corner sign pattern (256), every outcome of the face tests on its ambiguous
//! faces, and every outcome of the interior tests that can change its topology, the
//! generator:
//!
//! 1. draws the face arcs: on each face the crossed edges are joined in pairs, an ambiguous
//!    face by the asymptotic decider's outcome (Nielson and Hamann 1991); each arc is
//!    directed so that the positive (inside) side lies to its left seen from outside;
//! 2. follows the arcs into closed loops on the cube's surface;
//! 3. groups the corners into boundary regions (connected parts of the inside and of the
//!    outside on the cube's surface) and merges regions that the interior tests connect
//!    through the cell (see `src/mc33/ambiguity.rs` for the tests and their proof);
//! 4. groups the loops into surface pieces: two loops bound the same piece exactly when
//!    they separate the same inside component from the same outside component (the
//!    components and pieces form a tree, because a ball is simply connected; the
//!    generator checks `components = pieces + 1`), so a piece is a disc (one loop) or a
//!    tube (two loops, Chernyaev's tunnels);
//! 5. triangulates each piece with the lightest triangulation (edge lengths taken at the
//!    edge midpoints) whose inner edges never join two vertices of one cell face: such an
//!    edge would be shared with the neighbouring cell and could make a non-manifold edge.
//!    A disc that has no such triangulation is fanned around an interior vertex; a tube
//!    gets one interior vertex or, failing that, a ring of three. Interior vertices lie
//!    halfway between the mean of some of the piece's crossings and the mean of all of
//!    them, strictly inside the cell.
//!
//! Chernyaev (1995) enumerates the same topologies as 33 cases; this generator does not
//! name them, it derives them. The result is checked by the tests of `src/mc33/`, against
//! dense sampling of the trilinear function, not against another table.
//!
//! References: E. V. Chernyaev, "Marching Cubes 33: construction of topologically correct
//! isosurfaces", CERN CN/95-17, 1995. G. M. Nielson and B. Hamann, "The asymptotic decider:
//! resolving the ambiguity in marching cubes", IEEE Visualization 1991.

#[path = "../../../src/mc33/cube.rs"]
#[allow(dead_code)]
mod cube;

use cube::{
    corner_offset, edge_corners, edge_in_face, edges_share_face, face_axis_side, face_corners, EDGE_COUNT,
    FACE_COUNT, X_EDGE_CYCLE,
};
use std::fmt::Write;

/// Number of interior test bits; see `src/mc33/ambiguity.rs`.
pub const INTERIOR_BITS: usize = 4;

/// First vertex id used for interior vertices (ids below it are cell edges).
pub const FIRST_INTERIOR_VERTEX: u8 = EDGE_COUNT as u8;

/// One directed face arc between the crossings on two edges of a face.
#[derive(Clone, Copy, Debug)]
struct Arc {
    from: usize,
    to: usize,
    /// A corner of the face on the arc's inside, and one on its outside.
    inside_corner: usize,
    outside_corner: usize,
}

/// The triangulated surface of one cell for one combination of test outcomes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Variant {
    /// Triangles as vertex ids: `0..12` are edge crossings, `12..` interior vertices.
    pub triangles: Vec<[u8; 3]>,
    /// For each interior vertex, two masks of edges: the vertex lies halfway between the
    /// mean of the first mask's crossings and the mean of the second's (its whole piece),
    /// which keeps it strictly inside the cell.
    pub interior_vertices: Vec<(u16, u16)>,
    /// The test outcomes were contradictory (impossible for a trilinear function) and
    /// the surface was built from fewer interior connections.
    pub fell_back: bool,
}

/// All variants of one sign pattern and one set of face outcomes.
#[derive(Clone, Debug, Default)]
pub struct Subcase {
    /// Which interior test bits change the topology here.
    pub interior_mask: u8,
    /// Indexed by the relevant interior bits, packed in order.
    pub variants: Vec<Variant>,
}

/// All subcases of one sign pattern.
#[derive(Clone, Debug, Default)]
pub struct Case {
    /// Faces whose four corners alternate in sign.
    pub ambiguous_faces: u8,
    /// Indexed by the face outcomes of the ambiguous faces, packed in face order.
    pub subcases: Vec<Subcase>,
}

fn inside(config: usize, c: usize) -> bool {
    (config >> c) & 1 == 1
}

fn crossed(config: usize, e: usize) -> bool {
    let [a, b] = edge_corners(e);
    inside(config, a) != inside(config, b)
}

/// Faces whose corners alternate in sign (the face test decides them).
pub fn ambiguous_faces(config: usize) -> u8 {
    let mut mask = 0;
    for f in 0..FACE_COUNT {
        let [p00, p10, p01, p11] = face_corners(f).map(|c| inside(config, c));
        if p00 == p11 && p10 == p01 && p00 != p10 {
            mask |= 1 << f;
        }
    }
    mask
}

fn edge_midpoint(e: usize) -> [f64; 3] {
    let [a, b] = edge_corners(e).map(corner_offset);
    [0, 1, 2].map(|i| (a[i] + b[i]) as f64 / 2.0)
}

fn corner_point(c: usize) -> [f64; 3] {
    corner_offset(c).map(|v| v as f64)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn face_normal(f: usize) -> [f64; 3] {
    let (axis, side) = face_axis_side(f);
    let mut n = [0.0; 3];
    n[axis] = if side == 1 { 1.0 } else { -1.0 };
    n
}

/// Directs the arc between the crossings on edges `a` and `b` of face `f` so that, seen
/// from outside the cube, the inside corner lies on its left: then the loops run
/// counter-clockwise around the inside, which makes triangles built in loop order face
/// from inside to outside.
fn directed_arc(f: usize, a: usize, b: usize, inside_corner: usize, outside_corner: usize) -> Arc {
    let pa = edge_midpoint(a);
    let d = sub(edge_midpoint(b), pa);
    let side = dot(cross(face_normal(f), d), sub(corner_point(inside_corner), pa));
    assert!(side != 0.0, "corner {inside_corner} lies on the arc {a}-{b}");
    if side < 0.0 {
        Arc { from: a, to: b, inside_corner, outside_corner }
    } else {
        Arc { from: b, to: a, inside_corner, outside_corner }
    }
}

/// The two edges of face `f` that meet at corner `c`.
fn face_edges_at_corner(f: usize, c: usize) -> [usize; 2] {
    let edges: Vec<usize> =
        (0..EDGE_COUNT).filter(|&e| edge_in_face(e, f) && edge_corners(e).contains(&c)).collect();
    [edges[0], edges[1]]
}

fn face_arcs(config: usize, face_bits: u8) -> Vec<Arc> {
    let ambiguous = ambiguous_faces(config);
    let mut arcs = Vec::new();
    for f in 0..FACE_COUNT {
        let corners = face_corners(f);
        let in_face: Vec<usize> =
            (0..EDGE_COUNT).filter(|&e| edge_in_face(e, f) && crossed(config, e)).collect();
        let pos = *corners.iter().find(|&&c| inside(config, c)).unwrap_or(&0);
        let neg = *corners.iter().find(|&&c| !inside(config, c)).unwrap_or(&0);
        match in_face.len() {
            0 => {}
            2 => arcs.push(directed_arc(f, in_face[0], in_face[1], pos, neg)),
            4 => {
                debug_assert!(ambiguous & (1 << f) != 0);
                let inside_joined = (face_bits >> f) & 1 == 1;
                // The joined diagonal stays connected; each corner of the other diagonal
                // is cut off by its own arc.
                for c in corners {
                    if inside(config, c) == inside_joined {
                        continue;
                    }
                    let [a, b] = face_edges_at_corner(f, c);
                    let arc = if inside(config, c) {
                        directed_arc(f, a, b, c, neg)
                    } else {
                        directed_arc(f, a, b, pos, c)
                    };
                    arcs.push(arc);
                }
            }
            n => unreachable!("face {f} has {n} crossed edges"),
        }
    }
    arcs
}

/// A small union-find over corners.
#[derive(Clone)]
struct Regions([usize; 8]);

impl Regions {
    fn new() -> Self {
        Regions([0, 1, 2, 3, 4, 5, 6, 7])
    }
    fn find(&self, mut c: usize) -> usize {
        while self.0[c] != c {
            c = self.0[c];
        }
        c
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
    fn count_among(&self, corners: impl Iterator<Item = usize>) -> usize {
        let mut roots: Vec<usize> = corners.map(|c| self.find(c)).collect();
        roots.sort();
        roots.dedup();
        roots.len()
    }
}

/// Connected parts of the inside and of the outside on the cube's surface.
fn boundary_regions(config: usize, face_bits: u8) -> Regions {
    let mut regions = Regions::new();
    for e in 0..EDGE_COUNT {
        if !crossed(config, e) {
            let [a, b] = edge_corners(e);
            regions.union(a, b);
        }
    }
    let ambiguous = ambiguous_faces(config);
    for f in 0..FACE_COUNT {
        if ambiguous & (1 << f) == 0 {
            continue;
        }
        let [p00, p10, p01, p11] = face_corners(f);
        let inside_joined = (face_bits >> f) & 1 == 1;
        if inside(config, p00) == inside_joined {
            regions.union(p00, p11);
        } else {
            regions.union(p10, p01);
        }
    }
    regions
}

/// The corner of x-edge `e` whose sign is `want_inside`, if any.
fn x_edge_corner(config: usize, e: usize, want_inside: bool) -> Option<usize> {
    edge_corners(e).into_iter().find(|&c| inside(config, c) == want_inside)
}

/// The interior test bit `bit` as (diagonal of x-edges, sign it connects).
/// Bits 0 and 1 connect inside parts along the diagonals `(cycle[0], cycle[2])` and
/// `(cycle[1], cycle[3])`; bits 2 and 3 connect outside parts along the same diagonals.
pub fn interior_bit_meaning(bit: usize) -> ([usize; 2], bool) {
    let diagonal = if bit.is_multiple_of(2) {
        [X_EDGE_CYCLE[0], X_EDGE_CYCLE[2]]
    } else {
        [X_EDGE_CYCLE[1], X_EDGE_CYCLE[3]]
    };
    (diagonal, bit < 2)
}

/// The corners an interior test bit would connect, when it can change the topology.
fn interior_link(config: usize, regions: &Regions, bit: usize) -> Option<[usize; 2]> {
    let ([ea, eb], sign) = interior_bit_meaning(bit);
    let ca = x_edge_corner(config, ea, sign)?;
    let cb = x_edge_corner(config, eb, sign)?;
    (regions.find(ca) != regions.find(cb)).then_some([ca, cb])
}

struct Loop {
    vertices: Vec<usize>,
    inside_corner: usize,
    outside_corner: usize,
}

fn follow_loops(arcs: &[Arc]) -> Vec<Loop> {
    let mut next = [usize::MAX; EDGE_COUNT];
    let mut arc_of = [usize::MAX; EDGE_COUNT];
    for (i, arc) in arcs.iter().enumerate() {
        assert_eq!(next[arc.from], usize::MAX, "two arcs leave edge {}", arc.from);
        next[arc.from] = arc.to;
        arc_of[arc.from] = i;
    }
    let mut used = [false; EDGE_COUNT];
    let mut loops = Vec::new();
    for start in 0..EDGE_COUNT {
        if next[start] == usize::MAX || used[start] {
            continue;
        }
        let mut vertices = Vec::new();
        let mut e = start;
        while !used[e] {
            used[e] = true;
            vertices.push(e);
            e = next[e];
            assert_ne!(e, usize::MAX, "an arc ends at edge {e} with no arc leaving it");
        }
        assert_eq!(e, start, "arcs do not close into a loop");
        let arc = arcs[arc_of[start]];
        loops.push(Loop { vertices, inside_corner: arc.inside_corner, outside_corner: arc.outside_corner });
    }
    loops
}

/// Loops grouped into pieces by the components on their two sides, or `None` when the
/// components and pieces do not form a tree (contradictory interior outcomes).
fn group_pieces(config: usize, loops: &[Loop], regions: &Regions) -> Option<Vec<Vec<usize>>> {
    let mut keys: Vec<(usize, usize)> = Vec::new();
    let mut pieces: Vec<Vec<usize>> = Vec::new();
    for (i, l) in loops.iter().enumerate() {
        let key = (regions.find(l.inside_corner), regions.find(l.outside_corner));
        match keys.iter().position(|k| *k == key) {
            Some(p) => pieces[p].push(i),
            None => {
                keys.push(key);
                pieces.push(vec![i]);
            }
        }
    }
    let inside_count = regions.count_among((0..8).filter(|&c| inside(config, c)));
    let outside_count = regions.count_among((0..8).filter(|&c| !inside(config, c)));
    (inside_count + outside_count == pieces.len() + 1).then_some(pieces)
}

fn vertex_point(id: u8, interior: &[[f64; 3]]) -> [f64; 3] {
    if id < FIRST_INTERIOR_VERTEX {
        edge_midpoint(id as usize)
    } else {
        interior[(id - FIRST_INTERIOR_VERTEX) as usize]
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    dot(sub(a, b), sub(a, b)).sqrt()
}

/// Whether an inner edge may join these two vertices: never two crossings on one face.
fn chord_allowed(a: u8, b: u8) -> bool {
    if a == b {
        return false;
    }
    a >= FIRST_INTERIOR_VERTEX || b >= FIRST_INTERIOR_VERTEX || !edges_share_face(a as usize, b as usize)
}

/// Lightest triangulation of a polygon whose inner edges are all allowed; triangles keep
/// the polygon's orientation. Classic O(n^3) dynamic programme.
fn triangulate_polygon(polygon: &[u8], interior: &[[f64; 3]]) -> Option<(f64, Vec<[u8; 3]>)> {
    let n = polygon.len();
    let point = |i: usize| vertex_point(polygon[i], interior);
    let side_ok = |i: usize, j: usize| j == i + 1 || (i == 0 && j == n - 1);
    // A chord may not repeat a side (the cut polygon of a tube repeats vertices).
    let sides: Vec<(u8, u8)> = (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            (a.min(b), a.max(b))
        })
        .collect();
    let edge_ok = |i: usize, j: usize| {
        let (a, b) = (polygon[i], polygon[j]);
        side_ok(i, j) || (chord_allowed(a, b) && !sides.contains(&(a.min(b), a.max(b))))
    };
    let mut cost = vec![vec![f64::INFINITY; n]; n];
    let mut split = vec![vec![usize::MAX; n]; n];
    for i in 0..n - 1 {
        cost[i][i + 1] = 0.0;
    }
    for len in 2..n {
        for i in 0..n - len {
            let j = i + len;
            if !edge_ok(i, j) {
                continue;
            }
            for k in i + 1..j {
                let (a, b, c) = (polygon[i], polygon[k], polygon[j]);
                if a == b || b == c || a == c {
                    continue;
                }
                let w = cost[i][k] + cost[k][j] + distance(point(i), point(j));
                if w < cost[i][j] {
                    cost[i][j] = w;
                    split[i][j] = k;
                }
            }
        }
    }
    if !cost[0][n - 1].is_finite() {
        return None;
    }
    let mut triangles = Vec::new();
    let mut stack = vec![(0, n - 1)];
    while let Some((i, j)) = stack.pop() {
        if j <= i + 1 {
            continue;
        }
        let k = split[i][j];
        triangles.push([polygon[i], polygon[k], polygon[j]]);
        stack.push((i, k));
        stack.push((k, j));
    }
    Some((cost[0][n - 1], triangles))
}

/// Checks that `triangles` form one oriented genus-0 surface whose boundary is exactly the
/// given loops, with every inner edge shared by two oppositely wound triangles.
fn is_valid_piece(triangles: &[[u8; 3]], loops: &[Vec<u8>]) -> bool {
    use std::collections::{HashMap, HashSet};
    let mut directed: HashMap<(u8, u8), usize> = HashMap::new();
    for t in triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            return false;
        }
        for i in 0..3 {
            *directed.entry((t[i], t[(i + 1) % 3])).or_default() += 1;
        }
    }
    let mut boundary: HashSet<(u8, u8)> = HashSet::new();
    for l in loops {
        for i in 0..l.len() {
            boundary.insert((l[i], l[(i + 1) % l.len()]));
        }
    }
    for (&(a, b), &count) in &directed {
        if count != 1 {
            return false;
        }
        let reverse = directed.contains_key(&(b, a));
        if boundary.contains(&(a, b)) == reverse {
            return false;
        }
        if boundary.contains(&(b, a)) {
            return false;
        }
    }
    if boundary.iter().any(|e| !directed.contains_key(e)) {
        return false;
    }
    let vertices: HashSet<u8> = triangles.iter().flatten().copied().collect();
    let edges: HashSet<(u8, u8)> = directed.keys().map(|&(a, b)| (a.min(b), a.max(b))).collect();
    let edge_count = edges.len();
    let euler = vertices.len() as i64 - edge_count as i64 + triangles.len() as i64;
    euler == 2 - loops.len() as i64 && is_connected(triangles)
}

fn is_connected(triangles: &[[u8; 3]]) -> bool {
    let mut reached = vec![false; triangles.len()];
    let mut stack = vec![0];
    reached[0] = true;
    while let Some(t) = stack.pop() {
        for (u, other) in triangles.iter().enumerate() {
            if !reached[u] && other.iter().any(|v| triangles[t].contains(v)) {
                reached[u] = true;
                stack.push(u);
            }
        }
    }
    reached.into_iter().all(|r| r)
}

fn rotated(l: &[u8], start: usize) -> Vec<u8> {
    l[start..].iter().chain(&l[..start]).copied().collect()
}

/// Triangles of one piece and the (own, piece) edge masks of its interior vertices.
type Patch = (Vec<[u8; 3]>, Vec<(u16, u16)>);

fn centroid(ids: &[u8]) -> [f64; 3] {
    let n = ids.len() as f64;
    let points: Vec<[f64; 3]> = ids.iter().map(|&e| edge_midpoint(e as usize)).collect();
    [0, 1, 2].map(|i| points.iter().map(|p| p[i]).sum::<f64>() / n)
}

fn edge_mask(ids: &[u8]) -> u16 {
    ids.iter().fold(0, |m, &e| m | (1 << e))
}

/// Where an interior vertex lies at the edge midpoints (see `Variant::interior_vertices`).
fn interior_point((own, piece): (u16, u16)) -> [f64; 3] {
    let ids = |m: u16| -> Vec<u8> { (0..12).filter(|&e| m & (1 << e) != 0).collect() };
    let (p, q) = (centroid(&ids(own)), centroid(&ids(piece)));
    [0, 1, 2].map(|i| 0.5 * (p[i] + q[i]))
}

/// Lightest valid strip between loops `a` and `b` (cut along one allowed chord, then
/// triangulated as a polygon), optionally through the interior vertex `centre`.
fn triangulate_tube(
    a: &[u8],
    b: &[u8],
    centre: Option<u8>,
    interior: &[[f64; 3]],
) -> Option<(f64, Vec<[u8; 3]>)> {
    let loops = [a.to_vec(), b.to_vec()];
    let mut best: Option<(f64, Vec<[u8; 3]>)> = None;
    for i in 0..a.len() {
        for j in 0..b.len() {
            let mut polygon = rotated(a, i);
            polygon.push(a[i]);
            polygon.extend(centre);
            polygon.extend(rotated(b, j));
            polygon.push(b[j]);
            polygon.extend(centre);
            if centre.is_none() && !chord_allowed(a[i], b[j]) {
                continue;
            }
            let Some((cost, t)) = triangulate_polygon(&polygon, interior) else {
                continue;
            };
            if is_valid_piece(&t, &loops) && best.as_ref().is_none_or(|(c, _)| cost < *c) {
                best = Some((cost, t));
            }
        }
    }
    best
}

/// A tube through a ring of three interior vertices, for loops that no strip can join
/// without an edge in a cell face: each ring vertex averages one third of each loop.
fn triangulate_tube_with_ring(a: &[u8], b: &[u8], first_id: u8) -> Option<Patch> {
    let m = b.len();
    let sector = |l: &[u8], k: usize, shift: usize, reverse: bool| -> Vec<u8> {
        let len = l.len();
        (0..len)
            .filter(|&j| ((j + shift) % len) * 3 / len == k)
            .map(|j| if reverse { l[len - 1 - j] } else { l[j] })
            .collect()
    };
    // Align the thirds of `b` with those of `a` (the loops run opposite ways around a tube).
    let mut alignment = (f64::INFINITY, 0, false);
    for shift in 0..m {
        for reverse in [false, true] {
            let cost: f64 = (0..3)
                .map(|k| distance(centroid(&sector(a, k, 0, false)), centroid(&sector(b, k, shift, reverse))))
                .sum();
            if cost < alignment.0 {
                alignment = (cost, shift, reverse);
            }
        }
    }
    let (_, shift, reverse) = alignment;
    let piece: Vec<u8> = a.iter().chain(b).copied().collect();
    let masks: Vec<(u16, u16)> = (0..3)
        .map(|k| {
            (edge_mask(&sector(a, k, 0, false)) | edge_mask(&sector(b, k, shift, reverse)), edge_mask(&piece))
        })
        .collect();
    let mut interior = vec![[0.0; 3]; (first_id - FIRST_INTERIOR_VERTEX) as usize + 3];
    for k in 0..3 {
        interior[(first_id - FIRST_INTERIOR_VERTEX) as usize + k] = interior_point(masks[k]);
    }
    let ring = vec![first_id, first_id + 1, first_id + 2];
    let ring_reversed: Vec<u8> = ring.iter().rev().copied().collect();
    for (inner, outer) in [(&ring, &ring_reversed), (&ring_reversed, &ring)] {
        let Some((_, first)) = triangulate_tube(a, inner, None, &interior) else {
            continue;
        };
        let Some((_, second)) = triangulate_tube(outer, b, None, &interior) else {
            continue;
        };
        let all: Vec<[u8; 3]> = first.into_iter().chain(second).collect();
        if is_valid_piece(&all, &[a.to_vec(), b.to_vec()]) {
            return Some((all, masks));
        }
    }
    None
}

/// Triangulates a piece (one or two loops). Returns the triangles and the edge masks of
/// the interior vertices it needed, which get ids from `interior_id` on.
fn triangulate_piece(loops: &[Vec<u8>], interior_id: u8) -> Option<Patch> {
    let all: Vec<u8> = loops.iter().flatten().copied().collect();
    let mut interior = vec![[0.0; 3]; (interior_id - FIRST_INTERIOR_VERTEX) as usize + 1];
    interior[(interior_id - FIRST_INTERIOR_VERTEX) as usize] = centroid(&all);
    match loops {
        [l] => {
            if let Some((_, t)) = triangulate_polygon(l, &[]) {
                assert!(is_valid_piece(&t, loops));
                return Some((t, Vec::new()));
            }
            let n = l.len();
            let t: Vec<[u8; 3]> = (0..n).map(|i| [interior_id, l[i], l[(i + 1) % n]]).collect();
            assert!(is_valid_piece(&t, loops));
            Some((t, vec![(edge_mask(&all), edge_mask(&all))]))
        }
        [a, b] => {
            if let Some((_, t)) = triangulate_tube(a, b, None, &interior) {
                return Some((t, Vec::new()));
            }
            if let Some((_, t)) = triangulate_tube(a, b, Some(interior_id), &interior) {
                return Some((t, vec![(edge_mask(&all), edge_mask(&all))]));
            }
            triangulate_tube_with_ring(a, b, interior_id)
        }
        _ => None,
    }
}

/// Builds the surface for one sign pattern, face outcomes and interior outcomes.
pub fn build_variant(config: usize, face_bits: u8, interior_bits: u8) -> Variant {
    let arcs = face_arcs(config, face_bits);
    let loops = follow_loops(&arcs);
    let boundary = boundary_regions(config, face_bits);
    let mut links: Vec<[usize; 2]> = Vec::new();
    for bit in 0..INTERIOR_BITS {
        if (interior_bits >> bit) & 1 == 1 {
            if let Some(link) = interior_link(config, &boundary, bit) {
                links.push(link);
            }
        }
    }
    // Try every interior connection first; drop the outside ones, then the inside ones,
    // when the outcomes contradict each other.
    type Keep<'a> = &'a dyn Fn(&[usize; 2]) -> bool;
    let attempts: [Keep; 4] = [&|_| true, &|l| inside(config, l[0]), &|l| !inside(config, l[0]), &|_| false];
    for (n, keep) in attempts.iter().enumerate() {
        let mut regions = boundary.clone();
        for l in links.iter().filter(|l| keep(l)) {
            regions.union(l[0], l[1]);
        }
        let Some(pieces) = group_pieces(config, &loops, &regions) else {
            continue;
        };
        if std::env::var("GEN_DEBUG").is_ok() && pieces.iter().any(|p| p.len() > 2) {
            eprintln!(
                "config {config:#010b} faces {face_bits:#08b} interior {interior_bits:#06b}: {} loops {:?}",
                loops.len(),
                pieces
            );
        }
        if let Some(mut variant) = triangulate_pieces(&loops, &pieces) {
            variant.fell_back = n > 0 && !links.is_empty();
            return variant;
        }
    }
    unreachable!("the boundary regions alone always give discs, and every disc triangulates")
}

/// Triangulates every piece, or `None` when a tube has no triangulation in one cell.
fn triangulate_pieces(loops: &[Loop], pieces: &[Vec<usize>]) -> Option<Variant> {
    let mut variant = Variant::default();
    for piece in pieces {
        let piece_loops: Vec<Vec<u8>> =
            piece.iter().map(|&i| loops[i].vertices.iter().map(|&e| e as u8).collect()).collect();
        let id = FIRST_INTERIOR_VERTEX + variant.interior_vertices.len() as u8;
        let (triangles, interior) = triangulate_piece(&piece_loops, id)?;
        variant.triangles.extend(triangles);
        variant.interior_vertices.extend(interior);
    }
    Some(variant)
}

/// Interior bits that can change the topology of this sign pattern and face outcomes.
pub fn interior_mask(config: usize, face_bits: u8) -> u8 {
    let boundary = boundary_regions(config, face_bits);
    (0..INTERIOR_BITS)
        .filter(|&bit| interior_link(config, &boundary, bit).is_some())
        .fold(0, |m, bit| m | (1 << bit))
}

/// Spreads the packed bits `packed` over the set bits of `mask`, lowest first.
pub fn unpack_bits(packed: usize, mask: u8) -> u8 {
    let mut out = 0;
    let mut k = 0;
    for bit in 0..8 {
        if mask & (1 << bit) != 0 {
            if packed & (1 << k) != 0 {
                out |= 1 << bit;
            }
            k += 1;
        }
    }
    out
}

/// Every case of the table.
pub fn build_cases() -> Vec<Case> {
    (0..256)
        .map(|config| {
            let ambiguous = ambiguous_faces(config);
            let subcases = (0..1usize << ambiguous.count_ones())
                .map(|packed_faces| {
                    let face_bits = unpack_bits(packed_faces, ambiguous);
                    let mask = interior_mask(config, face_bits);
                    let variants = (0..1usize << mask.count_ones())
                        .map(|packed| build_variant(config, face_bits, unpack_bits(packed, mask)))
                        .collect();
                    Subcase { interior_mask: mask, variants }
                })
                .collect();
            Case { ambiguous_faces: ambiguous, subcases }
        })
        .collect()
}

/// The text of `src/mc33/tables.rs`.
pub fn generate() -> String {
    let cases = build_cases();
    let mut out = String::new();
    let mut subcases = Vec::new();
    let mut variants = Vec::new();
    let mut triangles: Vec<[u8; 3]> = Vec::new();
    let mut interior: Vec<(u16, u16)> = Vec::new();
    let mut case_rows = Vec::new();
    let (mut fell_back, mut with_interior) = (0, 0);
    for case in &cases {
        case_rows.push((case.ambiguous_faces, subcases.len()));
        for sub in &case.subcases {
            subcases.push((sub.interior_mask, variants.len()));
            for v in &sub.variants {
                fell_back += v.fell_back as usize;
                with_interior += !v.interior_vertices.is_empty() as usize;
                variants.push((
                    triangles.len(),
                    v.triangles.len(),
                    interior.len(),
                    v.interior_vertices.len(),
                ));
                triangles.extend(&v.triangles);
                interior.extend(&v.interior_vertices);
            }
        }
    }
    let max_triangles = variants.iter().map(|v| v.1).max().unwrap_or(0);
    let max_interior = variants.iter().map(|v| v.3).max().unwrap_or(0);
    writeln!(out, "//! Generated by tools/gen-tables from the trilinear topology (tools/gen-tables/src/lib.rs); do not edit.").unwrap();
    writeln!(out, "//!").unwrap();
    writeln!(
        out,
        "//! {} sign patterns, {} face subcases, {} variants ({} with an interior vertex, {} built",
        cases.len(),
        subcases.len(),
        variants.len(),
        with_interior,
        fell_back
    )
    .unwrap();
    writeln!(out, "//! from fewer interior connections because their outcomes contradict each other).")
        .unwrap();
    writeln!(out, "//! Regenerate with `cargo run -p gen-tables`; a test fails when this file is stale.")
        .unwrap();
    writeln!(out, "//! See docs/mc33.md for how the tables are indexed.").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Most triangles any variant emits.").unwrap();
    writeln!(out, "pub const MAX_TRIANGLES: usize = {max_triangles};").unwrap();
    writeln!(out, "/// Most interior vertices any variant uses.").unwrap();
    writeln!(out, "pub const MAX_INTERIOR: usize = {max_interior};").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Per sign pattern: (ambiguous face mask, first row in `SUBCASES`).").unwrap();
    writeln!(out, "pub static CASES: [(u8, u16); 256] = [").unwrap();
    for (m, first) in &case_rows {
        writeln!(out, "    ({m:#08b}, {first}),").unwrap();
    }
    writeln!(out, "];").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Per face subcase: (relevant interior bit mask, first row in `VARIANTS`).").unwrap();
    writeln!(out, "pub static SUBCASES: [(u8, u16); {}] = [", subcases.len()).unwrap();
    for (m, first) in &subcases {
        writeln!(out, "    ({m:#06b}, {first}),").unwrap();
    }
    writeln!(out, "];").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Per variant: (first row in `TRIANGLES`, triangle count, first row in `INTERIOR`, interior vertex count).").unwrap();
    writeln!(out, "pub static VARIANTS: [(u16, u8, u16, u8); {}] = [", variants.len()).unwrap();
    for (t, tc, i, ic) in &variants {
        writeln!(out, "    ({t}, {tc}, {i}, {ic}),").unwrap();
    }
    writeln!(out, "];").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Triangles as vertex ids: 0..12 are edge crossings, 12.. interior vertices.").unwrap();
    writeln!(out, "pub static TRIANGLES: [[u8; 3]; {}] = [", triangles.len()).unwrap();
    for chunk in triangles.chunks(6) {
        let row: Vec<String> = chunk.iter().map(|t| format!("[{}, {}, {}]", t[0], t[1], t[2])).collect();
        writeln!(out, "    {},", row.join(", ")).unwrap();
    }
    writeln!(out, "];").unwrap();
    writeln!(out).unwrap();
    writeln!(out, "/// Per interior vertex: two edge masks; the vertex lies halfway between the mean of the")
        .unwrap();
    writeln!(out, "/// first mask's crossings and the mean of the second's (the whole piece).").unwrap();
    writeln!(out, "pub static INTERIOR: [(u16, u16); {}] = [", interior.len()).unwrap();
    for chunk in interior.chunks(4) {
        let row: Vec<String> = chunk.iter().map(|(a, b)| format!("({a:#014b}, {b:#014b})")).collect();
        writeln!(out, "    {},", row.join(", ")).unwrap();
    }
    writeln!(out, "];").unwrap();
    out
}
