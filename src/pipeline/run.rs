//! `run`: one job from input to outcome, through every stage, for a single mesh or a label
//! map. The command, a batch and a Rust caller all come through here; nothing else strings
//! the stages together.

use super::report::{self, OutputInfo};
use super::{
    check_and_write, extract, labels, load, normals_for, prepare, Destination, Error, InputInfo, Job,
    MeshOutcome, Observer, Outcome, Output, Refusal, Settings, Summary, Target,
};
use crate::io::{self, Placement};
use crate::mesh::{self, Mesh};
use crate::volume::Volume;
use std::io::Write;
use std::time::Instant;

/// Runs `job` with `settings`: load, extract (or mesh each label), prepare, check, write the
/// mesh and the report.
///
/// A mesh that the validation gate refuses under `settings.strict` is not an error: the
/// outcome says so (`MeshOutcome::refused`, `LabelsSummary::refused`), no file is kept for
/// it, and the report is still written. An `Output::Estimate` job writes neither mesh nor
/// report; its outcome carries the sizes.
///
/// # Errors
/// `OutputKind` when the output does not fit the settings (a folder is for label maps and
/// only for them); any error of `load`, `extract`, `prepare`, `check_and_write` and
/// `mesh_labels`; `LabelNames` for an unreadable names file; `Report` or `ReportStream` when
/// the report cannot be written.
///
/// # Cost
/// The stages' own; the volume is freed before the mesh stages. With a report, one
/// components pass over the final mesh (union-find, O(triangles)).
pub fn run(settings: &Settings, job: Job, observer: &dyn Observer) -> Result<Outcome, Error> {
    let Job { input, output, report, command_line } = job;
    match (&settings.labels, &output) {
        (Some(_), Output::Folder(_)) | (None, Output::File(_) | Output::Stream(_) | Output::Estimate) => {}
        (labels, _) => return Err(Error::OutputKind { labels: labels.is_some() }),
    }
    let names = match settings.labels.as_ref().and_then(|l| l.names_file.as_deref()) {
        Some(path) => io::read_label_names(path).map_err(Error::LabelNames)?,
        None => Default::default(),
    };
    io::set_memory_limit(settings.max_memory.or_else(io::available_memory).unwrap_or(u64::MAX));
    observer.stage("load");
    let started = Instant::now();
    let (volume, info) = load(settings, &input, observer)?;
    let load_time = started.elapsed();
    if let (Some(selection), Output::Folder(folder)) = (&settings.labels, &output) {
        let mut summary = labels::mesh_labels(settings, &volume, &info, selection, &names, folder, observer)?;
        summary.load_seconds = load_time.as_secs_f64();
        if let Some(target) = report {
            write_report(&report::build_labels(settings, &summary, &command_line), target)?;
        }
        return Ok(Outcome::Labels(summary));
    }
    let output_path = output.display_path().unwrap_or_default();
    let (mesh, mut outcome) = mesh_one(settings, volume, info, output, observer)?;
    outcome.summary.timings.load = load_time;
    if let Some(target) = report.filter(|_| outcome.estimate.is_none()) {
        // Measured here, only for the report: the command's summary line needs neither.
        let summary = &mut outcome.summary;
        let placement = Placement::offset(settings.frame, summary.center_offset.unwrap_or([0.0; 3]));
        summary.bounding_box = placement.bounds(&mesh);
        let closed_manifold = summary.findings.as_ref().is_some_and(|f| f.is_closed() && f.is_manifold());
        summary.components = mesh::components(&mesh, closed_manifold);
        drop(mesh);
        let written =
            OutputInfo { path: output_path, format: settings.format, kept: outcome.refused.is_none() };
        write_report(&report::build(settings, &outcome.summary, &written, &command_line), target)?;
    }
    Ok(Outcome::Mesh(outcome))
}

/// The single-mesh stages: extract, normals from the field, prepare, then check and write
/// (or estimate). Returns the final mesh (for the report's measures) and the outcome.
fn mesh_one(
    settings: &Settings,
    volume: Volume,
    info: InputInfo,
    output: Output,
    observer: &dyn Observer,
) -> Result<(Mesh, MeshOutcome), Error> {
    let (mut mesh, mut summary) = extract(settings, &info.path, &volume, observer)?;
    summary.input = info;
    let field_normals = normals_for(settings, &volume, &mesh)?;
    // The checker's scratch can reuse the volume's memory.
    drop(volume);
    let outcome = |summary: Summary, refused| MeshOutcome { summary, refused, estimate: None };
    match prepare(settings, &mut mesh, &mut summary, observer) {
        Ok(()) => {}
        Err(Error::GateFailed { after, defects }) => {
            summary.defects = defects.clone();
            return Ok((mesh, outcome(summary, Some(Refusal { after, defects }))));
        }
        Err(e) => return Err(e),
    }
    let normals = field_normals.or_else(|| {
        (settings.normals && settings.prep.is_active()).then(|| mesh::area_weighted_normals(&mesh))
    });
    let written = match output {
        Output::Estimate => {
            let placement = if settings.center {
                Placement::centred(settings.frame, &mesh)
            } else {
                Placement::new(settings.frame)
            };
            let estimate = io::estimate_sizes(&mesh, &placement, normals.as_deref());
            return Ok((mesh, MeshOutcome { summary, refused: None, estimate: Some(estimate) }));
        }
        Output::File(path) => check_and_write(
            settings,
            &mesh,
            normals.as_deref(),
            &mut summary,
            Destination::File(&path),
            observer,
        ),
        Output::Stream(stream) => {
            let mut out = std::io::BufWriter::with_capacity(1 << 20, stream);
            let destination = Destination::Stream(&mut out);
            check_and_write(settings, &mesh, normals.as_deref(), &mut summary, destination, observer)
                .and_then(|()| out.flush().map_err(Error::Stream))
        }
        Output::Folder(_) => return Err(Error::OutputKind { labels: false }),
    };
    let refused = match written {
        Ok(()) => None,
        Err(Error::GateFailed { after, defects }) => Some(Refusal { after, defects }),
        Err(e) => return Err(e),
    };
    Ok((mesh, outcome(summary, refused)))
}

/// Writes the report `doc` (pretty JSON, one trailing newline) to `target`.
fn write_report(doc: &serde_json::Value, target: Target) -> Result<(), Error> {
    let text = serde_json::to_string_pretty(doc).expect("a JSON value always formats") + "\n";
    match target {
        Target::File(path) => io::write_text_file(&path, &text).map_err(Error::Report),
        Target::Stream(mut out) => {
            out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(Error::ReportStream)
        }
    }
}
