//! The surface of one label of a label map: the 0.5 isosurface of the label's indicator
//! (`volume::labels::indicator`) over the label's bounding box grown by one sample,
//! extracted in index space and placed through the whole volume's geometry.
//!
//! Because every vertex is computed from its index in the whole volume, the vertices of a
//! face two labels share are the same numbers in both meshes (the faces coincide exactly),
//! and the surface is the one the whole-volume indicator would give. Capping closes a label
//! cut by the volume border. It does not smooth, and it does not mesh several labels at
//! once (the caller runs labels in parallel).

use super::{extract, Error, ExtractOptions, Space};
use crate::mesh::Mesh;
use crate::volume::labels::{indicator, LabelBox};
use crate::volume::Volume;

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
    let mut mesh = extract(&region, &ExtractOptions::new().iso(0.5).cap(true).space(Space::Index))?;
    let offset = start.map(|s| s as f64);
    let geometry = volume.geometry();
    for p in &mut mesh.positions {
        let index = [0, 1, 2].map(|k| f64::from(p[k]) + offset[k]);
        *p = match space {
            Space::Index => index.map(|c| c as f32),
            Space::Patient => geometry.index_to_patient(index).map(|c| c as f32),
        };
    }
    if space == Space::Patient && geometry.is_mirroring() {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    Ok(mesh)
}
