//! Finding jobs under input roots: every DICOM series the single-input rule would choose in
//! each study (or every series that passes a filter), every NIfTI, NRRD and MetaImage file,
//! and every folder of PNG or TIFF slices; and, for the plan, each candidate not taken and
//! why.
//!
//! The tree is walked once (links followed, each folder and file once: `dicom::walk`);
//! files are sorted into volume files and slice images by name, and every other file's
//! header is read in parallel (`dicom::read_headers`). Series are grouped into studies by
//! StudyInstanceUID (by folder when it is missing). A DICOM job's input is the deepest
//! folder holding all of its series' files, so the job reads what `mcube FOLDER` would;
//! the series is named explicitly (by the label the folder's own scan gives it) only when
//! that folder holds other candidates the default rule could take instead. Nothing here
//! reads pixels.

use crate::io::dicom::{self, Candidate, FileStat, Study};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Which DICOM series become jobs: by default one per study, the one `mcube FOLDER` would
/// choose; with any filter set, every volume (a stack of two or more positions, not a
/// localizer) that passes all of them.
#[derive(Clone, Debug, Default)]
pub struct SeriesFilter {
    /// Every volume, not only each study's default.
    pub all_series: bool,
    /// Only this modality (case-insensitive).
    pub modality: Option<String>,
    /// Only series with at least this many slices.
    pub min_slices: Option<usize>,
    /// Only series whose SeriesDescription this matches.
    pub description: Option<regex::Regex>,
}

impl SeriesFilter {
    /// Whether any filter is set (and so every matching series is taken).
    pub fn is_active(&self) -> bool {
        self.all_series || self.modality.is_some() || self.min_slices.is_some() || self.description.is_some()
    }

    /// Why `c` does not pass, or `None` when it does.
    fn refuses(&self, c: &Candidate) -> Option<String> {
        if !dicom::is_volume(c) {
            return Some("not a volume (a single slice or a localizer)".to_string());
        }
        if let Some(m) = &self.modality {
            if !c.modality.eq_ignore_ascii_case(m) {
                return Some(format!("modality {} is not {m}", or_none(&c.modality)));
            }
        }
        if let Some(n) = self.min_slices {
            if c.slices.len() < n {
                return Some(format!("{} slices, fewer than {n}", c.slices.len()));
            }
        }
        if let Some(re) = &self.description {
            if !re.is_match(&c.description) {
                return Some(format!("description {:?} does not match {}", c.description, re.as_str()));
            }
        }
        None
    }
}

fn or_none(s: &str) -> &str {
    if s.is_empty() {
        "(none)"
    } else {
        s
    }
}

/// What a job reads.
#[derive(Clone, Debug)]
pub struct Source {
    /// The root it was found under.
    pub root: PathBuf,
    /// What `pipeline::run` reads: a file, or a folder.
    pub input: PathBuf,
    /// "DICOM", "NIfTI", "NRRD", "MetaImage" or "stack".
    pub kind: &'static str,
    /// For a DICOM series: what it is, and how its folder's scan names it.
    pub series: Option<Series>,
    /// The files the input fingerprint covers (sorted), with their sizes and times as the
    /// walk found them.
    pub files: Vec<(PathBuf, FileStat)>,
    /// Estimated bytes of samples (from the headers; compressed files by their stated
    /// size).
    pub cost: u64,
    /// For a DICOM series found by reading the headers: its folder's scan, which the run
    /// uses instead of reading them again (`Job::scanned`).
    pub scan: Option<std::sync::Arc<dicom::Scan>>,
}

/// A DICOM series taken as a job.
#[derive(Clone, Debug)]
pub struct Series {
    /// The series choice to pass to the run (`DicomOptions::series`): `None` when the
    /// folder's default choice is this series.
    pub choice: Option<String>,
    /// Its label in its folder's scan.
    pub label: String,
    /// SeriesInstanceUID.
    pub series_uid: String,
    /// SeriesNumber.
    pub series_number: Option<i64>,
    /// Modality.
    pub modality: String,
    /// SeriesDescription.
    pub description: String,
    /// Slices.
    pub slices: usize,
    /// Its study and patient.
    pub study: Study,
}

/// A candidate that did not become a job.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NotTaken {
    /// A file of it.
    pub path: PathBuf,
    /// What it is ("DICOM series 4 (CT, 1 slice)", "3 files").
    pub what: String,
    /// Why it was not taken.
    pub reason: String,
}

