//! `mcube info <DIR|FILE>`: what a DICOM folder holds, as a table or as JSON.
//!
//! One row per candidate volume (label for --series, modality, description, dimensions,
//! pixel spacing, slice steps, tilt, transfer syntax, and with --stats the value range
//! after rescale), the default choice marked, then the skipped files by reason.

use mcube::io::dicom::{self, Candidate, Scan};
use mcube::pipeline::{self, Status};
use serde_json::json;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

/// What one candidate's pixels hold, when `--stats` asked for it.
enum Stats {
    /// Not asked for.
    None,
    /// Smallest and largest value after rescale (padding already replaced).
    Range(f64, f64),
    /// Decoding failed.
    Error(String),
}

fn stats_of(c: &Candidate) -> Stats {
    match dicom::decode_all(c) {
        Ok(samples) => match samples.stored_range() {
            Some((lo, hi)) => Stats::Range(lo, hi),
            None => Stats::Error("no finite values".to_string()),
        },
        Err(e) => Stats::Error(pipeline::message(&e)),
    }
}

/// Runs `mcube info`: exit 1 when the folder cannot be read or holds no DICOM image, 4 when
/// standard output cannot take the listing (the run's table of exit codes).
pub fn info(input: &Path, stats: bool, json: bool, verbose: bool) -> ExitCode {
    // Decoding for --stats allocates what the series declares: within what is free.
    mcube::io::set_memory_limit(mcube::io::available_memory().unwrap_or(u64::MAX));
    let scan = match dicom::scan(input, &|_, _| {}) {
        Ok(scan) => scan,
        // The reader's error names the file.
        Err(e) => {
            super::terminal::say(format_args!("cannot list the DICOM series: {}", pipeline::message(&e)));
            return super::exit_code(Status::Input);
        }
    };
    let chosen = dicom::choose(&scan, None).ok();
    let stats: Vec<Stats> =
        scan.candidates.iter().map(|c| if stats { stats_of(c) } else { Stats::None }).collect();
    let text = if json { to_json(&scan, chosen, &stats) } else { to_table(&scan, chosen, &stats, verbose) };
    // The table holds text from the files (descriptions, names): escaped line by line.
    let text =
        if json { text } else { text.lines().map(|l| super::terminal::escape_controls(l) + "\n").collect() };
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        super::terminal::say(format_args!("cannot write the listing to standard output: {e}"));
        return super::exit_code(Status::Output);
    }
    ExitCode::SUCCESS
}

