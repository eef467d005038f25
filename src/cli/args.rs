//! The command line as the user typed it: clap definitions only, no I/O. Each flag's help
//! is written once here; `--help`, the man page and the completions come from it.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Turn a CT/MR volume into a closed, manifold, outward-oriented triangle mesh.
///
/// mcube extracts the isosurface at --iso with Marching Cubes 33 (topologically correct
/// against the trilinear interpolant), closes objects cut by the volume border, checks the
/// mesh (closed, manifold, oriented, no degenerate triangles) and writes STL, PLY or OBJ
/// (by the output's extension) in patient coordinates (LPS, mm) unless --frame says
/// otherwise. The input may be a DICOM folder, a NIfTI-1 or -2, NRRD or MetaImage file, a
/// raw volume or a stack of PNG, TIFF or raw slices. For
/// printing it can keep the largest parts, smooth and decimate the mesh without breaking
/// it (--preset print).
#[derive(Parser, Debug)]
#[command(
    name = "mcube",
    version,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = "Examples:\n  mcube scan/ --iso 300 -o bone.stl\n  mcube info scan/\n  mcube head.nii.gz --iso 300 -o bone.stl\n  mcube ct.raw --dims 512,512,400 --dtype i16 --spacing 0.8,0.8,1 --iso 300 -o bone.stl\n  mcube CThead/ --dims 256,256 --dtype i16 --endian big --spacing 1,1,2 --iso 1150 -o head.stl\n  mcube slices/ --spacing 0.05,0.05,0.05 --iso 12000 -o sample.stl\n  mcube head.nii.gz --iso -500 --frame ras -o skin.ply\n  mcube scan/ --iso 300 --preset print -o skull.stl\n  mcube segmentation.nii.gz --labels --label-names names.txt -o organs/\n\nExit codes (mcube info uses the same):\n  0    success: the mesh was written and passed its check\n  1    the input cannot be read or understood, or lacks what was asked for (a label, a series)\n  2    usage error: options that do not fit each other or the input, the same file named twice\n  3    the mesh failed its check: written for inspection, or with --strict not kept\n  4    the mesh or the report cannot be written (checked before the input is read)\n  5    no surface at this iso, or no label in a label map (--allow-empty writes an empty mesh)\n  130  interrupted by SIGINT (143 SIGTERM, 129 SIGHUP); no partial file is left\nWith --report, every outcome writes a report, a failed run too (docs/report.md)."
)]
pub struct Args {
    /// List a DICOM folder's series, or make the man page or shell completions, instead of
    /// a mesh.
    #[command(subcommand)]
    pub command: Option<Command>,

    /// Input volume: a DICOM folder (searched recursively; the largest CT/MR series unless
    /// --series), a DICOM file, NIfTI-1 or -2 (.nii, .nii.gz), NRRD (.nrrd, .nhdr),
    /// MetaImage (.mha, .mhd), a raw file (give --dims, --dtype,
    /// --spacing), a folder or quoted wildcard pattern ('scan/*.png') of PNG/TIFF slices in
    /// natural name order, a multi-page TIFF, or a folder of raw slices (--dims X,Y).
    #[arg(required = true, value_name = "INPUT")]
    pub input: Option<PathBuf>,

    /// Output mesh; the format follows the extension (.stl, .ply, .obj, .3mf, .glb) unless --format.
    /// With --labels, the folder the meshes go to (STL unless --format).
    /// "-" writes to standard output, and a device or named pipe is written directly
    /// (binary STL unless --format). Written to a temporary
    /// file in the same folder and renamed into place, so a failure leaves no partial file
    /// (symbolic links are followed; devices and named pipes are written directly).
    #[arg(short = 'o', long, required_unless_present = "estimate", value_name = "OUT")]
    pub output: Option<PathBuf>,

    /// The options every mesh run takes (shared with mcube batch).
    #[command(flatten)]
    pub mesh: MeshArgs,

