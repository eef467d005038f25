//! DICOM: find the image series in a folder (or one file), choose one, and read it into a
//! `Volume` on its true grid.
//!
//! `scan` walks the folder and reads every file's header in parallel (`header.rs`), skips
//! what is not an image slice with a reason, and groups the rest into candidate volumes
//! (`series.rs`). `choose` picks one (the largest CT/MR stack unless the caller's series
//! choice says otherwise). `read_candidate` checks the stack (duplicates, gaps), decodes the pixels
//! (`pixels.rs`) and builds the geometry: one origin per slice from ImagePositionPatient,
//! so a gantry-tilted or unevenly spaced stack is described exactly, never resampled.
//! `open_candidate_planes` makes the same checks and opens the series to be read in
//! windows of slices instead (`PlaneSource`), each window decoded as the whole series
//! holds it (`pixels::plan` decides the sample type and the padding value first).
//!
//! Rows and columns map to the volume's axes here, once: x is the column index (along the
//! row direction, the first three values of ImageOrientationPatient, spaced by the second
//! PixelSpacing value), y the row index (along the column direction, the last three values,
//! spaced by the first PixelSpacing value), z the slice order along row x column.

mod header;
mod j2k;
mod lengths;
mod open;
mod pixels;
mod prove;
mod rle;
mod series;

pub use header::{looks_like_dicom, Skip, SliceHeader, Study};
pub use pixels::{decode_problem, transfer_syntax_name};
pub use prove::can_decode;
pub use series::{default_choice, group, is_volume, Candidate, SlicePositions, GAP_FACTOR};

use crate::geom::{add, dot, normalize, scale, sub};
use crate::io::stream::{PlaneSource, Planes};
use crate::io::ReadError;
use crate::volume::{Geometry, Rescale, Samples, Volume};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Files of one skip reason.
#[derive(Clone, Debug)]
pub struct Skipped {
    /// Why.
    pub reason: Skip,
    /// How many files.
    pub count: usize,
    /// The first such file (in path order).
    pub example: PathBuf,
    /// What is wrong with it, for a damaged header.
    pub detail: Option<String>,
}

/// What a folder holds.
#[derive(Clone, Debug)]
pub struct Scan {
    /// The folder or file scanned.
    pub root: PathBuf,
    /// Files looked at.
    pub files: usize,
    /// Candidate volumes, ordered by series number.
    pub candidates: Vec<Candidate>,
    /// Files not used, by reason.
    pub skipped: Vec<Skipped>,
}

