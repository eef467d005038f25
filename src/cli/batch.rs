//! `mcube batch`: many inputs through the pipeline, resumable and shardable. This file
//! only turns the flags into the library's batch options, prints the plan, a line per job
//! and the summary, and picks the exit code; `pipeline::batch` finds, names, shards,
//! schedules and records the jobs.

use super::args::BatchArgs;
use super::config;
use indicatif::{ProgressBar, ProgressStyle};
use mcube::pipeline::batch::{
    self, Action, BatchObserver, BatchOptions, PlannedJob, Record, Rerun, SeriesFilter, Shard,
};
use mcube::pipeline::{Error, Outcome, Status};
use serde_json::json;
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `mcube batch`.
pub fn batch(args: BatchArgs) -> ExitCode {
    if let Some(dir) = &args.summary {
        return summary(dir, args.json);
    }
    let options = match options(&args) {
        Ok(o) => o,
        Err(message) => {
            say!("{message}");
            return super::exit_code(Status::Usage);
        }
    };
    let settings = match config::batch_settings(&args.mesh, args.manifest.is_some()) {
        Ok(s) => s,
        Err(message) => {
            say!("{message}");
            return super::exit_code(Status::Usage);
        }
    };
    if args.mesh.verbose {
        let _ = log::set_logger(&super::LOGGER).map(|()| log::set_max_level(log::LevelFilter::Warn));
    }
    let quiet = args.mesh.quiet;
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| ProgressBar::new(1));
    if let Some(bar) = &bar {
        bar.set_style(style("{msg:8} [{bar:40}] {pos}/{len} files"));
        bar.set_message("scan");
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
    }
    let progress = |done: usize, total: usize| {
        if let Some(bar) = &bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    };
    // The header pass keeps to --threads as the jobs do.
    let pool = args
        .mesh
        .threads
        .and_then(|n| rayon::ThreadPoolBuilder::new().num_threads(usize::from(n)).build().ok());
    let plan = match &pool {
        Some(pool) => pool.install(|| batch::plan(&settings, &options, &progress)),
        None => batch::plan(&settings, &options, &progress),
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let plan = match plan {
        Ok(p) => p,
        Err(e) => {
            say!("cannot plan the batch: {}", mcube::pipeline::message(&e));
            return super::exit_code(e.status());
        }
    };
    if plan.damaged_lines > 0 && !quiet {
        say!(
            "warning: {} results line(s) in {} did not parse (cut short by a crash?); they are ignored",
            plan.damaged_lines,
            plan.out_dir.display()
        );
    }
    if args.plan {
        return print(&plan_text(&plan, args.json), "the plan");
    }
    run(&plan, &args, &settings)
}

/// The library's batch options from the flags (and Slurm's variables).
fn options(args: &BatchArgs) -> Result<BatchOptions, String> {
    let description = match &args.series_description {
        Some(re) => Some(regex::Regex::new(re).map_err(|e| {
            format!("--series-description {re:?} is not a regular expression: {}", first_line(&e.to_string()))
        })?),
        None => None,
    };
    let shard = match args.shard {
        Some(s) => Some(s),
        None => {
            let var = |name: &str| std::env::var(name).ok();
            Shard::from_slurm(
                var("SLURM_ARRAY_TASK_ID").as_deref(),
                var("SLURM_ARRAY_TASK_MIN").as_deref(),
                var("SLURM_ARRAY_TASK_COUNT").as_deref(),
                var("SLURM_ARRAY_TASK_STEP").as_deref(),
            )
            .map_err(|e| format!("cannot take the shard from Slurm: {e}, or give --shard K/N"))?
        }
    };
    let out_dir = args.output.clone().ok_or("-o OUTDIR is required")?;
    if out_dir.exists() && !out_dir.is_dir() {
        return Err(format!("-o {} is a file; a batch writes into a folder", out_dir.display()));
    }
    Ok(BatchOptions {
        roots: args.roots.clone(),
        manifest: args.manifest.clone(),
        out_dir,
        report_dir: args.report_dir.clone(),
        preview: args.preview.then_some((args.preview_size.0, args.preview_size.1)),
        filter: SeriesFilter {
            all_series: args.all_series,
            modality: args.modality.clone(),
            min_slices: args.min_slices,
            description,
        },
        name: args.name.clone(),
        rerun: if args.force {
            Rerun::All
        } else if args.retry_failed {
            Rerun::Failed
        } else {
            Rerun::Changed
        },
        verify_content: args.verify_content,
        shard,
    })
}