    /// Write binary output (-o - with a binary format) even when standard output is a
    /// terminal.
    #[arg(short = 'f', long)]
    pub force: bool,

    /// Print the triangle and vertex counts, the size each output format would have and
    /// the peak memory read whole and streamed, and write nothing (-o is then optional).
    #[arg(long)]
    pub estimate: bool,

    /// Write a JSON report of the run to FILE ("-" for standard output): input, geometry,
    /// time and counts per stage, area, volume, bounding box, components, the mesh check's
    /// findings and the output (schema: docs/report.md).
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,

    /// Draw a picture of the mesh (with --labels, of every label's mesh in its colour,
    /// named in a legend) to FILE, a PNG: three orthographic views (anterior, left and superior in patient space),
    /// flat-shaded, faces seen from behind in dark red, with the input, the output, the
    /// triangle count, the volume and the check's verdict in its caption, and a scale bar.
    /// The mesh is held in memory to be drawn (a streamed volume's mesh is then not written
    /// as it is made); a refused mesh is drawn too.
    #[arg(long, value_name = "FILE.png", conflicts_with = "estimate", help_heading = "Preview")]
    pub preview: Option<PathBuf>,

    /// The preview picture's size in pixels, WIDTHxHEIGHT (240x120 to 6000x2000; the text
    /// grows with the height).
    #[arg(long, value_name = "WxH", default_value = "1200x400", value_parser = parse_size,
          requires = "preview", help_heading = "Preview")]
    pub preview_size: PictureSize,

    /// Mesh every label of a label map (an integer volume such as a segmentation) on its
    /// own, as the 0.5 isosurface of the label's indicator, into the folder -o names
    /// (label_<n>.stl, or the names of --label-names), or with -o organs.3mf (or .ply,
    /// .obj) as the named, coloured parts of one file; touching labels share their faces
    /// exactly. Labels are meshed in parallel; --smooth and the other print-preparation
    /// options apply to each label, smoothing and decimation to all labels together so
    /// that shared faces stay shared. --iso does not apply.
    #[arg(long, help_heading = "Label maps")]
    pub labels: bool,

    /// Only these labels, comma-separated (for example 3,7,12); implies --labels. A label
    /// that is not in the volume is an error, found before anything is written.
    #[arg(
        long,
        value_name = "N,...",
        value_delimiter = ',',
        allow_negative_numbers = true,
        help_heading = "Label maps"
    )]
    pub label: Option<Vec<i64>>,

    /// Names for the labels: a file with one "<n> <name>" per line (# starts a comment), or a
    /// 3D Slicer colour table ("<n> <name> <R> <G> <B> [<A>]", 0-255), whose colours the
    /// parts of one file take; each mesh of a folder is named after its label, made safe for
    /// a file name (letters, digits, - _ .; anything else, path separators included, becomes
    /// _); implies --labels. A Slicer .seg.nrrd names and colours its own segments.
    #[arg(long, value_name = "FILE", help_heading = "Label maps")]
    pub label_names: Option<PathBuf>,

    /// The most labels a label run meshes: a map with more is refused before anything is
    /// written (an intensity image such as a CT read with --labels has thousands).
    #[arg(long, value_name = "N", default_value_t = mcube::pipeline::DEFAULT_MAX_LABELS,
          help_heading = "Label maps")]
    pub max_labels: usize,

    /// Input format, when the name and content do not tell it.
    #[arg(long, value_enum, value_name = "FORMAT")]
    pub input_format: Option<FormatArg>,

    /// DICOM input: the series to mesh, by SeriesNumber, by the label `mcube info` shows
    /// (e.g. 3.2 when a series splits into acquisitions) or by a SeriesInstanceUID prefix.
    #[arg(long, value_name = "SERIES", help_heading = "DICOM input")]
    pub series: Option<String>,

    /// Raw input: samples per axis, x fastest (for example 512,512,400); for a folder of
    /// headerless slices, samples per slice (X,Y: the slice count is the file count).
    #[arg(long, value_name = "X,Y[,Z]", value_parser = parse_dims, help_heading = "Raw input")]
    pub dims: Option<DimsArg>,

    /// Raw input: sample type.
    #[arg(long, value_name = "TYPE", value_parser = sample_types(), help_heading = "Raw input")]
    pub dtype: Option<mcube::volume::SampleType>,

    /// Raw input: byte order of multi-byte samples.
    #[arg(long, value_enum, default_value_t = EndianArg::Little, help_heading = "Raw input")]
    pub endian: EndianArg,

    /// Raw input: bytes to skip before the first sample (of every file, for slices).
    #[arg(long, value_name = "N", default_value_t = 0, help_heading = "Raw input")]
    pub header_bytes: u64,
}

