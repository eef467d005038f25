//! Marching Cubes 33: the isosurface of a volume at an iso value, topologically correct with
//! respect to the trilinear interpolant of every cell.
//!
//! What it guarantees (tested exhaustively per cell, and on random and analytic volumes):
//! - face ambiguities are resolved by the asymptotic decider and interior ambiguities by an
//!   exact sweep test (`ambiguity.rs`), so every cell's surface has the topology of the
//!   trilinear level set (Chernyaev's 33 cases, tunnels included);
//! - one vertex per crossed grid edge, shared by every cell around the edge; interior
//!   vertices only where a piece cannot be triangulated without an edge in a cell face;
//! - closed and manifold where the object is closed, and at the volume border too unless
//!   capping is turned off;
//! - triangles wound so that normals point from inside (values above iso) to outside, also
//!   through a mirroring geometry;
//! - no zero-area triangle and no two vertices at one position (crossings stay
//!   `MIN_EDGE_FRACTION` away from grid points);
//! - no two triangles cross: those of different cells meet only in shared edges and
//!   corners, and a cell whose interior vertices would fold its surface has them moved
//!   (`untangle.rs`; found to succeed on every such cell seen, not proven for all);
//! - the same bytes whatever the number of threads.
//!
//! What it does not do: smoothing, decimation, component filtering or any file I/O.
//! The case tables are generated (`tables.rs`, by `tools/gen-tables`); docs/mc33.md
//! explains them. References are in `ambiguity.rs` and the generator.

mod ambiguity;
pub mod cube;
mod label;
mod normals;
mod parallel;
mod slab;
mod stream;
#[rustfmt::skip]
mod tables;
mod untangle;

pub use ambiguity::{face_joins_inside, interior_bits};
pub use label::extract_label;
pub(crate) use label::LabelStream;
pub use normals::gradient_normals;
pub use slab::{crossing_fraction, Space, MIN_EDGE_FRACTION};
pub use stream::{Consumer, NormalConsumer, Reader, StreamError};

use crate::mesh::Mesh;
use crate::volume::{Geometry, Rescale, Sample, Samples, Volume};

/// Errors from extraction.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The mesh outgrew 32-bit vertex indices.
    #[error("the mesh has more than {vertices} vertices, beyond the 4294967295 that 32-bit indices address; mesh a smaller region or a coarser volume")]
    TooManyVertices {
        /// Vertices reached when extraction stopped.
        vertices: u64,
    },
}

/// Options for `extract`.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtractOptions {
    iso: f64,
    cap: bool,
    space: Space,
}

impl ExtractOptions {
    /// Iso value 0, capped borders, LPS patient space.
    pub fn new() -> Self {
        ExtractOptions { iso: 0.0, cap: true, space: Space::Patient }
    }

    /// The iso value, in physical units after rescale (Hounsfield units for CT). Samples
    /// above it are inside; a sample equal to it is outside.
    pub fn iso(mut self, iso: f64) -> Self {
        self.iso = iso;
        self
    }

    /// Close objects that touch the volume border (default true).
    pub fn cap(mut self, cap: bool) -> Self {
        self.cap = cap;
        self
    }

    /// Output positions in patient space (default) or in sample index units.
    pub fn space(mut self, space: Space) -> Self {
        self.space = space;
        self
    }
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self::new()
    }
}

/// Extracts the isosurface of `volume`.
///
/// Positions are LPS millimetres (or index units with `Space::Index`); triangles face
/// outward. Runs on the current rayon pool; the result does not depend on its size.
///
/// # Errors
/// `TooManyVertices` when the mesh would need more than 32-bit indices.
///
/// # Cost
/// One pass over the samples plus work proportional to the surface; parallel over
/// z-slabs. Extra memory: a few bytes per sample of one plane per thread, and the mesh.
///
/// # Example
/// ```
/// use mcube::mc33::{extract, ExtractOptions};
/// use mcube::volume::{Geometry, Rescale, Samples, Volume};
/// // A single inside sample in a 3x3x3 block: a closed octahedron-like surface.
/// let mut v = vec![0u8; 27];
/// v[13] = 10;
/// let volume = Volume::new([3, 3, 3], Samples::U8(v), Geometry::scaled([1.0; 3]), Rescale::IDENTITY)?;
/// let mesh = extract(&volume, &ExtractOptions::new().iso(5.0))?;
/// assert_eq!(mesh.triangle_count(), 8);
/// assert!(mcube::mesh::check::validate(&mesh).is_watertight());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn extract(volume: &Volume, options: &ExtractOptions) -> Result<Mesh, Error> {
    extract_with_progress(volume, options, &|_, _| {})
}

