//! Batch runs: many inputs, one set of settings, each input a job through `pipeline::run`.
//!
//! `plan` finds the jobs (under input roots, `discover`, or from a manifest, `manifest`),
//! names their outputs (`name`), keeps those of one shard (`shard`) and decides for each
//! whether it must run or is already done, from the results file (`results`): a job whose
//! last record worked with the same settings hash and input fingerprint (`fingerprint`)
//! and whose outputs exist is skipped. `execute` runs the rest, several at once within a
//! memory budget, and appends one results line per job as it ends. Nothing here prints:
//! the caller observes (`BatchObserver`).

mod discover;
mod execute;
mod fingerprint;
mod manifest;
mod name;
mod results;
mod shard;
mod sheet;

pub use discover::{Cache, NotTaken, Series, SeriesFilter, Source};
pub use execute::{estimated_peak, execute, BatchEnd, BatchObserver, Execution};
pub use fingerprint::{input_fingerprint, settings_hash, stat_all};
pub use manifest::{ManifestError, Row, COLUMNS};
pub use name::{component, render, TemplateError, DEFAULT_TEMPLATE, FIELDS, MAX_COMPONENT};
pub use results::{counts, file_name, read_all, Record, ResultsFile};
pub use shard::{assign, key_hash, Shard};
pub use sheet::{write_sheet, SHEET_FILE};

use super::Settings;
use crate::mesh::{SmoothOptions, DEFAULT_PASS_BAND};
use std::path::{Path, PathBuf};

/// What a batch is asked to do, apart from the settings every job shares.
#[derive(Clone, Debug, Default)]
pub struct BatchOptions {
    /// Folders (or files) to find jobs under.
    pub roots: Vec<PathBuf>,
    /// A manifest giving the jobs instead.
    pub manifest: Option<PathBuf>,
    /// Where the meshes and the results file go.
    pub out_dir: PathBuf,
    /// Where each job's JSON report goes (same names, `.json`); `None`: no reports.
    pub report_dir: Option<PathBuf>,
    /// Each job's preview picture, beside its mesh (same name, `.png`), of this size in
    /// pixels; `None`: no pictures (and no contact sheet, `sheet`).
    pub preview: Option<(usize, usize)>,
    /// Which DICOM series become jobs.
    pub filter: SeriesFilter,
    /// The output name template (`DEFAULT_TEMPLATE` when `None`).
    pub name: Option<String>,
    /// Which finished jobs run again.
    pub rerun: Rerun,
    /// Fingerprint inputs by content, not only by size and time.
    pub verify_content: bool,
    /// Only this shard's jobs.
    pub shard: Option<Shard>,
}

/// Which jobs with a record run again.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Rerun {
    /// Only jobs whose settings, input or outputs changed since their last record (a job
    /// that failed with the same settings and input fails again, and is not rerun).
    #[default]
    Changed,
    /// Those, and every job whose last record failed.
    Failed,
    /// Every job.
    All,
}

/// What the plan does with a job.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Action {
    /// Runs it, and why ("new", "settings changed", ...).
    Run(String),
    /// Skips it, and why ("done", "failed before: ...").
    Skip(String),
}

/// One job of the plan.
#[derive(Clone, Debug)]
pub struct PlannedJob {
    /// The job's stable identity: its input, and for DICOM its series.
    pub key: String,
    /// What it reads.
    pub source: Source,
    /// Its settings (the batch's, with its own series and manifest overrides).
    pub settings: Settings,
    /// Its output name below the output folder, without the extension.
    pub name: PathBuf,
    /// The mesh file.
    pub output: PathBuf,
    /// The report file.
    pub report: Option<PathBuf>,
    /// The preview picture asked for.
    pub preview: Option<super::PreviewTarget>,
    /// A suffix was added to tell it from another job of the same name.
    pub renamed: bool,
    /// `settings_hash(&settings)`.
    pub settings_hash: String,
    /// The input fingerprint, or why it could not be taken.
    pub fingerprint: Result<String, String>,
    /// Run or skip.
    pub action: Action,
    /// The estimated peak memory of the run, bytes.
    pub memory: u64,
}