/// The options of a mesh run that a batch shares: the iso value, the output format and
/// frame, the check, print preparation, and how to read inputs whose format asks.
#[derive(clap::Args, Debug, Clone)]
pub struct MeshArgs {
    /// Iso value in physical units after rescale (Hounsfield units for CT: about 300 for
    /// bone, -500 for skin). Samples above it are inside; a sample equal to it is outside.
    #[arg(long, allow_negative_numbers = true, value_name = "VALUE")]
    pub iso: Option<f64>,

    /// Coordinate frame of the output: lps (DICOM patient, mm), ras (NIfTI world, mm),
    /// voxel (sample indices, no scaling).
    #[arg(long, value_enum, default_value_t = FrameArg::Lps)]
    pub frame: FrameArg,

    /// Output format, instead of the one the extension of OUT names (binary unless --ascii).
    #[arg(long, value_name = "FORMAT", value_parser = output_formats())]
    pub format: Option<String>,

    /// Write text instead of binary: ASCII STL or ASCII PLY (OBJ is always text).
    #[arg(long)]
    pub ascii: bool,

    /// Write per-vertex normals (PLY, OBJ and GLB), pointing outward: from the gradient of the
    /// scalar field at each vertex, or from the mesh after the print-preparation stages; STL
    /// carries facet normals only.
    #[arg(long)]
    pub normals: bool,

    /// The mesh's colour: R,G,B or R,G,B,A (0-255), or a tissue (bone, skin, muscle, fat,
    /// vessel, teeth, brain, lung, cartilage): a 3MF base material, PLY vertex colours, an
    /// OBJ material in a .mtl beside the file, or a GLB material (STL holds none). With --labels into one
    /// file, the colour of the labels that have none of their own.
    #[arg(long, value_name = "COLOUR")]
    pub color: Option<String>,

    /// Translate the mesh so the centre of its bounding box is at the origin (for printing);
    /// the offset is written into the file's frame statement (CENTERED_BY=x,y,z).
    #[arg(long)]
    pub center: bool,

    /// Leave objects that touch the volume border open instead of capping them.
    #[arg(long)]
    pub no_cap: bool,

    /// Accept an empty surface (an iso at or above every sample) and write an empty mesh
    /// instead of failing; for batch runs over scans that may lack the structure.
    #[arg(long)]
    pub allow_empty: bool,

    /// Skip the mesh check (closed, manifold, oriented, clean) to save time on huge meshes.
    #[arg(long, conflicts_with = "strict")]
    pub no_check: bool,

    /// Make any defect the mesh check finds an error: exit code 3 and no output file (a
    /// stream has already been written). Without it a defect is a warning.
    #[arg(long)]
    pub strict: bool,

    /// Also look for triangles that cross or touch each other (beyond the corners they
    /// share), exactly; each pair is a defect, and the report locates the first 100. The
    /// mesh is then held whole, smoothing pulls back vertices that would make a crossing and
    /// decimation refuses collapses that would (several times slower).
    #[arg(long, conflicts_with = "no_check")]
    pub check_intersections: bool,

