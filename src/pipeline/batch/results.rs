//! The results file: one JSON line per job, appended as the job ends, in
//! `OUTDIR/mcube-results.jsonl` (or `mcube-results.K.jsonl` for shard K, so shards on
//! different machines never write one file).
//!
//! A line is written with one `write` call on a file opened for appending, then synced to
//! disk, so a batch killed at any moment leaves every finished job's line whole; a line
//! cut short by a crash mid-write (or by a full disk) does not parse and is ignored when
//! read, and the next append starts on a new line. Reading takes every results file in the
//! folder and keeps, per job key, the line that ended last: that is what resuming and
//! `--summary` see. Fields: docs/batch.md.

use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The name of the results file of one shard, or of an unsharded batch.
pub fn file_name(shard: Option<super::Shard>) -> String {
    match shard {
        Some(s) => format!("mcube-results.{}.jsonl", s.index),
        None => "mcube-results.jsonl".to_string(),
    }
}

/// What became of one job: a results line.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// The whole line as written.
    pub doc: Value,
}

impl Record {
    /// The job's key.
    pub fn key(&self) -> &str {
        self.doc["key"].as_str().unwrap_or_default()
    }
    /// "ok", or the class of the failure ("input", "check failed", ...).
    pub fn status(&self) -> &str {
        self.doc["status"].as_str().unwrap_or_default()
    }
    /// The settings hash the job ran with.
    pub fn settings(&self) -> &str {
        self.doc["settings_hash"].as_str().unwrap_or_default()
    }
    /// The input fingerprint it ran on.
    pub fn fingerprint(&self) -> &str {
        self.doc["input_fingerprint"].as_str().unwrap_or_default()
    }
    /// The files it wrote.
    pub fn outputs(&self) -> Vec<PathBuf> {
        self.doc["outputs"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).map(PathBuf::from).collect())
            .unwrap_or_default()
    }
    /// When it ended, seconds since 1970.
    pub fn ended(&self) -> f64 {
        self.doc["ended"].as_f64().unwrap_or(0.0)
    }
    /// The one-line message of a failure (empty when it worked).
    pub fn message(&self) -> &str {
        self.doc["message"].as_str().unwrap_or_default()
    }
    /// The input.
    pub fn input(&self) -> &str {
        self.doc["input"].as_str().unwrap_or_default()
    }
}

/// An open results file, taking lines from several worker threads.
pub struct ResultsFile {
    path: PathBuf,
    file: std::sync::Mutex<std::fs::File>,
}

impl ResultsFile {
    /// Opens (or makes) `path` for appending. A last line cut short by a crash is ended
    /// first, so the next line starts whole.
    ///
    /// # Errors
    /// The file cannot be opened or written.
    pub fn open(path: &Path) -> std::io::Result<ResultsFile> {
        let mut file = std::fs::OpenOptions::new().create(true).append(true).read(true).open(path)?;
        let len = file.metadata()?.len();
        if len > 0 {
            use std::io::{Read, Seek, SeekFrom};
            let mut last = [0u8; 1];
            file.seek(SeekFrom::Start(len - 1))?;
            file.read_exact(&mut last)?;
            if last[0] != b'\n' {
                file.write_all(b"\n")?;
            }
        }
        Ok(ResultsFile { path: path.to_path_buf(), file: std::sync::Mutex::new(file) })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `record` as one line, in one write, and syncs it to disk.
    ///
    /// # Errors
    /// The write or the sync failed (a full disk, say).
    pub fn append(&self, record: &Record) -> std::io::Result<()> {
        let mut line = serde_json::to_string(&record.doc).expect("a JSON value always formats");
        line.push('\n');
        let file = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        (&*file).write_all(line.as_bytes())?;
        file.sync_data()
    }
}

/// Everything the results files in `dir` say, the latest line per job key first by key;
/// and how many lines did not parse (cut short by a crash).
///
/// # Errors
/// The folder or a results file cannot be read (a missing folder is no results).
pub fn read_all(dir: &Path) -> std::io::Result<(Vec<Record>, usize)> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(e),
    };
    let mut files = Vec::new();
    for entry in entries {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if name.starts_with("mcube-results") && name.ends_with(".jsonl") {
            files.push(path);
        }
    }
    files.sort();
    let mut latest: std::collections::BTreeMap<String, Record> = Default::default();
    let mut damaged = 0;
    for path in files {
        let text = std::fs::read(&path)?;
        for line in text.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
            let record = match serde_json::from_slice::<Value>(line) {
                Ok(doc) if doc["key"].is_string() => Record { doc },
                _ => {
                    damaged += 1;
                    continue;
                }
            };
            match latest.get(record.key()) {
                Some(old) if old.ended() > record.ended() => {}
                _ => {
                    latest.insert(record.key().to_string(), record);
                }
            }
        }
    }
    Ok((latest.into_values().collect(), damaged))
}

/// Counts by status, for the summary: ("ok", 12), ("input", 1), ...; "ok" first, then the
/// rest by name.
pub fn counts(records: &[Record]) -> Vec<(String, usize)> {
    let mut by: std::collections::BTreeMap<String, usize> = Default::default();
    for r in records {
        *by.entry(r.status().to_string()).or_default() += 1;
    }
    let mut out: Vec<(String, usize)> = by.remove("ok").map(|n| ("ok".to_string(), n)).into_iter().collect();
    out.extend(by);
    out
}

/// The line a job's record starts from: its key, input, shard and the program's version.
pub fn base(key: &str, input: &Path, shard: Option<super::Shard>) -> Value {
    json!({
        "key": key,
        "input": input.display().to_string(),
        "shard": shard.map(|s| s.to_string()),
        "mcube_version": env!("CARGO_PKG_VERSION"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(key: &str, status: &str, ended: f64) -> Record {
        Record { doc: json!({"key": key, "status": status, "ended": ended}) }
    }

    #[test]
    fn a_torn_line_is_skipped_and_the_next_starts_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(file_name(None));
        let f = ResultsFile::open(&path).unwrap();
        f.append(&record("a", "input", 1.0)).unwrap();
        drop(f);
        // A crash in the middle of the next line.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"{\"key\": \"b\", \"st")
            .unwrap();
        let f = ResultsFile::open(&path).unwrap();
        f.append(&record("a", "ok", 2.0)).unwrap();
        let (all, damaged) = read_all(dir.path()).unwrap();
        assert_eq!(damaged, 1);
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].status(), "ok");
    }

    #[test]
    fn shards_merge_by_latest_line_per_key() {
        let dir = tempfile::tempdir().unwrap();
        let one =
            ResultsFile::open(&dir.path().join(file_name(Some(super::super::Shard { index: 1, count: 2 }))))
                .unwrap();
        let two =
            ResultsFile::open(&dir.path().join(file_name(Some(super::super::Shard { index: 2, count: 2 }))))
                .unwrap();
        one.append(&record("x", "ok", 5.0)).unwrap();
        two.append(&record("x", "input", 3.0)).unwrap();
        two.append(&record("y", "input", 4.0)).unwrap();
        let (all, _) = read_all(dir.path()).unwrap();
        let got: Vec<(&str, &str)> = all.iter().map(|r| (r.key(), r.status())).collect();
        assert_eq!(got, [("x", "ok"), ("y", "input")]);
        assert_eq!(counts(&all), [("ok".to_string(), 1), ("input".to_string(), 1)]);
    }
}
