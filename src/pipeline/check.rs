//! The last step: the invariant check, run on a second thread while the mesh is formatted
//! and written, and the validation gate that decides whether the file is kept. Under
//! `strict` a refused file is removed before it is renamed into place.

use super::prepare::gate;
use super::{Error, Observer, Settings, Summary};
use crate::io::{self, Placement};
use crate::mesh::{check, Mesh};
use std::path::Path;
use std::time::Instant;

/// Where the mesh goes.
pub enum Destination<'a> {
    /// A file, written through a temporary file renamed into place.
    File(&'a Path),
    /// A stream, such as standard output.
    Stream(&'a mut dyn std::io::Write),
}

/// Where `stage` writes: a file output made before the work (`run` makes it before loading,
/// so a bad path fails at once), or a stream.
pub(crate) enum Sink<'a> {
    File(io::OutputFile),
    Stream(&'a mut dyn std::io::Write),
}

/// Checks the mesh (when the settings ask for it) while writing it: the checker runs on a
/// second thread (and the rayon pool) as the writer formats and writes. Findings already in
/// `summary.findings` (the last mesh stage's gate, from `prepare`, on this same mesh) are
/// used instead of checking again. The findings, the gate's defects, the centring offset
/// and both times go into `summary`.
///
/// # Errors
/// `Write` for a file, `Stream` for a stream; under `strict`, `GateFailed` when the gate
/// found a defect (the file is then not kept).
pub fn check_and_write(
    settings: &Settings,
    mesh: &Mesh,
    normals: Option<&[[f32; 3]]>,
    summary: &mut Summary,
    destination: Destination<'_>,
    observer: &dyn Observer,
) -> Result<(), Error> {
    let sink = match destination {
        Destination::File(path) => Sink::File(io::OutputFile::prepare(path)?),
        Destination::Stream(out) => Sink::Stream(out),
    };
    if let Some(pending) = stage(settings, mesh, normals, summary, sink, observer)? {
        pending.commit()?;
    }
    Ok(())
}

/// `check_and_write` up to the rename: a file's data is written and on disk, and the
/// pending file is returned for the caller to commit (with the report, in `run`); `None`
/// for a stream.
pub(crate) fn stage(
    settings: &Settings,
    mesh: &Mesh,
    normals: Option<&[[f32; 3]]>,
    summary: &mut Summary,
    sink: Sink<'_>,
    observer: &dyn Observer,
) -> Result<Option<io::Pending>, Error> {
    observer.stage("write");
    let prepared = summary.findings.take();
    let placement = if settings.center {
        Placement::centred(settings.frame, mesh)
    } else {
        Placement::new(settings.frame)
    };
    let volume = summary.volume;
    let gate = |findings: &Option<check::Findings>| -> Vec<String> {
        findings.as_ref().map_or_else(Vec::new, |r| gate(settings, r, volume))
    };
    let (findings, check_time, written, write_time) = std::thread::scope(|scope| {
        let checker = scope.spawn(|| {
            let started = Instant::now();
            let findings = prepared.or_else(|| settings.check.then(|| check::validate(mesh)));
            (findings, started.elapsed())
        });
        let started = Instant::now();
        let part =
            settings.colour.map(|c| io::Part::whole("mesh", c, mesh.vertex_count(), mesh.triangle_count()));
        let out = io::MeshOut { parts: part.as_slice(), ..io::MeshOut::new(mesh, normals) };
        // In MiB: the bar counts them.
        let progress =
            |done: u64, total: u64| observer.advance((done >> 20) as usize, total.div_ceil(1 << 20) as usize);
        let written = match sink {
            Sink::File(file) => io::write_mesh_to(out, settings.format, &placement, file, &progress)
                .map(Some)
                .map_err(Error::Write),
            Sink::Stream(stream) => {
                io::write_mesh_counted(out, settings.format, &placement, stream, &progress)
                    .map(|_| None)
                    .map_err(|(source, written)| Error::Stream { written, source })
            }
        };
        // The time to write the data, not the wait for the checker.
        let write_time = started.elapsed();
        let (findings, check_time) = checker.join().expect("the mesh checker does not panic");
        (findings, check_time, written, write_time)
    });
    summary.center_offset = settings.center.then_some(placement.offset);
    let defects = gate(&findings);
    summary.defects = defects.clone();
    summary.findings = findings;
    summary.timings.check = check_time;
    summary.timings.write = write_time;
    let pending = written?;
    summary.bytes_written = pending.as_ref().map_or(0, io::Pending::bytes);
    if settings.strict && !defects.is_empty() {
        // Dropping the pending file removes it.
        let after = summary.prep.last().map_or("extraction", |r| r.kind.describe());
        return Err(Error::GateFailed { after, defects });
    }
    Ok(pending)
}