    /// Keep the N largest parts by enclosed volume (default 1) and drop the rest (table,
    /// noise, loose fragments). A part is an outer surface with the walls of its cavities.
    /// With N > 1, a 3MF, PLY, OBJ or GLB file holds each as a named, coloured part.
    #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "1",
          value_parser = clap::value_parser!(u32).range(1..), help_heading = "Print preparation")]
    pub keep_largest: Option<u32>,

    /// Drop parts whose enclosed volume is below MM3 cubic millimetres.
    #[arg(long, value_name = "MM3", value_parser = parse_positive, help_heading = "Print preparation")]
    pub min_volume: Option<f64>,

    /// Drop closed surfaces that lie inside another (cavity walls and what floats in them),
    /// so the print is solid.
    #[arg(long, help_heading = "Print preparation")]
    pub drop_inner: bool,

    /// Smooth with N iterations of Taubin's lambda|mu filter (lambda 0.5, pass band 0.1),
    /// which removes the voxel staircase without shrinking; 0 is off.
    #[arg(long, value_name = "N", help_heading = "Print preparation")]
    pub smooth: Option<u32>,

    /// Smoothing moves no vertex further than D mm from where extraction put it.
    #[arg(long, value_name = "D", value_parser = parse_positive, help_heading = "Print preparation")]
    pub smooth_max_mm: Option<f64>,

    /// Decimate to this fraction of the triangles (0 < RATIO <= 1), keeping the mesh closed,
    /// manifold, oriented and of the same genus.
    #[arg(long, value_name = "RATIO", value_parser = parse_ratio, conflicts_with = "target_triangles",
          help_heading = "Print preparation")]
    pub decimate: Option<f64>,

    /// Decimate to at most N triangles.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..),
          help_heading = "Print preparation")]
    pub target_triangles: Option<u64>,

    /// Decimate only while the surface stays within E mm of the surface decimation started
    /// from (checked at every merged vertex and changed triangle's centroid); alone, it
    /// decimates as far as that allows.
    #[arg(long, value_name = "E", value_parser = parse_positive, help_heading = "Print preparation")]
    pub max_error_mm: Option<f64>,

    /// A set of the options above. print: --keep-largest 1 --drop-inner --smooth 20
    /// --max-error-mm 0.1 --strict; options given explicitly win.
    #[arg(long, value_enum, value_name = "PRESET", help_heading = "Print preparation")]
    pub preset: Option<PresetArg>,

    /// Worker threads (default: one per core). The output is the same for any count.
    #[arg(short = 'j', long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,

    /// Print nothing but errors (no summary, no warnings, no progress).
    #[arg(short = 'q', long, conflicts_with = "verbose")]
    pub quiet: bool,

    /// Also print the input's dimensions, spacing and value range, and the time per stage.
    #[arg(short = 'v', long)]
    pub verbose: bool,

    /// Which volume of a 4-D NIfTI file to mesh (0-based; default 0, with a warning).
    #[arg(long, value_name = "N")]
    pub frame_index: Option<usize>,

    /// Let a detached NRRD or MetaImage header name data files outside its own folder
    /// (by default a data file must lie in the header's folder or below it, after
    /// symbolic links, so a header cannot make mcube read files elsewhere).
    #[arg(long)]
    pub allow_outside_data: bool,

    /// The most memory the volume's samples may take, in bytes or with a unit (8G, 512M,
    /// 1.5GiB: powers of 1024). A file whose header declares more is refused before
    /// anything is allocated; a volume that can be streamed is (--stream). Default:
    /// the memory available when the run starts.
    #[arg(long, value_name = "SIZE", value_parser = mcube::io::parse_size)]
    pub max_memory: Option<u64>,

    /// Read the volume in windows of slices, each dropped once meshed, so a volume larger
    /// than memory can be meshed (the mesh is the same, byte for byte). Such a volume
    /// larger than --max-memory is streamed without it. Every input and option, label maps
    /// (--labels) too. A mesh file is written, checked and measured window by window too,
    /// so the mesh is never whole in memory either (component selection, smoothing and
    /// decimation read it again from a temporary file beside the output, and smooth and
    /// decimate it in bands of windows; --center writes the file from a second one once the
    /// bounding box is known; --normals go with each window's vertices).
    #[arg(long)]
    pub stream: bool,

    /// DICOM input: mesh across missing slices on the true slice positions instead of
    /// failing.
    #[arg(long, help_heading = "DICOM input")]
    pub allow_gaps: bool,

    /// Raw input and slice stacks: sample spacing in mm along x, y, z (for example
    /// 0.8,0.8,1). Required for raw input and PNG stacks; a TIFF stack without it takes the
    /// spacing from its resolution tags (ImageJ's slice spacing included), if they give it.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_spacing, help_heading = "Raw input")]
    pub spacing: Option<[f64; 3]>,
}