fn first_line(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// `--plan`: the jobs and what was not taken, as text (escaped) or JSON.
fn plan_text(plan: &batch::Plan, json: bool) -> String {
    use std::fmt::Write;
    let mut text = String::new();
    if json {
        let jobs: Vec<_> = plan.jobs.iter().map(job_json).collect();
        let not_taken: Vec<_> = plan
            .not_taken
            .iter()
            .map(|n| json!({"path": n.path.display().to_string(), "what": n.what, "reason": n.reason}))
            .collect();
        let doc = json!({
            "total": plan.total,
            "shard": plan.shard.map(|s| s.to_string()),
            "results": plan.results.display().to_string(),
            "jobs": jobs,
            "not_taken": not_taken,
        });
        return serde_json::to_string_pretty(&doc).expect("a JSON value always formats") + "\n";
    }
    let shard = plan.shard.map(|s| format!(" (shard {s} of a batch of {})", plan.total)).unwrap_or_default();
    let runs = plan.jobs.iter().filter(|j| matches!(j.action, Action::Run(_))).count();
    let _ =
        writeln!(text, "{} jobs{shard}: {runs} to run, {} to skip", plan.jobs.len(), plan.jobs.len() - runs);
    for j in &plan.jobs {
        let (what, why) = match &j.action {
            Action::Run(why) => ("run ", why.as_str()),
            Action::Skip(why) => ("skip", why.as_str()),
        };
        let series = j.source.series.as_ref().map(|s| format!(" series {}", s.label)).unwrap_or_default();
        let _ = writeln!(
            text,
            "{what} {}{series} -> {} ({why})",
            super::terminal::escape_controls(&j.source.input.display().to_string()),
            super::terminal::escape_controls(&j.output.display().to_string())
        );
    }
    if !plan.not_taken.is_empty() {
        let _ = writeln!(
            text,
            "not taken (--all-series or a series filter takes more than each study's default):"
        );
        for n in &plan.not_taken {
            let _ = writeln!(
                text,
                "  {} {}: {}",
                super::terminal::escape_controls(&n.what),
                super::terminal::escape_controls(&n.path.display().to_string()),
                super::terminal::escape_controls(&n.reason)
            );
        }
    }
    text
}

fn job_json(j: &PlannedJob) -> serde_json::Value {
    let (action, reason) = match &j.action {
        Action::Run(why) => ("run", why),
        Action::Skip(why) => ("skip", why),
    };
    json!({
        "key": j.key,
        "input": j.source.input.display().to_string(),
        "kind": j.source.kind,
        "series": j.source.series.as_ref().map(|s| json!({"label": s.label, "choice": s.choice,
            "number": s.series_number, "modality": s.modality, "description": s.description, "slices": s.slices})),
        "output": j.output.display().to_string(),
        "report": j.report.as_ref().map(|r| r.display().to_string()),
        "preview": j.preview.as_ref().map(|p| p.path.display().to_string()),
        "renamed": j.renamed,
        "action": action,
        "reason": reason,
        "estimated_memory_mb": (j.memory as f64 / (1u64 << 20) as f64).round(),
    })
}

/// Prints a line per job as it ends (above the bar on a terminal).
struct Lines {
    bar: Option<ProgressBar>,
    quiet: bool,
    json: bool,
    done: AtomicUsize,
    failed: AtomicUsize,
    total: usize,
    /// Standard output refused a line (`--json`): no more are tried, the batch goes on.
    stdout_failed: std::sync::atomic::AtomicBool,
}

impl BatchObserver for Lines {
    fn ended(&self, job: &PlannedJob, result: &Result<Outcome, Error>, record: Option<&Record>) {
        let Some(record) = record else { return };
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        let ok = matches!(result.as_ref().map(Outcome::status), Ok(Status::Ok));
        if !ok {
            self.failed.fetch_add(1, Ordering::Relaxed);
        }
        let line = if self.json {
            serde_json::to_string(&record.doc).expect("a JSON value always formats")
        } else {
            job_line(job, result, record, done, self.total)
        };
        let print = || {
            if self.json {
                use std::io::Write;
                if !self.stdout_failed.load(Ordering::Relaxed) {
                    let mut out = std::io::stdout().lock();
                    if writeln!(out, "{line}").and_then(|()| out.flush()).is_err() {
                        self.stdout_failed.store(true, Ordering::Relaxed);
                    }
                }
            } else if !self.quiet || !ok {
                super::terminal::say(&line);
            }
        };
        match &self.bar {
            Some(bar) => {
                bar.suspend(print);
                bar.set_position(done as u64);
                bar.set_message(format!("{} failed", self.failed.load(Ordering::Relaxed)));
            }
            None => print(),
        }
    }
}

/// "[3/20] ok p1/ct -> out/p1/ct.stl: 1234 triangles, 12.345 mL, 0.42 s".
fn job_line(
    job: &PlannedJob,
    result: &Result<Outcome, Error>,
    record: &Record,
    done: usize,
    total: usize,
) -> String {
    let input = job.source.input.display().to_string();
    let series = job.source.series.as_ref().map(|s| format!(" series {}", s.label)).unwrap_or_default();
    let seconds = record.doc["seconds"].as_f64().unwrap_or(0.0);
    match result {
        Ok(Outcome::Mesh(m)) if m.refused.is_none() && m.summary.defects.is_empty() => format!(
            "[{done}/{total}] ok {input}{series} -> {}: {} triangles, {:.3} mL, {seconds:.2} s",
            job.output.display(),
            m.summary.triangle_count,
            m.summary.volume / 1000.0
        ),
        Ok(_) => format!("[{done}/{total}] FAILED (check failed) {input}{series}: {}", record.message()),
        Err(e) => format!(
            "[{done}/{total}] FAILED ({}) {input}{series}: {}",
            e.status().name(),
            super::explain(e, &job.source.input)
        ),
    }
}

/// Runs the plan and prints the summary.
fn run(plan: &batch::Plan, args: &BatchArgs, settings: &mcube::pipeline::Settings) -> ExitCode {
    if let Err(e) = std::fs::create_dir_all(&plan.out_dir) {
        say!("cannot make the output folder {}: {e}", plan.out_dir.display());
        return super::exit_code(Status::Output);
    }
    let results = match batch::ResultsFile::open(&plan.results) {
        Ok(r) => r,
        Err(e) => {
            say!("cannot write the results file {}: {e}", plan.results.display());
            return super::exit_code(Status::Output);
        }
    };
    if let Err(e) = batch::save_discovery(plan) {
        // Only the next plan is slower.
        log::warn!("cannot store what discovery found: {}", mcube::pipeline::message(&e));
    }
    super::signals::install();
    let to_run = plan.jobs.iter().filter(|j| matches!(j.action, Action::Run(_))).count();
    let quiet = args.mesh.quiet;
    let bar = (!quiet && !args.json && std::io::stderr().is_terminal() && to_run > 0).then(|| {
        let bar = ProgressBar::new(to_run as u64);
        bar.set_style(style("{prefix:5} [{bar:40}] {pos}/{len} jobs, {msg}, ETA {eta}"));
        bar.set_prefix("batch");
        bar.set_message("0 failed");
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        bar
    });
    let lines = Lines {
        bar,
        quiet,
        json: args.json,
        done: AtomicUsize::new(0),
        failed: AtomicUsize::new(0),
        total: to_run,
        stdout_failed: Default::default(),
    };
    let exec = batch::Execution {
        jobs: usize::from(args.jobs),
        threads: args.mesh.threads.map(usize::from),
        fail_fast: args.fail_fast,
        max_memory: settings.max_memory,
    };
    let end = batch::execute(plan, &exec, &results, &lines);
    if let Some(bar) = &lines.bar {
        bar.finish_and_clear();
    }
    let end = match end {
        Ok(end) => end,
        Err(e) => {
            say!("{}; the batch stopped", mcube::pipeline::message(&e));
            return super::exit_code(e.status());
        }
    };
    if end.interrupted {
        say!(
            "interrupted by {}: {} jobs ended, {} not run or stopped (they run when the batch is started again)",
            super::signals::name(),
            end.succeeded + end.failed.len(),
            end.not_run
        );
        return super::exit_code(Status::Interrupted);
    }
    if !quiet && !args.json {
        let mut parts = vec![format!("{} ok", end.succeeded + end.done_before)];
        if end.done_before > 0 {
            parts[0] += &format!(" ({} done before)", end.done_before);
        }
        let failed = end.failed.len() + end.failed_before.len();
        if failed > 0 {
            let mut part = format!("{failed} failed");
            if !end.failed_before.is_empty() {
                part += &format!(" ({} before; --retry-failed runs them again)", end.failed_before.len());
            }
            parts.push(part);
        }
        if end.not_run > 0 {
            parts.push(format!("{} not run (--fail-fast)", end.not_run));
        }
        say!("batch: {} jobs: {}; results in {}", plan.jobs.len(), parts.join(", "), plan.results.display());
        for (key, status, message) in &end.failed {
            say!("  FAILED ({status}) {key}: {message}");
        }
        for (key, why) in &end.failed_before {
            say!("  {key}: {why}");
        }
    }
    if args.preview {
        match batch::write_sheet(&plan.out_dir) {
            Ok(jobs) if !quiet && !args.json => {
                say!(
                    "batch: contact sheet of {jobs} jobs in {}",
                    plan.out_dir.join(batch::SHEET_FILE).display()
                );
            }
            Ok(_) => {}
            Err(e) => {
                say!("{}", mcube::pipeline::message(&e));
                return super::exit_code(e.status());
            }
        }
    }
    if lines.stdout_failed.load(Ordering::Relaxed) {
        say!("standard output closed: the job lines are incomplete; the results file has every job");
        return super::exit_code(Status::Output);
    }
    if end.failed.is_empty() && end.failed_before.is_empty() && end.not_run == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// Writes `text` to standard output; exit 4 with a message when it cannot.
fn print(text: &str, what: &str) -> ExitCode {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("cannot write {what} to standard output: {e}");
            super::exit_code(Status::Output)
        }
    }
}

