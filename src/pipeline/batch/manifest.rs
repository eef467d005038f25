//! Jobs given explicitly: a manifest of one job per row, as CSV (a header row naming the
//! columns) or JSON Lines (one object per line; `.jsonl` or `.ndjson`), each with its input
//! and optionally its own output name, iso value, DICOM series and mesh stages.
//!
//! Columns (CSV) or keys (JSON): `input` (required; relative to the manifest's folder),
//! `name` (an output name or template, as `--name`), `iso`, `series`, `smooth`
//! (iterations, 0 off), `decimate` (fraction kept), `target_triangles`, `keep_largest`,
//! `min_volume` (mm^3), `max_error_mm`. An empty cell keeps the batch's setting; an
//! unknown column is an error, so a misspelt one cannot be silently ignored.

use std::path::{Path, PathBuf};

/// The columns a manifest may have.
pub const COLUMNS: &[&str] = &[
    "input",
    "name",
    "iso",
    "series",
    "smooth",
    "decimate",
    "target_triangles",
    "keep_largest",
    "min_volume",
    "max_error_mm",
];

/// One row: the input and what it overrides.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    /// 1-based line of the row in the file.
    pub line: usize,
    /// The input, resolved against the manifest's folder.
    pub input: PathBuf,
    /// The output name (a template).
    pub name: Option<String>,
    /// The iso value.
    pub iso: Option<f64>,
    /// The DICOM series.
    pub series: Option<String>,
    /// Smoothing iterations (0: off).
    pub smooth: Option<u32>,
    /// Fraction of triangles kept.
    pub decimate: Option<f64>,
    /// Most triangles kept.
    pub target_triangles: Option<usize>,
    /// Parts kept.
    pub keep_largest: Option<usize>,
    /// Smallest part kept, mm^3.
    pub min_volume: Option<f64>,
    /// Decimation error budget, mm.
    pub max_error_mm: Option<f64>,
}

