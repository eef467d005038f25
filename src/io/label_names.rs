//! Label names: the names file of a label map (one `<n> <name>` per line) and the file name each
//! label's mesh gets.
//!
//! Lines are a whole number, white space and the name (the rest of the line, trimmed);
//! blank lines and lines starting with `#` are skipped. A name becomes a file name by
//! keeping letters, digits, `-`, `_` and `.`, turning every other run of characters
//! (spaces, `/`, `\`, `:`) into one `_`, dropping leading dots and underscores (so no name
//! can leave the folder or hide a file) and capping the length; a name left empty, or one
//! that Windows reserves (CON, NUL, COM1, ...), falls back to `label_<n>`.

use super::{open, ReadError};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// Longest file stem a name becomes, in bytes.
const MAX_STEM: usize = 100;

/// Reads a label-names file into names by label.
///
/// # Errors
/// `OpenFile`/`ReadFile`; `LabelNamesLine` naming the line that is not `<n> <name>` or that
/// repeats a label.
pub fn read_label_names(path: &Path) -> Result<BTreeMap<i64, String>, ReadError> {
    let mut text = String::new();
    open(path)?
        .read_to_string(&mut text)
        .map_err(|source| ReadError::ReadFile { path: path.to_path_buf(), source })?;
    let mut names = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |reason: &'static str| ReadError::LabelNamesLine {
            path: path.to_path_buf(),
            line: i + 1,
            found: line.to_string(),
            reason,
        };
        let (number, name) =
            line.split_once(char::is_whitespace).ok_or_else(|| bad("expected <n> <name>"))?;
        let label = number.parse::<i64>().map_err(|_| bad("the first field is not a whole number"))?;
        let name = name.trim();
        if name.is_empty() {
            return Err(bad("the name is empty"));
        }
        if names.insert(label, name.to_string()).is_some() {
            return Err(bad("this label is named twice"));
        }
    }
    Ok(names)
}

/// The file stem for a label's mesh: the sanitised name, or `label_<n>`.
pub fn label_file_stem(label: i64, name: Option<&str>) -> String {
    let fallback = format!("label_{label}");
    let Some(name) = name else { return fallback };
    let mut stem = String::with_capacity(name.len());
    for c in name.chars() {
        if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
            stem.push(c);
        } else if !stem.ends_with('_') {
            stem.push('_');
        }
    }
    let stem = stem.trim_start_matches(['.', '_']).trim_end_matches(['.', '_']);
    let mut stem = stem.to_string();
    if stem.len() > MAX_STEM {
        stem.truncate(MAX_STEM);
    }
    let base = stem.split('.').next().unwrap_or_default().to_ascii_uppercase();
    let reserved = matches!(base.as_str(), "CON" | "PRN" | "AUX" | "NUL")
        || (base.len() == 4
            && (base.starts_with("COM") || base.starts_with("LPT"))
            && base.as_bytes()[3].is_ascii_digit());
    if stem.is_empty() || reserved {
        return fallback;
    }
    stem
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_safe_stems() {
        assert_eq!(label_file_stem(3, Some("liver")), "liver");
        assert_eq!(label_file_stem(3, Some("left kidney")), "left_kidney");
        assert_eq!(label_file_stem(3, Some("../../etc/passwd")), "etc_passwd");
        assert_eq!(label_file_stem(3, Some("C:\\Windows\\x")), "C_Windows_x");
        assert_eq!(label_file_stem(3, Some("...")), "label_3");
        assert_eq!(label_file_stem(3, Some("nul")), "label_3");
        assert_eq!(label_file_stem(3, Some("COM1.stl")), "label_3");
        assert_eq!(label_file_stem(-2, None), "label_-2");
        assert_eq!(label_file_stem(1, Some(&"a".repeat(300))).len(), MAX_STEM);
    }
}