/// `extract`, calling `progress(layers_done, layers_total)` from worker threads.
///
/// # Errors
/// As `extract`.
pub fn extract_with_progress(
    volume: &Volume,
    options: &ExtractOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, Error> {
    match volume.samples() {
        Samples::U8(v) => run(volume, v, options, progress),
        Samples::I8(v) => run(volume, v, options, progress),
        Samples::U16(v) => run(volume, v, options, progress),
        Samples::I16(v) => run(volume, v, options, progress),
        Samples::U32(v) => run(volume, v, options, progress),
        Samples::I32(v) => run(volume, v, options, progress),
        Samples::F32(v) => run(volume, v, options, progress),
        Samples::F64(v) => run(volume, v, options, progress),
    }
}

/// Extracts the isosurface of a volume read in windows of z-planes: `read(planes, spare)`
/// gives the samples of those planes (x fastest, then y, then z, as in a `Volume`) of a
/// volume of `dims` samples with `geometry` and `rescale`, into the memory of `spare` (the
/// samples of a window already swept) if it likes. The mesh is the one `extract` makes of
/// the whole volume, byte for byte, whatever `window_planes` is.
///
/// # Errors
/// `StreamError::Read` with the first error of `read`; `TooManyVertices` as `extract`.
///
/// # Cost
/// As `extract`; the planes shared by consecutive windows are read twice. Memory: two
/// windows of samples (one being read while the other is swept), and the mesh.
///
/// # Panics
/// When `read` gives a different number of samples than the planes asked for hold.
pub fn extract_planes<E: Send>(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    options: &ExtractOptions,
    window_planes: usize,
    read: &mut Reader<'_, E>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, StreamError<E>> {
    let out = stream::Out::Whole;
    stream::extract_windows(dims, geometry, rescale, options, window_planes, read, out, progress)
}

/// `extract_planes` without keeping the mesh: after each window, `consume` gets the
/// triangles it added and the vertices they refer to (a `Chunk`); the chunks, in order,
/// make the mesh `extract` makes, byte for byte. Returns the vertex and triangle counts.
///
/// # Errors
/// As `extract_planes`; `StreamError::Consume` with the first error of `consume`.
///
/// # Cost
/// As `extract_planes`, with two windows of the mesh in memory instead of all of it.
///
/// # Panics
/// As `extract_planes`.
#[allow(clippy::too_many_arguments)]
pub fn extract_planes_to<E: Send>(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    options: &ExtractOptions,
    window_planes: usize,
    read: &mut Reader<'_, E>,
    consume: &mut Consumer<'_, E>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(), StreamError<E>> {
    let out = stream::Out::Chunks(consume);
    stream::extract_windows(dims, geometry, rescale, options, window_planes, read, out, progress).map(drop)
}

/// `extract_planes_to` with the vertex normals from the field: each chunk goes to
/// `consume` with the unit outward normals of its new vertices, the ones
/// `gradient_normals` gives the whole volume's mesh, to the bit (in the space of
/// `options`), once the next window is read.
///
/// # Errors
/// As `extract_planes_to`.
///
/// # Cost
/// As `extract_planes_to`, and one plane of samples more; in patient space, a second
/// sweep of every window in index space (as `gradient_normals` needs the mesh in index
/// space), then 8 central differences per vertex.
///
/// # Panics
/// As `extract_planes`.
#[allow(clippy::too_many_arguments)]
pub fn extract_planes_with_normals_to<E: Send>(
    dims: [usize; 3],
    geometry: &Geometry,
    rescale: Rescale,
    options: &ExtractOptions,
    window_planes: usize,
    read: &mut Reader<'_, E>,
    consume: &mut NormalConsumer<'_, E>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(), StreamError<E>> {
    let out = stream::Out::WithNormals(consume);
    stream::extract_windows(dims, geometry, rescale, options, window_planes, read, out, progress).map(drop)
}

fn run<T: Sample>(
    volume: &Volume,
    data: &[T],
    options: &ExtractOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Mesh, Error> {
    let dims = volume.dims();
    let pad = options.cap as usize;
    let grid = slab::Grid {
        data,
        first_plane: 0,
        dims,
        pad,
        size: dims.map(|d| d + 2 * pad),
        rescale: volume.rescale(),
        iso: options.iso,
        geometry: volume.geometry(),
        space: options.space,
        flip: options.space == Space::Patient && volume.geometry().is_mirroring(),
    };
    parallel::extract_slabs(&grid, progress).map_err(|vertices| Error::TooManyVertices { vertices })
}