/// The jobs of a batch (of one shard), what was not taken, and where results go.
#[derive(Debug)]
pub struct Plan {
    /// This shard's jobs, by key.
    pub jobs: Vec<PlannedJob>,
    /// Jobs in the whole batch (all shards).
    pub total: usize,
    /// Candidates found but not taken, and why.
    pub not_taken: Vec<NotTaken>,
    /// The shard.
    pub shard: Option<Shard>,
    /// The output folder.
    pub out_dir: PathBuf,
    /// The results file this run appends to.
    pub results: PathBuf,
    /// Results lines that did not parse (cut short by a crash).
    pub damaged_lines: usize,
    /// What discovery found, for `save_discovery` (`None` for a manifest).
    pub discovery: Option<serde_json::Value>,
}

/// Why a batch cannot start.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A root cannot be read.
    #[error(transparent)]
    Read(#[from] crate::io::ReadError),
    /// The manifest is wrong.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// The name template is wrong.
    #[error("the name template {template:?}")]
    Template {
        /// The template.
        template: String,
        /// What is wrong with it.
        source: TemplateError,
    },
    /// Two manifest rows are one job.
    #[error("manifest rows {first} and {second} are the same job ({key}); give one of them its own name")]
    DuplicateRow {
        /// The first row's line.
        first: usize,
        /// The second row's line.
        second: usize,
        /// The job's key.
        key: String,
    },
    /// The output folder cannot be made or read.
    #[error("cannot use the output folder {}", path.display())]
    OutDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The results file cannot be opened or written.
    #[error("cannot write the results file {}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The contact sheet cannot be written.
    #[error("cannot write the contact sheet {}", path.display())]
    Sheet {
        /// The page.
        path: PathBuf,
        /// The cause.
        source: crate::io::WriteError,
    },
    /// No job was found.
    #[error("no job found under {roots}: no DICOM series, NIfTI, NRRD or MetaImage file, or folder of PNG/TIFF slices")]
    NoJobs {
        /// The roots searched.
        roots: String,
    },
}

impl BatchError {
    /// The class of outcome: a wrong template, manifest row or empty batch is the request's
    /// fault; an output folder or results file that cannot be written, the output's.
    pub fn status(&self) -> super::Status {
        match self {
            BatchError::Read(_) | BatchError::NoJobs { .. } => super::Status::Input,
            BatchError::Manifest(ManifestError::Read { .. }) => super::Status::Input,
            BatchError::Manifest(_) | BatchError::Template { .. } | BatchError::DuplicateRow { .. } => {
                super::Status::Usage
            }
            BatchError::OutDir { .. } | BatchError::Results { .. } | BatchError::Sheet { .. } => {
                super::Status::Output
            }
        }
    }
}

/// A job before naming.
struct Draft {
    key: String,
    source: Source,
    settings: Settings,
    template: String,
    line: usize,
}

