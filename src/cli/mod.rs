//! The command line: the only code that knows about clap, the terminal, signals, standard
//! streams and progress bars. It resolves the arguments into settings and a job, runs the
//! job through `pipeline::run` (on a thread pool of the requested size) and prints what the
//! outcome says; it strings no stages together itself.

/// `mcube: <message>` on stderr, control characters escaped (`terminal::say`).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::terminal::say(format_args!($($arg)*))
    };
}

pub mod args;
mod batch;
mod config;
mod generate;
mod hint;
mod info;
mod signals;
pub mod terminal;

use config::{Destination, Output, Request};
use indicatif::{ProgressBar, ProgressStyle};
use mcube::io::Frame;
use mcube::pipeline::{self, Job, Observer, Outcome, PreviewTarget, Status, Summary, Target};
use std::io::IsTerminal;
use std::process::ExitCode;
use std::time::Instant;

/// Notes and warnings from the library, printed to stderr unless `--quiet`. Records of
/// other crates are dropped: a decoder's chatter (OpenJPEG's lines on a damaged frame,
/// through the jpeg2k crate) is not mcube's to print; the error it leads to is.
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Info && metadata.target().split("::").next() == Some("mcube")
    }
    fn log(&self, record: &log::Record) {
        if !self.enabled(record.metadata()) {
            return;
        }
        match record.level() {
            log::Level::Error | log::Level::Warn => say!(
                "warning: {}{}",
                record.args(),
                hint::for_log_target(record.target()).unwrap_or_default()
            ),
            log::Level::Info => say!("{}", record.args()),
            _ => {}
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// What the terminal shows while a job runs: a progress bar on stderr (only when stderr is
/// a terminal) and, unless `--quiet`, a line as each mesh stage ends.
struct Bar {
    bar: Option<ProgressBar>,
    quiet: bool,
    frame: Frame,
}

impl Observer for Bar {
    fn stage(&self, name: &str) {
        if let Some(bar) = &self.bar {
            // Scanning counts files, decoding and extraction slices; the other stages only
            // say what is running.
            let template = match name {
                "scan" => "{msg:8} [{bar:40}] {pos}/{len} files",
                "decode" | "extract" => "{msg:8} [{bar:40}] {pos}/{len} slices",
                "mesh" => "{msg:8} [{bar:40}] {pos}/{len} labels",
                "smooth" => "{msg:8} [{bar:40}] {pos}/{len} iterations",
                "decimate" => "{msg:8} [{bar:40}] {pos}/{len} triangles removed",
                "write" => "{msg:8} [{bar:40}] {pos}/{len} MiB",
                _ => "{msg:8} {spinner}",
            };
            // A new stage counts from 0 (the last one's count would show until its first
            // step).
            bar.set_position(0);
            bar.unset_length();
            bar.set_style(
                ProgressStyle::with_template(template)
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_message(name.to_string());
            bar.set_prefix("");
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
        }
    }
    fn advance(&self, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            // Workers report out of order: the bar only moves forward within a stage.
            bar.set_length(total as u64);
            if done as u64 > bar.position() {
                bar.set_position(done as u64);
            }
        }
    }
    fn streamed(&self, read: u64, total: u64, triangles: Option<u64>) {
        if let Some(bar) = &self.bar {
            // A streamed extraction also says how much of the volume has been read, the
            // triangles so far, and the time left at the rate so far.
            if bar.prefix().is_empty() {
                let template = "{msg:8} [{bar:40}] {pos}/{len} slices, {prefix}, {eta} left";
                if let Ok(style) = ProgressStyle::with_template(template) {
                    bar.set_style(style.progress_chars("=> "));
                }
            }
            let made = triangles.map(|t| format!(", {t} triangles")).unwrap_or_default();
            let (read, total) = (mcube::io::describe_bytes(read), mcube::io::describe_bytes(total));
            bar.set_prefix(format!("{read} of {total} read{made}"));
        }
    }
    fn replayed(&self, done: u64, total: u64) {
        if let Some(bar) = &self.bar {
            // A pass over a streamed mesh's copy counts triangles, whatever its stage (the
            // prefix, reset by `stage`, says the style is set).
            if bar.prefix().is_empty() {
                let template = "{msg:8} [{bar:40}] {pos}/{len} triangles read back, {eta} left{prefix}";
                if let Ok(style) = ProgressStyle::with_template(template) {
                    bar.set_style(style.progress_chars("=> "));
                }
                bar.set_prefix(" ");
            }
            bar.set_length(total);
            bar.set_position(done.min(total));
        }
    }
    fn stage_done(&self, record: &pipeline::StageRecord) {
        if self.quiet {
            return;
        }
        let line = stage_line(record, self.frame);
        match &self.bar {
            Some(bar) => bar.suspend(|| say!("{line}")),
            None => say!("{line}"),
        }
    }
}

fn bar(quiet: bool, frame: Frame) -> Bar {
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| ProgressBar::new(1));
    Bar { bar, quiet, frame }
}

/// The exit code of each class of outcome (the man page and `--help` list them; so does
/// docs/reliability.md). An interrupted run exits with 128 + the signal's number, as a
/// shell reports a process killed by it.
pub fn exit_code(status: Status) -> ExitCode {
    ExitCode::from(status.exit_code().unwrap_or_else(signals::exit_status))
}

/// Runs the command and says how it ended.
pub fn run(args: args::Args) -> ExitCode {
    match args.command {
        Some(args::Command::Generate { what, shell }) => {
            let stdout = std::io::stdout();
            let mut out = stdout.lock();
            if let Err(e) = generate::generate(what, shell, &mut out) {
                say!("cannot write to standard output: {e}");
                return exit_code(Status::Output);
            }
            return ExitCode::SUCCESS;
        }
        Some(args::Command::Batch(batch)) => return batch::batch(*batch),
        Some(args::Command::Info { input, stats, json, verbose }) => {
            return info::info(&input, stats, json, verbose)
        }
        None => {}
    }
    let request = match config::request(args) {
        Ok(r) => r,
        Err(message) => {
            say!("{message}");
            return exit_code(Status::Usage);
        }
    };
    if !request.quiet {
        let _ = log::set_logger(&LOGGER).map(|()| log::set_max_level(log::LevelFilter::Info));
    }
    signals::install();
    let pool = {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = request.threads {
            builder = builder.num_threads(n);
        }
        builder.build()
    };
    match pool {
        Ok(pool) => pool.install(|| mesh(&request)),
        Err(e) => {
            say!("cannot start the worker threads: {e}");
            exit_code(Status::Input)
        }
    }
}

/// The job the request describes: its input, where the mesh and the report go, and the
/// command line for the report.
fn job(request: &Request) -> Job {
    let output = match &request.destination {
        Destination::Mesh(Output::File(path)) => pipeline::Output::File(path.clone()),
        Destination::Mesh(Output::Stdout) => pipeline::Output::Stream(Box::new(std::io::stdout())),
        Destination::Folder(path) => pipeline::Output::Folder(path.clone()),
        Destination::Estimate => pipeline::Output::Estimate,
    };
    let report = request.report.as_ref().map(|target| match target {
        Output::File(path) => Target::File(path.clone()),
        Output::Stdout => Target::Stream(Box::new(std::io::stdout())),
    });
    Job {
        input: request.input.clone(),
        output,
        report,
        command_line: std::env::args().collect(),
        scanned: None,
        preview: request
            .preview
            .as_ref()
            .map(|(path, size)| PreviewTarget { path: path.clone(), size: *size }),
    }
}

/// Runs the job through the pipeline and prints its outcome.
fn mesh(request: &Request) -> ExitCode {
    let started = Instant::now();
    let settings = &request.settings;
    let observer = bar(request.quiet, settings.frame);
    let result = pipeline::run(settings, job(request), &observer);
    if let Some(bar) = &observer.bar {
        bar.finish_and_clear();
    }
    let outcome = match result {
        Ok(outcome) => outcome,
        Err(e) => {
            say!("{}", explain(&e, &request.input));
            return exit_code(e.status());
        }
    };
    let seconds = started.elapsed().as_secs_f64();
    match outcome {
        Outcome::Labels(summary) => print_labels(request, &summary, seconds),
        Outcome::Mesh(outcome) => print_mesh(request, &outcome, seconds),
        _ => ExitCode::SUCCESS,
    }
}

/// A pipeline error as the command says it: one line with the step that failed, the error
/// chain, and the advice when it names a flag.
fn explain(e: &pipeline::Error, input: &std::path::Path) -> String {
    use pipeline::Error as E;
    match e {
        E::Stream { written, source } if source.kind() == std::io::ErrorKind::BrokenPipe => {
            return format!("standard output closed after {written} bytes; the mesh is incomplete");
        }
        E::Interrupted => return format!("interrupted by {}; no partial file was left", signals::name()),
        _ => {}
    }
    // The wrapper variants say only what the step says; their chain starts at the cause.
    let (step, first): (String, &dyn std::error::Error) = match e {
        E::Stream { source, .. } => ("cannot write the mesh to standard output".to_string(), source),
        E::ReportStream(cause) => ("cannot write the report to standard output".to_string(), cause),
        E::Report(cause) => ("cannot write the report".to_string(), cause),
        E::Preview(cause) => ("cannot write the preview picture".to_string(), cause),
        E::LabelNames(cause) => ("cannot read the label names".to_string(), cause),
        _ => (step_of(e, input), e),
    };
    format!("{step}: {}{}", pipeline::message(first), hint::for_error(e).unwrap_or_default())
}

/// The step a pipeline error happened in, as the command names it.
fn step_of(e: &pipeline::Error, input: &std::path::Path) -> String {
    use pipeline::Error as E;
    match e {
        E::OutputIsInput { .. } | E::SameOutput { .. } | E::PreviewOfEstimate => {
            "refusing to write".to_string()
        }
        E::OutputKind { .. } => "cannot write there".to_string(),
        E::Read(_) | E::MissingRawLayout { .. } | E::NotAStack { .. } | E::NotDicom { .. } => {
            "cannot read the input volume".to_string()
        }
        E::Write(_) => "cannot write the mesh".to_string(),
        // These name the input themselves.
        E::LabelMap { .. } | E::NoLabels { .. } | E::TooManyLabels { .. } => {
            "cannot mesh the labels".to_string()
        }
        E::NoValues { .. } => "cannot mesh the volume".to_string(),
        E::LabelNotFound { .. } | E::CreateFolder { .. } => {
            format!("cannot mesh the labels of {}", input.display())
        }
        _ => format!("cannot mesh {}", input.display()),
    }
}

/// The outcome of a label run: a line per label, a total; exit 3 when any mesh failed its
/// check (refused under --strict, else written with its defects), whatever --quiet says.
fn print_labels(request: &Request, summary: &pipeline::LabelsSummary, seconds: f64) -> ExitCode {
    let settings = &request.settings;
    if !request.quiet {
        for l in &summary.labels {
            say!("{}", label_line(l, settings.frame));
        }
        let (output, format) = (summary.output.display(), settings.format.name());
        let into = match (summary.one_file, summary.file_bytes) {
            (true, Some(bytes)) => format!("as the parts of {output} ({format}, {bytes} bytes)"),
            (true, None) => format!("for {output} ({format}; not written: no label kept)"),
            (false, _) => format!("into {output} ({format})"),
        };
        say!(
            "{} of {} meshed {into}, {seconds:.2} s",
            summary.labels.len() - summary.refused.len(),
            count(summary.labels_present, "label", "labels"),
        );
    }
    if let Some(p) = summary.preview.as_ref().filter(|_| request.verbose) {
        say!("{}", preview_line(p));
    }
    let list = |labels: Vec<i64>| labels.iter().map(i64::to_string).collect::<Vec<_>>().join(", ");
    if !summary.refused.is_empty() {
        let left = if summary.one_file {
            format!("--strict left them out of {}", summary.output.display())
        } else {
            "--strict kept no file for them".to_string()
        };
        say!("the validation gate refused the meshes of labels {}; {left}", list(summary.refused.clone()));
    }
    let defective: Vec<i64> =
        summary.labels.iter().filter(|l| l.kept && !l.summary.defects.is_empty()).map(|l| l.label).collect();
    if !defective.is_empty() {
        say!(
            "the meshes of labels {} failed their check; they were written for inspection (--strict keeps no file)",
            list(defective)
        );
    }
    exit_code(Outcome::Labels(summary.clone()).status())
}

/// "label 3 (liver): 1234 triangles, volume 1.234 mL, closed yes, ... -> organs/liver.stl".
fn label_line(l: &pipeline::LabelResult, frame: Frame) -> String {
    let s = &l.summary;
    let name = l.name.as_deref().map(|n| format!(" ({n})")).unwrap_or_default();
    let volume = if frame == Frame::Voxel {
        format!("{:.1} voxel^3", s.volume)
    } else {
        format!("{:.3} mL", s.volume / 1000.0)
    };
    let checks = match &s.findings {
        Some(r) => format!(
            "closed {}, manifold {}, oriented {}",
            yes_no(r.is_closed()),
            yes_no(r.is_manifold()),
            yes_no(r.is_oriented())
        ),
        None => "not checked".to_string(),
    };
    let dest = if l.kept { format!("-> {}", l.path.display()) } else { "refused, not written".to_string() };
    let defects =
        if s.defects.is_empty() { String::new() } else { format!(", defects: {}", s.defects.join(", ")) };
    let stages: Vec<&str> = s.prep.iter().map(|r| r.kind.name()).collect();
    let stages = if stages.is_empty() { String::new() } else { format!(" after {}", stages.join(", ")) };
    format!(
        "label {}{name}: {} triangles{stages}, volume {volume}, {checks}{defects} {dest}",
        l.label, s.triangle_count
    )
}

/// The outcome of a single-mesh run: the estimate, or the refusal, or the verbose lines, a
/// failed check and the summary line. A failed check exits 3 whatever --quiet says.
fn print_mesh(request: &Request, outcome: &pipeline::MeshOutcome, seconds: f64) -> ExitCode {
    let summary = &outcome.summary;
    if let Some(refusal) = &outcome.refused {
        say!(
            "the mesh failed its check after {} ({}); --strict kept no output",
            refusal.after,
            refusal.defects.join(", ")
        );
        return exit_code(Status::CheckFailed);
    }
    if let Some(estimate) = &outcome.estimate {
        print_estimate(summary, estimate);
        return ExitCode::SUCCESS;
    }
    if request.verbose {
        say!("{}", input_line(summary));
        let t = &summary.timings;
        let mut times = vec![
            format!("load {:.3} s", t.load.as_secs_f64()),
            format!("extract {:.3} s", t.extract.as_secs_f64()),
        ];
        times.extend(summary.prep.iter().map(|r| format!("{} {:.3} s", r.kind.name(), r.seconds)));
        times.push(format!("check {:.3} s", t.check.as_secs_f64()));
        times.push(format!("write {:.3} s", t.write.as_secs_f64()));
        say!("{}", times.join(", "));
        if let Some([x, y, z]) = summary.center_offset {
            say!("centred: the bounding-box centre ({x}, {y}, {z}) was subtracted from every vertex");
        }
        if let Some(p) = &outcome.preview {
            say!("{}", preview_line(p));
        }
    }
    if !request.quiet {
        say!("{}", summary_line(summary, request.settings.frame, seconds));
    }
    // Without capping, objects cut by the border are open by request; all else must hold.
    if !summary.defects.is_empty() {
        let written = match &request.destination {
            Destination::Mesh(Output::File(path)) => {
                format!("it was written to {} for inspection", path.display())
            }
            _ => "it was written for inspection".to_string(),
        };
        say!(
            "the mesh failed its check: {}; {written} (--strict keeps no file; please report this with the input)",
            summary.defects.join(", ")
        );
        return exit_code(Status::CheckFailed);
    }
    ExitCode::SUCCESS
}

/// "preview 1200x400 -> bone.png (81234 bytes, 0.214 s)".
fn preview_line(p: &pipeline::PreviewInfo) -> String {
    format!(
        "preview {}x{} -> {} ({} bytes, {:.3} s)",
        p.width,
        p.height,
        p.path.display(),
        p.bytes,
        p.seconds
    )
}

/// `--estimate`: counts, the size of each format (exact for binary formats), then the
/// peak memory read whole and streamed, and which the run does.
fn print_estimate(summary: &Summary, estimate: &mcube::pipeline::Estimate) {
    println!("{} triangles, {} vertices", summary.triangle_count, summary.vertex_count);
    for e in &estimate.sizes {
        let mib = e.bytes as f64 / (1 << 20) as f64;
        let how = if e.exact { "exact" } else { "estimated" };
        println!("{:<11} {:>13} bytes ({mib:.1} MiB, {how})", e.format.name(), e.bytes);
    }
    let peak = &estimate.peak;
    let whole = mcube::io::describe_bytes(peak.in_memory);
    match peak.streamed {
        Some(streamed) => {
            let streamed = mcube::io::describe_bytes(streamed);
            let chosen = if peak.run_streams {
                "the run streams"
            } else {
                "the run reads it whole (--stream streams it)"
            };
            println!("peak memory about {whole} read whole, about {streamed} streamed; {chosen}");
        }
        None => println!("peak memory about {whole} (the input was read whole, so only that is estimated)"),
    }
}

/// "1 vertex", "3 vertices".
fn count(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// What was read: dimensions, sample type, spacing, value range and iso.
fn input_line(s: &Summary) -> String {
    let [x, y, z] = s.dims;
    let [sx, sy, sz] = s.spacing_mm;
    let streamed = match s.input.streamed {
        Some(w) => {
            let windows =
                if w.windows == 1 { "1 window".to_string() } else { format!("{} windows", w.windows) };
            let mesh = if w.mesh_streamed { ", the mesh written as it was made" } else { "" };
            format!(", streamed in {windows} of up to {} slices{mesh}", w.window_planes)
        }
        None => String::new(),
    };
    format!(
        "input {x}x{y}x{z} {} samples, spacing {sx:.4} x {sy:.4} x {sz:.4} mm, values {} to {}, iso {}{streamed}",
        s.sample_type, s.value_range.0, s.value_range.1, s.iso
    )
}

/// One line per print-preparation stage: what it kept or changed and how far it moved the
/// surface.
fn stage_line(r: &pipeline::StageRecord, frame: Frame) -> String {
    use mcube::mesh::Verdict;
    let unit = frame.unit();
    let (before, after) = r.triangles;
    let moved = |a: &pipeline::Accuracy| {
        format!(
            "volume {:+.3} %, area {:+.2} %, from the unsmoothed surface mean {:.3} / max {:.3} {unit}",
            a.volume_change_pct, a.area_change_pct, a.deviation.mean, a.deviation.max
        )
    };
    match &r.kind {
        pipeline::StageKind::Components(list) => {
            let count = |v: Verdict| list.iter().filter(|s| s.verdict == v).count();
            let dropped: Vec<String> = [Verdict::Inner, Verdict::BelowMinVolume, Verdict::NotLargest]
                .into_iter()
                .filter(|&v| count(v) > 0)
                .map(|v| format!("{} {}", count(v), v.describe()))
                .collect();
            let dropped = if dropped.is_empty() { "none".to_string() } else { dropped.join(", ") };
            // A part is an outer surface with the walls of its cavities: say which are which.
            let parts: std::collections::BTreeSet<usize> =
                list.iter().filter(|s| s.verdict == Verdict::Kept).map(|s| s.part).collect();
            let walls = count(Verdict::Kept) - parts.len();
            let what = if walls == 0 {
                self::count(parts.len(), "part", "parts")
            } else {
                format!(
                    "{}: {} and {}",
                    self::count(parts.len(), "part", "parts"),
                    self::count(parts.len(), "outer surface", "outer surfaces"),
                    self::count(walls, "cavity wall", "cavity walls")
                )
            };
            format!(
                "components: kept {} of {} ({what}; {before} -> {after} triangles); dropped: {dropped}",
                count(Verdict::Kept),
                list.len()
            )
        }
        pipeline::StageKind::Smooth { stats, accuracy, .. } => {
            let mut held = String::new();
            if stats.clamped_vertices > 0 {
                held += &format!(", {} vertices held at --smooth-max-mm", stats.clamped_vertices);
            }
            if stats.held_vertices > 0 {
                held += &format!(
                    ", {} pulled back so no triangle flips or collapses",
                    count(stats.held_vertices, "vertex", "vertices")
                );
            }
            let collapsed = if stats.degenerate_repaired > 0 {
                format!(", {} zero-area triangles or coincident vertices repaired", stats.degenerate_repaired)
            } else {
                String::new()
            };
            format!(
                "smooth: {} iterations, {}, {} repaired{collapsed}{held}",
                stats.iterations,
                moved(accuracy),
                count(stats.flips_repaired, "flipped triangle", "flipped triangles"),
            )
        }
        pipeline::StageKind::Decimate { stats, accuracy, from_input, max_error_mm, .. } => {
            let why = match stats.stop {
                mcube::mesh::Stop::Target => "target reached",
                mcube::mesh::Stop::NoCollapse if max_error_mm.is_some() => {
                    "no collapse left within the budget"
                }
                mcube::mesh::Stop::NoCollapse => "no collapse left that keeps the topology",
            };
            format!(
                "decimate: {before} -> {after} triangles ({why}), max {:.3} {unit} from its input; {}",
                from_input.max,
                moved(accuracy)
            )
        }
    }
}

/// The one-line summary: counts, area, volume, checks, time.
fn summary_line(s: &Summary, frame: Frame, seconds: f64) -> String {
    let (area, volume) = if frame == Frame::Voxel {
        (format!("{:.1} voxel^2", s.area), format!("{:.1} voxel^3", s.volume))
    } else {
        (format!("{:.1} mm^2", s.area), format!("{:.3} mL", s.volume / 1000.0))
    };
    let checks = match &s.findings {
        Some(r) => format!(
            "closed {}, manifold {}, oriented {}, clean {}, {}, check {}",
            yes_no(r.is_closed()),
            yes_no(r.is_manifold()),
            yes_no(r.is_oriented()),
            yes_no(r.is_clean()),
            count(r.components, "component", "components"),
            if s.defects.is_empty() { "passed" } else { "FAILED" }
        ),
        None => "not checked".to_string(),
    };
    format!(
        "{}, {}, area {area}, volume {volume}, {checks}, {seconds:.2} s",
        count(s.triangle_count, "triangle", "triangles"),
        count(s.vertex_count, "vertex", "vertices")
    )
}
