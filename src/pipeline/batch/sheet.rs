//! The contact sheet of a batch with previews: `OUTDIR/index.html`, one static page with a
//! row per job of every shard's results (the latest line per job, as `--summary` reads
//! them): its picture, key, status, counts, volume, the check's verdict, the message and the
//! time, sortable by any column.
//!
//! The page needs nothing but itself and the pictures beside it: no external style sheet,
//! script, font or network request; the sorting is a small inline script (a click on a
//! column's header sorts by it, again the other way; `#sort=COLUMN` or `#sort=-COLUMN` in
//! the address sorts on load, so a sorted view can be linked). Every text that comes from a
//! file or a results line (keys, paths, messages, DICOM descriptions) is HTML-escaped, and
//! every link is a percent-encoded path relative to the page. Written beside its target and
//! renamed into place, so a reader never sees half a page; every shard rewrites it from all
//! shards' results when it ends, so the last to end leaves the whole batch.
//!
//! Not done: thumbnails of their own (the browser scales each picture down), paging or
//! filtering for batches of many thousands of jobs (the page holds one row per job).

use super::{BatchError, Record};
use crate::io::OutputFile;
use serde_json::Value;
use std::fmt::Write;
use std::path::Path;

/// The contact sheet's name in the output folder.
pub const SHEET_FILE: &str = "index.html";

/// Writes `out_dir`'s contact sheet from the results files there: the number of jobs it
/// shows.
///
/// # Errors
/// `OutDir` when the results cannot be read, `Sheet` when the page cannot be written.
pub fn write_sheet(out_dir: &Path) -> Result<usize, BatchError> {
    let (records, _) = super::read_all(out_dir)
        .map_err(|source| BatchError::OutDir { path: out_dir.to_path_buf(), source })?;
    let page = page(out_dir, &records);
    let path = out_dir.join(SHEET_FILE);
    let sheet = |source| BatchError::Sheet { path: path.clone(), source };
    let file = OutputFile::prepare(&path).map_err(sheet)?;
    file.write(|w| std::io::Write::write_all(w, page.as_bytes())).and_then(|p| p.commit()).map_err(sheet)?;
    Ok(records.len())
}

/// The sortable columns: the key the address and the script use, the header, and whether
/// it sorts as a number.
const COLUMNS: [(&str, &str, bool); 8] = [
    ("job", "job", false),
    ("status", "status", false),
    ("triangles", "triangles", true),
    ("volume", "volume (mL)", true),
    ("check", "check", false),
    ("message", "message", false),
    ("seconds", "seconds", true),
    ("mesh", "mesh", false),
];

/// The page for `records` (of the batch in `out_dir`).
fn page(out_dir: &Path, records: &[Record]) -> String {
    let mut html = String::with_capacity(4096 + 1024 * records.len());
    let title = format!("mcube batch: {}", out_dir.display());
    let counts = super::counts(records);
    let counted: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n\
         <style>\n{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n<p>{} jobs: {} (mcube {})</p>\n",
        escape(&title),
        escape(&title),
        records.len(),
        escape(&counted.join(", ")),
        env!("CARGO_PKG_VERSION")
    );
    html.push_str("<table id=\"jobs\">\n<thead><tr><th>picture</th>");
    for (key, header, numeric) in COLUMNS {
        let kind = if numeric { "number" } else { "text" };
        let _ = write!(html, "<th data-key=\"{key}\" data-type=\"{kind}\" tabindex=\"0\">{header}</th>");
    }
    html.push_str("</tr></thead>\n<tbody>\n");
    for (i, record) in records.iter().enumerate() {
        row(&mut html, out_dir, i, record);
    }
    html.push_str("</tbody>\n</table>\n<script>\n");
    html.push_str(SCRIPT);
    html.push_str("</script>\n</body>\n</html>\n");
    html
}

