//! Print preparation: the mesh stages between extraction and writing, in their fixed order
//! (component selection, smoothing, decimation), each followed by the validation gate, and
//! each measured against the unsmoothed surface. The algorithms are in `mesh`; this runs
//! them, records what they did (`StageRecord`) and tells the observer as each one ends.

use super::{Accuracy, Error, Observer, Settings, StageKind, StageRecord, Summary};
use crate::mesh::{self, check, Mesh};
use std::time::Instant;

/// The validation gate on `mesh`: what the checker finds (boundary edges only when
/// capping), plus a negative enclosed volume on a closed mesh (inward normals).
pub(crate) fn gate(settings: &Settings, findings: &check::Findings, volume: f64) -> Vec<String> {
    let mut defects = findings.defects(settings.cap);
    if findings.is_closed() && volume < 0.0 {
        defects.push(format!("negative enclosed volume {volume:.3} (inward normals)"));
    }
    defects
}

/// How many crossings of a mesh the report locates (`Intersections::first`).
pub(crate) const CROSSINGS_LOCATED: usize = 100;

/// The self-intersections of `mesh` as `placement` writes it (its written coordinates, so
/// the locations are in the output frame), when the settings ask (`check` and
/// `check_intersections`); and the time taken.
pub(crate) fn crossings(
    settings: &Settings,
    mesh: &Mesh,
    placement: &crate::io::Placement,
) -> (Option<mesh::Intersections>, std::time::Duration) {
    let started = Instant::now();
    if !(settings.check && settings.check_intersections) {
        return (None, started.elapsed());
    }
    let found = if placement.is_identity() {
        mesh::self_intersections(&mesh.positions, &mesh.triangles, CROSSINGS_LOCATED)
    } else {
        use rayon::prelude::*;
        let placed: Vec<[f32; 3]> = mesh.positions.par_iter().map(|&p| placement.apply(p)).collect();
        mesh::self_intersections(&placed, &mesh.triangles, CROSSINGS_LOCATED)
    };
    (Some(found), started.elapsed())
}

/// The gate's defect for the crossings `found` ("12 pairs of crossing triangles"), if any.
pub(crate) fn crossing_defect(found: Option<&mesh::Intersections>) -> Option<String> {
    let pairs = found?.pairs;
    match pairs {
        0 => None,
        1 => Some("1 pair of crossing triangles".into()),
        n => Some(format!("{n} pairs of crossing triangles")),
    }
}

/// Records a stage that made `mesh` (measuring `area, volume`) from `before` triangles in
/// `seconds`: the gate on it (unless checking is off), whose findings stand for the final
/// check when this is the last stage, its record in `summary.prep` (told to `observer`),
/// and the mesh's counts and measures in `summary`.
///
/// # Errors
/// Under `strict`, `GateFailed` when the gate finds a defect; without it the defects are a
/// warning (and recorded).
pub(super) fn record(
    settings: &Settings,
    observer: &dyn Observer,
    summary: &mut Summary,
    mesh: &Mesh,
    (area, volume): (f64, f64),
    (seconds, before): (f64, usize),
    kind: StageKind,
) -> Result<(), Error> {
    let findings = settings.check.then(|| check::validate(mesh));
    let defects = findings.as_ref().map_or_else(Vec::new, |r| gate(settings, r, volume));
    summary.findings = findings;
    let after = kind.describe();
    let record =
        StageRecord { seconds, triangles: (before, mesh.triangle_count()), defects: defects.clone(), kind };
    observer.stage_done(&record);
    summary.prep.push(record);
    summary.triangle_count = mesh.triangle_count();
    summary.vertex_count = mesh.vertex_count();
    summary.area = area;
    summary.volume = volume;
    if defects.is_empty() {
        return Ok(());
    }
    if settings.strict {
        return Err(Error::GateFailed { after, defects });
    }
    log::warn!("after {after} the mesh has defects: {}", defects.join(", "));
    Ok(())
}

/// Area and volume change (percent of the reference's) and deviation from the reference.
/// `measured` is the mesh's own (area, volume).
pub(super) fn accuracy(
    mesh: &Mesh,
    measured: (f64, f64),
    reference: (f64, f64),
    index: &mesh::SurfaceIndex,
) -> Accuracy {
    accuracy_of(measured, reference, mesh::deviation(mesh, index))
}

/// The accuracy of a mesh measuring `measured` (area, volume) against the `reference`'s,
/// at `deviation` from it.
pub(super) fn accuracy_of(
    measured: (f64, f64),
    reference: (f64, f64),
    deviation: mesh::Deviation,
) -> Accuracy {
    let (area, volume) = measured;
    let pct = |now: f64, was: f64| if was != 0.0 { 100.0 * (now - was) / was } else { 0.0 };
    Accuracy {
        volume_change_pct: pct(volume, reference.1),
        area_change_pct: pct(area, reference.0),
        deviation,
    }
}