/// What is wrong with a manifest.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// It cannot be read.
    #[error("cannot read the manifest {}", path.display())]
    Read {
        /// The manifest.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A row or the header is wrong.
    #[error("{}, line {line}: {message}", path.display())]
    Row {
        /// The manifest.
        path: PathBuf,
        /// The line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Reads the manifest at `path`.
///
/// # Errors
/// `Read`, or `Row` for the first row (or header) that is wrong: a missing `input`, an
/// unknown column, a value that is not what its column takes.
pub fn read(path: &Path) -> Result<Vec<Row>, ManifestError> {
    let text = std::fs::read(path).map_err(|source| ManifestError::Read { path: path.into(), source })?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_ascii_lowercase();
    let base = path.parent().unwrap_or(Path::new(""));
    let row_error = |line: usize, message: String| ManifestError::Row { path: path.into(), line, message };
    let cells = if name.ends_with(".jsonl") || name.ends_with(".ndjson") {
        json_cells(&text).map_err(|(line, m)| row_error(line, m))?
    } else {
        csv_cells(&text).map_err(|(line, m)| row_error(line, m))?
    };
    let rows: Vec<Row> = cells
        .into_iter()
        .map(|(line, cells)| row(base, line, &cells).map_err(|m| row_error(line, m)))
        .collect::<Result<_, _>>()?;
    if rows.is_empty() {
        return Err(row_error(1, "no jobs: the manifest has no rows".to_string()));
    }
    Ok(rows)
}

type Cells = Vec<(usize, Vec<(String, String)>)>;

fn csv_cells(text: &[u8]) -> Result<Cells, (usize, String)> {
    let mut reader = csv::ReaderBuilder::new().flexible(false).trim(csv::Trim::All).from_reader(text);
    let header: Vec<String> =
        reader.headers().map_err(|e| (1, format!("not CSV: {e}")))?.iter().map(str::to_string).collect();
    let mut out = Vec::new();
    for record in reader.records() {
        let record =
            record.map_err(|e| (e.position().map_or(0, |p| p.line() as usize), format!("not CSV: {e}")))?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let cells = header.iter().cloned().zip(record.iter().map(str::to_string)).collect();
        out.push((line, cells));
    }
    Ok(out)
}

fn json_cells(text: &[u8]) -> Result<Cells, (usize, String)> {
    let mut out = Vec::new();
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let value: serde_json::Value =
            serde_json::from_slice(line).map_err(|e| (i + 1, format!("not a JSON object: {e}")))?;
        let serde_json::Value::Object(map) = value else {
            return Err((i + 1, "not a JSON object".to_string()));
        };
        let cells = map
            .into_iter()
            .filter(|(_, v)| !v.is_null())
            .map(|(k, v)| (k, v.as_str().map_or_else(|| v.to_string(), str::to_string)))
            .collect();
        out.push((i + 1, cells));
    }
    Ok(out)
}

fn row(base: &Path, line: usize, cells: &[(String, String)]) -> Result<Row, String> {
    let mut row = Row { line, ..Row::default() };
    let mut input = None;
    for (column, value) in cells {
        if !COLUMNS.contains(&column.as_str()) {
            return Err(format!("unknown column {column:?} (columns: {})", COLUMNS.join(", ")));
        }
        if value.is_empty() {
            continue;
        }
        let bad = |what: &str| format!("{column} is {value:?}, expected {what}");
        let positive = |v: &str| v.parse::<f64>().ok().filter(|x| x.is_finite() && *x > 0.0);
        match column.as_str() {
            "input" => input = Some(base.join(value)),
            "name" => row.name = Some(value.clone()),
            "iso" => {
                row.iso =
                    Some(value.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| bad("a number"))?)
            }
            "series" => row.series = Some(value.clone()),
            "smooth" => row.smooth = Some(value.parse().map_err(|_| bad("a whole number of iterations"))?),
            "decimate" => {
                row.decimate = Some(
                    positive(value)
                        .filter(|x| *x <= 1.0)
                        .ok_or_else(|| bad("a fraction above 0, at most 1"))?,
                )
            }
            "target_triangles" => {
                row.target_triangles = Some(
                    value.parse().ok().filter(|&n: &usize| n > 0).ok_or_else(|| bad("a count above 0"))?,
                )
            }
            "keep_largest" => {
                row.keep_largest = Some(
                    value.parse().ok().filter(|&n: &usize| n > 0).ok_or_else(|| bad("a count above 0"))?,
                )
            }
            "min_volume" => row.min_volume = Some(positive(value).ok_or_else(|| bad("a volume above 0"))?),
            "max_error_mm" => {
                row.max_error_mm = Some(positive(value).ok_or_else(|| bad("a distance above 0"))?)
            }
            _ => unreachable!("every column is matched"),
        }
    }
    row.input = input.ok_or("no input: every row needs one")?;
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn csv_and_jsonl_give_the_same_rows() {
        let (_a, csv) = write("m.csv", "input,iso,smooth,name\nct/a.nii.gz,300,20,\"bone, a\"\nb,,,\n");
        let (_b, jsonl) =
            write("m.jsonl", "{\"input\": \"ct/a.nii.gz\", \"iso\": 300, \"smooth\": 20, \"name\": \"bone, a\"}\n\n{\"input\": \"b\"}\n");
        let a = read(&csv).unwrap();
        let b = read(&jsonl).unwrap();
        assert_eq!(a.len(), 2);
        assert_eq!(a[0].iso, Some(300.0));
        assert_eq!(a[0].smooth, Some(20));
        assert_eq!(a[0].name.as_deref(), Some("bone, a"));
        assert!(a[0].input.ends_with("ct/a.nii.gz"));
        assert_eq!(a[1].iso, None);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!((x.iso, x.smooth, &x.name), (y.iso, y.smooth, &y.name));
            assert_eq!(x.input.file_name(), y.input.file_name());
        }
    }

    #[test]
    fn bad_rows_name_their_line() {
        let cases = [
            ("m.csv", "input,isovalue\na,3\n", "unknown column"),
            ("m.csv", "iso\n300\n", "no input"),
            ("m.csv", "input,decimate\na,1.5\n", "decimate is \"1.5\""),
            ("m.csv", "input,iso\na,nan\n", "iso is"),
            ("m.jsonl", "{\"input\": \"a\"}\n[1]\n", "line 2"),
            ("m.csv", "input\n", "no jobs"),
        ];
        for (name, text, needle) in cases {
            let (_d, path) = write(name, text);
            let e = read(&path).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
    }
}