/// Parses the command line. Help and the version print and exit 0; a usage error prints
/// one line, the first of clap's message, and a hint, and exits 2.
pub fn parse() -> Args {
    match Args::try_parse() {
        Ok(args) => args,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            let text = e.render().to_string();
            let mut lines = text.lines();
            let first = lines.next().unwrap_or_default();
            let mut line = first.strip_prefix("error: ").unwrap_or(first).to_string();
            // "the following required arguments were not provided:" lists them below.
            if line.ends_with(':') {
                let listed: Vec<&str> =
                    lines.clone().take_while(|l| l.starts_with(' ')).map(str::trim).collect();
                line = format!("{} {}", line.trim_end_matches(':'), listed.join(", "));
            }
            // clap's tip on a misspelt flag names the flag meant; its others do not help.
            let tip = lines
                .filter_map(|l| l.trim().strip_prefix("tip: "))
                .find(|t| t.contains("similar"))
                .map(|t| format!("; {t}"));
            super::terminal::say(format_args!(
                "{line}{} (mcube --help lists the options)",
                tip.unwrap_or_default()
            ));
            std::process::exit(2);
        }
    }
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// List the candidate volumes of a DICOM folder or file (series, modality, dimensions,
    /// spacing, tilt, transfer syntax) and the files skipped, by reason.
    Info {
        /// A DICOM folder (searched recursively) or file.
        #[arg(value_name = "DIR|FILE")]
        input: PathBuf,
        /// Also decode every candidate and show its value range after rescale.
        #[arg(long)]
        stats: bool,
        /// Print JSON (for scripts) instead of a table.
        #[arg(long)]
        json: bool,
        /// Also show each series' SeriesInstanceUID (what --series takes as a prefix).
        #[arg(short = 'v', long)]
        verbose: bool,
    },
    /// Mesh many inputs: every DICOM series, NIfTI, NRRD or MetaImage file and slice-stack
    /// folder under the roots (or the jobs of a manifest), each into its own file under
    /// OUTDIR, with a results line per job in OUTDIR/mcube-results.jsonl. A rerun skips
    /// the jobs already done with the same settings and input, so a stopped batch resumes.
    /// Exit code 0 when every job worked, 1 when any failed (docs/batch.md).
    #[command(
        after_help = "Examples:\n  mcube batch pacs/ --iso 300 -o meshes/\n  mcube batch pacs/ --iso 300 -o meshes/ --plan\n  mcube batch pacs/ --modality CT --min-slices 50 --iso 300 --preset print -o meshes/ --jobs 2\n  mcube batch --manifest jobs.csv --iso 300 -o meshes/\n  mcube batch pacs/ --iso 300 -o meshes/ --shard 2/8\n  mcube batch --summary meshes/"
    )]
    Batch(Box<BatchArgs>),
    /// Write the man page or a shell completion script to standard output.
    Generate {
        /// What to generate.
        #[arg(value_enum)]
        what: GenerateWhat,
        /// Shell for completions.
        #[arg(long, value_enum, default_value_t = clap_complete::Shell::Bash)]
        shell: clap_complete::Shell,
    },
}

