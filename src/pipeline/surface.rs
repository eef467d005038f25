//! Extraction: the value-range checks that tell an iso outside the data before any work, the
//! isosurface itself (`mc33`), and the vertex normals from the field's gradient.

use super::{Error, Observer, Settings, Summary, Timings};
use crate::io::Frame;
use crate::mc33::{self, ExtractOptions, Space};
use crate::mesh::Mesh;
use crate::volume::Volume;
use std::path::Path;
use std::time::Instant;

/// Extracts and measures the surface of `volume`. The check is done by
/// `check_and_write`: drop the volume first (the checker's scratch then reuses its memory).
///
/// With `allow_empty`, an iso outside the values (below every sample, where all would be
/// inside, or at or above every sample) and a constant volume give an empty mesh, not
/// extracted.
///
/// # Errors
/// `NoValues`; unless `allow_empty`: `ConstantVolume`, `IsoOutOfRange` for an iso outside
/// the values, and `EmptySurface` when the mesh is empty anyway.
pub fn extract(
    settings: &Settings,
    input: &Path,
    volume: &Volume,
    observer: &dyn Observer,
) -> Result<(Mesh, Summary), Error> {
    observer.stage("extract");
    let (min, max) = volume.value_range().ok_or_else(|| Error::NoValues { path: input.to_path_buf() })?;
    let outside = settings.iso < min || settings.iso >= max;
    match (settings.allow_empty, min == max, outside) {
        (true, true, _) | (true, _, true) => {
            let mesh = Mesh::default();
            let summary = Summary::of_extracted(volume, &mesh, (min, max), settings.iso);
            return Ok((mesh, summary));
        }
        (false, true, _) => return Err(Error::ConstantVolume { value: min }),
        (false, false, true) => return Err(Error::IsoOutOfRange { iso: settings.iso, min, max }),
        _ => {}
    }
    let mut timings = Timings::default();
    let started = Instant::now();
    let options = ExtractOptions::new().iso(settings.iso).cap(settings.cap).space(settings.space());
    let mesh = mc33::extract_with_progress(volume, &options, &|done, total| observer.advance(done, total))?;
    timings.extract = started.elapsed();
    if mesh.is_empty() && !settings.allow_empty {
        return Err(Error::EmptySurface { iso: settings.iso });
    }
    let mut summary = Summary::of_extracted(volume, &mesh, (min, max), settings.iso);
    summary.timings = timings;
    Ok((mesh, summary))
}

/// Unit outward vertex normals of `mesh` (as `extract` made it from `volume`), from the
/// field's gradient, in the internal frame of the positions.
///
/// # Errors
/// `Extract` when the index-space extraction fails.
///
/// # Cost
/// For a patient-space mesh, a second extraction in index space (the same vertices in the
/// same order) and 12 bytes per vertex while it lasts; then 8 central differences per vertex.
pub fn field_normals(settings: &Settings, volume: &Volume, mesh: &Mesh) -> Result<Vec<[f32; 3]>, Error> {
    if settings.frame == Frame::Voxel {
        return Ok(mc33::gradient_normals(volume, &mesh.positions, Space::Index));
    }
    let options = ExtractOptions::new().iso(settings.iso).cap(settings.cap).space(Space::Index);
    let index = mc33::extract(volume, &options)?;
    debug_assert_eq!(index.positions.len(), mesh.positions.len());
    Ok(mc33::gradient_normals(volume, &index.positions, Space::Patient))
}

/// The normals to write: from the field's gradient for an extracted mesh, from the mesh
/// (area-weighted) once print preparation has moved or dropped vertices. `None` unless
/// `settings.normals`.
///
/// # Errors
/// As `field_normals`.
pub fn normals_for(
    settings: &Settings,
    volume: &Volume,
    mesh: &Mesh,
) -> Result<Option<Vec<[f32; 3]>>, Error> {
    if !settings.normals || settings.prep.is_active() {
        return Ok(None);
    }
    field_normals(settings, volume, mesh).map(Some)
}
