//! Print preparation of the label meshes of one map together: joint smoothing and joint
//! decimation (`mesh::smooth_parts`, `mesh::decimate_parts`), so that labels that shared
//! faces when extracted still share them, vertex for vertex, after each stage (no gap and
//! no overlap opens between them). `labels.rs` runs component selection on each label
//! first, as for one mesh, then this.
//!
//! Each stage is followed by every part's validation gate and recorded in every part's
//! summary as `prepare` records it for one mesh (its own statistics, its accuracy against
//! its own unsmoothed surface), with the joint stage's wall time. A part the gate refuses
//! under `strict` is left as that stage made it and takes no part in later stages. All the
//! parts are held in memory together, with a grid of each one's unsmoothed surface.

use super::prepare::{accuracy, decimation, record, target_triangles};
use super::{Error, Observer, Settings, Silent, StageKind, Summary};
use crate::mc33;
use crate::mesh::{self, DecimateOptions, JointPart, Mesh, SurfaceIndex};
use rayon::prelude::*;
use std::time::Instant;

/// Whether a label run of `labels` labels with `settings` prepares them together: with
/// smoothing or decimation and more than one label.
pub(super) fn together(settings: &Settings, labels: usize) -> bool {
    (settings.prep.smooth.is_some() || settings.prep.decimate.is_some()) && labels > 1
}

/// One label's mesh on its way through the joint stages.
pub(super) struct Part {
    /// The mesh (after each stage, that stage's output).
    pub(super) mesh: Mesh,
    /// Its counts, measures and stage records.
    pub(super) summary: Summary,
    /// False once the gate refused it (`strict`).
    pub(super) kept: bool,
}

/// A part's decimation: its result, statistics, target and budget surface.
type Decimated = (Mesh, mesh::DecimateStats, usize, Option<SurfaceIndex>);

/// What the joint stages found the parts share.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct JointRecord {
    /// Joint smoothing's shared vertices, when it ran.
    pub smooth: Option<mesh::Sharing>,
    /// Joint decimation's shared triangles, when it ran.
    pub decimate: Option<mesh::SharedFaces>,
}

/// The error for parts with 2^32 vertices or more together.
fn too_many(e: mesh::TooManyVertices) -> Error {
    Error::Extract(mc33::Error::TooManyVertices { vertices: e.0 })
}

/// The gate on `part` after a stage; a refusal (`strict`) leaves it out from here on.
fn gate_part(
    settings: &Settings,
    part: &mut Part,
    measured: (f64, f64),
    time: (f64, usize),
    kind: StageKind,
) -> Result<(), Error> {
    match record(settings, &Silent, &mut part.summary, &part.mesh, measured, time, kind) {
        Err(Error::GateFailed { defects, .. }) => {
            part.summary.defects = defects;
            part.kept = false;
            Ok(())
        }
        other => other,
    }
}