/// The jobs found under some roots, and what was not taken.
#[derive(Debug, Default)]
pub struct Found {
    /// In root order, then path order.
    pub sources: Vec<Source>,
    /// In the order found.
    pub not_taken: Vec<NotTaken>,
}

/// The volume file formats a batch takes by name.
fn volume_kind(path: &Path) -> Option<&'static str> {
    let name = path.file_name()?.to_str()?.to_ascii_lowercase();
    [
        (".nii", "NIfTI"),
        (".nii.gz", "NIfTI"),
        (".nrrd", "NRRD"),
        (".nhdr", "NRRD"),
        (".mha", "MetaImage"),
        (".mhd", "MetaImage"),
    ]
    .iter()
    .find(|(ext, _)| name.ends_with(ext) && name.len() > ext.len())
    .map(|&(_, kind)| kind)
}

fn is_slice_image(path: &Path) -> bool {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_ascii_lowercase();
    [".png", ".tif", ".tiff"].iter().any(|e| name.ends_with(e))
}

/// A volume file's name without its format's extension ("ct" for "ct.nii.gz").
pub fn stem_of(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    for ext in [".nii.gz", ".nii", ".nrrd", ".nhdr", ".mha", ".mhd"] {
        if lower.ends_with(ext) && lower.len() > ext.len() {
            return name[..name.len() - ext.len()].to_string();
        }
    }
    name
}

