//! Label maps: one mesh per label of an integer volume, into a folder.
//!
//! Finds the labels and their boxes in one pass (`volume::labels`), checks that every label
//! asked for exists before anything is written, then meshes the labels in parallel: each is
//! the 0.5 isosurface of its indicator over its box (`mc33::extract_label`), so touching
//! labels share their faces exactly and no value is interpolated across labels. Each mesh
//! then goes through the same print-preparation stages, validation gate and atomic write as
//! a single mesh (`prepare`, `check_and_write`), to `<folder>/label_<n>.<ext>` or to the
//! label's sanitised name. The output does not depend on the thread count.

use super::{check_and_write, prepare, Config, Destination, Error, InputInfo, Progress, Summary};
use crate::io::{self, Frame};
use crate::mc33::{self, Space};
use crate::mesh;
use crate::volume::labels::{label_boxes, LabelBox};
use crate::volume::Volume;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Which labels to mesh, what to call them and where their meshes go.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LabelOptions {
    /// Only these labels, in this order (every label but 0 when `None`).
    pub only: Option<Vec<i64>>,
    /// Names by label (a `--label-names` file); a label without one is `label_<n>`.
    pub names: BTreeMap<i64, String>,
    /// The folder the meshes are written to (created when missing).
    pub folder: PathBuf,
}

/// What became of one label.
#[derive(Clone, Debug)]
pub struct LabelResult {
    /// The label value.
    pub label: i64,
    /// Its name from the names file, if any.
    pub name: Option<String>,
    /// The mesh file.
    pub path: PathBuf,
    /// Its box and voxel count.
    pub region: LabelBox,
    /// The mesh's counts, measures, stages, check and bytes (as for a single mesh).
    pub summary: Summary,
    /// False when `strict` refused the mesh (no file was left).
    pub kept: bool,
    /// Smallest and largest written coordinate per axis, in the output frame; `None` for an
    /// empty mesh.
    pub bounding_box: Option<([f32; 3], [f32; 3])>,
    /// Wall time for this label, seconds.
    pub seconds: f64,
}

/// The whole label run.
#[derive(Clone, Debug)]
pub struct LabelsSummary {
    /// What was read.
    pub input: InputInfo,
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
    /// Reading the input.
    pub load_seconds: f64,
    /// Finding the labels and their boxes.
    pub scan_seconds: f64,
    /// Meshing, preparing, checking and writing every label.
    pub mesh_seconds: f64,
}

