//! Label maps: one mesh per label of an integer volume, into a folder or as the parts of
//! one file.
//!
//! Finds the labels and their boxes in one pass (`volume::labels`), checks that every label
//! asked for exists before anything is written, then meshes the labels in parallel: each is
//! the 0.5 isosurface of its indicator over its box (`mc33::extract_label`), so touching
//! labels share their faces exactly and no value is interpolated across labels. Each mesh
//! then goes through the same print-preparation stages and validation gate as a single mesh
//! (`prepare`, the check; smoothing and decimation of several labels run on all of them
//! together, `joint.rs`, so that touching labels keep their shared faces), and the same
//! atomic write (`check_and_write`) to
//! `<folder>/label_<n>.<ext>` or to the label's sanitised name; or, for one file, every
//! label's mesh that is kept becomes a part of it (`io::Part`: its name, or `label_<n>`, and
//! its colour from the names file or the segmentation, else the settings' colour, else
//! `io::palette`), in label
//! order, each with its own vertices, the file written once all are made. The output does
//! not depend on the thread count. `run` calls this for a job whose settings ask for
//! labels; it writes no report (`run` does). A map read in windows of slices is meshed into
//! a folder by `labels_stream.rs`, with the same outcome (but label by label where
//! touching labels are smoothed or decimated); one file holds its parts' meshes in memory
//! until written.

use super::joint::Part;
use super::prepare::gate;
use super::LabelSelection;
use super::{check_and_write, prepare, Destination, Error, InputInfo, Observer, Settings, Silent, Summary};
use crate::io::{self, LabelEntry, Placement, Rgba};
use crate::mc33;
use crate::mesh;
use crate::render;
use crate::volume::labels::{label_boxes, LabelBox};
use crate::volume::{Rescale, Volume};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// What became of one label.
#[derive(Clone, Debug)]
pub struct LabelResult {
    /// The label value.
    pub label: i64,
    /// Its name from the names file or the segmentation, if any.
    pub name: Option<String>,
    /// Its colour, when the output holds it (a part of one file).
    pub colour: Option<Rgba>,
    /// The mesh file (for a part of one file, that file).
    pub path: PathBuf,
    /// Its box and voxel count.
    pub region: LabelBox,
    /// The mesh's counts, measures, stages, check and bytes (as for a single mesh).
    pub summary: Summary,
    /// False when `strict` refused the mesh (no file was left).
    pub kept: bool,
    /// Wall time for this label, seconds.
    pub seconds: f64,
}

/// The whole label run.
#[derive(Clone, Debug)]
pub struct LabelsSummary {
    /// What was read.
    pub input: InputInfo,
    /// The folder the meshes went to, or the one file of them all.
    pub output: PathBuf,
    /// Whether `output` is one file of every label's mesh (else a folder of a file each).
    pub one_file: bool,
    /// The one file's bytes; `None` for a folder (each label's are in its summary), and for
    /// one file that was not written because the gate refused every label.
    pub file_bytes: Option<u64>,
    /// Samples per axis of the label map.
    pub dims: [usize; 3],
    /// Sample type of the label map.
    pub sample_type: &'static str,
    /// Spacing, mm.
    pub spacing_mm: [f64; 3],
    /// Labels in the map (other than 0).
    pub labels_present: usize,
    /// One entry per label meshed, in label order (or the order asked for).
    pub labels: Vec<LabelResult>,
    /// Labels whose mesh `strict` refused (no file was kept for them).
    pub refused: Vec<i64>,
    /// Reading the input.
    pub load_seconds: f64,
    /// Finding the labels and their boxes.
    pub scan_seconds: f64,
    /// Meshing, preparing, checking and writing every label.
    pub mesh_seconds: f64,
    /// The preview picture, when the job asked for one.
    pub preview: Option<super::PreviewInfo>,
    /// What the labels shared through joint smoothing and decimation, when they ran
    /// (`joint.rs`: with smoothing or decimation and more than one label).
    pub joint: Option<super::JointRecord>,
}

/// The labels to mesh, in order, after checking that each one asked for is present.
fn chosen(boxes: &[LabelBox], only: Option<&[i64]>) -> Result<Vec<LabelBox>, Error> {
    let Some(only) = only else { return Ok(boxes.to_vec()) };
    let mut seen = std::collections::HashSet::new();
    only.iter()
        .filter(|&&label| seen.insert(label))
        .map(|&label| {
            boxes
                .iter()
                .find(|b| b.label == label)
                .copied()
                .ok_or_else(|| Error::LabelNotFound { label, present: present_list(boxes) })
        })
        .collect()
}