/// The options of `mcube batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// Folders (searched recursively) or files to find jobs in.
    #[arg(value_name = "ROOT", required_unless_present_any = ["manifest", "summary"])]
    pub roots: Vec<std::path::PathBuf>,

    /// The output folder: meshes (named by --name), the results file
    /// mcube-results.jsonl (mcube-results.K.jsonl for shard K). Made when missing.
    #[arg(short = 'o', long, value_name = "OUTDIR", required_unless_present = "summary")]
    pub output: Option<std::path::PathBuf>,

    /// The jobs from a file instead of the roots: CSV with a header row, or JSON Lines
    /// (.jsonl), one job per row with an input (relative to the file) and optionally its
    /// own name, iso, series, smooth, decimate, target_triangles, keep_largest, min_volume,
    /// max_error_mm.
    #[arg(long, value_name = "FILE", conflicts_with = "roots", help_heading = "Jobs")]
    pub manifest: Option<std::path::PathBuf>,

    /// List the jobs (input, output, run or skip and why) and the candidates not taken (and
    /// why), and write nothing.
    #[arg(long, help_heading = "Jobs")]
    pub plan: bool,

    /// Print the plan, the summary or each job's end as JSON (for scripts).
    #[arg(long)]
    pub json: bool,

    /// Print the summary of the results in OUTDIR (every shard's file merged) and exit:
    /// 0 when every job worked, 1 when any failed.
    #[arg(long, value_name = "OUTDIR", conflicts_with_all = ["roots", "manifest", "plan"])]
    pub summary: Option<std::path::PathBuf>,

    /// Every DICOM volume series, not only the one per study that mcube FOLDER would mesh
    /// (the largest CT/MR stack).
    #[arg(long, conflicts_with = "manifest", help_heading = "Jobs")]
    pub all_series: bool,

    /// Only DICOM series of this modality (CT, MR, ...); implies every series that passes.
    #[arg(long, value_name = "MODALITY", conflicts_with = "manifest", help_heading = "Jobs")]
    pub modality: Option<String>,

    /// Only DICOM series with at least N slices; implies every series that passes.
    #[arg(long, value_name = "N", conflicts_with = "manifest", help_heading = "Jobs")]
    pub min_slices: Option<usize>,

    /// Only DICOM series whose SeriesDescription matches this regular expression (Rust
    /// regex syntax; (?i) for any case); implies every series that passes.
    #[arg(long, value_name = "REGEX", conflicts_with = "manifest", help_heading = "Jobs")]
    pub series_description: Option<String>,

    /// Output names: a path below OUTDIR with {fields}: {PatientID} {StudyDate}
    /// {StudyInstanceUID} {AccessionNumber} {SeriesNumber} {SeriesDescription} {Modality}
    /// from DICOM, {relpath} {stem} {parent} from the input's path, {iso}. Default
    /// {relpath}: the input tree mirrored, no patient data in names. Values are made safe
    /// for file names; names that collide get -SERIES or -HASH (docs/batch.md).
    #[arg(long, value_name = "TEMPLATE", help_heading = "Jobs")]
    pub name: Option<String>,

    /// Write each job's JSON report into this folder, named as its mesh (.json).
    #[arg(long, value_name = "DIR")]
    pub report_dir: Option<std::path::PathBuf>,

    /// Draw each job's picture beside its mesh (NAME.png, as mcube INPUT --preview draws
    /// it; a job whose picture is missing or of another size runs again), and write
    /// OUTDIR/index.html: a contact sheet of every job (picture, status, triangles, volume,
    /// the check's verdict, message, time), sortable, a static page with no external
    /// resources.
    #[arg(long, help_heading = "Preview")]
    pub preview: bool,

    /// The pictures' size in pixels, WIDTHxHEIGHT (240x120 to 6000x2000).
    #[arg(long, value_name = "WxH", default_value = "1200x400", value_parser = parse_size,
          requires = "preview", help_heading = "Preview")]
    pub preview_size: PictureSize,

    /// Run every job again, done or not.
    #[arg(short = 'f', long, help_heading = "Resuming")]
    pub force: bool,

    /// Run again the jobs whose last run failed (by default a job that failed with the
    /// same settings and input is not retried).
    #[arg(long, conflicts_with = "force", help_heading = "Resuming")]
    pub retry_failed: bool,

    /// Tell changed inputs by their content (SHA-256 of every file), not only by file
    /// sizes and modification times.
    #[arg(long, help_heading = "Resuming")]
    pub verify_content: bool,

    /// Volumes meshed at once, each with its share of the threads; jobs start only while
    /// their estimated peak memory fits --max-memory (default: the memory available).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: u16,

    /// Stop starting jobs after the first failure.
    #[arg(long)]
    pub fail_fast: bool,

    /// Run only shard K of N (1 <= K <= N): the jobs are split by estimated cost, the same
    /// way by every shard. Inside a Slurm array job the shard comes from
    /// SLURM_ARRAY_TASK_ID, _MIN, _COUNT and _STEP when --shard is not given.
    #[arg(long, value_name = "K/N", value_parser = mcube::pipeline::batch::Shard::parse)]
    pub shard: Option<mcube::pipeline::batch::Shard>,

    /// The mesh options, as for a single input.
    #[command(flatten)]
    pub mesh: MeshArgs,
}