/// `--summary OUTDIR`: every shard's results merged.
fn summary(dir: &Path, json: bool) -> ExitCode {
    let (records, damaged) = match batch::read_all(dir) {
        Ok(r) => r,
        Err(e) => {
            say!("cannot read the results in {}: {e}", dir.display());
            return super::exit_code(Status::Input);
        }
    };
    if records.is_empty() {
        say!("no results in {} (no mcube-results*.jsonl with a job in it)", dir.display());
        return super::exit_code(Status::Input);
    }
    let counts = batch::counts(&records);
    let failed: Vec<&Record> = records.iter().filter(|r| r.status() != "ok").collect();
    use std::fmt::Write;
    let mut text = String::new();
    if json {
        let doc = json!({
            "jobs": records.len(),
            "counts": counts.iter().map(|(k, n)| (k.clone(), json!(n))).collect::<serde_json::Map<_, _>>(),
            "failed": failed.iter().map(|r| json!({"key": r.key(), "input": r.input(), "status": r.status(), "message": r.message()})).collect::<Vec<_>>(),
            "damaged_lines": damaged,
        });
        text = serde_json::to_string_pretty(&doc).expect("a JSON value always formats") + "\n";
    } else {
        let parts: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
        let _ = writeln!(text, "{} jobs: {}", records.len(), parts.join(", "));
        for r in &failed {
            let _ = writeln!(
                text,
                "FAILED ({}) {}: {}",
                r.status(),
                super::terminal::escape_controls(r.key()),
                super::terminal::escape_controls(r.message())
            );
        }
        if damaged > 0 {
            let _ = writeln!(text, "{damaged} results line(s) did not parse (cut short by a crash)");
        }
    }
    if print(&text, "the summary") != ExitCode::SUCCESS {
        return super::exit_code(Status::Output);
    }
    if failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