/// "1, 2, 5 .. 40 (37 labels)".
fn present_list(boxes: &[LabelBox]) -> String {
    const SHOWN: usize = 12;
    let labels: Vec<String> = boxes.iter().map(|b| b.label.to_string()).collect();
    if labels.is_empty() {
        return "none (every sample is 0)".into();
    }
    if labels.len() <= SHOWN {
        return labels.join(", ");
    }
    format!("{} .. {} ({} labels)", labels[..SHOWN - 1].join(", "), labels[labels.len() - 1], labels.len())
}

/// Where a label run's meshes go.
pub enum LabelsOut<'a> {
    /// A file per label in this folder (made when missing).
    Folder(&'a Path),
    /// One file holding every label as a part (a format that `stores_parts`).
    File(io::OutputFile),
}

/// Meshes one label and prepares it: the mesh, its summary, and whether the gate kept it
/// (`strict` refuses a mesh a stage left defective).
fn make_one(
    settings: &Settings,
    volume: &Volume,
    region: &LabelBox,
    input: &InputInfo,
) -> Result<(mesh::Mesh, Summary, bool), Error> {
    let started = Instant::now();
    let mut mesh = mc33::extract_label(volume, region, settings.space())?;
    let mut summary = Summary::of_extracted(volume, &mesh, (0.0, 1.0), 0.5);
    summary.input = input.clone();
    summary.timings.extract = started.elapsed();
    let kept = match prepare(settings, &mut mesh, &mut summary, &Silent) {
        Ok(()) => true,
        Err(Error::GateFailed { defects, .. }) => {
            summary.defects = defects;
            false
        }
        Err(e) => return Err(e),
    };
    Ok((mesh, summary, kept))
}

/// The preview picture the labels' meshes are drawn into as they are made, from any
/// thread (one at a time: each draws on its own thread, holding the lock).
pub(super) struct Drawing {
    preview: Mutex<render::Preview>,
    /// Time spent drawing, all threads told, in nanoseconds.
    nanos: AtomicU64,
}

impl Drawing {
    /// A picture of `size` framed on every label of `labels` (of `volume`).
    pub(super) fn new(
        settings: &Settings,
        size: (usize, usize),
        volume: &Volume,
        labels: &[LabelBox],
    ) -> Drawing {
        let frame = super::preview::labels_frame(settings, volume.geometry(), volume.dims(), labels);
        let preview = render::Preview::new(size.0, size.1, frame, super::preview::units(settings));
        Drawing { preview: Mutex::new(preview), nanos: AtomicU64::new(0) }
    }

    /// Draws `mesh` as part `part` in `colour`.
    fn draw(&self, mesh: &mesh::Mesh, part: usize, colour: [u8; 3]) {
        let started = Instant::now();
        // A thread that panicked holding the lock left a picture no worse than partial.
        let mut preview = self.preview.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        preview.draw_serial(mesh, part as u32, colour);
        drop(preview);
        self.nanos.fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }

    /// The picture, and the seconds spent drawing it.
    pub(super) fn finish(self) -> (render::Preview, f64) {
        let preview = self.preview.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
        (preview, self.nanos.into_inner() as f64 * 1e-9)
    }
}

/// One label to mesh: its box, its place among the labels meshed, its name and colour.
struct Chosen<'a> {
    region: &'a LabelBox,
    part: usize,
    entry: Option<&'a LabelEntry>,
}

/// A label's mesh as the stages left it, its summary, and whether the gate kept it.
type Made = (mesh::Mesh, Summary, bool);

/// Writes the mesh `made` of one label to `path` (when the gate kept it), and draws it:
/// its result, counting `earlier` seconds spent on it before.
fn write_one(
    settings: &Settings,
    chosen: &Chosen<'_>,
    path: &Path,
    made: Made,
    earlier: f64,
    drawing: Option<&Drawing>,
) -> Result<LabelResult, Error> {
    let started = Instant::now();
    let Chosen { region, part, entry } = *chosen;
    let name = entry.map(|e| e.name.as_str());
    let (mesh, mut summary, mut kept) = made;
    if kept {
        let normals = settings.normals.then(|| mesh::area_weighted_normals(&mesh));
        match check_and_write(
            settings,
            &mesh,
            normals.as_deref(),
            &mut summary,
            Destination::File(path),
            &Silent,
        ) {
            Ok(()) => {}
            Err(Error::GateFailed { .. }) => kept = false,
            Err(e) => return Err(e),
        }
    }
    // Label runs refuse centring, so the written coordinates are the frame's.
    summary.bounding_box = Placement::new(settings.frame).bounds(&mesh);
    if let Some(drawing) = drawing {
        let colour = super::preview::label_colour(settings, entry, region.label);
        drawing.draw(&mesh, part, super::preview::rgb(colour));
    }
    Ok(LabelResult {
        label: region.label,
        name: name.map(str::to_string),
        colour: None,
        path: path.to_path_buf(),
        region: *region,
        summary,
        kept,
        seconds: earlier + started.elapsed().as_secs_f64(),
    })
}

