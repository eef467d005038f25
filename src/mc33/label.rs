//! The surface of one label of a label map: the 0.5 isosurface of the label's indicator
//! (`volume::labels::indicator`) over the label's bounding box grown by one sample,
//! extracted in index space and placed through the whole volume's geometry.
//!
//! Because every vertex is computed from its index in the whole volume, the vertices of a
//! face two labels share are the same numbers in both meshes (the faces coincide exactly),
//! and the surface is the one the whole-volume indicator would give. Capping closes a label
//! cut by the volume border. It does not smooth, and it does not mesh several labels at
//! once (the caller runs labels in parallel).

use super::stream::{Consumer, StreamError, Sweep};
use super::{extract, Error, ExtractOptions, Space};
use crate::mesh::{Chunk, Mesh};
use crate::volume::labels::{append_indicator_planes, indicator, region_of, LabelBox};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::ops::Range;

/// Extracts the surface of `label` (a box from `label_boxes(volume)`), in LPS mm or, with
/// `Space::Index`, in the whole volume's index units. Triangles face outward.
///
/// # Errors
/// `TooManyVertices` when the mesh would need more than 32-bit indices.
///
/// # Cost
/// The indicator (one byte per sample of the grown box) and one extraction over it.
pub fn extract_label(volume: &Volume, label: &LabelBox, space: Space) -> Result<Mesh, Error> {
    let (region, start) = indicator(volume, label);
    let mut mesh = extract(&region, &indicator_options())?;
    let geometry = volume.geometry();
    for p in &mut mesh.positions {
        *p = place(*p, start, geometry, space);
    }
    if space == Space::Patient && geometry.is_mirroring() {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    Ok(mesh)
}

/// How a label's indicator is meshed: its 0.5 isosurface, capped, in the region's indices.
fn indicator_options() -> ExtractOptions {
    ExtractOptions::new().iso(0.5).cap(true).space(Space::Index)
}

/// A vertex of the indicator's mesh at `p` (region indices) placed in the whole volume's
/// indices or LPS mm; the region starts at `start`.
#[inline]
fn place(p: [f32; 3], start: [usize; 3], geometry: &Geometry, space: Space) -> [f32; 3] {
    let index = [0, 1, 2].map(|k| f64::from(p[k]) + start[k] as f64);
    match space {
        Space::Index => index.map(|c| c as f32),
        Space::Patient => geometry.index_to_patient(index).map(|c| c as f32),
    }
}

/// Layers swept counts nothing here: a label's progress is its map's planes read.
fn no_progress(_: usize, _: usize) {}

/// The surface of one label of a label map read in windows of planes: the caller gives it
/// each window of the map as it is read (`feed`), and it hands the mesh out chunk by chunk,
/// the chunks in order making the mesh `extract_label` makes of the whole map, byte for
/// byte. It holds at most one of its own windows of the indicator (one byte per sample of
/// the label's region, `window_planes` planes) and two of the mesh.
pub(crate) struct LabelStream {
    dims: [usize; 3],
    label: LabelBox,
    start: [usize; 3],
    size: [usize; 3],
    sweep: Sweep<'static>,
    /// The indicator's planes from region plane `from` on.
    pending: Vec<u8>,
    from: usize,
    space: Space,
    /// The placed positions and the (flipped) triangles of the chunk being handed out.
    placed: Vec<[f32; 3]>,
    flipped: Vec<[u32; 3]>,
}

impl LabelStream {
    /// The stream of `label` (a box of a label map of `dims` samples), in windows of
    /// `window_planes` (two or more) planes of its region.
    pub(crate) fn new(dims: [usize; 3], label: &LabelBox, space: Space, window_planes: usize) -> LabelStream {
        let (start, size) = region_of(dims, label);
        let unit = Geometry::scaled([1.0; 3]);
        let sweep =
            Sweep::new(size, unit, Rescale::IDENTITY, &indicator_options(), window_planes, &no_progress);
        LabelStream {
            dims,
            label: *label,
            start,
            size,
            sweep,
            pending: Vec::new(),
            from: 0,
            space,
            placed: Vec::new(),
            flipped: Vec::new(),
        }
    }

    /// The map's planes the label's region covers.
    pub(crate) fn planes(&self) -> Range<usize> {
        self.start[2]..self.start[2] + self.size[2]
    }

    /// The label's windows (swept or to sweep).
    pub(crate) fn windows(&self) -> usize {
        self.sweep.window_count()
    }

    /// Whether the whole surface has been handed out.
    pub(crate) fn is_done(&self) -> bool {
        self.sweep.next_planes().is_none()
    }

    /// Takes the map's planes in `samples` (whole planes from `first_plane` on, after those
    /// of the window fed before), sweeps every window of the label they complete and hands
    /// each window's chunk, placed through `geometry` (the map's), to `consume`.
    ///
    /// # Errors
    /// `StreamError::Consume` with the first error of `consume`; `TooManyVertices`.
    pub(crate) fn feed<E>(
        &mut self,
        samples: &Samples,
        first_plane: usize,
        geometry: &Geometry,
        consume: &mut Consumer<'_, E>,
    ) -> Result<(), StreamError<E>> {
        let held = samples.len() / (self.dims[0] * self.dims[1]);
        let window_end = (first_plane + held).min(self.start[2] + self.size[2]);
        let plane = self.size[0] * self.size[1];
        let mirror = self.space == Space::Patient && geometry.is_mirroring();
        while let Some(next) = self.sweep.next_planes() {
            // Region planes held, and those the next window needs, up to what came.
            let have = self.from + self.pending.len() / plane;
            let upto = (self.start[2] + next.end).min(window_end);
            if self.start[2] + have < upto {
                let planes = (self.start[2] + have).max(first_plane)..upto;
                debug_assert_eq!(planes.start, self.start[2] + have, "windows come in order");
                append_indicator_planes(
                    samples,
                    self.dims,
                    first_plane,
                    &self.label,
                    planes,
                    &mut self.pending,
                );
            }
            if self.from + self.pending.len() / plane < next.end {
                return Ok(());
            }
            let window = &self.pending[(next.start - self.from) * plane..(next.end - self.from) * plane];
            let (start, space) = (self.start, self.space);
            let (placed, flipped) = (&mut self.placed, &mut self.flipped);
            let mut place_chunk = |chunk: Chunk<'_>| -> Result<(), E> {
                placed.clear();
                placed.extend(chunk.positions.iter().map(|&p| place(p, start, geometry, space)));
                let triangles = if mirror {
                    flipped.clear();
                    flipped.extend(chunk.triangles.iter().map(|&[a, b, c]| [a, c, b]));
                    &flipped[..]
                } else {
                    chunk.triangles
                };
                consume(Chunk { base: chunk.base, positions: placed, new_from: chunk.new_from, triangles })
            };
            self.sweep.push(window, Some(&mut place_chunk))?;
            // Keep the planes from the next window's first on.
            let keep = self.sweep.next_planes().map_or(next.end, |n| n.start);
            self.pending.drain(..(keep - self.from) * plane);
            self.from = keep;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::labels::label_boxes;

    /// A 13x11x17 map: two touching boxes, a ball cut by the border and a lone voxel.
    fn map(geometry: Geometry) -> Volume {
        let dims = [13usize, 11, 17];
        let mut v = vec![0u16; dims.iter().product()];
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let i = x + dims[0] * (y + dims[1] * z);
                    let r2 = (x as f64 - 2.0).powi(2) + (y as f64 - 5.0).powi(2) + (z as f64 - 15.5).powi(2);
                    v[i] = if (3..8).contains(&x) && (2..9).contains(&y) && (1..7).contains(&z) {
                        4
                    } else if (8..12).contains(&x) && (2..9).contains(&y) && (2..12).contains(&z) {
                        9
                    } else if r2 < 9.0 {
                        2
                    } else if [x, y, z] == [10, 1, 14] {
                        7
                    } else {
                        0
                    };
                }
            }
        }
        Volume::new(dims, Samples::U16(v), geometry, Rescale::IDENTITY).unwrap()
    }

    /// The chunks a label's stream gives, fed the map in windows of `read` planes, joined.
    fn streamed(volume: &Volume, label: &LabelBox, space: Space, own: usize, read: usize) -> Mesh {
        let dims = volume.dims();
        let plane = dims[0] * dims[1];
        let mut stream = LabelStream::new(dims, label, space, own);
        let mut mesh = Mesh::default();
        let mut take = |chunk: Chunk<'_>| -> Result<(), ()> {
            assert_eq!(chunk.new_from as usize, mesh.positions.len());
            mesh.positions.extend_from_slice(chunk.new_positions());
            mesh.triangles.extend_from_slice(chunk.triangles);
            Ok(())
        };
        let Samples::U16(all) = volume.samples() else { unreachable!() };
        for z in (0..dims[2]).step_by(read) {
            let end = (z + read).min(dims[2]);
            if end <= stream.planes().start || z >= stream.planes().end {
                continue;
            }
            let window = Samples::U16(all[z * plane..end * plane].to_vec());
            stream.feed(&window, z, volume.geometry(), &mut take).unwrap();
        }
        assert!(stream.is_done());
        mesh
    }

    #[test]
    fn a_label_streamed_in_any_windows_is_the_label_meshed_whole() {
        let mirrored = Geometry::Affine {
            origin: [10.0, -4.0, 2.5],
            axes: [[-0.5, 0.0, 0.0], [0.0, 0.7, 0.1], [0.0, 0.0, 1.25]],
        };
        for geometry in [Geometry::scaled([0.5, 0.7, 1.25]), mirrored] {
            let volume = map(geometry);
            let boxes = label_boxes(&volume).unwrap();
            assert_eq!(boxes.len(), 4);
            for space in [Space::Patient, Space::Index] {
                for label in &boxes {
                    let whole = extract_label(&volume, label, space).unwrap();
                    assert!(!whole.triangles.is_empty());
                    for (own, read) in [(2, 1), (3, 5), (4, 2), (7, 17), (40, 3)] {
                        let mesh = streamed(&volume, label, space, own, read);
                        assert_eq!(mesh.positions, whole.positions, "label {} {own}/{read}", label.label);
                        assert_eq!(mesh.triangles, whole.triangles, "label {} {own}/{read}", label.label);
                    }
                }
            }
        }
    }
}