/// Finds the jobs under `roots` (folders or files), leaving out every file below a folder
/// of `exclude` (the output folders). `progress(done, total)` counts DICOM headers read.
///
/// `cache` holds what earlier calls found, per root: a root whose files (paths, sizes and
/// times) and filter are unchanged is not read again (its headers are not parsed), so a
/// resumed batch over thousands of series plans in a walk. `find` updates `cache` with what
/// it read; the caller stores it (`Cache::to_json`).
///
/// # Errors
/// A root that does not exist or a folder that cannot be listed (`ReadFile`, `OpenFile`).
pub fn find(
    roots: &[PathBuf],
    filter: &SeriesFilter,
    exclude: &[PathBuf],
    cache: &mut Cache,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Found, crate::io::ReadError> {
    let mut found = Found::default();
    let excluded: Vec<PathBuf> = exclude.iter().filter_map(|p| std::fs::canonicalize(p).ok()).collect();
    for root in roots {
        let files = if root.is_dir() {
            dicom::walk_stat(root)?
        } else {
            let file = crate::io::open(root)?;
            let m = file
                .metadata()
                .map_err(|source| crate::io::ReadError::ReadFile { path: root.clone(), source })?;
            vec![(root.clone(), FileStat::of(&m))]
        };
        let mut parents: std::collections::HashMap<PathBuf, bool> = Default::default();
        let files: Vec<(PathBuf, FileStat)> = files
            .into_iter()
            .filter(|(f, _)| {
                let parent = f.parent().unwrap_or(Path::new("")).to_path_buf();
                !*parents.entry(parent.clone()).or_insert_with(|| {
                    std::fs::canonicalize(&parent).is_ok_and(|c| excluded.iter().any(|e| c.starts_with(e)))
                })
            })
            .collect();
        let mut listing = format!("{filter:?}\n");
        for (f, st) in &files {
            listing += &format!("{}\0{}\0{}\n", f.display(), st.size, st.modified_ns);
        }
        let key = super::fingerprint::hash_text(&listing);
        let slot = root.display().to_string();
        let stats: std::collections::HashMap<&Path, FileStat> =
            files.iter().map(|(p, s)| (p.as_path(), *s)).collect();
        if let Some(hit) = cache.entries.get(&slot).filter(|e| e.key == key).and_then(|e| e.restore(&stats)) {
            found.sources.extend(hit.sources);
            found.not_taken.extend(hit.not_taken);
            continue;
        }
        let mut here = Found::default();
        find_in(root, files, filter, &mut here, progress);
        cache.entries.insert(slot, CacheEntry::of(key, &here));
        found.sources.extend(here.sources);
        found.not_taken.extend(here.not_taken);
    }
    Ok(found)
}

/// What earlier discoveries found, per root (see `find`).
#[derive(Debug, Default)]
pub struct Cache {
    entries: std::collections::BTreeMap<String, CacheEntry>,
}

#[derive(Debug)]
struct CacheEntry {
    key: String,
    doc: Value,
}

impl Cache {
    /// The cache a `to_json` document holds; an empty cache for anything else (a damaged
    /// or older cache is only slower).
    pub fn from_json(doc: &Value) -> Cache {
        let mut cache = Cache::default();
        if doc["version"] != json!(1) {
            return cache;
        }
        if let Some(roots) = doc["roots"].as_object() {
            for (root, e) in roots {
                if let Some(key) = e["key"].as_str() {
                    cache.entries.insert(root.clone(), CacheEntry { key: key.to_string(), doc: e.clone() });
                }
            }
        }
        cache
    }

    /// The cache as a JSON document.
    pub fn to_json(&self) -> Value {
        let roots: serde_json::Map<String, Value> =
            self.entries.iter().map(|(root, e)| (root.clone(), e.doc.clone())).collect();
        json!({"version": 1, "roots": roots})
    }
}

impl CacheEntry {
    fn of(key: String, found: &Found) -> CacheEntry {
        let path = |p: &Path| p.to_string_lossy().into_owned();
        let sources: Vec<Value> = found
            .sources
            .iter()
            .map(|s| {
                json!({
                    "root": path(&s.root), "input": path(&s.input), "kind": s.kind, "cost": s.cost,
                    "files": s.files.iter().map(|(f, _)| path(f)).collect::<Vec<_>>(),
                    "series": s.series.as_ref().map(|x| json!({
                        "choice": x.choice, "label": x.label, "uid": x.series_uid, "number": x.series_number,
                        "modality": x.modality, "description": x.description, "slices": x.slices,
                        "study": [x.study.patient_id, x.study.study_uid, x.study.study_date, x.study.accession_number],
                    })),
                })
            })
            .collect();
        let not_taken: Vec<Value> = found
            .not_taken
            .iter()
            .map(|n| json!({"path": path(&n.path), "what": n.what, "reason": n.reason}))
            .collect();
        CacheEntry { key: key.clone(), doc: json!({"key": key, "sources": sources, "not_taken": not_taken}) }
    }

    /// What the entry found, with the stats of this walk; `None` when it does not read.
    fn restore(&self, stats: &std::collections::HashMap<&Path, FileStat>) -> Option<Found> {
        let text = |v: &Value| v.as_str().map(str::to_string);
        let mut found = Found::default();
        for s in self.doc["sources"].as_array()? {
            let kind =
                ["DICOM", "NIfTI", "NRRD", "MetaImage", "stack"].into_iter().find(|k| s["kind"] == *k)?;
            let mut files = Vec::new();
            for f in s["files"].as_array()? {
                let p = PathBuf::from(f.as_str()?);
                let stat = *stats.get(p.as_path())?;
                files.push((p, stat));
            }
            let series = match &s["series"] {
                Value::Null => None,
                x => {
                    let study = x["study"].as_array()?;
                    Some(Series {
                        choice: if x["choice"].is_null() { None } else { Some(text(&x["choice"])?) },
                        label: text(&x["label"])?,
                        series_uid: text(&x["uid"])?,
                        series_number: x["number"].as_i64(),
                        modality: text(&x["modality"])?,
                        description: text(&x["description"])?,
                        slices: usize::try_from(x["slices"].as_u64()?).ok()?,
                        study: Study {
                            patient_id: text(study.first()?)?,
                            study_uid: text(study.get(1)?)?,
                            study_date: text(study.get(2)?)?,
                            accession_number: text(study.get(3)?)?,
                        },
                    })
                }
            };
            found.sources.push(Source {
                root: PathBuf::from(s["root"].as_str()?),
                input: PathBuf::from(s["input"].as_str()?),
                kind,
                series,
                files,
                cost: s["cost"].as_u64()?,
                scan: None,
            });
        }
        for n in self.doc["not_taken"].as_array()? {
            found.not_taken.push(NotTaken {
                path: PathBuf::from(n["path"].as_str()?),
                what: text(&n["what"])?,
                reason: text(&n["reason"])?,
            });
        }
        Some(found)
    }
}

/// The jobs among `files` (sorted, all under `root`).
fn find_in(
    root: &Path,
    files: Vec<(PathBuf, FileStat)>,
    filter: &SeriesFilter,
    found: &mut Found,
    progress: &(dyn Fn(usize, usize) + Sync),
) {
    let mut images: std::collections::BTreeMap<PathBuf, Vec<(PathBuf, FileStat)>> = Default::default();
    let mut others = Vec::new();
    for (f, stat) in &files {
        if let Some(kind) = volume_kind(f) {
            found.sources.push(file_source(root, f, kind, &files));
        } else if is_slice_image(f) {
            images
                .entry(f.parent().unwrap_or(Path::new("")).to_path_buf())
                .or_default()
                .push((f.clone(), *stat));
        } else {
            others.push(f.clone());
        }
    }
    for (folder, slices) in images {
        if slices.len() < 2 {
            found.not_taken.push(NotTaken {
                path: slices[0].0.clone(),
                what: "1 image".to_string(),
                reason:
                    "a single image is not a stack (give it alone as the input if it is a multi-page TIFF)"
                        .to_string(),
            });
            continue;
        }
        let cost = slices.iter().map(|(s, _)| image_bytes(s)).sum();
        found.sources.push(Source {
            root: root.to_path_buf(),
            input: folder,
            kind: "stack",
            series: None,
            files: slices,
            cost,
            scan: None,
        });
    }
    if others.is_empty() {
        return;
    }
    let (slices, skipped_files) = dicom::read_headers(&others, progress);
    for s in dicom::count_skips(&skipped_files) {
        let what = if s.count == 1 { "1 file".to_string() } else { format!("{} files", s.count) };
        found.not_taken.push(NotTaken { path: s.example, what, reason: s.reason.describe().to_string() });
    }
    let mut all_slices = slices.clone();
    all_slices.sort_by(|a, b| a.path.cmp(&b.path).then(a.frame.cmp(&b.frame)));
    let candidates = dicom::group(slices);
    // Studies, in order of their first candidate.
    let mut studies: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, c) in candidates.iter().enumerate() {
        let first = &c.slices[0];
        let key = if first.study.study_uid.is_empty() {
            format!("folder:{}", first.path.parent().unwrap_or(Path::new("")).display())
        } else {
            first.study.study_uid.clone()
        };
        match studies.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(i),
            None => studies.push((key, vec![i])),
        }
    }
    let mut taken: Vec<usize> = Vec::new();
    for (_, members) in &studies {
        if filter.is_active() {
            for &i in members {
                match filter.refuses(&candidates[i]) {
                    None => taken.push(i),
                    Some(reason) => found.not_taken.push(not_taken(&candidates[i], reason)),
                }
            }
            continue;
        }
        let among: Vec<Candidate> = members.iter().map(|&i| candidates[i].clone()).collect();
        let chosen = dicom::default_choice(&among).map(|k| members[k]);
        for &i in members {
            match chosen {
                Some(k) if k == i => taken.push(i),
                Some(k) => found.not_taken.push(not_taken(
                    &candidates[i],
                    format!("not its study's default choice (series {} was taken)", describe(&candidates[k])),
                )),
                None => found.not_taken.push(not_taken(
                    &candidates[i],
                    "its study has no volume (single slices or localizers only)".to_string(),
                )),
            }
        }
    }
    taken.sort_unstable();
    for i in taken {
        found.sources.push(series_source(root, &candidates[i], &files, &all_slices, &skipped_files));
    }
}