/// The mesh `made` of one label checked for a part of the file at `path`, and drawn: its
/// result (counting `earlier` seconds spent on it before), and its mesh (with its normals
/// when asked) when the gate keeps it.
#[allow(clippy::type_complexity)]
fn keep_part(
    settings: &Settings,
    chosen: &Chosen<'_>,
    path: &Path,
    made: Made,
    earlier: f64,
    drawing: Option<&Drawing>,
) -> (LabelResult, Option<(mesh::Mesh, Option<Vec<[f32; 3]>>)>) {
    let started = Instant::now();
    let Chosen { region, part, entry } = *chosen;
    let (mesh, mut summary, mut kept) = made;
    if kept {
        let checking = Instant::now();
        let findings =
            summary.findings.take().or_else(|| settings.check.then(|| mesh::check::validate(&mesh)));
        summary.defects = findings.as_ref().map_or_else(Vec::new, |f| gate(settings, f, summary.volume));
        summary.findings = findings;
        summary.timings.check = checking.elapsed();
        let (crossed, crossing_time) =
            super::prepare::crossings(settings, &mesh, &Placement::new(settings.frame));
        summary.defects.extend(super::prepare::crossing_defect(crossed.as_ref()));
        summary.intersections = crossed;
        summary.timings.intersections = crossing_time;
        kept = !settings.strict || summary.defects.is_empty();
    }
    summary.bounding_box = Placement::new(settings.frame).bounds(&mesh);
    let colour = super::preview::label_colour(settings, entry, region.label);
    if let Some(drawing) = drawing {
        drawing.draw(&mesh, part, super::preview::rgb(colour));
    }
    let normals = (kept && settings.normals).then(|| mesh::area_weighted_normals(&mesh));
    let result = LabelResult {
        label: region.label,
        name: entry.map(|e| e.name.clone()),
        colour: Some(colour),
        path: path.to_path_buf(),
        region: *region,
        summary,
        kept,
        seconds: earlier + started.elapsed().as_secs_f64(),
    };
    (result, kept.then_some((mesh, normals)))
}

/// Writes the kept meshes of `made` (in label order) as the parts of one file, and gives
/// its bytes (none written when no mesh is kept).
///
/// # Errors
/// `Write`.
#[allow(clippy::type_complexity)]
fn write_parts(
    settings: &Settings,
    made: Vec<(LabelResult, Option<(mesh::Mesh, Option<Vec<[f32; 3]>>)>)>,
    file: io::OutputFile,
    observer: &dyn Observer,
) -> Result<(Vec<LabelResult>, Option<u64>), Error> {
    observer.stage("write");
    let mut whole = mesh::Mesh::default();
    let mut normals = Vec::new();
    let mut parts = Vec::new();
    let mut results = Vec::with_capacity(made.len());
    for (mut result, kept) in made {
        if let Some((mesh, own_normals)) = kept {
            let (v, t) = (whole.positions.len(), whole.triangles.len());
            let vertices = (v + mesh.positions.len()) as u64;
            if vertices > u64::from(u32::MAX) {
                return Err(Error::Extract(mc33::Error::TooManyVertices { vertices }));
            }
            let offset = v as u32;
            whole.positions.extend_from_slice(&mesh.positions);
            whole.triangles.extend(mesh.triangles.iter().map(|t| t.map(|i| i + offset)));
            normals.extend(own_normals.unwrap_or_default());
            parts.push(io::Part {
                name: result.name.clone().unwrap_or_else(|| format!("label_{}", result.label)),
                colour: result.colour,
                vertices: v..whole.positions.len(),
                triangles: t..whole.triangles.len(),
            });
        } else {
            result.colour = None;
        }
        results.push(result);
    }
    if parts.is_empty() {
        // Every label refused (`strict`): no file, as no file is kept for a refused mesh.
        return Ok((results, None));
    }
    let started = Instant::now();
    let out = io::MeshOut {
        parts: &parts,
        ..io::MeshOut::new(&whole, settings.normals.then_some(normals.as_slice()))
    };
    let progress =
        |done: u64, total: u64| observer.advance((done >> 20) as usize, total.div_ceil(1 << 20) as usize);
    let placement = Placement::new(settings.frame);
    let bytes = io::write_mesh_to(out, settings.format, &placement, file, &progress)?.commit()?;
    let seconds = started.elapsed();
    for r in results.iter_mut().filter(|r| r.kept) {
        r.summary.timings.write = seconds;
    }
    Ok((results, Some(bytes)))
}