impl Scan {
    /// "12 secondary capture, 1 DICOMDIR", or "nothing".
    pub fn skipped_summary(&self) -> String {
        if self.skipped.is_empty() {
            return "nothing".to_string();
        }
        self.skipped
            .iter()
            .map(|s| match &s.detail {
                Some(why) => {
                    format!("{} {} (first: {}: {why})", s.count, s.reason.describe(), s.example.display())
                }
                None => format!("{} {}", s.count, s.reason.describe()),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Options of the DICOM reader.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DicomOptions {
    /// SeriesNumber, candidate label ("3.2") or SeriesInstanceUID prefix; `None` picks the
    /// largest CT/MR volume.
    pub series: Option<String>,
    /// Mesh across missing slices (on the true positions) instead of failing.
    pub allow_gaps: bool,
}

/// Every regular file under `root` (following links, each file and folder once however
/// many links lead to it), in path order.
///
/// # Errors
/// `ReadFile` when a folder cannot be listed or a path is too long to open.
pub fn walk(root: &Path) -> Result<Vec<PathBuf>, ReadError> {
    Ok(walk_stat(root)?.into_iter().map(|(p, _)| p).collect())
}

/// A file's size and modification time (nanoseconds since 1970; 0 when unknown).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileStat {
    /// Bytes.
    pub size: u64,
    /// Modification time, ns since 1970.
    pub modified_ns: u128,
}

impl FileStat {
    /// The size and time of `m`.
    pub fn of(m: &std::fs::Metadata) -> FileStat {
        let modified_ns = m
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        FileStat { size: m.len(), modified_ns }
    }
}

/// As `walk`, with each file's size and modification time (from the one `stat` the walk
/// makes anyway).
///
/// # Errors
/// As `walk`.
pub fn walk_stat(root: &Path) -> Result<Vec<(PathBuf, FileStat)>, ReadError> {
    // Each folder and each file once, however many links lead to it (a link to `.` or to a
    // parent would otherwise repeat the series or never end).
    let mut seen = std::collections::HashSet::new();
    let mut files = Vec::new();
    let mut pending = vec![root.to_path_buf()];
    while let Some(dir) = pending.pop() {
        match std::fs::metadata(&dir) {
            Ok(m) if seen.insert(identity(&dir, &m)) => {}
            Err(source) if too_long(&source) => return Err(ReadError::ReadFile { path: dir, source }),
            _ => continue,
        }
        let entries =
            std::fs::read_dir(&dir).map_err(|source| ReadError::ReadFile { path: dir.clone(), source })?;
        let mut paths = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|source| ReadError::ReadFile { path: dir.clone(), source })?;
            paths.push(entry.path());
        }
        paths.sort();
        let mut folders = Vec::new();
        for path in paths {
            match std::fs::metadata(&path) {
                Ok(m) if m.is_dir() => folders.push(path),
                Ok(m) if m.is_file() && seen.insert(identity(&path, &m)) => {
                    files.push((path, FileStat::of(&m)))
                }
                // A path too long to open holds files that would be missed: say so. Broken
                // links and link loops are skipped.
                Err(source) if too_long(&source) => return Err(ReadError::ReadFile { path, source }),
                _ => {}
            }
        }
        // Depth first, in name order: files reached directly come before their links.
        pending.extend(folders.into_iter().rev());
    }
    files.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(files)
}

/// The system refused a path as too long (ENAMETOOLONG: PATH_MAX, or a name beyond
/// NAME_MAX). `ErrorKind::InvalidFilename` says so from Rust 1.87, past the MSRV.
fn too_long(e: &std::io::Error) -> bool {
    const ENAMETOOLONG: i32 = if cfg!(target_os = "linux") { 36 } else { 63 }; // 63: BSDs, macOS
    cfg!(unix) && e.raw_os_error() == Some(ENAMETOOLONG)
}

/// What makes two paths the same file or folder: the device and inode on Unix, the
/// canonical path elsewhere.
fn identity(path: &Path, metadata: &std::fs::Metadata) -> (u64, u64, PathBuf) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let _ = path;
        (metadata.dev(), metadata.ino(), PathBuf::new())
    }
    #[cfg(not(unix))]
    {
        let _ = metadata;
        (0, 0, std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()))
    }
}

/// Reads the headers of every file under `root` (or of the one file `root`) and groups the
/// image slices into candidate volumes. `progress(done, total)` counts files.
///
/// # Errors
/// `OpenFile` when `root` cannot be opened, `ReadFile` when a folder cannot be listed;
/// `DicomNoImages` when no file is an image
/// slice (with the skip reasons).
pub fn scan(root: &Path, progress: &(dyn Fn(usize, usize) + Sync)) -> Result<Scan, ReadError> {
    let files = if root.is_dir() {
        walk(root)?
    } else {
        crate::io::open(root)?;
        vec![root.to_path_buf()]
    };
    let total = files.len();
    let (slices, skipped) = read_headers(&files, progress);
    let scan = Scan {
        root: root.to_path_buf(),
        files: total,
        candidates: series::group(slices),
        skipped: count_skips(&skipped),
    };
    if scan.candidates.is_empty() {
        return Err(ReadError::DicomNoImages {
            path: root.to_path_buf(),
            files: total,
            skipped: scan.skipped_summary(),
        });
    }
    Ok(scan)
}