/// "3 (CT \"Head\", 120 slices)".
fn describe(c: &Candidate) -> String {
    let desc = if c.description.is_empty() { String::new() } else { format!(" {:?}", c.description) };
    let n = c.slices.len();
    // The number, not the label: labels of a whole tree's scan (2.7 for the seventh series
    // numbered 2) mean nothing in one folder.
    let id = c.series_number.map_or_else(|| c.series_uid.clone(), |n| n.to_string());
    let part = c.part.as_deref().map(|p| format!(", {p}")).unwrap_or_default();
    format!("{id} ({}{desc}, {n} slice{}{part})", or_none(&c.modality), if n == 1 { "" } else { "s" })
}

fn not_taken(c: &Candidate, reason: String) -> NotTaken {
    NotTaken { path: c.slices[0].path.clone(), what: format!("DICOM series {}", describe(c)), reason }
}

/// The entries of sorted `items` at or below `folder` (a contiguous run: paths sort by
/// component).
fn below<'a, T>(items: &'a [T], folder: &Path, path: impl Fn(&T) -> &Path) -> &'a [T] {
    let start = items.partition_point(|x| path(x) < folder);
    let len = items[start..].iter().take_while(|x| path(x).starts_with(folder)).count();
    &items[start..start + len]
}

fn series_source(
    root: &Path,
    c: &Candidate,
    files: &[(PathBuf, FileStat)],
    all_slices: &[dicom::SliceHeader],
    skipped: &[dicom::SkippedFile],
) -> Source {
    // The deepest folder holding every file of the series.
    let mut folder = c.slices[0].path.parent().unwrap_or(Path::new("")).to_path_buf();
    for s in &c.slices {
        while !s.path.starts_with(&folder) {
            if !folder.pop() {
                break;
            }
        }
    }
    // The folder's own scan, as the job will see it.
    let here: Vec<dicom::SliceHeader> = below(all_slices, &folder, |s| &s.path).to_vec();
    let local = dicom::group(here);
    let first = (&c.slices[0].path, c.slices[0].frame);
    let k = local
        .iter()
        .position(|l| l.series_uid == c.series_uid && l.slices.iter().any(|s| (&s.path, s.frame) == first))
        .unwrap_or(0);
    let label = local.get(k).map_or_else(|| c.label.clone(), |l| l.label.clone());
    let choice = (dicom::default_choice(&local) != Some(k)).then(|| label.clone());
    let [x, y] = c.slice_dims();
    let bytes = u64::from(c.slices[0].bits_allocated.div_ceil(8).max(1));
    let frames = c.slices.len() as u64;
    let files = below(files, &folder, |(f, _)| f.as_path()).to_vec();
    // What `dicom::scan(folder)` would find: the job need not read the headers again.
    let scan = dicom::Scan {
        root: folder.clone(),
        files: files.len(),
        candidates: local,
        skipped: dicom::count_skips(below(skipped, &folder, |s| s.path.as_path())),
    };
    Source {
        root: root.to_path_buf(),
        input: folder.clone(),
        kind: "DICOM",
        series: Some(Series {
            choice,
            label,
            series_uid: c.series_uid.clone(),
            series_number: c.series_number,
            modality: c.modality.clone(),
            description: c.description.clone(),
            slices: c.slices.len(),
            study: c.slices[0].study.clone(),
        }),
        files,
        scan: Some(std::sync::Arc::new(scan)),
        cost: (x as u64).saturating_mul(y as u64).saturating_mul(frames).saturating_mul(bytes),
    }
}