/// The labels of `boxes` (every label of the map at `path`) to mesh with `selection`,
/// after the checks every label run makes before anything is written.
///
/// # Errors
/// `NoLabels`, `LabelNotFound`, `TooManyLabels`.
pub(super) fn to_mesh(
    boxes: &[LabelBox],
    selection: &LabelSelection,
    path: &Path,
    rescale: Rescale,
) -> Result<Vec<LabelBox>, Error> {
    if boxes.is_empty() {
        return Err(Error::NoLabels { path: path.to_path_buf() });
    }
    if rescale != Rescale::IDENTITY {
        log::warn!(
            "{}: the labels are the stored values; the file's rescale (slope {}, intercept {}) is not applied to them",
            path.display(),
            rescale.slope,
            rescale.intercept
        );
    }
    let labels = chosen(boxes, selection.only.as_deref())?;
    if labels.len() > selection.max_labels {
        return Err(Error::TooManyLabels {
            path: path.to_path_buf(),
            count: labels.len(),
            limit: selection.max_labels,
            negative: boxes.first().is_some_and(|b| b.label < 0),
        });
    }
    Ok(labels)
}

/// Makes `folder` and gives the file of each of `labels` in it.
///
/// # Errors
/// `CreateFolder`.
pub(super) fn make_folder(
    settings: &Settings,
    folder: &Path,
    labels: &[LabelBox],
    names: &BTreeMap<i64, LabelEntry>,
) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(folder)
        .map_err(|source| Error::CreateFolder { path: folder.to_path_buf(), source })?;
    Ok(file_paths(folder, labels, names, settings.format.extension()))
}

/// The file of every label: the sanitised name (or `label_<n>`) with the format's
/// extension; a name two labels share gets `_<n>` on the second.
fn file_paths(
    folder: &Path,
    labels: &[LabelBox],
    names: &BTreeMap<i64, LabelEntry>,
    extension: &str,
) -> Vec<PathBuf> {
    let mut used = std::collections::HashSet::new();
    labels
        .iter()
        .map(|b| {
            let mut stem = io::label_file_stem(b.label, names.get(&b.label).map(|e| e.name.as_str()));
            if !used.insert(stem.to_ascii_lowercase()) {
                stem = format!("{stem}_{}", b.label);
                used.insert(stem.to_ascii_lowercase());
            }
            folder.join(format!("{stem}.{extension}"))
        })
        .collect()
}

/// Meshes the labels of `volume` (as `load` read it from `input.path`) chosen by `selection`,
/// named and coloured by `names`, into `out`.
///
/// # Errors
/// `LabelMap` when the volume is not a label map; `NoLabels` when every sample is 0;
/// `LabelNotFound` for a label asked for that is not there, `TooManyLabels` for more labels
/// than `selection.max_labels` (both before anything is written);
/// `CreateFolder`; `Extract`; `Write` for a mesh that cannot be written. A mesh refused by
/// the gate under `strict` is not an error here: its result says `kept: false` (it has no
/// file, or is not a part of the one file).
///
/// # Cost
/// One pass over the volume for the boxes; per label, one byte per sample of its box and
/// one extraction over it; labels run in parallel, each mesh freed once written (for one
/// file, once the file is written; with smoothing or decimation, every label's mesh is held
/// until the joint stages end, with a grid of each one's surface).
pub fn mesh_labels(
    settings: &Settings,
    volume: &Volume,
    input: &InputInfo,
    selection: &LabelSelection,
    names: &BTreeMap<i64, LabelEntry>,
    out: LabelsOut<'_>,
    observer: &dyn Observer,
) -> Result<LabelsSummary, Error> {
    mesh_labels_drawn(settings, volume, input, selection, names, out, None, observer)
        .map(|(summary, _)| summary)
}

