//! Extraction: the value-range checks that tell an iso outside the data before any work, the
//! isosurface itself (`mc33`), and the vertex normals from the field's gradient.

use super::{Error, Observer, Settings, Streamed, Summary, Timings};
use crate::io::{self, Frame, PlaneSource};
use crate::mc33::{self, ExtractOptions, Space};
use crate::mesh::{Chunk, Mesh};
use crate::volume::{Samples, Volume};
use std::ops::Range;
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

/// The most bytes one window of a streamed volume takes: a quarter of the memory limit
/// (two windows exist at once, and the mesh needs the rest), at most 256 MiB (enough to
/// keep both cores busy, and to read the disk in large pieces).
const MAX_WINDOW_BYTES: u64 = 256 << 20;

/// The most planes per window of a mesh that is smoothed as it streams.
const SMOOTHED_WINDOW_PLANES: usize = 17;

/// Planes per window for `planes` under `memory_limit`: at least two.
pub(crate) fn window_planes(planes: &PlaneSource, memory_limit: u64) -> usize {
    let budget = (memory_limit / 4).min(MAX_WINDOW_BYTES);
    let fit = (budget / planes.plane_bytes().max(1)).min(planes.dims()[2] as u64) as usize;
    fit.max(2)
}

/// What takes a streamed mesh chunk by chunk: each chunk, and with `streams_field_normals`
/// the normals from the field of its new vertices.
pub(crate) type Take<'a> = dyn FnMut(Chunk<'_>, Option<&[[f32; 3]]>) -> Result<(), Error> + 'a;

/// Whether the vertex normals `settings` ask for are the field's gradient (not print
/// preparation's area-weighted ones, nor a label's): made during a streamed extraction,
/// window by window (`mc33::extract_planes_with_normals_to`).
pub(crate) fn streams_field_normals(settings: &Settings) -> bool {
    settings.normals && !settings.prep.is_active() && settings.labels.is_none()
}