/// What `mcube generate` writes.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum GenerateWhat {
    /// The man page (roff).
    Man,
    /// A shell completion script.
    Completions,
}

/// Presets.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresetArg {
    /// One solid, smooth, light part for 3D printing: --keep-largest 1 --drop-inner
    /// --smooth 20 --max-error-mm 0.1 --strict.
    Print,
}

/// Output frames.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameArg {
    /// DICOM patient coordinates (x left, y posterior, z superior), mm.
    Lps,
    /// NIfTI world coordinates (x right, y anterior, z superior), mm.
    Ras,
    /// Sample index units.
    Voxel,
}

/// The `--format` values: one per extension in the library's list of formats, each with
/// the formats it names ("binary STL; ASCII STL with --ascii").
fn output_formats() -> clap::builder::PossibleValuesParser {
    let mut values: Vec<clap::builder::PossibleValue> = Vec::new();
    for f in mcube::io::FORMATS {
        if values.iter().any(|v| v.get_name() == f.extension()) {
            continue;
        }
        let named: Vec<_> = mcube::io::FORMATS.iter().filter(|g| g.extension() == f.extension()).collect();
        let help = match named[..] {
            [only] => format!("{} ({})", only.name(), only.about()),
            _ => named
                .iter()
                .map(|g| {
                    let with = if g.text() { " with --ascii" } else { "" };
                    format!("{} ({}){with}", g.name(), g.about())
                })
                .collect::<Vec<_>>()
                .join("; "),
        };
        values.push(clap::builder::PossibleValue::new(f.extension()).help(help));
    }
    clap::builder::PossibleValuesParser::new(values)
}

/// Input formats.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatArg {
    /// DICOM: a folder holding a series, or a DICOM file.
    Dicom,
    /// NIfTI-1 or NIfTI-2 (.nii, .nii.gz).
    Nifti,
    /// NRRD (.nrrd, .nhdr).
    Nrrd,
    /// MetaImage (.mha, .mhd).
    Metaimage,
    /// Raw samples (needs --dims, --dtype, --spacing).
    Raw,
    /// A slice stack: a folder or wildcard pattern of PNG, TIFF or raw slices (raw needs
    /// --dims X,Y), or a multi-page TIFF file.
    Stack,
}