fn file_source(root: &Path, file: &Path, kind: &'static str, files: &[(PathBuf, FileStat)]) -> Source {
    // A detached header's data files sit beside it under its stem (ct.nhdr, ct.raw.gz).
    let lower = file.to_string_lossy().to_ascii_lowercase();
    let detached = lower.ends_with(".nhdr") || lower.ends_with(".mhd");
    let stem = format!("{}.", stem_of(file));
    let parent = file.parent().unwrap_or(Path::new(""));
    let mine: Vec<(PathBuf, FileStat)> = files
        .iter()
        .filter(|(f, _)| {
            f == file
                || (detached
                    && f.parent() == Some(parent)
                    && f.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&stem))
                    && volume_kind(f).is_none())
        })
        .cloned()
        .collect();
    let cost = if detached {
        mine.iter().filter(|(f, _)| f != file).map(|(f, _)| data_bytes(f)).sum()
    } else {
        data_bytes(file)
    };
    Source {
        root: root.to_path_buf(),
        input: file.to_path_buf(),
        kind,
        series: None,
        files: mine,
        cost,
        scan: None,
    }
}

/// The bytes a data file holds once decompressed: its size, or for gzip the size its
/// trailer states (modulo 4 GiB, as gzip keeps it; at least the compressed size).
fn data_bytes(path: &Path) -> u64 {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else { return 0 };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let mut magic = [0u8; 2];
    let gz = f.read_exact(&mut magic).is_ok() && magic == [0x1f, 0x8b];
    if !gz || len < 18 {
        return len;
    }
    let mut isize = [0u8; 4];
    match f.seek(SeekFrom::End(-4)).and_then(|_| f.read_exact(&mut isize)) {
        Ok(()) => u64::from(u32::from_le_bytes(isize)).max(len),
        Err(_) => len,
    }
}

/// The bytes of a slice image's samples: width x height x bytes per sample from a PNG's
/// header, the file's size otherwise.
fn image_bytes(path: &Path) -> u64 {
    use std::io::Read;
    let mut head = [0u8; 26];
    let ok = std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok();
    if ok && head[..8] == [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a] && &head[12..16] == b"IHDR" {
        let w = u64::from(u32::from_be_bytes([head[16], head[17], head[18], head[19]]));
        let h = u64::from(u32::from_be_bytes([head[20], head[21], head[22], head[23]]));
        return w.saturating_mul(h).saturating_mul(u64::from(head[24].div_ceil(8).max(1)));
    }
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}