/// `mesh_labels`, drawing every label's mesh as it is made into a preview picture of
/// `picture` pixels when asked: the summary, and the picture (uncaptioned) with the seconds
/// spent drawing it.
///
/// # Errors
/// As `mesh_labels`.
#[allow(clippy::too_many_arguments)]
pub(super) fn mesh_labels_drawn(
    settings: &Settings,
    volume: &Volume,
    input: &InputInfo,
    selection: &LabelSelection,
    names: &BTreeMap<i64, LabelEntry>,
    out: LabelsOut<'_>,
    picture: Option<(usize, usize)>,
    observer: &dyn Observer,
) -> Result<(LabelsSummary, Option<(render::Preview, f64)>), Error> {
    observer.stage("labels");
    let started = Instant::now();
    let boxes = label_boxes(volume).map_err(|source| Error::LabelMap { path: input.path.clone(), source })?;
    let labels = to_mesh(&boxes, selection, &input.path, volume.rescale())?;
    let drawing = picture.map(|size| Drawing::new(settings, size, volume, &labels));
    let chosen: Vec<Chosen<'_>> = labels
        .iter()
        .enumerate()
        .map(|(part, region)| Chosen { region, part, entry: names.get(&region.label) })
        .collect();
    let scan_seconds = started.elapsed().as_secs_f64();
    observer.stage("mesh");
    let done = AtomicUsize::new(0);
    let tick = || observer.advance(done.fetch_add(1, Ordering::Relaxed) + 1, labels.len());
    let one_file = matches!(out, LabelsOut::File(_));
    let (output, paths, file) = match out {
        LabelsOut::Folder(folder) => {
            (folder.to_path_buf(), Some(make_folder(settings, folder, &labels, names)?), None)
        }
        LabelsOut::File(file) => (file.target().to_path_buf(), None, Some(file)),
    };
    // A label's file or part, from its mesh as the stages left it.
    let finish = |k: usize, made: Made, earlier: f64| match &paths {
        Some(paths) => {
            write_one(settings, &chosen[k], &paths[k], made, earlier, drawing.as_ref()).map(|r| (r, None))
        }
        None => Ok(keep_part(settings, &chosen[k], &output, made, earlier, drawing.as_ref())),
    };
    // Touching labels are smoothed and decimated together, all held at once; else each
    // label is made and finished on its own (and, for a folder, freed once written).
    let (finished, joint) = if super::joint::together(settings, labels.len()) {
        let select_only = Settings {
            prep: super::Prep { smooth: None, decimate: None, ..settings.prep.clone() },
            ..settings.clone()
        };
        let made: Vec<Result<(Part, f64), Error>> = chosen
            .par_iter()
            .map(|label| {
                let started = Instant::now();
                let (mesh, summary, kept) = make_one(&select_only, volume, label.region, input)?;
                tick();
                Ok((Part { mesh, summary, kept }, started.elapsed().as_secs_f64()))
            })
            .collect();
        let (mut parts, seconds): (Vec<Part>, Vec<f64>) =
            made.into_iter().collect::<Result<Vec<_>, _>>()?.into_iter().unzip();
        let started = Instant::now();
        let joint = super::joint::prepare_parts(settings, &mut parts, observer)?;
        let together_seconds = started.elapsed().as_secs_f64();
        if paths.is_some() {
            observer.stage("write");
            done.store(0, Ordering::Relaxed);
        }
        let finished: Vec<Result<_, Error>> = parts
            .into_par_iter()
            .zip(seconds)
            .enumerate()
            .map(|(k, (part, earlier))| {
                let result = finish(k, (part.mesh, part.summary, part.kept), earlier + together_seconds);
                if paths.is_some() {
                    tick();
                }
                result
            })
            .collect();
        (finished, Some(joint))
    } else {
        let finished = (0..chosen.len())
            .into_par_iter()
            .map(|k| {
                let started = Instant::now();
                let made = make_one(settings, volume, chosen[k].region, input)?;
                let result = finish(k, made, started.elapsed().as_secs_f64());
                tick();
                result
            })
            .collect();
        (finished, None)
    };
    let finished = finished.into_iter().collect::<Result<Vec<_>, _>>()?;
    let (results, file_bytes) = match file {
        None => (finished.into_iter().map(|(r, _)| r).collect(), None),
        Some(file) => write_parts(settings, finished, file, observer)?,
    };
    let refused = results.iter().filter(|l| !l.kept).map(|l| l.label).collect();
    let summary = LabelsSummary {
        input: input.clone(),
        output,
        one_file,
        file_bytes,
        refused,
        dims: volume.dims(),
        sample_type: volume.samples().sample_type().name(),
        spacing_mm: volume.spacing_mm(),
        labels_present: boxes.len(),
        labels: results,
        load_seconds: 0.0,
        scan_seconds,
        mesh_seconds: started.elapsed().as_secs_f64() - scan_seconds,
        preview: None,
        joint,
    };
    Ok((summary, drawing.map(Drawing::finish)))
}