/// `--dims`: a whole raw volume, or one raw slice of a stack.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DimsArg {
    /// X,Y,Z.
    Volume([usize; 3]),
    /// X,Y: one slice.
    Slice([usize; 2]),
}

/// The `--dtype` values: the library's sample types by their short names.
fn sample_types() -> impl clap::builder::TypedValueParser<Value = mcube::volume::SampleType> {
    use clap::builder::TypedValueParser;
    let values = mcube::volume::SampleType::ALL
        .map(|t| clap::builder::PossibleValue::new(t.name()).help(t.describe()));
    clap::builder::PossibleValuesParser::new(values).try_map(|s| s.parse::<mcube::volume::SampleType>())
}

/// Byte orders.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndianArg {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

fn parse_list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>, String> {
    s.split(',')
        .map(str::trim)
        .map(|p| p.parse::<T>().map_err(|_| format!("{p:?} is not a valid number")))
        .collect()
}

fn parse_triple<T: std::str::FromStr + Copy>(s: &str) -> Result<[T; 3], String> {
    match parse_list(s)?[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(format!("expected three comma-separated values like 512,512,400, found {s:?}")),
    }
}

fn parse_dims(s: &str) -> Result<DimsArg, String> {
    let d: Vec<usize> = parse_list(s)?;
    if d.iter().any(|&v| v < 2) {
        return Err(format!("every axis needs at least 2 samples, found {s}"));
    }
    match d[..] {
        [x, y, z] => Ok(DimsArg::Volume([x, y, z])),
        [x, y] => Ok(DimsArg::Slice([x, y])),
        _ => Err(format!(
            "expected X,Y,Z for a raw volume (like 512,512,400) or X,Y for a folder of raw slices, found {s:?}"
        )),
    }
}

/// A picture's width and height in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PictureSize(pub usize, pub usize);

fn parse_size(s: &str) -> Result<PictureSize, String> {
    let (min, max) = (mcube::render::MIN_SIZE, mcube::render::MAX_SIZE);
    let range = format!("{}x{} to {}x{}", min.0, min.1, max.0, max.1);
    let parsed =
        s.split_once(['x', 'X']).and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h)) if (min.0..=max.0).contains(&w) && (min.1..=max.1).contains(&h) => Ok(PictureSize(w, h)),
        Some(_) => Err(format!("expected a size from {range} pixels, found {s}")),
        None => Err(format!("expected WIDTHxHEIGHT in pixels (like 1200x400, from {range}), found {s:?}")),
    }
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a finite number above 0, found {s:?}")),
    }
}

fn parse_ratio(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("expected a fraction of the triangles to keep, above 0 and at most 1 (0.1 keeps 10 %), found {s:?}")),
    }
}

fn parse_spacing(s: &str) -> Result<[f64; 3], String> {
    let d: [f64; 3] = parse_triple(s)?;
    if d.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(format!("spacing must be finite and positive on every axis, found {s}"));
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flag_table_is_consistent() {
        Args::command().debug_assert();
    }

    #[test]
    fn triples_parse_and_reject() {
        assert_eq!(parse_dims("512, 512,400"), Ok(DimsArg::Volume([512, 512, 400])));
        assert_eq!(parse_dims("256,256"), Ok(DimsArg::Slice([256, 256])));
        assert!(parse_dims("512").is_err());
        assert!(parse_dims("2,2,2,2").is_err());
        assert!(parse_dims("1,2,2").is_err());
        assert!(parse_spacing("0.8,0.8,0").is_err());
        assert!(parse_spacing("0.8,nan,1").is_err());
        assert_eq!(parse_spacing("0.5,0.5,2"), Ok([0.5, 0.5, 2.0]));
    }

    #[test]
    fn negative_iso_parses() {
        let a = Args::try_parse_from(["mcube", "in.nii", "--iso", "-500", "-o", "x.stl"]).unwrap();
        assert_eq!(a.mesh.iso, Some(-500.0));
    }
}
