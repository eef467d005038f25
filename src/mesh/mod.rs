//! `Mesh`: an indexed triangle mesh (struct of arrays) and the algorithms that run on it.
//!
//! No file I/O here; writers live in `io`. The frame of `positions` is whatever the
//! producer states (the extractor documents LPS mm or index space).

pub mod check;
mod components;
mod measure;

pub use components::{components, Component};
pub use measure::{area_and_volume, enclosed_volume, surface_area};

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

impl Mesh {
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

    /// Reverses the winding of every triangle (flips all normals).
    pub fn flip_winding(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }
}
