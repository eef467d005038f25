//! `Mesh`: an indexed triangle mesh (struct of arrays) and the algorithms that run on it.
//!
//! No file I/O here; writers live in `io`. The print-preparation stages run in a fixed
//! order: `select_components` -> `smooth` -> `decimate` -> `area_weighted_normals`, each checked by
//! `check::validate` in the pipeline; `deviation` measures how far a stage moved the surface;
//! `smooth_parts` and `decimate_parts` smooth and decimate touching parts together. The frame of `positions` is whatever the
//! producer states (the extractor documents LPS mm or index space).

mod adjacency;
pub mod check;
mod check_stream;
mod components;
mod decimate;
mod decimate_curves;
mod decimate_joint;
mod decimate_stream;
mod distance;
mod inside;
mod intersect;
mod joined;
mod measure;
mod normals;
mod parts;
mod select;
mod select_stream;
mod shared_sets;
mod smooth;
mod smooth_apart;
mod smooth_joint;
mod smooth_pull;
mod smooth_stream;
mod sum;
mod union_find;
mod wedges;

pub use adjacency::Adjacency;
pub use check_stream::StreamedCheck;
pub use components::{components, label_components, Component, Labels, Streamed as StreamedComponents};
pub use decimate::{decimate, decimate_with_progress, DecimateOptions, DecimateStats, Stop, MIN_NORMAL_COS};
pub use decimate_joint::{decimate_parts, JointPart, SharedFaces};
pub use decimate_stream::{DecimatedStream, StreamedDecimation, StreamedTarget};
pub use distance::{deviation, Deviation, SurfaceIndex, MAX_SAMPLES};
pub use intersect::{
    crossings_with, self_intersections, triangles_cross, triangles_meet, Crossing, Intersections,
};
pub use joined::TooManyVertices;
pub use measure::{area_and_volume, enclosed_volume, surface_area, StreamedMeasures};
pub use normals::{area_weighted_normals, StreamedNormals};
pub use parts::{split_parts, PartRange};
pub use select::{select_components, SelectOptions, Selected, Verdict};
pub use select_stream::{Containers, Gathered, Hits, Keep, StreamedSelection};
pub use smooth::{
    smooth, smooth_with_progress, SmoothOptions, SmoothStats, DEFAULT_LAMBDA, DEFAULT_PASS_BAND,
};
pub use smooth_joint::{smooth_parts, Sharing};
pub use smooth_stream::{BandError, StreamedSmoothing};

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions. From `mc33::extract`: LPS patient coordinates in mm, or sample
    /// index units when the extraction asked for index space.
    pub positions: Vec<[f32; 3]>,
    /// Triangles as indices into `positions`, wound counter-clockwise seen from outside
    /// (the normal `(p1 - p0) x (p2 - p0)` points out of the object).
    pub triangles: Vec<[u32; 3]>,
}

/// A piece of a mesh made in order (a streamed extraction hands them out window by
/// window): the triangles added since the last chunk, and the vertices they can refer to.
/// Vertex ids are global. The vertices from `new_from` on are new; those from `base` to
/// `new_from` came with the chunk before and are repeated because their last triangles
/// are in this one. No triangle of a later chunk refers to a vertex below `new_from`.
#[derive(Clone, Copy, Debug)]
pub struct Chunk<'a> {
    /// Global id of `positions[0]`.
    pub base: u32,
    /// The positions of vertices `base..base + positions.len()`.
    pub positions: &'a [[f32; 3]],
    /// Global id of the first new vertex.
    pub new_from: u32,
    /// The new triangles, in order, as global vertex ids (all at least `base`).
    pub triangles: &'a [[u32; 3]],
}

impl Chunk<'_> {
    /// The position of global vertex `v` (which the chunk must hold).
    #[inline]
    pub fn position(&self, v: u32) -> [f32; 3] {
        self.positions[(v - self.base) as usize]
    }

    /// The new vertices' positions.
    pub fn new_positions(&self) -> &[[f32; 3]] {
        &self.positions[(self.new_from - self.base) as usize..]
    }

    /// Global id one past the last vertex.
    pub fn end(&self) -> u32 {
        self.base + self.positions.len() as u32
    }
}

impl Mesh {
    /// The whole mesh as one chunk (every vertex new).
    pub fn as_chunk(&self) -> Chunk<'_> {
        Chunk { base: 0, positions: &self.positions, new_from: 0, triangles: &self.triangles }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The mesh of `triangles` (indices into `positions`) with only the vertices they use,
    /// in their order in `positions`; indices must be in range.
    pub fn with_used_vertices(positions: &[[f32; 3]], triangles: Vec<[u32; 3]>) -> Mesh {
        let mut remap = vec![u32::MAX; positions.len()];
        for t in &triangles {
            for &i in t {
                remap[i as usize] = 0;
            }
        }
        let mut kept = Vec::new();
        for (i, p) in positions.iter().enumerate() {
            if remap[i] == 0 {
                remap[i] = kept.len() as u32;
                kept.push(*p);
            }
        }
        let triangles = triangles.into_iter().map(|t| t.map(|i| remap[i as usize])).collect();
        Mesh { positions: kept, triangles }
    }

    /// Reverses the winding of every triangle (flips all normals).
    pub fn flip_winding(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }
}