/// Finds the jobs, names them, keeps this shard's and decides what runs.
/// `progress(done, total)` counts DICOM headers read.
///
/// # Errors
/// `Read` for a root that cannot be read, `Manifest`, `DuplicateRow`, `Template`,
/// `OutDir` when the output folder's results cannot be read, `NoJobs`.
pub fn plan(
    settings: &Settings,
    options: &BatchOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Plan, BatchError> {
    let template = options.name.clone().unwrap_or_else(|| DEFAULT_TEMPLATE.to_string());
    let checked = |t: &str| {
        name::validate(t).map_err(|source| BatchError::Template { template: t.to_string(), source })
    };
    checked(&template)?;
    let mut not_taken = Vec::new();
    let cache_path = options.out_dir.join(CACHE_FILE);
    let mut cache = std::fs::read(&cache_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .map(|doc| Cache::from_json(&doc))
        .unwrap_or_default();
    let mut drafts = match &options.manifest {
        Some(path) => manifest_drafts(settings, path, &template)?,
        None => {
            let exclude: Vec<PathBuf> =
                [Some(options.out_dir.clone()), options.report_dir.clone()].into_iter().flatten().collect();
            let found = discover::find(&options.roots, &options.filter, &exclude, &mut cache, progress)?;
            not_taken = found.not_taken;
            found.sources.into_iter().map(|s| draft(settings, s, &template)).collect()
        }
    };
    if drafts.is_empty() {
        let roots = options.roots.iter().map(|r| r.display().to_string()).collect::<Vec<_>>().join(", ");
        return Err(BatchError::NoJobs { roots });
    }
    unique_keys(&mut drafts, options.manifest.is_some())?;
    for d in &drafts {
        checked(&d.template)?;
    }
    let mut named = name_all(&drafts)?;
    drafts.sort_by(|a, b| a.key.cmp(&b.key));
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let total = drafts.len();
    let mine: Vec<bool> = match options.shard {
        Some(s) => {
            let costs: Vec<(&str, u64)> = drafts.iter().map(|d| (d.key.as_str(), d.source.cost)).collect();
            assign(&costs, s.count).into_iter().map(|k| k + 1 == s.index).collect()
        }
        None => vec![true; total],
    };
    let (records, damaged_lines) = read_all(&options.out_dir)
        .map_err(|source| BatchError::OutDir { path: options.out_dir.clone(), source })?;
    let records: std::collections::HashMap<&str, &Record> = records.iter().map(|r| (r.key(), r)).collect();
    let mut jobs = Vec::new();
    for ((d, (_, name, renamed)), mine) in drafts.into_iter().zip(named).zip(mine) {
        if !mine {
            continue;
        }
        let ext = d.settings.format.extension();
        let output = with_extension(&options.out_dir.join(&name), ext);
        let report = options.report_dir.as_ref().map(|r| with_extension(&r.join(&name), "json"));
        let preview = options.preview.map(|size| super::PreviewTarget {
            path: with_extension(&options.out_dir.join(&name), "png"),
            size,
        });
        let settings_hash = settings_hash(&d.settings);
        let fingerprint = input_fingerprint(&d.source.files, options.verify_content)
            .map_err(|(path, e)| format!("cannot read {}: {e}", path.display()));
        let memory = estimated_peak(&d.settings, d.source.cost);
        let last = records.get(d.key.as_str()).copied();
        let action = decide(last, &settings_hash, &fingerprint, &output, preview.as_ref(), options.rerun);
        jobs.push(PlannedJob {
            key: d.key,
            source: d.source,
            settings: d.settings,
            name,
            output,
            report,
            preview,
            renamed,
            settings_hash,
            fingerprint,
            action,
            memory,
        });
    }
    Ok(Plan {
        jobs,
        total,
        not_taken,
        shard: options.shard,
        results: options.out_dir.join(file_name(options.shard)),
        out_dir: options.out_dir.clone(),
        damaged_lines,
        discovery: options.manifest.is_none().then(|| cache.to_json()),
    })
}

/// The file in the output folder that keeps what discovery found (`Cache`).
pub const CACHE_FILE: &str = ".mcube-discovery.json";

/// Stores what the plan's discovery found, so the next plan of the same tree reads no
/// header (`--plan` does not call this: it writes nothing). Written beside its target and
/// renamed into place.
///
/// # Errors
/// The file cannot be written.
pub fn save_discovery(plan: &Plan) -> Result<(), crate::io::WriteError> {
    let Some(doc) = &plan.discovery else { return Ok(()) };
    let text = serde_json::to_vec(doc).expect("a JSON value always formats");
    let file = crate::io::OutputFile::prepare(&plan.out_dir.join(CACHE_FILE))?;
    file.write(|w| std::io::Write::write_all(w, &text))?.commit().map(drop)
}

/// `path` with `.ext` added (not replacing anything: names may hold dots).
fn with_extension(path: &Path, ext: &str) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Whether a job runs, from its last record. A picture asked for that the last run did
/// not draw at this size (or whose file is gone) reruns a job that worked; the settings
/// hash leaves pictures out, so a batch run again without `--preview` redoes nothing.
fn decide(
    last: Option<&Record>,
    settings_hash: &str,
    fingerprint: &Result<String, String>,
    output: &Path,
    preview: Option<&super::PreviewTarget>,
    rerun: Rerun,
) -> Action {
    let Some(last) = last else { return Action::Run("new".to_string()) };
    if rerun == Rerun::All {
        return Action::Run("forced".to_string());
    }
    if last.settings() != settings_hash {
        return Action::Run("settings changed".to_string());
    }
    match fingerprint {
        Ok(f) if f == last.fingerprint() => {}
        Ok(_) => return Action::Run("input changed".to_string()),
        Err(_) => return Action::Run("input unreadable".to_string()),
    }
    if last.status() == "ok" {
        if !output.exists() || last.outputs().iter().any(|o| !o.exists()) {
            return Action::Run("output missing".to_string());
        }
        if let Some(p) = preview {
            let drawn = &last.doc["preview"];
            let size = [&drawn["width"], &drawn["height"]].map(|v| v.as_u64().map(|n| n as usize));
            let (min, max) = (crate::render::MIN_SIZE, crate::render::MAX_SIZE);
            let asked = [Some(p.size.0.clamp(min.0, max.0)), Some(p.size.1.clamp(min.1, max.1))];
            if drawn.is_null() || !p.path.exists() {
                return Action::Run("preview missing".to_string());
            }
            if size != asked {
                return Action::Run("preview size changed".to_string());
            }
        }
        return Action::Skip("done".to_string());
    }
    if rerun == Rerun::Failed {
        return Action::Run(format!("failed before ({})", last.status()));
    }
    Action::Skip(format!("failed before ({}): {}", last.status(), last.message()))
}

/// The draft of a found source: its key and settings.
fn draft(settings: &Settings, source: Source, template: &str) -> Draft {
    let mut settings = settings.clone();
    // A slice spacing is for slice stacks; the other formats carry their own.
    if source.kind != "stack" {
        settings.stack = Default::default();
    }
    let key = match &source.series {
        Some(s) => {
            settings.dicom.series = s.choice.clone();
            format!("{}#{}", source.input.display(), s.series_uid)
        }
        None => source.input.display().to_string(),
    };
    Draft { key, source, settings, template: template.to_string(), line: 0 }
}

/// The drafts of a manifest's rows.
fn manifest_drafts(settings: &Settings, path: &Path, template: &str) -> Result<Vec<Draft>, BatchError> {
    let rows = manifest::read(path)?;
    let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut drafts = Vec::new();
    for row in rows {
        let mut s = settings.clone();
        if let Some(iso) = row.iso {
            s.iso = iso;
        }
        if row.series.is_some() {
            s.dicom.series = row.series.clone();
        }
        if let Some(n) = row.smooth {
            s.prep.smooth = (n > 0).then(|| SmoothOptions {
                max_displacement: s.prep.smooth.and_then(|o| o.max_displacement),
                ..SmoothOptions::taubin(n, DEFAULT_PASS_BAND)
            });
        }
        if row.decimate.is_some() || row.target_triangles.is_some() || row.max_error_mm.is_some() {
            let mut d = s.prep.decimate.unwrap_or_default();
            if row.decimate.is_some() {
                d.ratio = row.decimate;
                d.target_triangles = None;
            }
            if row.target_triangles.is_some() {
                d.target_triangles = row.target_triangles;
                d.ratio = None;
            }
            d.max_error_mm = row.max_error_mm.or(d.max_error_mm);
            s.prep.decimate = Some(d);
        }
        if let Some(n) = row.keep_largest {
            s.prep.select.keep_largest = Some(n);
        }
        if row.min_volume.is_some() {
            s.prep.select.min_volume = row.min_volume;
        }
        if !s.iso.is_finite() {
            return Err(ManifestError::Row {
                path: path.to_path_buf(),
                line: row.line,
                message: "no iso value: the row gives none and neither does the batch".to_string(),
            }
            .into());
        }
        let source = manifest_source(&base, &row.input);
        if !source.input.is_dir() {
            s.stack = Default::default();
        }
        let mut key = source.input.display().to_string();
        if let Some(series) = &row.series {
            key += &format!("#{series}");
        }
        drafts.push(Draft {
            key,
            source,
            settings: s,
            template: row.name.clone().unwrap_or_else(|| template.to_string()),
            line: row.line,
        });
    }
    Ok(drafts)
}

/// What a manifest row's input is, for naming, fingerprint and cost (its headers are read
/// by the run itself).
fn manifest_source(base: &Path, input: &Path) -> Source {
    // What cannot be listed or read now is left out; the run says what is wrong with it.
    let files = if input.is_dir() {
        crate::io::dicom::walk_stat(input).unwrap_or_default()
    } else {
        stat_all(&[input.to_path_buf()]).unwrap_or_default()
    };
    let cost = files.iter().map(|(_, s)| s.size).sum();
    let root = if input.starts_with(base) {
        base.to_path_buf()
    } else {
        input.parent().unwrap_or(base).to_path_buf()
    };
    Source { root, input: input.to_path_buf(), kind: "manifest", series: None, files, cost, scan: None }
}

/// Makes keys unique: discovered series that split into parts get their label; manifest
/// rows that repeat an input get their name, and rows still the same are an error. A job
/// found twice (under two roots, one inside the other) is kept once.
fn unique_keys(drafts: &mut Vec<Draft>, manifest: bool) -> Result<(), BatchError> {
    if !manifest {
        let mut found = std::collections::HashSet::new();
        drafts.retain(|d| {
            found.insert(format!("{}#{}", d.key, d.source.series.as_ref().map_or("", |s| s.label.as_str())))
        });
    }
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    let dupes: std::collections::HashSet<String> = drafts
        .iter()
        .filter(|d| {
            let n = seen.entry(d.key.clone()).or_default();
            *n += 1;
            *n == 2
        })
        .map(|d| d.key.clone())
        .collect();
    for d in drafts.iter_mut().filter(|d| dupes.contains(&d.key)) {
        match (&d.source.series, manifest) {
            (Some(s), _) => d.key += &format!("#{}", s.label),
            (None, true) => d.key += &format!("@{}", d.template),
            (None, false) => {}
        }
    }
    let mut first: std::collections::HashMap<&str, usize> = Default::default();
    for d in drafts.iter() {
        if let Some(&line) = first.get(d.key.as_str()) {
            return Err(BatchError::DuplicateRow { first: line, second: d.line, key: d.key.clone() });
        }
        first.insert(&d.key, d.line);
    }
    Ok(())
}

/// The value of a template field for a draft.
fn field(d: &Draft, name: &str) -> Option<String> {
    let s = d.source.series.as_ref();
    let input = &d.source.input;
    let relative = |p: &Path| {
        let rel = p.strip_prefix(&d.source.root).unwrap_or(p);
        if rel.as_os_str().is_empty() {
            d.source
                .root
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "input".into())
        } else {
            rel.to_string_lossy().into_owned()
        }
    };
    Some(match name {
        "PatientID" => s?.study.patient_id.clone(),
        "StudyDate" => s?.study.study_date.clone(),
        "StudyInstanceUID" => s?.study.study_uid.clone(),
        "AccessionNumber" => s?.study.accession_number.clone(),
        "SeriesNumber" => s?.series_number?.to_string(),
        "SeriesDescription" => s?.description.clone(),
        "Modality" => s?.modality.clone(),
        "relpath" if input.is_dir() || s.is_some() => relative(input),
        "relpath" => {
            let rel = relative(input);
            let stem = discover::stem_of(input);
            match rel.rfind('/') {
                Some(i) => format!("{}/{stem}", &rel[..i]),
                None => stem,
            }
        }
        "stem" if input.is_dir() || s.is_some() => input.file_name()?.to_string_lossy().into_owned(),
        "stem" => discover::stem_of(input),
        "parent" => input.parent()?.file_name()?.to_string_lossy().into_owned(),
        "iso" => d.settings.iso.to_string(),
        _ => return None,
    })
}

/// Every draft's name: (key, name, renamed). Names that collide (ignoring case, as some file
/// systems do) get a suffix: `-LABEL` for DICOM series (the series label in its folder),
/// then, if still the same, `-` and 8 hex digits of the key's hash; every member of a
/// colliding group gets one, so no name depends on which job came first.
fn name_all(drafts: &[Draft]) -> Result<Vec<(String, PathBuf, bool)>, BatchError> {
    let mut names: Vec<(String, PathBuf, bool)> = Vec::new();
    for d in drafts {
        let name = render(&d.template, &|f| field(d, f))
            .map_err(|source| BatchError::Template { template: d.template.clone(), source })?;
        names.push((d.key.clone(), name, false));
    }
    for round in 0..2 {
        let mut groups: std::collections::HashMap<String, Vec<usize>> = Default::default();
        for (i, (_, n, _)) in names.iter().enumerate() {
            groups.entry(n.to_string_lossy().to_lowercase()).or_default().push(i);
        }
        for members in groups.values().filter(|m| m.len() > 1) {
            for &i in members {
                let suffix = match (&drafts[i].source.series, round) {
                    (Some(s), 0) => component(&s.label),
                    _ => format!("{:08x}", key_hash(&drafts[i].key) >> 32),
                };
                let (_, n, renamed) = &mut names[i];
                let mut s = n.as_os_str().to_os_string();
                s.push(format!("-{suffix}"));
                *n = PathBuf::from(s);
                *renamed = true;
            }
        }
    }
    Ok(names)
}