/// The candidate's transfer syntaxes by name, each marked when its slices cannot be decoded.
fn syntaxes(c: &Candidate) -> String {
    c.transfer_syntaxes()
        .iter()
        .map(|uid| {
            let name = dicom::transfer_syntax_name(uid);
            let mut name = name.split(" (").next().unwrap_or(&name).to_string();
            if inferred(c, uid) {
                name += " (inferred: no file meta header)";
            }
            match problem(c, uid) {
                Some(why) => format!("{name} [cannot decode: {why}]"),
                None => name,
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Whether the slices in `uid` have no meta group, so the syntax was inferred.
fn inferred(c: &Candidate, uid: &str) -> bool {
    c.slices.iter().any(|s| s.transfer_syntax == uid && s.syntax_inferred)
}

fn problem(c: &Candidate, uid: &str) -> Option<&'static str> {
    c.slices.iter().filter(|s| s.transfer_syntax == uid).find_map(dicom::decode_problem)
}

fn to_table(scan: &Scan, chosen: Option<usize>, stats: &[Stats], verbose: bool) -> String {
    let mut rows: Vec<Vec<String>> = vec![[
        "",
        "series",
        "modality",
        "description",
        "dims",
        "pixel mm",
        "step mm min/med/max",
        "tilt deg",
        "transfer syntax",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()];
    if stats.iter().any(|s| !matches!(s, Stats::None)) {
        rows[0].push("values".to_string());
    }
    if verbose {
        rows[0].push("series instance UID".to_string());
    }
    for (i, c) in scan.candidates.iter().enumerate() {
        let positions = c.positions();
        let [x, y] = c.slice_dims();
        let s0 = &c.slices[0];
        let steps = positions
            .step_stats()
            .map(|(lo, med, hi)| format!("{lo:.3}/{med:.3}/{hi:.3}"))
            .unwrap_or_else(|| "-".to_string());
        let mut notes = Vec::new();
        if let Some(p) = &c.part {
            notes.push(p.clone());
        }
        if c.localizer {
            notes.push("localizer".to_string());
        }
        if !positions.duplicates.is_empty() {
            notes.push(format!("{} repeated positions", positions.duplicates.len()));
        }
        if !positions.gaps.is_empty() {
            notes.push(format!("{} gaps", positions.gaps.len()));
        }
        let mut description = c.description.clone();
        if !notes.is_empty() {
            description += &format!(" ({})", notes.join(", "));
        }
        let mut row = vec![
            if Some(i) == chosen { "*".to_string() } else { String::new() },
            c.label.clone(),
            c.modality.clone(),
            description,
            format!("{x}x{y}x{}", c.slices.len()),
            format!("{:.4}x{:.4}", s0.pixel_spacing[1], s0.pixel_spacing[0]),
            steps,
            format!("{:.2}", positions.tilt_deg),
            syntaxes(c),
        ];
        match &stats[i] {
            Stats::None => {}
            Stats::Range(lo, hi) => row.push(format!("{lo} to {hi}")),
            Stats::Error(e) => row.push(format!("error: {e}")),
        }
        if verbose {
            row.push(c.series_uid.clone());
        }
        rows.push(row);
    }
    let widths: Vec<usize> =
        (0..rows[0].len()).map(|k| rows.iter().map(|r| r[k].chars().count()).max().unwrap_or(0)).collect();
    let plural = |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    let mut out = format!(
        "{}: {}, {}\n",
        scan.root.display(),
        plural(scan.files, "file", "files"),
        plural(scan.candidates.len(), "candidate volume", "candidate volumes")
    );
    for r in &rows {
        let cells: Vec<String> = r.iter().zip(&widths).map(|(c, w)| format!("{c:<w$}")).collect();
        out += cells.join("  ").trim_end();
        out += "\n";
    }
    match chosen {
        Some(i) => {
            out += &format!("* default: series {} (choose another with --series)\n", scan.candidates[i].label)
        }
        None => out += "no candidate is a volume (single images and localizers only)\n",
    }
    if scan.skipped.is_empty() {
        out += "skipped: nothing\n";
    } else {
        out += "skipped:\n";
        for s in &scan.skipped {
            let why = s.detail.as_ref().map(|d| format!(": {d}")).unwrap_or_default();
            out += &format!(
                "  {:>5}  {} (for example {}{why})\n",
                s.count,
                s.reason.describe(),
                s.example.display()
            );
        }
    }
    out
}

fn to_json(scan: &Scan, chosen: Option<usize>, stats: &[Stats]) -> String {
    let candidates: Vec<serde_json::Value> = scan
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let positions = c.positions();
            let [x, y] = c.slice_dims();
            let s0 = &c.slices[0];
            let steps =
                positions.step_stats().map(|(lo, med, hi)| json!({"min": lo, "median": med, "max": hi}));
            let mut v = json!({
                "label": c.label,
                "default": Some(i) == chosen,
                "series_number": c.series_number,
                "series_instance_uid": c.series_uid,
                "modality": c.modality,
                "description": c.description,
                "part": c.part,
                "localizer": c.localizer,
                "slices": c.slices.len(),
                "dims": [x, y, c.slices.len()],
                "pixel_spacing_mm": [s0.pixel_spacing[1], s0.pixel_spacing[0]],
                "slice_step_mm": steps,
                "tilt_deg": positions.tilt_deg,
                "repeated_positions": positions.duplicates.len(),
                "gaps": positions.gaps.len(),
                "transfer_syntaxes": c.transfer_syntaxes().iter().map(|t| json!({
                    "uid": t,
                    "name": dicom::transfer_syntax_name(t),
                    "inferred": inferred(c, t),
                    "decodable": problem(c, t).is_none(),
                    "problem": problem(c, t),
                })).collect::<Vec<_>>(),
            });
            match &stats[i] {
                Stats::None => {}
                Stats::Range(lo, hi) => v["value_range"] = json!([lo, hi]),
                Stats::Error(e) => v["decode_error"] = json!(e),
            }
            v
        })
        .collect();
    let skipped: Vec<serde_json::Value> = scan
        .skipped
        .iter()
        .map(|s| json!({"reason": s.reason.describe(), "count": s.count, "example": s.example.display().to_string(), "detail": s.detail}))
        .collect();
    let doc = json!({
        "path": scan.root.display().to_string(),
        "files": scan.files,
        "candidates": candidates,
        "skipped": skipped,
    });
    format!("{}\n", serde_json::to_string_pretty(&doc).unwrap_or_default())
}
