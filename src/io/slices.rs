//! Which files of a folder are the slices of a stack, in which order, and how their
//! decoded planes fill one volume: shared by raw slice stacks (`stack.rs`) and image
//! stacks (`slice_image.rs`).
//!
//! Choosing the slices: the candidates are the folder's regular, non-hidden files (for
//! images, those named .png, .tif or .tiff). Each name is split around its last run of
//! digits into a pattern (`CThead.<n>`) and a number; the pattern with the most files is
//! the stack, and every other file is skipped and reported by name (CThead's `desc.txt`,
//! headsq's `quarter.nhdr`). If no name has a number, all candidates are the stack, in
//! natural order. Slices go in the order of their number (`slice2` before `slice10`); two
//! names with the same number are an error, and a jump in the numbering is a warning (a
//! slice may be missing). It does not sort by any header position.

use super::ReadError;
use crate::volume::Samples;
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a stack was made of, for the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StackInfo {
    /// "PNG", "TIFF", "multi-page TIFF" or "raw".
    pub kind: &'static str,
    /// The name pattern the slices share (`CThead.<n>`), or empty when the names have no
    /// numbers.
    pub pattern: String,
    /// Slices read.
    pub slices: usize,
    /// Names of the files in the folder that are not slices of the stack.
    pub skipped: Vec<String>,
    /// Where the spacing came from: "given" (by the caller) or a description of the TIFF tags.
    pub spacing_source: String,
}

/// The slice files of a stack, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceFiles {
    /// The files, first slice first.
    pub files: Vec<PathBuf>,
    /// The shared name pattern (`CThead.<n>`), empty when the names have no numbers.
    pub pattern: String,
    /// File names not taken, sorted.
    pub skipped: Vec<String>,
}

/// Which files of a folder can be slices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Candidates {
    /// Files named .png, .tif or .tiff.
    Images,
    /// Every regular file.
    Any,
}

/// Whether `name` has an image extension mcube reads.
pub(super) fn has_image_extension(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    [".png", ".tif", ".tiff"].iter().any(|e| lower.ends_with(e))
}

/// Compares file names in natural order: runs of digits by their value, the rest by
/// bytes; equal keys fall back to the plain byte order so the order is total.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    loop {
        match (x.first(), y.first()) {
            (None, None) => return a.cmp(b),
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(p), Some(q)) if p.is_ascii_digit() && q.is_ascii_digit() => {
                let (dx, rx) = split_digits(x);
                let (dy, ry) = split_digits(y);
                let order = compare_numbers(dx, dy);
                if order != Ordering::Equal {
                    return order;
                }
                (x, y) = (rx, ry);
            }
            (Some(p), Some(q)) => {
                if p != q {
                    return p.cmp(q);
                }
                (x, y) = (&x[1..], &y[1..]);
            }
        }
    }
}

fn split_digits(s: &[u8]) -> (&[u8], &[u8]) {
    let n = s.iter().take_while(|c| c.is_ascii_digit()).count();
    s.split_at(n)
}

/// Compares two digit strings by value, whatever their length.
fn compare_numbers(a: &[u8], b: &[u8]) -> Ordering {
    let trim = |s: &[u8]| -> usize { s.iter().take_while(|&&c| c == b'0').count() };
    let (a, b) = (&a[trim(a)..], &b[trim(b)..]);
    a.len().cmp(&b.len()).then_with(|| a.cmp(b))
}

/// A name split around its last run of digits: (prefix, digits, suffix).
fn split_number(name: &str) -> Option<(&str, &str, &str)> {
    let bytes = name.as_bytes();
    let end = bytes.iter().rposition(|c| c.is_ascii_digit())? + 1;
    let start = bytes[..end].iter().rposition(|c| !c.is_ascii_digit()).map_or(0, |i| i + 1);
    Some((&name[..start], &name[start..end], &name[end..]))
}

/// Whether `name` matches `pattern`, where `*` matches any run of characters and `?` one.
fn wildcard_match(pattern: &str, name: &str) -> bool {
    let (p, n): (Vec<char>, Vec<char>) = (pattern.chars().collect(), name.chars().collect());
    // Greedy matching with backtracking to the last star.
    let (mut i, mut j, mut star, mut mark) = (0, 0, None, 0);
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some(i);
            mark = j;
            i += 1;
        } else if let Some(s) = star {
            i = s + 1;
            mark += 1;
            j = mark;
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

/// Whether `path` is a wildcard pattern (its file name holds `*` or `?`) and not a file.
pub fn is_pattern(path: &Path) -> bool {
    !path.exists() && path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(['*', '?']))
}

