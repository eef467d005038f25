//! Label names and colours: the names file of a label map and the file name each label's
//! mesh gets.
//!
//! A line is a whole number, white space and the name (the rest of the line, trimmed), or
//! a line of a 3D Slicer colour table, `<n> <name> <R> <G> <B> [<A>]`: five or six fields
//! of which the last three or four are whole numbers 0 to 255 (the name is then the second
//! field alone, as Slicer writes names without spaces; alpha defaults to 255). Blank lines
//! and lines starting with `#` are skipped. A name becomes a file name by
//! keeping letters, digits, `-`, `_` and `.`, turning every other run of characters
//! (spaces, `/`, `\`, `:`) into one `_`, dropping leading dots and underscores (so no name
//! can leave the folder or hide a file) and capping the length; a name left empty, or one
//! that Windows reserves (CON, NUL, COM1, ...), falls back to `label_<n>`.

use super::colour::Rgba;
use super::{open, ReadError};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// Longest file stem a name becomes, in bytes.
const MAX_STEM: usize = 100;

/// What a label is called, and its colour when the file gives one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LabelEntry {
    /// Its name, as written.
    pub name: String,
    /// Its colour.
    pub colour: Option<Rgba>,
}

/// Reads a label-names file (or a Slicer colour table) into names and colours by label.
///
/// # Errors
/// `OpenFile`/`ReadFile`; `LabelNamesLine` naming the line that is not `<n> <name>` or that
/// repeats a label.
pub fn read_label_names(path: &Path) -> Result<BTreeMap<i64, LabelEntry>, ReadError> {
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
        let entry =
            colour_line(line).unwrap_or_else(|| LabelEntry { name: name.trim().to_string(), colour: None });
        if entry.name.is_empty() {
            return Err(bad("the name is empty"));
        }
        if names.insert(label, entry).is_some() {
            return Err(bad("this label is named twice"));
        }
    }
    Ok(names)
}

/// The name and colour of a colour-table line (`<n> <name> <R> <G> <B> [<A>]`), or `None`
/// when the line is not one.
fn colour_line(line: &str) -> Option<LabelEntry> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    if !(5..=6).contains(&fields.len()) {
        return None;
    }
    let channels: Vec<u8> = fields[2..].iter().map(|f| f.parse::<u8>()).collect::<Result<_, _>>().ok()?;
    let alpha = channels.get(3).copied().unwrap_or(255);
    Some(LabelEntry {
        name: fields[1].to_string(),
        colour: Some(Rgba([channels[0], channels[1], channels[2], alpha])),
    })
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
    fn names_and_colour_tables_are_read() {
        let dir = std::env::temp_dir().join(format!("mcube-names-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("names.txt");
        let text = "# Color table file\n0 Background 0 0 0 0\n1 left kidney\n2 liver 221 130 101 255\n\
                    3 spleen 157 108 162\n4 rib 12 7\n5 disc 300 1 2\n";
        std::fs::write(&path, text).unwrap();
        let names = read_label_names(&path).unwrap();
        let entry =
            |name: &str, colour: Option<[u8; 4]>| LabelEntry { name: name.into(), colour: colour.map(Rgba) };
        assert_eq!(names[&0], entry("Background", Some([0, 0, 0, 0])));
        assert_eq!(names[&1], entry("left kidney", None));
        assert_eq!(names[&2], entry("liver", Some([221, 130, 101, 255])));
        assert_eq!(names[&3], entry("spleen", Some([157, 108, 162, 255])));
        // Four fields, or a channel past 255: a name with numbers in it.
        assert_eq!(names[&4], entry("rib 12 7", None));
        assert_eq!(names[&5], entry("disc 300 1 2", None));
        std::fs::write(&path, "1 a 1 2 3\n1 b\n").unwrap();
        let err = read_label_names(&path).unwrap_err();
        assert!(matches!(err, ReadError::LabelNamesLine { line: 2, .. }), "{err:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