/// Runs the print-preparation stages of `settings.prep` on `mesh` in their fixed order
/// (components, smoothing, decimation), each followed by the validation gate, and records
/// what each did in `summary.prep`; the mesh's counts and measures in `summary` become
/// those of the result. On a gate error `mesh` is the output of the stage that failed.
///
/// # Errors
/// Under `strict`, `GateFailed` when a stage's output has a defect; without it the defects
/// are a warning (and recorded).
///
/// # Cost
/// Each stage's own (see `mesh`), plus a validation per stage. With smoothing or
/// decimation, a grid of the unsmoothed surface (`SurfaceIndex`: about 20 bytes per
/// triangle and 12 per vertex) for the deviation, and with both a second one of the
/// smoothed surface: during the decimation for an error budget, else after it (for the
/// deviation from the decimation's input, once the decimation's state is freed).
pub fn prepare(
    settings: &Settings,
    mesh: &mut Mesh,
    summary: &mut Summary,
    observer: &dyn Observer,
) -> Result<(), Error> {
    let prep = &settings.prep;
    if !prep.is_active() {
        return Ok(());
    }
    let record = |summary: &mut Summary,
                  mesh: &Mesh,
                  measured: (f64, f64),
                  started: Instant,
                  before: usize,
                  kind: StageKind| {
        record(settings, observer, summary, mesh, measured, (started.elapsed().as_secs_f64(), before), kind)
    };
    if prep.select.is_active() {
        observer.stage("components");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let (kept, list) = mesh::select_components(mesh, &prep.select);
        *mesh = kept;
        let measured = mesh::area_and_volume(mesh);
        record(summary, mesh, measured, started, before, StageKind::Components(list))?;
    }
    if prep.smooth.is_none() && prep.decimate.is_none() {
        return Ok(());
    }
    let reference = mesh::area_and_volume(mesh);
    let reference_index = mesh::SurfaceIndex::new(mesh);
    let mut smoothed = false;
    if let Some(options) = &prep.smooth {
        // Checked for crossings, the mesh gets none from smoothing.
        let options =
            &mesh::SmoothOptions { keep_apart: settings.check && settings.check_intersections, ..*options };
        observer.stage("smooth");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let stats = mesh::smooth_with_progress(mesh, options, &|done, total| observer.advance(done, total));
        let measured = mesh::area_and_volume(mesh);
        let accuracy = accuracy(mesh, measured, reference, &reference_index);
        record(
            summary,
            mesh,
            measured,
            started,
            before,
            StageKind::Smooth { options: *options, stats, accuracy },
        )?;
        smoothed = true;
    }
    if let Some(d) = &prep.decimate {
        observer.stage("decimate");
        let started = Instant::now();
        let before = mesh.triangle_count();
        let target_triangles = target_triangles(d, before);
        // The error budget is measured against the decimation's input: its index is needed
        // during the decimation only with a budget (and after smoothing: without it the
        // input is the reference). Without a budget it is built after the decimation, when
        // the decimation's own state is gone, for the deviation from the input.
        let budget_index = (smoothed && d.max_error_mm.is_some()).then(|| mesh::SurfaceIndex::new(mesh));
        let surface = budget_index.as_ref().unwrap_or(&reference_index);
        // Checked for crossings, the mesh gets none from decimation.
        let keep_apart = settings.check && settings.check_intersections;
        let options = mesh::DecimateOptions { target_triangles, max_error: d.max_error_mm, keep_apart };
        let (out, stats) = mesh::decimate_with_progress(mesh, &options, Some(surface), &|done, total| {
            observer.advance(done, total)
        });
        let measured = mesh::area_and_volume(&out);
        let accuracy = accuracy(&out, measured, reference, &reference_index);
        let kind =
            decimation(d, (target_triangles, stats, accuracy), &out, mesh, budget_index.as_ref(), smoothed);
        *mesh = out;
        record(summary, mesh, measured, started, before, kind)?;
    }
    Ok(())
}

/// The record of decimation `d` (to its target, with its statistics and accuracy against
/// the unsmoothed surface) that made `out` from `input`: with its deviation from `input`,
/// measured against `budget`, the grid of `input` its error budget used, when there was
/// one (else a grid of `input` made now after smoothing; without smoothing `input` is the
/// unsmoothed surface, and the deviation the accuracy's).
pub(super) fn decimation(
    d: &super::Decimation,
    (target_triangles, stats, accuracy): (usize, mesh::DecimateStats, Accuracy),
    out: &Mesh,
    input: &Mesh,
    budget: Option<&mesh::SurfaceIndex>,
    smoothed: bool,
) -> StageKind {
    let from_input = match (budget, smoothed) {
        (Some(index), _) => mesh::deviation(out, index),
        (None, true) => mesh::deviation(out, &mesh::SurfaceIndex::new(input)),
        (None, false) => accuracy.deviation,
    };
    StageKind::Decimate { target_triangles, max_error_mm: d.max_error_mm, stats, accuracy, from_input }
}

/// The triangle count decimation `d` of a mesh of `before` triangles stops at (0: none):
/// the ratio's count or the target, the larger with both.
pub(super) fn target_triangles(d: &super::Decimation, before: usize) -> usize {
    let by_ratio = d.ratio.map(|r| (before as f64 * r).floor() as usize);
    match (by_ratio, d.target_triangles) {
        (Some(a), Some(b)) => a.max(b),
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => 0,
    }
}
