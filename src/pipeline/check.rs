//! The last step: the invariant check, run on a second thread while the mesh is formatted
//! and written, and the validation gate that decides whether the file is kept. Under
//! `strict` a refused file is removed before it is renamed into place.

use super::prepare::{crossing_defect, crossings, gate};
use super::{Error, Observer, Settings, Summary, WrittenPart};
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

/// Whether a mesh's parts go apart into a format that keeps parts apart: `keep_largest`
/// of more than one, a single surface (not labels).
pub(super) fn keeps_parts(settings: &Settings) -> bool {
    settings.labels.is_none() && settings.prep.select.keep_largest.is_some_and(|n| n > 1)
}

/// Whether a mesh's parts are written apart (`split`): `keeps_parts` and a format that
/// keeps parts apart.
pub(super) fn writes_parts(settings: &Settings) -> bool {
    keeps_parts(settings) && settings.format.stores_parts()
}

/// A mesh split into its parts for the file (`mesh::split_parts`), with its normals in the
/// split order, the parts named "part 1" and on, largest first, in the palette's colours
/// unless `colour`, and what the report says of each; `None` when the mesh has one part
/// (or cannot be split: then it is written as one).
#[allow(clippy::type_complexity)]
fn split(
    mesh: &Mesh,
    normals: Option<&[[f32; 3]]>,
    colour: Option<io::Rgba>,
) -> Option<(Mesh, Option<Vec<[f32; 3]>>, Vec<io::Part>, Vec<WrittenPart>)> {
    let (split, ranges, old_of) = crate::mesh::split_parts(mesh)?;
    if ranges.len() < 2 {
        return None;
    }
    let normals = normals.map(|n| old_of.iter().map(|&v| n[v as usize]).collect());
    let parts: Vec<io::Part> = ranges
        .iter()
        .enumerate()
        .map(|(k, r)| io::Part {
            name: format!("part {}", k + 1),
            colour: Some(colour.unwrap_or_else(|| io::palette(k as i64 + 1))),
            vertices: r.vertices.clone(),
            triangles: r.triangles.clone(),
        })
        .collect();
    let written = parts
        .iter()
        .zip(&ranges)
        .map(|(p, r)| WrittenPart {
            name: p.name.clone(),
            colour: p.colour,
            triangles: r.triangles.len(),
            vertices: r.vertices.len(),
            volume: r.volume,
        })
        .collect();
    Some((split, normals, parts, written))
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
    let (findings, check_time, written, write_time, parts, (crossed, crossing_time)) =
        std::thread::scope(|scope| {
            let checker = scope.spawn(|| {
                let started = Instant::now();
                let findings = prepared.or_else(|| settings.check.then(|| check::validate(mesh)));
                let check_time = started.elapsed();
                (findings, check_time, crossings(settings, mesh, &placement))
            });
            let started = Instant::now();
            // The parts the selection kept, apart, for a file that keeps parts apart.
            let split = writes_parts(settings).then(|| split(mesh, normals, settings.colour)).flatten();
            let (mesh, normals, parts, written_parts) = match split {
                Some((split, normals, parts, written)) => {
                    (std::borrow::Cow::Owned(split), normals.map(std::borrow::Cow::Owned), parts, written)
                }
                None => {
                    let part = settings
                        .colour
                        .map(|c| io::Part::whole("mesh", c, mesh.vertex_count(), mesh.triangle_count()));
                    let normals = normals.map(std::borrow::Cow::Borrowed);
                    (std::borrow::Cow::Borrowed(mesh), normals, part.into_iter().collect(), Vec::new())
                }
            };
            let out = io::MeshOut { parts: &parts, ..io::MeshOut::new(&mesh, normals.as_deref()) };
            // In MiB: the bar counts them.
            let progress = |done: u64, total: u64| {
                observer.advance((done >> 20) as usize, total.div_ceil(1 << 20) as usize)
            };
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
            let (findings, check_time, crossed) = checker.join().expect("the mesh checker does not panic");
            (findings, check_time, written, write_time, written_parts, crossed)
        });
    summary.parts = parts;
    summary.center_offset = settings.center.then_some(placement.offset);
    let mut defects = gate(&findings);
    defects.extend(crossing_defect(crossed.as_ref()));
    summary.defects = defects.clone();
    summary.findings = findings;
    summary.intersections = crossed;
    summary.timings.check = check_time;
    summary.timings.intersections = crossing_time;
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