/// Reads the header of every file in `files` (in parallel): the image slices they hold, and
/// each file skipped with its reason (and what is wrong with it, for a damaged header), in
/// the order of `files`. `progress(done, total)` counts files. `group` makes candidate
/// volumes of the slices; `count_skips` the summary a `Scan` holds.
pub fn read_headers(
    files: &[PathBuf],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> (Vec<SliceHeader>, Vec<SkippedFile>) {
    let total = files.len();
    let counter = std::sync::atomic::AtomicUsize::new(0);
    let headers: Vec<header::FileHeader> = files
        .par_iter()
        .map(|f| {
            let h = header::read_file_header(f);
            progress(counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
            h
        })
        .collect();
    let mut slices = Vec::new();
    let mut skipped = Vec::new();
    for (path, h) in files.iter().zip(headers) {
        match h {
            header::FileHeader::Slices(s) => slices.extend(s),
            header::FileHeader::Skipped(reason) => {
                skipped.push(SkippedFile { path: path.clone(), reason, detail: None })
            }
            header::FileHeader::Unreadable(why) => {
                skipped.push(SkippedFile { path: path.clone(), reason: Skip::Unreadable, detail: Some(why) })
            }
        }
    }
    (slices, skipped)
}

/// One file that is not an image slice.
#[derive(Clone, Debug)]
pub struct SkippedFile {
    /// The file.
    pub path: PathBuf,
    /// Why it is skipped.
    pub reason: Skip,
    /// What is wrong with it, for a damaged header.
    pub detail: Option<String>,
}

/// The skipped files by reason (sorted by reason; the first file of each is its example).
pub fn count_skips(files: &[SkippedFile]) -> Vec<Skipped> {
    let mut skipped = Vec::new();
    for f in files {
        note_skip(&mut skipped, f.reason, &f.path, f.detail.clone());
    }
    skipped.sort_by_key(|s| s.reason);
    skipped
}

/// Counts one skipped file; the first of each reason is the example.
fn note_skip(skipped: &mut Vec<Skipped>, reason: Skip, path: &Path, detail: Option<String>) {
    match skipped.iter_mut().find(|s| s.reason == reason) {
        Some(s) => s.count += 1,
        None => skipped.push(Skipped { reason, count: 1, example: path.to_path_buf(), detail }),
    }
}

/// The candidate to read: the one `series` names, or the default.
///
/// # Errors
/// `DicomSeriesNotFound` when `series` names none; `DicomNotAVolume` when no candidate is a
/// volume (single images, localizers only); `DicomMixedSeries` when the choice shares its
/// series and orientation with slices of another size or spacing, unless `series` names
/// the candidate by its exact label.
pub fn choose(scan: &Scan, series: Option<&str>) -> Result<usize, ReadError> {
    let chosen = pick(scan, series)?;
    let exact = series.is_some_and(|s| s == scan.candidates[chosen].label);
    if !exact {
        if let Some(other) = series::mixed_with(&scan.candidates, chosen) {
            let (c, o) = (&scan.candidates[chosen], &scan.candidates[other]);
            let size = |c: &Candidate| {
                let [x, y] = c.slice_dims();
                let s = c.slices[0].pixel_spacing;
                format!("{} of {x}x{y} at {:.4}x{:.4} mm", slice_count(c.slices.len()), s[1], s[0])
            };
            return Err(ReadError::DicomMixedSeries {
                path: o.slices[0].path.clone(),
                series: c.series_number.map_or_else(|| c.series_uid.clone(), |n| n.to_string()),
                detail: format!("{} ({}) and {} ({})", size(c), c.label, size(o), o.label),
                choices: [c.label.clone(), o.label.clone()],
            });
        }
    }
    Ok(chosen)
}

fn slice_count(n: usize) -> String {
    if n == 1 {
        "1 slice".to_string()
    } else {
        format!("{n} slices")
    }
}

fn pick(scan: &Scan, series: Option<&str>) -> Result<usize, ReadError> {
    let listing = || {
        scan.candidates
            .iter()
            .map(|c| {
                format!(
                    "{} ({} {}, {})",
                    c.label,
                    c.modality,
                    quoted(&c.description),
                    slice_count(c.slices.len())
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let Some(asked) = series else {
        return series::default_choice(&scan.candidates)
            .ok_or_else(|| ReadError::DicomNotAVolume { path: scan.root.clone(), found: listing() });
    };
    let matches = series::matching(&scan.candidates, asked);
    let among: Vec<Candidate> = matches.iter().map(|&i| scan.candidates[i].clone()).collect();
    match series::default_choice(&among) {
        Some(k) => {
            if matches.len() > 1 {
                log::warn!(
                    "the series choice {asked} matches {} candidates; using {} (the largest); name one as {}",
                    matches.len(),
                    among[k].label,
                    among.iter().map(|c| c.label.as_str()).collect::<Vec<_>>().join(" or ")
                );
            }
            Ok(matches[k])
        }
        None if matches.len() == 1 => Ok(matches[0]),
        None if !matches.is_empty() => {
            Err(ReadError::DicomNotAVolume { path: scan.root.clone(), found: listing() })
        }
        None if series::uids_with_prefix(&scan.candidates, asked).len() > 1 => {
            let uids = series::uids_with_prefix(&scan.candidates, asked);
            Err(ReadError::DicomSeriesAmbiguous {
                path: scan.root.clone(),
                asked: asked.to_string(),
                count: uids.len(),
                matches: uids.join(", "),
            })
        }
        None => Err(ReadError::DicomSeriesNotFound {
            path: scan.root.clone(),
            asked: asked.to_string(),
            available: listing(),
        }),
    }
}

fn quoted(s: &str) -> String {
    if s.is_empty() {
        "no description".to_string()
    } else {
        format!("\"{s}\"")
    }
}

/// Reads candidate `c` into a volume of physical values (HU for CT). `progress(done, total)`
/// counts decoded slices.
///
/// # Errors
/// `DicomNotAVolume` for fewer than two positions; `DicomDuplicate` for two slices at one
/// position with different pixels; `DicomGap` for a missing slice unless `allow_gaps`;
/// decoding errors naming the file and transfer syntax.
pub fn read_candidate(
    c: &Candidate,
    allow_gaps: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Volume, ReadError> {
    let slices = prepare(c, allow_gaps)?;
    let total = slices.len();
    let samples = pixels::decode(&slices, &|done| progress(done, total))?;
    let [columns, rows] = c.slice_dims();
    let geometry = geometry_of(&slices);
    Volume::new([columns, rows, slices.len()], samples, geometry, Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: slices[0].path.clone(), source })
}

/// The slices of `c` to read, in position order, with what `read_candidate` checks and
/// says before it decodes them.
fn prepare(c: &Candidate, allow_gaps: bool) -> Result<Vec<&SliceHeader>, ReadError> {
    let positions = c.positions();
    let keep = distinct_slices(c, &positions)?;
    if keep.len() < 2 {
        return Err(ReadError::DicomNotAVolume {
            path: c.slices[0].path.clone(),
            found: format!("series {} has one slice position; a volume needs at least two", c.label),
        });
    }
    if !allow_gaps {
        if let Some(&k) = positions.gaps.first() {
            let (a, b) = (keep[k], keep[k + 1]);
            let (_, median, _) = positions.step_stats().unwrap_or((0.0, 0.0, 0.0));
            return Err(ReadError::DicomGap {
                before: c.slices[a].path.clone(),
                after: c.slices[b].path.clone(),
                step: positions.steps[k],
                median,
            });
        }
    }
    warn_about_geometry(c, &positions, allow_gaps);
    let slices: Vec<&SliceHeader> = keep.iter().map(|&k| &c.slices[k]).collect();
    let replaced: Vec<&&SliceHeader> = slices.iter().filter(|s| s.slope_replaced.is_some()).collect();
    if let Some(first) = replaced.first() {
        log::warn!(
            "series {}: {} of {} slices have RescaleSlope {} (first: {}), which maps no values; read as 1",
            c.label,
            replaced.len(),
            slices.len(),
            crate::io::short_number(first.slope_replaced.unwrap_or(0.0)),
            first.path.display()
        );
    }
    Ok(slices)
}

/// The bytes the samples of `c` take as int16 (the least a whole read takes; slices that
/// repeat a position counted too), for choosing whether to read it whole or in windows.
pub fn candidate_bytes(c: &Candidate) -> u64 {
    let [columns, rows] = c.slice_dims();
    (columns as u64) * (rows as u64) * (c.slices.len() as u64) * 2
}

/// Most bytes of samples (as f32) decoded at once by the pass that plans a streamed series.
const MAX_PLAN_BYTES: u64 = 256 << 20;

/// A series opened to be read in windows of slices (`PlaneSource`): its slices in position
/// order, and the plan that makes each window what the whole series holds for it.
struct SeriesPlanes {
    slices: Vec<SliceHeader>,
    plan: pixels::Plan,
    /// Files whose bytes after the pixel data were left out, said once the last window
    /// is read.
    tails: pixels::Tails,
}

impl Planes for SeriesPlanes {
    fn read(&self, planes: std::ops::Range<usize>) -> Result<Samples, ReadError> {
        let all: Vec<&SliceHeader> = self.slices.iter().collect();
        let samples = pixels::decode_window(&all[planes.clone()], &self.plan, &self.tails)?;
        if planes.end == all.len() {
            let tails = std::mem::take(&mut *self.tails.lock().unwrap_or_else(|e| e.into_inner()));
            pixels::warn_tails(std::sync::Mutex::new(tails), &all);
        }
        Ok(samples)
    }
}

/// Opens candidate `c` to be read in windows of slices (`PlaneSource`), with the checks
/// of `read_candidate` before any pixel is decoded. When the slices' layouts do not
/// decide the sample type and padding value alone, every slice is decoded once first, in
/// parts of at most `MAX_PLAN_BYTES` and a quarter of the memory limit (`pixels::plan`;
/// `progress(done, total)` counts them), and the windows decode them again.
///
/// # Errors
/// As `read_candidate`; a window's decoding errors come when it is read.
pub fn open_candidate_planes(
    c: &Candidate,
    allow_gaps: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<PlaneSource, ReadError> {
    let slices = prepare(c, allow_gaps)?;
    let total = slices.len();
    let [columns, rows] = c.slice_dims();
    let slice_bytes = (columns as u64 * rows as u64 * 4).max(1);
    let budget = (crate::io::memory_limit() / 4).min(MAX_PLAN_BYTES);
    let chunk = (budget / slice_bytes).max(1) as usize;
    let plan = pixels::plan(&slices, chunk, &|done| progress(done, total))?;
    let dims = [columns, rows, slices.len()];
    let geometry = geometry_of(&slices);
    Volume::check_layout(dims, &geometry)
        .map_err(|source| ReadError::InvalidVolume { path: slices[0].path.clone(), source })?;
    let path = slices[0].path.clone();
    let sample_type = plan.sample_type;
    let series =
        SeriesPlanes { slices: slices.into_iter().cloned().collect(), plan, tails: Default::default() };
    Ok(PlaneSource::of_planes(&path, Box::new(series), dims, sample_type, geometry))
}

/// Decodes every slice of `c` as they are (duplicates included), for statistics.
///
/// # Errors
/// Decoding errors naming the file and transfer syntax.
pub fn decode_all(c: &Candidate) -> Result<Samples, ReadError> {
    let slices: Vec<&SliceHeader> = c.slices.iter().collect();
    pixels::decode(&slices, &|_| {})
}

/// Indices of the slices to read: duplicates with identical pixels are dropped (with a
/// warning), duplicates with different pixels are an error.
fn distinct_slices(c: &Candidate, positions: &SlicePositions) -> Result<Vec<usize>, ReadError> {
    let mut dropped = vec![false; c.slices.len()];
    for &(a, b) in &positions.duplicates {
        let (sa, sb) = (&c.slices[a], &c.slices[b]);
        if pixels::same_pixels(sa, sb)? {
            dropped[b] = true;
        } else {
            return Err(ReadError::DicomDuplicate {
                first: sa.path.clone(),
                second: sb.path.clone(),
                height: positions.heights[a],
            });
        }
    }
    let n = dropped.iter().filter(|d| **d).count();
    if n > 0 {
        log::warn!("series {}: dropped {n} slices that repeat another slice's position and pixels", c.label);
    }
    Ok((0..c.slices.len()).filter(|&k| !dropped[k]).collect())
}

fn warn_about_geometry(c: &Candidate, positions: &SlicePositions, allow_gaps: bool) {
    if positions.tilt_deg.abs() > 0.01 {
        log::warn!(
            "series {}: gantry tilt {:.2} deg; meshed on the true slice positions (no resampling)",
            c.label,
            positions.tilt_deg
        );
    }
    if let Some((lo, median, hi)) = positions.step_stats().filter(|_| positions.is_irregular()) {
        log::warn!(
            "series {}: uneven slice spacing {lo:.3}..{hi:.3} mm (median {median:.3}); meshed on the true positions",
            c.label
        );
    }
    if allow_gaps && !positions.gaps.is_empty() {
        log::warn!(
            "series {}: {} missing-slice gaps meshed across (gaps allowed)",
            c.label,
            positions.gaps.len()
        );
    }
}

/// The index-to-patient map of `slices` (ordered along the normal): an affine map (with a
/// sheared z axis when tilted) when every origin lies within 1e-4 mm of an evenly spaced
/// stack, else one origin per slice. Both are exact; neither resamples.
fn geometry_of(slices: &[&SliceHeader]) -> Geometry {
    let s0 = slices[0];
    let [row_dir, col_dir] = s0.orientation.map(normalize);
    let x_axis = scale(row_dir, s0.pixel_spacing[1]);
    let y_axis = scale(col_dir, s0.pixel_spacing[0]);
    let origins: Vec<[f64; 3]> = slices.iter().map(|s| s.position).collect();
    let n = origins.len();
    let first = origins[0];
    let step = scale(sub(origins[n - 1], first), 1.0 / (n - 1) as f64);
    let even = origins.iter().enumerate().all(|(k, o)| {
        let off = sub(*o, add(first, scale(step, k as f64)));
        dot(off, off).sqrt() < 1e-4
    });
    if even {
        Geometry::Affine { origin: first, axes: [x_axis, y_axis, step] }
    } else {
        Geometry::Slices { axes: [x_axis, y_axis], origins }
    }
}
