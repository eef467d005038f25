//! The command line: the only code that knows about clap, anyhow, the terminal, standard
//! streams and progress bars. It resolves the arguments, runs the pipeline (on a thread
//! pool of the requested size) and prints a one-line summary.

pub mod args;
mod config;
mod generate;
mod info;

use anyhow::Context;
use config::{Output, Settings};
use indicatif::{ProgressBar, ProgressStyle};
use mcube::io::Frame;
use mcube::pipeline::{self, Destination, Progress, Summary};
use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::time::Instant;

/// Notes and warnings from the library, printed to stderr unless `--quiet`.
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Info
    }
    fn log(&self, record: &log::Record) {
        match record.level() {
            log::Level::Error | log::Level::Warn => eprintln!("mcube: warning: {}", record.args()),
            log::Level::Info => eprintln!("mcube: {}", record.args()),
            _ => {}
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// A progress bar on stderr, shown only when stderr is a terminal.
struct Bar(Option<ProgressBar>);

impl Progress for Bar {
    fn stage(&self, name: &str) {
        if let Some(bar) = &self.0 {
            // Scanning counts files, decoding and extraction slices; the other stages only
            // say what is running.
            let template = match name {
                "scan" => "{msg:8} [{bar:40}] {pos}/{len} files",
                "decode" | "extract" => "{msg:8} [{bar:40}] {pos}/{len} slices",
                "mesh" => "{msg:8} [{bar:40}] {pos}/{len} labels",
                _ => "{msg:8} {spinner}",
            };
            bar.set_style(
                ProgressStyle::with_template(template)
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_message(name.to_string());
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
        }
    }
    fn advance(&self, done: usize, total: usize) {
        if let Some(bar) = &self.0 {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    }
}

fn bar(quiet: bool) -> Bar {
    if quiet || !std::io::stderr().is_terminal() {
        return Bar(None);
    }
    Bar(Some(ProgressBar::new(1)))
}

/// Runs the command. `Ok` carries the exit code; `Err` is a runtime failure (exit 1).
///
/// # Errors
/// Any pipeline error, with the step that failed as context.
pub fn run(args: args::Args) -> anyhow::Result<ExitCode> {
    match args.command {
        Some(args::Command::Generate { what, shell }) => {
            let stdout = std::io::stdout();
            let mut out = stdout.lock();
            generate::generate(what, shell, &mut out).context("failed to write to standard output")?;
            return Ok(ExitCode::SUCCESS);
        }
        Some(args::Command::Info { input, stats, json }) => return info::info(&input, stats, json),
        None => {}
    }
    let settings = match config::settings(args) {
        Ok(s) => s,
        Err(message) => {
            eprintln!("mcube: {message}");
            return Ok(ExitCode::from(2));
        }
    };
    if !settings.quiet {
        let _ = log::set_logger(&LOGGER).map(|()| log::set_max_level(log::LevelFilter::Info));
    }
    let pool = {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = settings.threads {
            builder = builder.num_threads(n);
        }
        builder.build().context("failed to start the worker threads")?
    };
    match &settings.labels {
        Some(request) => pool.install(|| mesh_labels(&settings, request)),
        None => pool.install(|| mesh(&settings)),
    }
}

/// `--labels`: one mesh per label into the folder, a line per label, the report.
fn mesh_labels(settings: &Settings, request: &config::LabelRequest) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let config = &settings.config;
    let names = match &request.names_file {
        Some(path) => mcube::io::read_label_names(path).context("cannot read the label names")?,
        None => Default::default(),
    };
    let options =
        pipeline::LabelOptions { only: request.only.clone(), names, folder: request.folder.clone() };
    let progress = bar(settings.quiet);
    let result = pipeline::run_labels(config, &options, &progress);
    if let Some(bar) = &progress.0 {
        bar.finish_and_clear();
    }
    let summary = result.with_context(|| format!("cannot mesh the labels of {}", config.input.display()))?;
    if let Some(target) = &settings.report {
        let command_line: Vec<String> = std::env::args().collect();
        let doc = mcube::report::build_labels(config, &summary, &command_line);
        let text = serde_json::to_string_pretty(&doc).context("failed to format the report")? + "\n";
        match target {
            Output::File(path) => {
                mcube::io::write_text_file(path, &text).context("cannot write the report")?
            }
            Output::Stdout => {
                let stdout = std::io::stdout();
                let mut out = stdout.lock();
                out.write_all(text.as_bytes())
                    .and_then(|()| out.flush())
                    .context("cannot write the report")?;
            }
        }
    }
    let refused: Vec<String> =
        summary.labels.iter().filter(|l| !l.kept).map(|l| l.label.to_string()).collect();
    if !settings.quiet {
        for l in &summary.labels {
            eprintln!("mcube: {}", label_line(l, config.frame));
        }
        eprintln!(
            "mcube: {} of {} labels meshed into {} ({}), {:.2} s",
            summary.labels.len() - refused.len(),
            summary.labels_present,
            request.folder.display(),
            config.format.name(),
            started.elapsed().as_secs_f64()
        );
    }
    if !refused.is_empty() {
        eprintln!(
            "mcube: the validation gate refused the meshes of labels {}; --strict kept no file for them",
            refused.join(", ")
        );
        return Ok(ExitCode::from(3));
    }
    Ok(ExitCode::SUCCESS)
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
    let checks = match &s.report {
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

fn mesh(settings: &Settings) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let config = &settings.config;
    let progress = bar(settings.quiet);
    let input = config.input.display();
    progress.stage("load");
    let loaded = Instant::now();
    let (volume, input_info) = pipeline::load(config, &progress).context("cannot read the input volume")?;
    let load_time = loaded.elapsed();
    let (mesh, mut summary) =
        pipeline::extract(config, &volume, &progress).with_context(|| format!("cannot mesh {input}"))?;
    summary.timings.load = load_time;
    summary.input = input_info;
    let field_normals =
        pipeline::normals_for(config, &volume, &mesh).context("cannot compute the vertex normals")?;
    drop(volume);
    let mut mesh = mesh;
    let prepared = pipeline::prepare(config, &mut mesh, &mut summary, &progress);
    if !settings.quiet {
        for record in &summary.prep {
            eprintln!("mcube: {}", stage_line(record, config.frame));
        }
    }
    match prepared {
        Ok(()) => {}
        Err(e @ pipeline::Error::GateFailed { .. }) => {
            if let Some(bar) = &progress.0 {
                bar.finish_and_clear();
            }
            if let Some(target) = &settings.report {
                write_report(settings, &summary, &mesh, target, false)?;
            }
            return Ok(gate_failed(&e));
        }
        Err(e) => return Err(e).context("cannot prepare the mesh"),
    }
    let normals = field_normals
        .or_else(|| (config.normals && config.prep.is_active()).then(|| mcube::mesh::vertex_normals(&mesh)));
    if settings.estimate {
        print_estimate(config, &mesh, normals.as_deref());
        return Ok(ExitCode::SUCCESS);
    }
    let gate_error = match &settings.output {
        Output::File(path) => {
            match pipeline::check_and_write(
                config,
                &mesh,
                normals.as_deref(),
                &mut summary,
                Destination::File(path),
                &progress,
            ) {
                Ok(()) => None,
                Err(e @ pipeline::Error::GateFailed { .. }) => Some(e),
                Err(e) => return Err(e).context("cannot write the mesh"),
            }
        }
        Output::Stdout => {
            let stdout = std::io::stdout();
            let mut out = std::io::BufWriter::with_capacity(1 << 20, stdout.lock());
            let result = pipeline::check_and_write(
                config,
                &mesh,
                normals.as_deref(),
                &mut summary,
                Destination::Stream(&mut out),
                &progress,
            )
            .and_then(|()| out.flush().map_err(pipeline::Error::Stream));
            match result {
                Ok(()) => None,
                // A closed pipe (mcube ... -o - | head) is the reader's choice, not a failure.
                Err(pipeline::Error::Stream(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                    return Ok(ExitCode::SUCCESS)
                }
                Err(e @ pipeline::Error::GateFailed { .. }) => Some(e),
                Err(e) => return Err(e).context("cannot write the mesh to standard output"),
            }
        }
    };
    if let Some(bar) = &progress.0 {
        bar.finish_and_clear();
    }
    if let Some(target) = &settings.report {
        write_report(settings, &summary, &mesh, target, gate_error.is_none())?;
    }
    if let Some(e) = gate_error {
        return Ok(gate_failed(&e));
    }
    if settings.verbose {
        eprintln!("mcube: {}", input_line(&summary));
        let t = &summary.timings;
        eprintln!(
            "mcube: load {:.3} s, extract {:.3} s, check {:.3} s, write {:.3} s",
            t.load.as_secs_f64(),
            t.extract.as_secs_f64(),
            t.check.as_secs_f64(),
            t.write.as_secs_f64()
        );
        if let Some([x, y, z]) = summary.center_offset {
            eprintln!(
                "mcube: centred: the bounding-box centre ({x}, {y}, {z}) was subtracted from every vertex"
            );
        }
    }
    // Without capping, objects cut by the border are open by request; all else must hold.
    if !summary.defects.is_empty() {
        log::warn!(
            "the mesh failed its check: {} (please report this with the input; --strict makes it an error)",
            summary.defects.join(", ")
        );
    }
    if !settings.quiet {
        eprintln!("mcube: {}", summary_line(&summary, config.frame, started.elapsed().as_secs_f64()));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--estimate`: counts, then the size of each format (exact for binary formats).
fn print_estimate(config: &mcube::pipeline::Config, mesh: &mcube::mesh::Mesh, normals: Option<&[[f32; 3]]>) {
    let placement = if config.center {
        mcube::io::Placement::centred(config.frame, mesh)
    } else {
        mcube::io::Placement::new(config.frame)
    };
    println!("{} triangles, {} vertices", mesh.triangle_count(), mesh.vertex_count());
    for e in mcube::io::estimate_sizes(mesh, &placement, normals) {
        let mib = e.bytes as f64 / (1 << 20) as f64;
        let how = if e.exact { "exact" } else { "estimated" };
        println!("{:<11} {:>13} bytes ({mib:.1} MiB, {how})", e.format.name(), e.bytes);
    }
}

/// Writes the JSON report to a file (atomically) or standard output.
fn write_report(
    settings: &Settings,
    summary: &Summary,
    mesh: &mcube::mesh::Mesh,
    target: &Output,
    kept: bool,
) -> anyhow::Result<()> {
    let output = mcube::report::OutputInfo {
        path: match &settings.output {
            Output::File(p) => p.display().to_string(),
            Output::Stdout => "-".to_string(),
        },
        format: settings.config.format,
        kept,
    };
    let command_line: Vec<String> = std::env::args().collect();
    let doc = mcube::report::build(&settings.config, summary, mesh, &output, &command_line);
    let text = serde_json::to_string_pretty(&doc).context("failed to format the report")? + "\n";
    match target {
        Output::File(path) => mcube::io::write_text_file(path, &text).context("cannot write the report")?,
        Output::Stdout => {
            let stdout = std::io::stdout();
            let mut out = stdout.lock();
            out.write_all(text.as_bytes()).and_then(|()| out.flush()).context("cannot write the report")?;
        }
    }
    Ok(())
}

/// The exit for a mesh that failed the validation gate under --strict: the reason, code 3.
fn gate_failed(e: &pipeline::Error) -> ExitCode {
    eprintln!("mcube: {e}");
    ExitCode::from(3)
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
    format!(
        "input {x}x{y}x{z} {} samples, spacing {sx:.4} x {sy:.4} x {sz:.4} mm, values {}..={}, iso {}",
        s.sample_type, s.value_range.0, s.value_range.1, s.iso
    )
}

/// One line per print-preparation stage: what it kept or changed and how far it moved the
/// surface.
fn stage_line(r: &pipeline::StageRecord, frame: Frame) -> String {
    use mcube::mesh::Verdict;
    let unit = if frame == Frame::Voxel { "voxel" } else { "mm" };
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
            format!(
                "components: kept {} of {} ({before} -> {after} triangles); dropped: {dropped}",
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
                held += &format!(", {} vertices pulled back so no triangle flips", stats.held_vertices);
            }
            format!(
                "smooth: {} iterations, {}, {} flipped triangles{held}",
                stats.iterations,
                moved(accuracy),
                stats.flipped_triangles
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
    let checks = match &s.report {
        Some(r) => format!(
            "closed {}, manifold {}, oriented {}, {} components",
            yes_no(r.is_closed()),
            yes_no(r.is_manifold()),
            yes_no(r.is_oriented()),
            r.components
        ),
        None => "not checked".to_string(),
    };
    format!(
        "{} triangles, {} vertices, area {area}, volume {volume}, {checks}, {seconds:.2} s",
        s.triangle_count, s.vertex_count
    )
}
