//! Output names from a template: `{Field}` replaced by a value of the job (DICOM
//! attributes, parts of the input's path, the iso value), every value made safe for a file
//! name on any system, and the result a relative path below the output folder.
//!
//! What "safe" means here: no path separator or control byte inside a value, no `.` or
//! `..` component, none of the names Windows reserves (CON, PRN, AUX, NUL, COM1-9, LPT1-9,
//! with or without an extension), none of `<>:"|?*`, no leading or trailing space or dot,
//! and at most `MAX_COMPONENT` bytes per component. This does not make names unique: the
//! plan does (`unique`).

use std::path::PathBuf;

/// The fields a template may name. The DICOM ones are empty for other inputs and become
/// `unknown`, as does an attribute a file lacks.
pub const FIELDS: &[&str] = &[
    "PatientID",
    "StudyDate",
    "StudyInstanceUID",
    "AccessionNumber",
    "SeriesNumber",
    "SeriesDescription",
    "Modality",
    "relpath",
    "stem",
    "parent",
    "iso",
];

/// The default template: the input's path below its root, so the output tree mirrors the
/// input tree and no patient attribute ends up in a file name.
pub const DEFAULT_TEMPLATE: &str = "{relpath}";

/// The longest component a name may have, in bytes (file systems allow 255; the rest is
/// room for a suffix and the extension).
pub const MAX_COMPONENT: usize = 120;

/// What is wrong with a template.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TemplateError {
    /// A `{name}` that is not a field.
    #[error("{{{field}}} is not a field (fields: {})", FIELDS.join(", "))]
    UnknownField {
        /// The name in the braces.
        field: String,
    },
    /// A `{` without its `}`, or a `}` without its `{`.
    #[error("unbalanced braces at byte {at}")]
    Braces {
        /// Where, in bytes from the start.
        at: usize,
    },
    /// An absolute template, or one that is empty.
    #[error("a name must be a relative path with at least one character")]
    NotRelative,
}

/// Checks `template` once, before any job is named.
///
/// # Errors
/// `UnknownField`, `Braces`, `NotRelative`.
pub fn validate(template: &str) -> Result<(), TemplateError> {
    render(template, &|_| Some(String::new())).map(drop)
}

/// `template` with each field replaced by `value(field)` (`None` or empty: `unknown`),
/// made safe. `relpath` keeps its separators (each of its components is made safe); in
/// every other value a separator becomes `_`. Literal `/` in the template separates
/// folders.
///
/// # Errors
/// As `validate`.
pub fn render(template: &str, value: &dyn Fn(&str) -> Option<String>) -> Result<PathBuf, TemplateError> {
    if template.is_empty() || template.starts_with('/') || template.starts_with('\\') {
        return Err(TemplateError::NotRelative);
    }
    // Separators between components are kept as '\u{0}' markers while values are
    // inserted, so a value can never add one.
    const SEP: char = '\u{0}';
    let mut out = String::new();
    let mut rest = template;
    let mut at = 0;
    while let Some(open) = rest.find(['{', '}']) {
        out.push_str(&rest[..open].replace('/', &SEP.to_string()));
        if rest.as_bytes()[open] == b'}' {
            return Err(TemplateError::Braces { at: at + open });
        }
        let Some(close) = rest[open..].find('}') else {
            return Err(TemplateError::Braces { at: at + open });
        };
        let field = &rest[open + 1..open + close];
        if !FIELDS.contains(&field) {
            return Err(TemplateError::UnknownField { field: field.to_string() });
        }
        let v = value(field).filter(|v| !v.is_empty()).unwrap_or_else(|| "unknown".to_string());
        if field == "relpath" {
            let parts: Vec<String> = v.split(['/', '\\']).filter(|p| !p.is_empty()).map(component).collect();
            out.push_str(&parts.join(&SEP.to_string()));
        } else {
            out.push_str(&v.replace(['/', '\\', SEP], "_"));
        }
        at += open + close + 1;
        rest = &rest[open + close + 1..];
    }
    out.push_str(&rest.replace('/', &SEP.to_string()));
    let parts: Vec<String> = out.split(SEP).filter(|p| !p.is_empty()).map(component).collect();
    if parts.is_empty() {
        return Err(TemplateError::NotRelative);
    }
    Ok(parts.iter().collect())
}

/// One path component made safe (see the module comment).
pub fn component(raw: &str) -> String {
    let mut s: String =
        raw.chars().map(|c| if c.is_control() || "<>:\"|?*/\\".contains(c) { '_' } else { c }).collect();
    s = s.trim_matches([' ', '.']).to_string();
    if s.is_empty() {
        return "_".to_string();
    }
    if s.len() > MAX_COMPONENT {
        let mut end = MAX_COMPONENT;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        s.truncate(end);
        s = s.trim_end_matches([' ', '.']).to_string();
    }
    let base = s.split('.').next().unwrap_or_default().to_ascii_uppercase();
    let reserved = matches!(base.as_str(), "CON" | "PRN" | "AUX" | "NUL")
        || (base.len() == 4
            && (base.starts_with("COM") || base.starts_with("LPT"))
            && base.as_bytes()[3].is_ascii_digit()
            && base.as_bytes()[3] != b'0');
    if reserved {
        s.insert(0, '_');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(value: &'static str) -> impl Fn(&str) -> Option<String> {
        move |_| Some(value.to_string())
    }

    #[test]
    fn hostile_values_stay_inside_one_component() {
        let p = render("{PatientID}", &with("../../etc/passwd")).unwrap();
        assert_eq!(p, PathBuf::from("_.._etc_passwd"));
        let p = render("{PatientID}/x", &with("a\u{0}b\u{1b}[31m")).unwrap();
        assert_eq!(p, PathBuf::from("a_b_[31m/x"));
        assert_eq!(render("{PatientID}", &with("..")).unwrap(), PathBuf::from("_"));
        assert_eq!(render("{PatientID}", &with("con")).unwrap(), PathBuf::from("_con"));
        assert_eq!(render("{PatientID}", &with("LPT1.txt")).unwrap(), PathBuf::from("_LPT1.txt"));
        assert_eq!(render("{PatientID}", &with("COM0")).unwrap(), PathBuf::from("COM0"));
        let long = render("{SeriesDescription}", &with(Box::leak("é".repeat(300).into_boxed_str()))).unwrap();
        assert!(long.as_os_str().len() <= MAX_COMPONENT);
        assert_eq!(render("{Modality}", &|_| None).unwrap(), PathBuf::from("unknown"));
    }

    #[test]
    fn relpath_keeps_its_folders_but_not_dot_dot() {
        let p = render("{relpath}", &with("p1/../study 2/ct")).unwrap();
        assert_eq!(p, PathBuf::from("p1/_/study 2/ct"));
        assert_eq!(render("out/{stem}-{iso}", &with("a")).unwrap(), PathBuf::from("out/a-a"));
    }

    #[test]
    fn bad_templates_are_refused() {
        assert!(matches!(validate("{Nope}"), Err(TemplateError::UnknownField { .. })));
        assert!(matches!(validate("{stem"), Err(TemplateError::Braces { .. })));
        assert!(matches!(validate("stem}"), Err(TemplateError::Braces { .. })));
        assert_eq!(validate("/abs/{stem}"), Err(TemplateError::NotRelative));
        assert_eq!(validate(""), Err(TemplateError::NotRelative));
        assert!(validate("{PatientID}/{StudyDate}_{SeriesNumber}").is_ok());
    }
}