/// One job's row.
fn row(html: &mut String, out_dir: &Path, i: usize, record: &Record) {
    let doc = &record.doc;
    let status = record.status();
    let class = if status == "ok" { "ok" } else { "failed" };
    let _ = write!(html, "<tr data-i=\"{i}\" class=\"{class}\"><td>");
    match doc["preview"]["file"].as_str() {
        Some(file) => {
            let href = url(file);
            let (w, h) = (doc["preview"]["width"].as_u64(), doc["preview"]["height"].as_u64());
            let _ = write!(
                html,
                "<a href=\"{href}\"><img src=\"{href}\" width=\"{}\" height=\"{}\" alt=\"{}\"></a>",
                w.unwrap_or(0),
                h.unwrap_or(0),
                escape(record.key())
            );
        }
        None => html.push_str("<span class=\"none\">no picture</span>"),
    }
    html.push_str("</td>");
    text_cell(html, record.key());
    text_cell(html, status);
    number_cell(html, doc["triangles"].as_u64().map(|n| n as f64), 0);
    number_cell(html, doc["volume_ml"].as_f64(), 2);
    text_cell(html, &verdict(doc));
    text_cell(html, record.message());
    number_cell(html, doc["seconds"].as_f64(), 2);
    // The mesh is the output that is neither the picture nor a report (a refused mesh left
    // only its picture).
    let is_mesh = |p: &std::path::PathBuf| !p.extension().is_some_and(|e| e == "png" || e == "json");
    let mesh = record.outputs().into_iter().find(is_mesh).filter(|_| doc["triangles"].is_u64());
    match mesh.as_deref().and_then(|m| m.strip_prefix(out_dir).ok()) {
        Some(relative) => {
            let shown = relative.display().to_string();
            let _ = write!(
                html,
                "<td data-v=\"{}\"><a href=\"{}\">{}</a></td>",
                escape(&shown),
                url(&shown),
                escape(&shown)
            );
        }
        None => text_cell(html, ""),
    }
    html.push_str("</tr>\n");
}