/// `extract` for a volume read in windows of planes (`load` opened it so): the same mesh
/// and summary, with the value-range checks made once every sample has been read (the
/// range is only known then); and how it was streamed. With `streams_field_normals`, the
/// normals from the field too, those `field_normals` gives.
///
/// With `consume`, the mesh is not kept: each window's chunk goes to `consume` (with its
/// normals), and the mesh returned is empty; the summary then has the counts but not the
/// area and volume (the consumer measures them). `emptied` says that the checks turned the
/// surface into an empty mesh (`allow_empty` with an iso outside the values): what
/// `consume` was given is then not the result.
///
/// # Errors
/// As `extract`; `Read` for a window that cannot be read; `Interrupted` once a stop was
/// requested (checked before each window); the errors of `consume`.
pub(crate) fn extract_streamed(
    settings: &Settings,
    input: &Path,
    planes: &PlaneSource,
    observer: &dyn Observer,
    consume: Option<&mut Take<'_>>,
) -> Result<Extracted, Error> {
    observer.stage("extract");
    let started = Instant::now();
    let mut window = window_planes(planes, io::memory_limit());
    if consume.is_some() && settings.prep.smooth.is_some() {
        // Streamed smoothing holds bands of whole chunks: thinner ones keep them small.
        window = window.min(SMOOTHED_WINDOW_PLANES);
    }
    let dims = planes.dims();
    let plane_samples = dims[0] * dims[1];
    let options = ExtractOptions::new().iso(settings.iso).cap(settings.cap).space(settings.space());
    // The stored range and the NaN count of every plane, each plane counted once (the
    // plane two windows share is read twice).
    let mut range: Option<(f64, f64)> = None;
    let mut nan = 0usize;
    let mut counted = 0usize;
    let mut windows = 0usize;
    // Triangles handed out so far (by the consumer, read by the window reader).
    let made = std::sync::atomic::AtomicU64::new(0);
    let held = consume.is_none();
    let with_normals = streams_field_normals(settings);
    // A stop requested (a signal) ends the run at the next window.
    let mut read = |z: Range<usize>, spare: Option<Samples>| -> Result<Samples, Error> {
        if io::stop_requested() {
            return Err(Error::Interrupted);
        }
        let (samples, part) = planes.read_reusing(z.clone(), spare)?;
        windows += 1;
        range = match (range, part) {
            (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
            (r, None) | (None, r) => r,
        };
        let new = counted.max(z.start)..z.end;
        let skip = (new.start - z.start) * plane_samples;
        nan += match &samples {
            Samples::F32(v) => v[skip..].iter().filter(|x| x.is_nan()).count(),
            Samples::F64(v) => v[skip..].iter().filter(|x| x.is_nan()).count(),
            _ => 0,
        };
        counted = counted.max(z.end);
        let triangles = (!held).then(|| made.load(std::sync::atomic::Ordering::Relaxed));
        observer.streamed(counted as u64 * planes.plane_bytes(), planes.volume_bytes(), triangles);
        Ok(samples)
    };
    let progress = |done, total| observer.advance(done, total);
    let (geometry, rescale) = (planes.geometry(), planes.rescale());
    let mut counts = (0usize, 0usize);
    // Held whole with normals, the chunks are gathered into the mesh and its normals.
    let mut gathered = (held && with_normals).then(|| (Mesh::default(), Vec::new()));
    let mut gather = |chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>| -> Result<(), Error> {
        let (mesh, all) = gathered.as_mut().expect("gathering");
        mesh.positions.extend_from_slice(chunk.new_positions());
        mesh.triangles.extend_from_slice(chunk.triangles);
        all.extend_from_slice(normals.expect("the field's normals come with each chunk"));
        Ok(())
    };
    let handed = consume.is_some() || with_normals;
    let mut given = consume;
    let mut consume = |chunk: Chunk<'_>, normals: Option<&[[f32; 3]]>| match given.as_deref_mut() {
        Some(consume) => consume(chunk, normals),
        None => gather(chunk, normals),
    };
    let extracted = if !handed {
        mc33::extract_planes(dims, geometry, rescale, &options, window, &mut read, &progress)
    } else {
        let mut count = |chunk: &Chunk<'_>| {
            counts.0 = chunk.end() as usize;
            counts.1 += chunk.triangles.len();
            made.store(counts.1 as u64, std::sync::atomic::Ordering::Relaxed);
        };
        if with_normals {
            let mut counting = |chunk: Chunk<'_>, normals: &[[f32; 3]]| {
                count(&chunk);
                consume(chunk, Some(normals))
            };
            let extract = mc33::extract_planes_with_normals_to;
            extract(dims, geometry, rescale, &options, window, &mut read, &mut counting, &progress)
        } else {
            let mut counting = |chunk: Chunk<'_>| {
                count(&chunk);
                consume(chunk, None)
            };
            let extract = mc33::extract_planes_to;
            extract(dims, geometry, rescale, &options, window, &mut read, &mut counting, &progress)
        }
        .map(|()| Mesh::default())
    };
    let (mesh, normals) = match gathered {
        Some((mesh, normals)) => (extracted.map(|_| mesh), Some(normals)),
        None => (extracted, None),
    };
    let mesh = mesh.map_err(|e| match e {
        mc33::StreamError::Read(e) | mc33::StreamError::Consume(e) => e,
        mc33::StreamError::TooManyVertices(vertices) => {
            Error::Extract(mc33::Error::TooManyVertices { vertices })
        }
    })?;
    if held {
        counts = (mesh.vertex_count(), mesh.triangle_count());
    }
    let elapsed = started.elapsed();
    if nan > 0 {
        log::warn!("{}: {nan} samples are NaN; they count as outside the surface", input.display());
    }
    let (lo, hi) = range.ok_or_else(|| Error::NoValues { path: input.to_path_buf() })?;
    let (a, b) = (rescale.apply(lo), rescale.apply(hi));
    let (min, max) = (a.min(b), a.max(b));
    let shape = (dims, planes.sample_type(), geometry.spacing_mm());
    let outside = settings.iso < min || settings.iso >= max;
    let streamed = Streamed { window_planes: window, windows, mesh_streamed: !held };
    match (settings.allow_empty, min == max, outside) {
        (true, true, _) | (true, _, true) => {
            let mesh = Mesh::default();
            let summary = Summary::of_mesh(shape, &mesh, (min, max), settings.iso);
            let normals = with_normals.then(Vec::new);
            return Ok(Extracted { mesh, normals, summary, streamed, emptied: true });
        }
        (false, true, _) => return Err(Error::ConstantVolume { value: min }),
        (false, false, true) => return Err(Error::IsoOutOfRange { iso: settings.iso, min, max }),
        _ => {}
    }
    if counts.1 == 0 && !settings.allow_empty {
        return Err(Error::EmptySurface { iso: settings.iso });
    }
    let mut summary = Summary::of_mesh(shape, &mesh, (min, max), settings.iso);
    summary.triangle_count = counts.1;
    summary.vertex_count = counts.0;
    summary.extracted = (counts.1, counts.0);
    summary.timings = Timings { extract: elapsed, ..Timings::default() };
    Ok(Extracted { mesh, normals, summary, streamed, emptied: false })
}

/// What `extract_streamed` gives.
pub(crate) struct Extracted {
    /// The mesh (empty when it went to a consumer).
    pub mesh: Mesh,
    /// The normals from the field of the mesh held whole (`streams_field_normals`).
    pub normals: Option<Vec<[f32; 3]>>,
    pub summary: Summary,
    pub streamed: Streamed,
    /// Whether the checks replaced the surface by an empty mesh.
    pub emptied: bool,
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
