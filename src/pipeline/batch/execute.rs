//! Running a plan: its jobs to run, several at once, each through `pipeline::run`, each
//! ending in one results line.
//!
//! `jobs` workers take jobs in plan order. A job starts only when the estimated peak
//! memory of the jobs running beside it plus its own fits the budget (a job larger than the
//! budget runs alone, and the run's own limit refuses it if its samples do not fit). Each
//! worker has its own thread pool of `threads / jobs` threads, so the volumes share the
//! cores; the output of a job does not depend on the thread count. A failed job is
//! recorded and the batch goes on (unless `fail_fast`). A stop request (`io::request_stop`)
//! ends the running jobs at their next stage and starts no more; an interrupted job leaves
//! no record, so the next run does it again.

use super::{Action, Plan, PlannedJob, Record, ResultsFile};
use crate::pipeline::{self, Error, Job, Outcome, Output, Status, Target};
use serde_json::json;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Instant, SystemTime};

/// How to run a plan.
#[derive(Clone, Copy, Debug)]
pub struct Execution {
    /// Jobs at once (at least 1).
    pub jobs: usize,
    /// Threads in all (`None`: one per core).
    pub threads: Option<usize>,
    /// Stop taking jobs after the first failure.
    pub fail_fast: bool,
    /// The memory budget of the jobs running at once, bytes (`None`: the memory available
    /// at the start).
    pub max_memory: Option<u64>,
}

/// What the caller is told while a batch runs. Called from the worker threads.
pub trait BatchObserver: Sync {
    /// A job starts.
    fn started(&self, _job: &PlannedJob) {}
    /// A job ended with `result`, recorded as `record` (`None` when it was interrupted).
    fn ended(&self, _job: &PlannedJob, _result: &Result<Outcome, Error>, _record: Option<&Record>) {}
}

/// What a batch run did.
#[derive(Clone, Debug, Default)]
pub struct BatchEnd {
    /// Jobs that ran and worked.
    pub succeeded: usize,
    /// Jobs that ran and failed: (key, status, message).
    pub failed: Vec<(String, String, String)>,
    /// Jobs skipped as done.
    pub done_before: usize,
    /// Jobs skipped because they failed before with the same settings and input.
    pub failed_before: Vec<(String, String)>,
    /// Jobs not run because the batch was stopped (a signal, or `fail_fast`).
    pub not_run: usize,
    /// A stop was requested.
    pub interrupted: bool,
}

/// The estimated peak memory of a job whose samples take `bytes`: the samples, half as much
/// again for the mesh and the checker's scratch (2.25 M triangles of a 512 x 512 x 400 CT
/// take about that), four times with smoothing or decimation (their per-vertex state), and
/// 64 MiB for the program. A coarse model for scheduling; the results record what was
/// measured.
pub fn estimated_peak(settings: &pipeline::Settings, bytes: u64) -> u64 {
    let factor = if settings.prep.smooth.is_some() || settings.prep.decimate.is_some() { 4.0 } else { 1.5 };
    (bytes as f64 * factor) as u64 + (64 << 20)
}

/// The memory of the jobs running now.
struct Budget {
    used: Mutex<u64>,
    freed: Condvar,
    limit: u64,
}