/// Lists the folder (or the pattern's folder) and chooses the slice files, as the module
/// comment says.
///
/// # Errors
/// `OpenFile`/`ReadFile` when the folder cannot be listed; `StackEmpty` when no file can
/// be a slice; `StackAmbiguousOrder` when two names carry the same number.
pub(super) fn select_slices(input: &Path, candidates: Candidates) -> Result<SliceFiles, ReadError> {
    let (folder, pattern) = if is_pattern(input) {
        let name = input.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let parent = input.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        (parent.to_path_buf(), Some(name))
    } else {
        (input.to_path_buf(), None)
    };
    let read_error = |source| ReadError::ReadFile { path: folder.clone(), source };
    let entries =
        std::fs::read_dir(&folder).map_err(|source| ReadError::OpenFile { path: folder.clone(), source })?;
    let mut names = Vec::new();
    let mut skipped = Vec::new();
    for entry in entries {
        let entry = entry.map_err(read_error)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || !entry.path().is_file() {
            continue;
        }
        let wanted = pattern.as_deref().is_none_or(|p| wildcard_match(p, &name))
            && (candidates == Candidates::Any || has_image_extension(&name));
        if wanted {
            names.push(name);
        } else if pattern.as_deref().is_none_or(|p| wildcard_match(p, &name)) {
            skipped.push(name);
        }
    }
    let mut groups: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    let mut unnumbered = Vec::new();
    for name in names {
        match split_number(&name) {
            Some((prefix, _, suffix)) => {
                groups.entry((prefix.to_string(), suffix.to_string())).or_default().push(name)
            }
            None => unnumbered.push(name),
        }
    }
    // The largest group; among equals, the first pattern in natural order.
    let best = groups
        .iter()
        .max_by(|a, b| a.1.len().cmp(&b.1.len()).then_with(|| natural_cmp(&b.0 .0, &a.0 .0)))
        .map(|(key, _)| key.clone());
    let (pattern_text, mut chosen) = match best {
        Some(key) => {
            let chosen = groups.remove(&key).unwrap_or_default();
            skipped.extend(groups.into_values().flatten());
            skipped.extend(unnumbered);
            (format!("{}<n>{}", key.0, key.1), chosen)
        }
        None => (String::new(), unnumbered),
    };
    if chosen.is_empty() {
        let what = match candidates {
            Candidates::Images => "PNG or TIFF (.png, .tif, .tiff) file",
            Candidates::Any => "file",
        };
        skipped.sort_by(|a, b| natural_cmp(a, b));
        let holder = if pattern.is_some() { "the pattern matches" } else { "the folder holds" };
        let found = match skipped.len() {
            0 if pattern.is_some() => "the pattern matches no file".to_string(),
            0 => "the folder holds no file".to_string(),
            n => {
                const SHOWN: usize = 5;
                let more = if n > SHOWN { format!(" and {} more", n - SHOWN) } else { String::new() };
                let files = if n == 1 { "file" } else { "files" };
                let names = skipped.iter().take(SHOWN).map(String::as_str).collect::<Vec<_>>().join(", ");
                format!("{holder} {n} other {files}: {names}{more}")
            }
        };
        return Err(ReadError::StackEmpty { path: input.to_path_buf(), what, found });
    }
    chosen.sort_by(|a, b| natural_cmp(a, b));
    check_numbering(&folder, &chosen)?;
    skipped.sort_by(|a, b| natural_cmp(a, b));
    let files = chosen.iter().map(|n| folder.join(n)).collect();
    Ok(SliceFiles { files, pattern: pattern_text, skipped })
}