/// "closed, manifold, oriented", or what the mesh is not, and its defects; empty when
/// nothing was checked.
fn verdict(doc: &Value) -> String {
    let said = |field: &str, yes: &str, no: &str| match doc[field].as_bool() {
        Some(true) => Some(yes.to_string()),
        Some(false) => Some(no.to_string()),
        None => None,
    };
    let parts: Vec<String> = [
        said("closed", "closed", "open"),
        said("manifold", "manifold", "not manifold"),
        said("oriented", "oriented", "not oriented"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if parts.is_empty() {
        return String::new();
    }
    let defects: Vec<&str> =
        doc["defects"].as_array().into_iter().flatten().filter_map(Value::as_str).collect();
    if defects.is_empty() {
        parts.join(", ")
    } else {
        format!("{}; {}", parts.join(", "), defects.join(", "))
    }
}

fn text_cell(html: &mut String, text: &str) {
    let text = escape(text);
    let _ = write!(html, "<td data-v=\"{text}\">{text}</td>");
}

/// A number shown to `decimals` places and sorted by its value; empty when absent.
fn number_cell(html: &mut String, value: Option<f64>, decimals: usize) {
    match value.filter(|v| v.is_finite()) {
        Some(v) => {
            let _ = write!(html, "<td class=\"n\" data-v=\"{v}\">{v:.decimals$}</td>");
        }
        None => html.push_str("<td class=\"n\" data-v=\"\"></td>"),
    }
}

/// `text` safe inside an element or a quoted attribute.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            // Control characters (a terminal escape in a DICOM tag) are shown, not kept.
            c if c.is_control() => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// A relative path as a URL path: every byte but letters, digits, `-._~` and `/`
/// percent-encoded (so `#`, `?`, `%`, spaces and non-ASCII names link to their file).
fn url(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for &b in path.as_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;margin:1em;color:#222}\n\
table{border-collapse:collapse}\n\
th,td{border:1px solid #ccc;padding:4px 6px;vertical-align:top;text-align:left}\n\
th[data-key]{cursor:pointer;background:#eee;white-space:nowrap}\n\
th[aria-sort=ascending]::after{content:\" \\25b2\"}\n\
th[aria-sort=descending]::after{content:\" \\25bc\"}\n\
td.n{text-align:right;font-variant-numeric:tabular-nums}\n\
td:nth-child(2),td:nth-child(7){max-width:24em;overflow-wrap:break-word}\n\
tr.failed td:nth-child(3){color:#a00;font-weight:bold}\n\
img{width:360px;height:auto;display:block}\n\
.none,td.missing{color:#888}\n\
td.missing img{display:none}\n\
td.missing::after{content:\"picture missing\"}\n";

/// Sorting: by the clicked header's column (again: the other way), or by `#sort=[-]KEY` on
/// load. Numbers compare as numbers (empty cells last), text by the locale; ties keep the
/// page's order (by key). A picture that does not load marks its cell `missing`.
const SCRIPT: &str = r#""use strict";
(function () {
  var table = document.getElementById("jobs");
  var body = table.tBodies[0];
  var heads = Array.prototype.slice.call(table.tHead.rows[0].cells);
  function value(row, col, numeric) {
    var v = row.cells[col].getAttribute("data-v");
    if (!numeric) { return v; }
    var n = parseFloat(v);
    return isNaN(n) ? null : n;
  }
  function sortBy(col, descending) {
    var numeric = heads[col].getAttribute("data-type") === "number";
    var sign = descending ? -1 : 1;
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = value(a, col, numeric), y = value(b, col, numeric), c = 0;
      if (numeric) {
        if (x === null || y === null) { c = (x === null) - (y === null); }
        else { c = sign * (x - y); }
      } else {
        c = sign * x.localeCompare(y);
      }
      return c || (a.getAttribute("data-i") - b.getAttribute("data-i"));
    });
    rows.forEach(function (r) { body.appendChild(r); });
    heads.forEach(function (h) { h.removeAttribute("aria-sort"); });
    heads[col].setAttribute("aria-sort", descending ? "descending" : "ascending");
    table.setAttribute("data-sorted", (descending ? "-" : "") + heads[col].getAttribute("data-key"));
  }
  heads.forEach(function (h, col) {
    if (!h.hasAttribute("data-key")) { return; }
    var toggle = function () { sortBy(col, h.getAttribute("aria-sort") === "ascending"); };
    h.addEventListener("click", toggle);
    h.addEventListener("keydown", function (e) { if (e.key === "Enter") { toggle(); } });
  });
  /* A picture gone since the page was written says so instead of a broken image. */
  function missing(img) { img.parentNode.parentNode.classList.add("missing"); }
  Array.prototype.forEach.call(document.images, function (img) {
    if (img.complete && img.naturalWidth === 0) { missing(img); }
    else { img.addEventListener("error", function () { missing(img); }); }
  });
  var asked = /^#sort=(-?)([a-z]+)$/.exec(window.location.hash);
  if (asked) {
    heads.forEach(function (h, col) {
      if (h.getAttribute("data-key") === asked[2]) { sortBy(col, asked[1] === "-"); }
    });
  }
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn text_from_files_is_escaped_and_links_are_encoded() {
        assert_eq!(escape("<b a=\"x\">&'\u{1b}[31m"), "&lt;b a=&quot;x&quot;&gt;&amp;&#39;\u{fffd}[31m");
        assert_eq!(url("P 1/a#b%c?.png"), "P%201/a%23b%25c%3F.png");
        assert_eq!(url("é/x.png"), "%C3%A9/x.png");
    }

    #[test]
    fn a_row_says_what_the_job_did_and_links_its_files_inside_the_folder() {
        let out = Path::new("out");
        let ok = Record {
            doc: json!({"key": "a<b>", "status": "ok", "triangles": 1200, "volume_ml": 3.0516,
                "closed": true, "manifold": true, "oriented": true, "defects": [], "message": "",
                "seconds": 0.25, "outputs": ["out/a b.stl", "out/a b.png"],
                "preview": {"file": "a b.png", "width": 1200, "height": 400}}),
        };
        let refused = Record {
            doc: json!({"key": "r", "status": "check failed", "triangles": 10, "outputs": ["out/r.png"],
                "preview": {"file": "r.png", "width": 600, "height": 200}, "closed": false,
                "manifold": true, "oriented": true, "defects": ["open"], "seconds": 0.1}),
        };
        let refused = page(out, &[refused]);
        assert!(refused.contains("src=\"r.png\"") && !refused.contains("href=\"r.png\">r.png"), "{refused}");
        assert!(refused.contains(">open, manifold, oriented; open</td>"), "{refused}");
        let failed = Record {
            doc: json!({"key": "c", "status": "input", "message": "cannot read c: <eof>",
                "outputs": [], "preview": null, "seconds": 0.01}),
        };
        let html = page(out, &[ok, failed]);
        assert!(html.contains("<img src=\"a%20b.png\" width=\"1200\" height=\"400\" alt=\"a&lt;b&gt;\">"));
        assert!(html.contains("<td class=\"n\" data-v=\"1200\">1200</td>"));
        assert!(html.contains(">3.05</td>"));
        assert!(html.contains(">closed, manifold, oriented</td>"));
        assert!(html.contains("<a href=\"a%20b.stl\">a b.stl</a>"));
        assert!(html.contains("no picture"));
        assert!(html.contains("cannot read c: &lt;eof&gt;"));
        assert!(!html.contains("<eof>") && !html.contains("a<b>"));
        assert_eq!(html.matches("<tr data-i=").count(), 2);
        assert!(html.contains("2 jobs: 1 ok, 1 input"));
        // Nothing outside the page and its folder.
        assert!(!html.contains("http") && !html.contains("//") && !html.contains("src=\"/"));
    }
}