/// The labels to mesh, in order, after checking that each one asked for is present.
fn chosen(boxes: &[LabelBox], only: Option<&[i64]>) -> Result<Vec<LabelBox>, Error> {
    let Some(only) = only else { return Ok(boxes.to_vec()) };
    only.iter()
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

/// Meshes one label and writes it.
fn mesh_one(
    config: &Config,
    volume: &Volume,
    region: &LabelBox,
    name: Option<&str>,
    path: &Path,
    input: &InputInfo,
) -> Result<LabelResult, Error> {
    let started = Instant::now();
    let space = if config.frame == Frame::Voxel { Space::Index } else { Space::Patient };
    let mut mesh = mc33::extract_label(volume, region, space)?;
    let mut summary = Summary::of_extracted(volume, &mesh, (0.0, 1.0), 0.5);
    summary.input = input.clone();
    summary.timings.extract = started.elapsed();
    let quiet = super::NoProgress;
    let mut kept = true;
    match prepare(config, &mut mesh, &mut summary, &quiet) {
        Ok(()) => {}
        Err(Error::GateFailed { defects, .. }) => {
            summary.defects = defects;
            kept = false;
        }
        Err(e) => return Err(e),
    }
    if kept {
        let normals = config.normals.then(|| mesh::vertex_normals(&mesh));
        match check_and_write(
            config,
            &mesh,
            normals.as_deref(),
            &mut summary,
            Destination::File(path),
            &quiet,
        ) {
            Ok(()) => {}
            Err(Error::GateFailed { .. }) => kept = false,
            Err(e) => return Err(e),
        }
    }
    let bounding_box = io::Placement::new(config.frame).bounds(&mesh);
    Ok(LabelResult {
        bounding_box,
        label: region.label,
        name: name.map(str::to_string),
        path: path.to_path_buf(),
        region: *region,
        summary,
        kept,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The file of every label: the sanitised name (or `label_<n>`) with the format's
/// extension; a name two labels share gets `_<n>` on the second.
fn file_paths(
    folder: &Path,
    labels: &[LabelBox],
    names: &BTreeMap<i64, String>,
    extension: &str,
) -> Vec<PathBuf> {
    let mut used = std::collections::HashSet::new();
    labels
        .iter()
        .map(|b| {
            let mut stem = io::label_file_stem(b.label, names.get(&b.label).map(String::as_str));
            if !used.insert(stem.to_ascii_lowercase()) {
                stem = format!("{stem}_{}", b.label);
                used.insert(stem.to_ascii_lowercase());
            }
            folder.join(format!("{stem}.{extension}"))
        })
        .collect()
}

/// Meshes the labels of `volume` (as `load` read it from `config.input`) into
/// `options.folder`.
///
/// # Errors
/// `LabelMap` when the volume is not a label map; `NoLabels` when every sample is 0;
/// `LabelNotFound` for a label asked for that is not there (before anything is written);
/// `CreateFolder`; `Extract`; `Write` for a mesh that cannot be written. A mesh refused by
/// the gate under `strict` is not an error here: its result says `kept: false`.
///
/// # Cost
/// One pass over the volume for the boxes; per label, one byte per sample of its box and
/// one extraction over it; labels run in parallel, each mesh freed once written.
pub fn mesh_labels(
    config: &Config,
    volume: &Volume,
    input: &InputInfo,
    options: &LabelOptions,
    progress: &dyn Progress,
) -> Result<LabelsSummary, Error> {
    progress.stage("labels");
    let started = Instant::now();
    let boxes =
        label_boxes(volume).map_err(|source| Error::LabelMap { path: config.input.clone(), source })?;
    if boxes.is_empty() {
        return Err(Error::NoLabels { path: config.input.clone() });
    }
    if volume.rescale() != crate::volume::Rescale::IDENTITY {
        log::warn!(
            "{}: the labels are the stored values; the file's rescale (slope {}, intercept {}) is not applied to them",
            config.input.display(),
            volume.rescale().slope,
            volume.rescale().intercept
        );
    }
    let labels = chosen(&boxes, options.only.as_deref())?;
    let scan_seconds = started.elapsed().as_secs_f64();
    std::fs::create_dir_all(&options.folder)
        .map_err(|source| Error::CreateFolder { path: options.folder.clone(), source })?;
    let paths = file_paths(&options.folder, &labels, &options.names, config.format.extension());
    progress.stage("mesh");
    let done = AtomicUsize::new(0);
    let results: Vec<Result<LabelResult, Error>> = labels
        .par_iter()
        .zip(&paths)
        .map(|(region, path)| {
            let name = options.names.get(&region.label).map(String::as_str);
            let result = mesh_one(config, volume, region, name, path, input);
            progress.advance(done.fetch_add(1, Ordering::Relaxed) + 1, labels.len());
            result
        })
        .collect();
    let labels = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(LabelsSummary {
        input: input.clone(),
        dims: volume.dims(),
        sample_type: volume.samples().type_name(),
        spacing_mm: volume.spacing_mm(),
        labels_present: boxes.len(),
        labels,
        load_seconds: 0.0,
        scan_seconds,
        mesh_seconds: started.elapsed().as_secs_f64() - scan_seconds,
    })
}

/// What `mcube --labels` does: loads the input and meshes its labels.
///
/// # Errors
/// As `load` and `mesh_labels`.
pub fn run_labels(
    config: &Config,
    options: &LabelOptions,
    progress: &dyn Progress,
) -> Result<LabelsSummary, Error> {
    progress.stage("load");
    let started = Instant::now();
    let (volume, input) = super::load(config, progress)?;
    let load_seconds = started.elapsed().as_secs_f64();
    let mut summary = mesh_labels(config, &volume, &input, options, progress)?;
    summary.load_seconds = load_seconds;
    Ok(summary)
}