/// Two names with one number are an error; a jump in the numbering is a warning.
fn check_numbering(folder: &Path, sorted: &[String]) -> Result<(), ReadError> {
    let numbers: Vec<&str> = sorted.iter().filter_map(|n| split_number(n).map(|(_, d, _)| d)).collect();
    if numbers.len() != sorted.len() {
        return Ok(());
    }
    let value = |d: &str| d.trim_start_matches('0').parse::<u64>().unwrap_or(0);
    for (i, pair) in numbers.windows(2).enumerate() {
        if compare_numbers(pair[0].as_bytes(), pair[1].as_bytes()) == Ordering::Equal {
            return Err(ReadError::StackAmbiguousOrder {
                first: folder.join(&sorted[i]),
                second: folder.join(&sorted[i + 1]),
            });
        }
    }
    let steps: Vec<u64> = numbers.windows(2).map(|p| value(p[1]).saturating_sub(value(p[0]))).collect();
    if let Some(&first) = steps.first() {
        if let Some(i) = steps.iter().position(|&s| s != first) {
            log::warn!(
                "{}: the slice numbers go up by {first} but jump from {} to {}; a slice may be missing",
                folder.display(),
                sorted[i],
                sorted[i + 1]
            );
        }
    }
    Ok(())
}

/// Fills the volume's samples slice by slice, in parallel: `decode(k)` gives slice `k` of
/// `files` (after checking its size); `first` is slice 0, already decoded. A slice of
/// another sample type is a `SliceSize` error. The error of the lowest failing slice is
/// returned, so the message does not depend on the thread count.
pub(super) fn fill_slices(
    first: Samples,
    files: &[PathBuf],
    decode: &(dyn Fn(usize) -> Result<Samples, ReadError> + Sync),
) -> Result<Samples, ReadError> {
    let mismatch = |k: usize, other: &Samples, plane: usize, name: &str| ReadError::SliceSize {
        path: files[k].clone(),
        found: format!("{} samples of {}", other.len(), other.sample_type().name()),
        expected: format!("{plane} samples of {name} like the first slice, {}", files[0].display()),
    };
    macro_rules! fill {
        ($variant:ident, $first:expr) => {{
            let plane = $first.len();
            let mut all = Vec::with_capacity(plane * files.len());
            all.extend_from_slice(&$first);
            all.resize(plane * files.len(), Default::default());
            let name = Samples::$variant(Vec::new()).sample_type().name();
            let results: Vec<Result<(), ReadError>> = all[plane..]
                .par_chunks_mut(plane.max(1))
                .enumerate()
                .map(|(i, chunk)| match decode(i + 1)? {
                    Samples::$variant(s) if s.len() == plane => {
                        chunk.copy_from_slice(&s);
                        Ok(())
                    }
                    other => Err(mismatch(i + 1, &other, plane, name)),
                })
                .collect();
            results.into_iter().collect::<Result<(), ReadError>>()?;
            Samples::$variant(all)
        }};
    }
    Ok(match first {
        Samples::U8(f) => fill!(U8, f),
        Samples::I8(f) => fill!(I8, f),
        Samples::U16(f) => fill!(U16, f),
        Samples::I16(f) => fill!(I16, f),
        Samples::U32(f) => fill!(U32, f),
        Samples::I32(f) => fill!(I32, f),
        Samples::F32(f) => fill!(F32, f),
        Samples::F64(f) => fill!(F64, f),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_is_numeric() {
        let mut names = vec!["slice10.png", "slice2.png", "slice1.png", "slice002.png", "a.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["a.png", "slice1.png", "slice002.png", "slice2.png", "slice10.png"]);
        assert_eq!(natural_cmp("CThead.9", "CThead.113"), Ordering::Less);
        assert_eq!(natural_cmp("x99999999999999999999999", "x100000000000000000000000"), Ordering::Less);
    }

    #[test]
    fn names_split_around_the_last_number() {
        assert_eq!(split_number("CThead.113"), Some(("CThead.", "113", "")));
        assert_eq!(split_number("s2_img0010.tif"), Some(("s2_img", "0010", ".tif")));
        assert_eq!(split_number("desc.txt"), None);
    }

    #[test]
    fn wildcards_match() {
        assert!(wildcard_match("slice_*.png", "slice_001.png"));
        assert!(!wildcard_match("slice_*.png", "slice_001.tif"));
        assert!(wildcard_match("s?i*", "slice"));
        assert!(!wildcard_match("s?c*", "slice"));
        assert!(wildcard_match("*", ""));
        assert!(!wildcard_match("a*b", "acbd"));
    }
}
