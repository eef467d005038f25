//! The last step: the invariant check, run on a second thread while the mesh is formatted
//! and written, and the validation gate that decides whether the file is kept.

use super::prepare::gate;
use super::{Error, Observer, Settings, Summary};
use crate::io::{self, Placement};
use crate::mesh::{check, Mesh};
use std::path::Path;
use std::time::{Duration, Instant};

/// Where the mesh goes.
pub enum Destination<'a> {
    /// A file, written through a temporary file renamed into place.
    File(&'a Path),
    /// A stream, such as standard output.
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
        let mut checked = None;
        let mut join = Some(checker);
        let mut data_written = None;
        // Called by the file writer after the data is written, before the rename.
        let mut keep = || {
            data_written = Some(started.elapsed());
            let result = join.take().map(|c| c.join().expect("the mesh checker does not panic"));
            let passes = result.as_ref().is_none_or(|(r, _)| !settings.strict || gate(r).is_empty());
            checked = result;
            passes
        };
        let written = match destination {
            Destination::File(path) => io::write_mesh_file(
                io::MeshOut { mesh, normals },
                settings.format,
                &placement,
                path,
                &mut keep,
            )
            .map_err(Error::Write),
            Destination::Stream(out) => {
                io::write_mesh_counted(io::MeshOut { mesh, normals }, settings.format, &placement, out)
                    .map_err(Error::Stream)
                    .map(|bytes| io::Written { bytes, kept: true })
            }
        };
        // The time to write the data, not the wait for the checker before the rename.
        let write_time = data_written.unwrap_or_else(|| started.elapsed());
        let (findings, check_time) = match (checked, join) {
            (Some(r), _) => r,
            (None, Some(c)) => c.join().expect("the mesh checker does not panic"),
            (None, None) => (None, Duration::ZERO),
        };
        (findings, check_time, written, write_time)
    });
    summary.center_offset = settings.center.then_some(placement.offset);
    let defects = gate(&findings);
    summary.defects = defects.clone();
    summary.findings = findings;
    summary.timings.check = check_time;
    summary.timings.write = write_time;
    summary.bytes_written = written?.bytes;
    if settings.strict && !defects.is_empty() {
        let after = summary.prep.last().map_or("extraction", |r| r.kind.describe());
        return Err(Error::GateFailed { after, defects });
    }
    Ok(())
}