impl Budget {
    /// Waits until `need` fits beside what runs (or nothing runs), then takes it.
    fn take(&self, need: u64) {
        let mut used = self.used.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        while *used > 0 && used.saturating_add(need) > self.limit && !crate::io::stop_requested() {
            used = self
                .freed
                .wait_timeout(used, std::time::Duration::from_millis(200))
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
        *used += need;
    }

    fn give(&self, need: u64) {
        let mut used = self.used.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        *used = used.saturating_sub(need);
        self.freed.notify_all();
    }
}

/// Runs the plan's jobs that its actions say run, recording each in `results`.
///
/// # Errors
/// `Results` when a results line cannot be written (the batch stops: what it did could not
/// be recorded). A job whose output folder cannot be made is a failed job (`CreateFolder`,
/// class output), not an error of the batch.
pub fn execute(
    plan: &Plan,
    exec: &Execution,
    results: &ResultsFile,
    observer: &dyn BatchObserver,
) -> Result<BatchEnd, super::BatchError> {
    let mut end = BatchEnd::default();
    let mut queue = std::collections::VecDeque::new();
    for job in &plan.jobs {
        match &job.action {
            Action::Run(_) => queue.push_back(job),
            Action::Skip(why) if why == "done" => end.done_before += 1,
            Action::Skip(why) => end.failed_before.push((job.key.clone(), why.clone())),
        }
    }
    let workers = exec.jobs.max(1).min(queue.len().max(1));
    let cores = exec.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let per_job = (cores / workers).max(1);
    let budget = Budget {
        used: Mutex::new(0),
        freed: Condvar::new(),
        limit: exec.max_memory.or_else(crate::io::available_memory).unwrap_or(u64::MAX),
    };
    let queue = Mutex::new(queue);
    let end = Mutex::new(end);
    let stop = AtomicBool::new(false);
    let write_error: Mutex<Option<std::io::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(per_job).build() {
                    Ok(p) => p,
                    Err(_) => return,
                };
                loop {
                    if stop.load(Ordering::Relaxed) || crate::io::stop_requested() {
                        return;
                    }
                    let Some(job) =
                        queue.lock().unwrap_or_else(std::sync::PoisonError::into_inner).pop_front()
                    else {
                        return;
                    };
                    budget.take(job.memory);
                    if crate::io::stop_requested() {
                        budget.give(job.memory);
                        return;
                    }
                    observer.started(job);
                    let (result, record) = pool.install(|| run_one(plan, job, workers));
                    budget.give(job.memory);
                    let mut e = end.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                    if let Some(record) = &record {
                        if let Err(err) = results.append(record) {
                            *write_error.lock().unwrap_or_else(std::sync::PoisonError::into_inner) =
                                Some(err);
                            stop.store(true, Ordering::Relaxed);
                        }
                        match result.as_ref().map(Outcome::status) {
                            Ok(Status::Ok) => e.succeeded += 1,
                            _ => {
                                e.failed.push((
                                    job.key.clone(),
                                    record.status().to_string(),
                                    record.message().to_string(),
                                ));
                                if exec.fail_fast {
                                    stop.store(true, Ordering::Relaxed);
                                }
                            }
                        }
                    }
                    drop(e);
                    observer.ended(job, &result, record.as_ref());
                }
            });
        }
    });
    let mut end = end.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(source) = write_error.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner) {
        return Err(super::BatchError::Results { path: results.path().to_path_buf(), source });
    }
    end.not_run = queue.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner).len();
    end.interrupted = crate::io::stop_requested();
    if end.interrupted {
        // The jobs that were running when the stop came left no record.
        let recorded = end.succeeded + end.failed.len() + end.done_before + end.failed_before.len();
        end.not_run = plan.jobs.len() - recorded;
    }
    Ok(end)
}

/// Runs one job; its record, unless it was interrupted.
fn run_one(plan: &Plan, job: &PlannedJob, workers: usize) -> (Result<Outcome, Error>, Option<Record>) {
    let started_at = SystemTime::now();
    let started = Instant::now();
    if workers == 1 {
        crate::io::reset_peak_resident_memory();
    }
    let result = prepare_folders(job).and_then(|()| {
        let mut j = Job::new(&job.source.input, Output::File(job.output.clone()));
        j.scanned = job.source.scan.clone();
        if let Some(r) = &job.report {
            j = j.report(Target::File(r.clone()));
        }
        if let Some(p) = &job.preview {
            j = j.preview(p.path.clone(), p.size);
        }
        let line = vec![
            "mcube".to_string(),
            "batch".to_string(),
            format!("(job {} of {})", job.key, plan.out_dir.display()),
        ];
        pipeline::run(&job.settings, j.command_line(line), &pipeline::Silent)
    });
    if matches!(result, Err(Error::Interrupted)) || crate::io::stop_requested() {
        return (result, None);
    }
    let seconds = started.elapsed().as_secs_f64();
    let record = record(plan, job, &result, seconds, started_at);
    (result, Some(record))
}

/// Makes the folders of the job's outputs, and removes what an earlier run of this job
/// killed mid-write left beside them (its temporary files: `.NAME.mcube-PID.part`).
fn prepare_folders(job: &PlannedJob) -> Result<(), Error> {
    let picture = job.preview.as_ref().map(|p| &p.path);
    for path in std::iter::once(&job.output).chain(job.report.as_ref()).chain(picture) {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|source| Error::CreateFolder { path: parent.to_path_buf(), source })?;
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let prefix = format!(".{name}.mcube-");
            if let Ok(entries) = std::fs::read_dir(parent) {
                for entry in entries.flatten() {
                    let n = entry.file_name().to_string_lossy().into_owned();
                    if n.starts_with(&prefix) && n.ends_with(".part") {
                        let _ = std::fs::remove_file(entry.path());
                    }
                }
            }
        }
    }
    Ok(())
}