/// Runs the smoothing and decimation of `settings.prep` on the kept ones of `parts`
/// together, each stage followed by each part's gate: what they shared.
///
/// # Errors
/// `Extract` (`TooManyVertices`) when the parts hold 2^32 vertices or more together. A part
/// the gate refuses is not an error: it says `kept: false`.
///
/// # Cost
/// The joint stages' (`mesh::smooth_parts`, `mesh::decimate_parts`); a `SurfaceIndex` per
/// part for its accuracy (about 20 bytes per triangle and 12 per vertex), all at once, and
/// with both stages and a budget a second one of each smoothed part during the decimation.
pub(super) fn prepare_parts(
    settings: &Settings,
    parts: &mut [Part],
    observer: &dyn Observer,
) -> Result<JointRecord, Error> {
    let prep = &settings.prep;
    let mut joint = JointRecord::default();
    if prep.smooth.is_none() && prep.decimate.is_none() {
        return Ok(joint);
    }
    let references: Vec<Option<((f64, f64), SurfaceIndex)>> = parts
        .par_iter()
        .map(|p| p.kept.then(|| (mesh::area_and_volume(&p.mesh), SurfaceIndex::new(&p.mesh))))
        .collect();
    let live = |parts: &[Part]| -> Vec<usize> { (0..parts.len()).filter(|&k| parts[k].kept).collect() };
    let progress = |done: usize, total: usize| observer.advance(done, total);
    if let Some(options) = &prep.smooth {
        // Checked for crossings, the meshes get none from smoothing.
        let options =
            &mesh::SmoothOptions { keep_apart: settings.check && settings.check_intersections, ..*options };
        observer.stage("smooth");
        let started = Instant::now();
        let live = live(parts);
        let mut meshes: Vec<Mesh> = live.iter().map(|&k| std::mem::take(&mut parts[k].mesh)).collect();
        let smoothed = mesh::smooth_parts(&mut meshes, options, &progress);
        for (&k, m) in live.iter().zip(meshes) {
            parts[k].mesh = m;
        }
        let (stats, sharing) = smoothed.map_err(too_many)?;
        joint.smooth = Some(sharing);
        let seconds = started.elapsed().as_secs_f64();
        let mut of_part = vec![None; parts.len()];
        for (&k, s) in live.iter().zip(stats) {
            of_part[k] = Some(s);
        }
        parts.par_iter_mut().zip(of_part).zip(&references).try_for_each(|((part, stats), reference)| {
            let (Some(stats), Some((reference, index))) = (stats, reference) else { return Ok(()) };
            let measured = mesh::area_and_volume(&part.mesh);
            let accuracy = accuracy(&part.mesh, measured, *reference, index);
            let kind = StageKind::Smooth { options: *options, stats, accuracy };
            let before = part.mesh.triangle_count();
            gate_part(settings, part, measured, (seconds, before), kind)
        })?;
    }
    if let Some(d) = &prep.decimate {
        observer.stage("decimate");
        let started = Instant::now();
        let smoothed = prep.smooth.is_some();
        let live = live(parts);
        // The budget is measured against the decimation's input: after smoothing, a grid of
        // the smoothed part; else its reference.
        let budgets: Vec<Option<SurfaceIndex>> = live
            .par_iter()
            .map(|&k| (smoothed && d.max_error_mm.is_some()).then(|| SurfaceIndex::new(&parts[k].mesh)))
            .collect();
        let inputs: Vec<JointPart<'_>> = live
            .iter()
            .zip(&budgets)
            .map(|(&k, budget)| {
                let mesh = &parts[k].mesh;
                let target_triangles = target_triangles(d, mesh.triangle_count());
                let surface = budget.as_ref().or(references[k].as_ref().map(|r| &r.1));
                JointPart {
                    mesh,
                    options: DecimateOptions {
                        target_triangles,
                        max_error: d.max_error_mm,
                        keep_apart: settings.check && settings.check_intersections,
                    },
                    surface,
                }
            })
            .collect();
        let (outs, shared) = mesh::decimate_parts(&inputs, &progress).map_err(too_many)?;
        joint.decimate = Some(shared);
        let targets: Vec<usize> = inputs.iter().map(|p| p.options.target_triangles).collect();
        drop(inputs);
        let seconds = started.elapsed().as_secs_f64();
        let mut of_part: Vec<Option<Decimated>> = (0..parts.len()).map(|_| None).collect();
        for (((&k, (out, stats)), target), budget) in live.iter().zip(outs).zip(targets).zip(budgets) {
            of_part[k] = Some((out, stats, target, budget));
        }
        parts.par_iter_mut().zip(of_part).zip(&references).try_for_each(|((part, done), reference)| {
            let (Some((out, stats, target_triangles, budget)), Some((reference, index))) = (done, reference)
            else {
                return Ok(());
            };
            let before = part.mesh.triangle_count();
            let measured = mesh::area_and_volume(&out);
            let accuracy = accuracy(&out, measured, *reference, index);
            let done = (target_triangles, stats, accuracy);
            let kind = decimation(d, done, &out, &part.mesh, budget.as_ref(), smoothed);
            part.mesh = out;
            gate_part(settings, part, measured, (seconds, before), kind)
        })?;
    }
    Ok(joint)
}