fn unix_seconds(t: SystemTime) -> f64 {
    t.duration_since(SystemTime::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The results line of a job that ran.
fn record(
    plan: &Plan,
    job: &PlannedJob,
    result: &Result<Outcome, Error>,
    seconds: f64,
    started_at: SystemTime,
) -> Record {
    let mut doc = super::results::base(&job.key, &job.source.input, plan.shard);
    let status = match result {
        Ok(o) => o.status(),
        Err(e) => e.status(),
    };
    let mb = |b: u64| (b as f64 / (1u64 << 20) as f64 * 10.0).round() / 10.0;
    let fields = doc.as_object_mut().expect("the base is an object");
    fields.insert("kind".into(), json!(job.source.kind));
    if let Some(s) = &job.source.series {
        fields.insert(
            "series".into(),
            json!({"label": s.label, "number": s.series_number, "uid": s.series_uid, "modality": s.modality,
                   "description": s.description, "slices": s.slices}),
        );
    }
    fields.insert("status".into(), json!(status.name()));
    fields.insert("exit_code".into(), json!(status.exit_code()));
    let mut outputs = Vec::new();
    let mut preview = serde_json::Value::Null;
    match result {
        Ok(Outcome::Mesh(m)) => {
            let s = &m.summary;
            if m.refused.is_none() {
                outputs.push(job.output.display().to_string());
            }
            if let Some(p) = &m.preview {
                outputs.push(p.path.display().to_string());
                // Relative to the output folder, as the contact sheet links it.
                let file = p.path.strip_prefix(&plan.out_dir).unwrap_or(&p.path);
                preview = json!({"file": file.display().to_string(), "width": p.width, "height": p.height});
            }
            let message = match &m.refused {
                Some(r) => format!(
                    "the mesh failed its check after {} ({}); no file was kept",
                    r.after,
                    r.defects.join(", ")
                ),
                None if !s.defects.is_empty() => {
                    format!(
                        "the mesh failed its check ({}); it was written for inspection",
                        s.defects.join(", ")
                    )
                }
                None => String::new(),
            };
            fields.insert("message".into(), json!(message));
            fields.insert("triangles".into(), json!(s.triangle_count));
            fields.insert("vertices".into(), json!(s.vertex_count));
            fields.insert("area_mm2".into(), json!(s.area));
            fields.insert("volume_ml".into(), json!(s.volume / 1000.0));
            let f = s.findings.as_ref();
            fields.insert("closed".into(), json!(f.map(|f| f.is_closed())));
            fields.insert("manifold".into(), json!(f.map(|f| f.is_manifold())));
            fields.insert("oriented".into(), json!(f.map(|f| f.is_oriented())));
            fields.insert("defects".into(), json!(s.defects));
            let t = &s.timings;
            let mut stages = serde_json::Map::new();
            stages.insert("load".into(), json!(t.load.as_secs_f64()));
            stages.insert("extract".into(), json!(t.extract.as_secs_f64()));
            for r in &s.prep {
                stages.insert(r.kind.name().into(), json!(r.seconds));
            }
            stages.insert("check".into(), json!(t.check.as_secs_f64()));
            stages.insert("write".into(), json!(t.write.as_secs_f64()));
            fields.insert("stage_seconds".into(), serde_json::Value::Object(stages));
        }
        Ok(_) => {
            fields.insert("message".into(), json!(""));
        }
        Err(e) => {
            fields.insert("message".into(), json!(pipeline::message(e)));
        }
    }
    if let Some(r) = &job.report {
        if r.exists() {
            outputs.push(r.display().to_string());
        }
    }
    fields.insert("outputs".into(), json!(outputs));
    fields.insert("preview".into(), preview);
    fields.insert("seconds".into(), json!(seconds));
    fields.insert("peak_memory_mb".into(), json!(crate::io::peak_resident_memory().map(mb)));
    fields.insert("estimated_memory_mb".into(), json!(mb(job.memory)));
    fields.insert("settings_hash".into(), json!(job.settings_hash));
    fields.insert("input_fingerprint".into(), json!(job.fingerprint.as_ref().ok()));
    fields.insert("started".into(), json!(unix_seconds(started_at)));
    fields.insert("ended".into(), json!(unix_seconds(SystemTime::now())));
    Record { doc }
}
