//! From what the user typed to what the pipeline runs: defaults, cross-flag checks, hints.

use super::args::{Args, DimsArg, EndianArg, FormatArg, FrameArg, MeshArgs, PresetArg};
use mcube::io::{
    DataFiles, DicomOptions, Endian, Frame, InputFormat, MeshFormat, NiftiOptions, RawOptions,
    RawSliceLayout, StackOptions,
};
use mcube::mesh::{SelectOptions, SmoothOptions, DEFAULT_PASS_BAND};
use mcube::pipeline::{Decimation, LabelSelection, Prep, Settings};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Where the mesh goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// A file, written atomically.
    File(PathBuf),
    /// Standard output.
    Stdout,
}

/// A label-map run: which labels, the names file, the folder or the one file.
#[derive(Debug)]
struct LabelRequest {
    selection: LabelSelection,
    output: PathBuf,
    /// Whether `output` is one file of parts (its extension names a mesh format).
    one_file: bool,
}

/// Where the mesh goes, as the user asked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// One file, or standard output.
    Mesh(Output),
    /// A folder of label meshes.
    Folder(PathBuf),
    /// Nothing: print the sizes (`--estimate`).
    Estimate,
}

/// Everything a run needs: the pipeline's settings, the job's paths, and what only the
/// terminal cares about.
#[derive(Debug)]
pub struct Request {
    pub settings: Settings,
    pub input: PathBuf,
    pub destination: Destination,
    /// Where the JSON report goes.
    pub report: Option<Output>,
    /// The preview picture's file and size (width, height).
    pub preview: Option<(PathBuf, (usize, usize))>,
    pub threads: Option<usize>,
    pub quiet: bool,
    pub verbose: bool,
}

/// The output format: `--format`, else the extension of `output`; `--ascii` picks text.
fn output_format(output: &Output, format: Option<&str>, ascii: bool) -> Result<MeshFormat, String> {
    let extensions = || {
        let mut all: Vec<&str> = mcube::io::FORMATS.iter().map(|f| f.extension()).collect();
        all.dedup();
        all
    };
    let extension = match (format, output) {
        (Some(f), _) => f.to_string(),
        // A stream, a device or a named pipe (/dev/null, a FIFO) has no extension: STL.
        (None, Output::Stdout) => "stl".into(),
        // A folder is refused by the run as an output that cannot be written (exit 4).
        (None, Output::File(path)) if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) => "stl".into(),
        (None, Output::File(path)) => {
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default();
            if mcube::io::format_for(ext, false).is_none() {
                let names: Vec<String> = extensions().iter().map(|e| format!(".{e}")).collect();
                return Err(format!(
                    "cannot tell the output format from {}: name it {}, or give --format {}",
                    path.display(),
                    or_list(&names),
                    extensions().join("|")
                ));
            }
            ext.to_string()
        }
    };
    mcube::io::format_for(&extension, ascii).ok_or_else(|| {
        let binary =
            mcube::io::format_for(&extension, false).map_or(extension.clone(), |f| f.name().to_string());
        format!("--ascii: {binary} has no text form")
    })
}

/// "a, b or c".
fn or_list(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

/// Whether `format` can hold what the options ask for: vertex normals with `normals`, and
/// the units of `frame` (a format that states millimetres takes no voxel units).
fn format_takes(format: MeshFormat, normals: bool, frame: Frame) -> Result<(), String> {
    let name = format.extension().to_ascii_uppercase();
    if normals && !format.stores_vertex_normals() {
        let mut with: Vec<String> = mcube::io::FORMATS
            .iter()
            .filter(|f| f.stores_vertex_normals())
            .map(|f| f.extension().to_ascii_uppercase())
            .collect();
        with.dedup();
        let with = or_list(&with);
        return Err(format!(
            "--normals needs {with} output: {name} stores no vertex normals; give --format {}",
            with.to_ascii_lowercase()
        ));
    }
    if frame == Frame::Voxel && format.states_millimetres() {
        return Err(format!(
            "{name} states a length unit, and --frame voxel meshes in sample units; use --frame lps or ras"
        ));
    }
    Ok(())
}

/// The colour of --color: `R,G,B[,A]` (0-255) or a tissue's name; and that `format` holds
/// it (unless only sizes are estimated: they are given for every format).
fn colour(text: Option<&str>, format: MeshFormat, estimate: bool) -> Result<Option<mcube::io::Rgba>, String> {
    let Some(text) = text else { return Ok(None) };
    let named = mcube::io::TISSUE_COLOURS.iter().find(|(name, _)| name.eq_ignore_ascii_case(text.trim()));
    let colour = match named {
        Some((_, colour)) => *colour,
        None => {
            let channels: Result<Vec<u8>, _> = text.split(',').map(|c| c.trim().parse::<u8>()).collect();
            match channels.as_deref() {
                Ok(&[r, g, b]) => mcube::io::Rgba([r, g, b, 255]),
                Ok(&[r, g, b, a]) => mcube::io::Rgba([r, g, b, a]),
                _ => {
                    let names: Vec<&str> = mcube::io::TISSUE_COLOURS.iter().map(|(n, _)| *n).collect();
                    return Err(format!(
                        "--color {text}: expected R,G,B or R,G,B,A (each 0-255), or one of {}",
                        or_list(&names.iter().map(|n| n.to_string()).collect::<Vec<_>>())
                    ));
                }
            }
        }
    };
    if !format.stores_parts() && !estimate {
        return Err(format!(
            "--color: {} holds no colour; give --format 3mf, ply, obj or glb",
            format.name()
        ));
    }
    Ok(Some(colour))
}

/// The print-preparation stages from the flags and the preset (explicit flags win).
fn prep(mesh: &MeshArgs, frame: Frame) -> Result<Prep, String> {
    let print = mesh.preset == Some(PresetArg::Print);
    if frame == Frame::Voxel {
        let in_mm = [
            ("--min-volume", mesh.min_volume.is_some()),
            ("--smooth-max-mm", mesh.smooth_max_mm.is_some()),
            ("--max-error-mm", mesh.max_error_mm.is_some()),
            ("--preset print", print),
        ];
        if let Some((flag, _)) = in_mm.iter().find(|(_, given)| *given) {
            return Err(format!(
                "{flag} is in millimetres, and --frame voxel meshes in sample units; use --frame lps or ras"
            ));
        }
    }
    let select = SelectOptions {
        keep_largest: mesh.keep_largest.or(print.then_some(1)).map(|n| n as usize),
        min_volume: mesh.min_volume,
        drop_inner: mesh.drop_inner || print,
    };
    let iterations = mesh.smooth.unwrap_or(if print { 20 } else { 0 });
    if iterations == 0 && mesh.smooth_max_mm.is_some() {
        return Err("--smooth-max-mm limits smoothing; give --smooth N (N > 0) too".into());
    }
    let smooth = (iterations > 0).then(|| SmoothOptions {
        max_displacement: mesh.smooth_max_mm,
        ..SmoothOptions::taubin(iterations, DEFAULT_PASS_BAND)
    });
    let max_error_mm = mesh.max_error_mm.or(print.then_some(0.1));
    let decimate = (mesh.decimate.is_some() || mesh.target_triangles.is_some() || max_error_mm.is_some())
        .then_some(Decimation {
            ratio: mesh.decimate,
            target_triangles: mesh.target_triangles.map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
            max_error_mm,
        });
    Ok(Prep { select, smooth, decimate })
}

/// The label run from --labels, --label, --label-names and -o; `None` without them.
fn label_request(args: &mut Args) -> Result<Option<LabelRequest>, String> {
    if !(args.labels || args.label.is_some() || args.label_names.is_some()) {
        if args.max_labels != mcube::pipeline::DEFAULT_MAX_LABELS {
            return Err("--max-labels limits a label run; give --labels too".into());
        }
        return Ok(None);
    }
    let refused = [
        ("--estimate", args.estimate),
        ("--center", args.mesh.center),
        ("--no-cap", args.mesh.no_cap),
        ("--allow-empty", args.mesh.allow_empty),
    ];
    if let Some((flag, _)) = refused.iter().find(|(_, given)| *given) {
        return Err(format!(
            "{flag} does not go with --labels (each label is meshed closed, in place, into its own file)"
        ));
    }
    let output = match args.output.take() {
        None => {
            return Err(
                "--labels writes one mesh per label: give the folder with -o DIR, or one file with -o FILE.3mf"
                    .into(),
            )
        }
        Some(p) if p.as_os_str() == "-" => return Err(
            "--labels writes one mesh per label into a folder or a file; -o - (standard output) cannot hold them"
                .into(),
        ),
        Some(p) => p,
    };
    // A name with a mesh format's extension is one file of parts; anything else a folder.
    let named = output.extension().and_then(|e| e.to_str()).and_then(|e| mcube::io::format_for(e, false));
    let one_file = named.is_some() && !output.is_dir();
    match named {
        Some(format) if one_file && !format.stores_parts() => {
            return Err(format!(
                "{} holds one unnamed part: give a folder (-o DIR) for a file per label, or one .3mf, .ply, .obj or .glb file",
                format.name()
            ))
        }
        _ if !one_file && output.is_file() => {
            return Err(format!(
                "--labels writes into a folder or a .3mf, .ply, .obj or .glb file, and {} is another file",
                output.display()
            ))
        }
        _ => {}
    }
    let selection = LabelSelection {
        only: args.label.take(),
        names_file: args.label_names.take(),
        max_labels: args.max_labels,
    };
    Ok(Some(LabelRequest { selection, output, one_file }))
}

/// The name of an input format whose header carries its own layout and spacing.
fn headed_format(format: FormatArg) -> Option<&'static str> {
    match format {
        FormatArg::Dicom => Some("dicom"),
        FormatArg::Nifti => Some("nifti"),
        FormatArg::Nrrd => Some("nrrd"),
        FormatArg::Metaimage => Some("metaimage"),
        FormatArg::Raw | FormatArg::Stack => None,
    }
}

/// The layout of a raw volume, or the options of a slice stack, from --dims, --dtype,
/// --endian, --spacing and --header-bytes.
fn raw_and_stack(args: &Args, input: &std::path::Path) -> Result<(Option<RawOptions>, StackOptions), String> {
    let endian = match args.endian {
        EndianArg::Little => Endian::Little,
        EndianArg::Big => Endian::Big,
    };
    let raw_wanted = args.input_format == Some(FormatArg::Raw) || args.dims.is_some() || args.dtype.is_some();
    if !raw_wanted {
        if args.header_bytes != 0 || args.endian != EndianArg::Little {
            return Err(
                "--header-bytes and --endian describe raw input; give --dims and --dtype (and --spacing) too"
                    .into(),
            );
        }
        if let Some(name) = args.input_format.and_then(headed_format).filter(|_| args.mesh.spacing.is_some())
        {
            return Err(format!("--spacing is for raw input and slice stacks; {name} input carries its own"));
        }
        return Ok((None, StackOptions { spacing_mm: args.mesh.spacing, raw: None }));
    }
    if let Some(name) = args.input_format.and_then(headed_format) {
        return Err(format!(
            "--dims and --dtype describe a raw input; they do not go with --input-format {name}"
        ));
    }
    let (Some(dims), Some(dtype), Some(spacing_mm)) = (args.dims, args.dtype, args.mesh.spacing) else {
        let missing: Vec<&str> = [
            ("--dims", args.dims.is_none()),
            ("--dtype", args.dtype.is_none()),
            ("--spacing", args.mesh.spacing.is_none()),
        ]
        .into_iter()
        .filter(|(_, m)| *m)
        .map(|(n, _)| n)
        .collect();
        return Err(format!(
            "a raw input needs --dims (X,Y,Z for a file, X,Y for a folder of slices), --dtype and --spacing; missing {}",
            missing.join(", ")
        ));
    };
    let sample_type = dtype;
    Ok(match dims {
        DimsArg::Volume(dims) => {
            if args.input_format == Some(FormatArg::Stack) {
                return Err(
                    "a raw slice stack takes --dims X,Y (per slice); the slice count is the file count"
                        .into(),
                );
            }
            (
                Some(RawOptions { dims, sample_type, endian, spacing_mm, header_bytes: args.header_bytes }),
                StackOptions::default(),
            )
        }
        DimsArg::Slice(dims) => {
            if input.is_file() {
                return Err(
                    "--dims X,Y describes the slices of a folder; for a raw volume file give --dims X,Y,Z"
                        .into(),
                );
            }
            let layout = RawSliceLayout { dims, sample_type, endian, header_bytes: args.header_bytes };
            (None, StackOptions { spacing_mm: Some(spacing_mm), raw: Some(layout) })
        }
    })
}

/// Resolves the arguments; `Err` is a usage error (exit code 2) with its message.
pub fn request(mut args: Args) -> Result<Request, String> {
    let input = args.input.take().ok_or("an INPUT volume is required")?;
    let labels = label_request(&mut args)?;
    let iso = match (args.mesh.iso, &labels) {
        (Some(_), Some(_)) => {
            return Err("--iso does not go with --labels: each label is meshed at 0.5 of its indicator".into())
        }
        (None, Some(_)) => 0.5,
        (Some(iso), None) => iso,
        (None, None) => return Err("--iso is required".into()),
    };
    if !iso.is_finite() {
        return Err(format!("--iso must be a finite number, found {iso}"));
    }
    let frame = match args.mesh.frame {
        FrameArg::Lps => Frame::Lps,
        FrameArg::Ras => Frame::Ras,
        FrameArg::Voxel => Frame::Voxel,
    };
    let prep = prep(&args.mesh, frame)?;
    let (raw, stack) = raw_and_stack(&args, &input)?;
    // The print preset makes the gate strict unless the check is switched off.
    let strict = args.mesh.strict || (args.mesh.preset == Some(PresetArg::Print) && !args.mesh.no_check);
    let output = match (args.output, args.estimate) {
        // A label run's output is `labels.output`; this is not used.
        _ if labels.is_some() => Output::File(PathBuf::new()),
        (Some(p), _) if p.as_os_str() == "-" => Output::Stdout,
        (Some(p), _) => Output::File(p),
        // --estimate writes nothing; the format is only needed for its extension rules.
        (None, true) => Output::Stdout,
        (None, false) => return Err("-o/--output is required".into()),
    };
    let format = if let Some(l) = labels.as_ref().filter(|l| l.one_file) {
        let format =
            output_format(&Output::File(l.output.clone()), args.mesh.format.as_deref(), args.mesh.ascii)?;
        if !format.stores_parts() {
            return Err(format!(
                "--format {}: one file of labels needs a format that keeps its parts apart (3mf, ply, obj or glb)",
                format.extension()
            ));
        }
        format
    } else if labels.is_some() {
        output_format(&Output::Stdout, args.mesh.format.as_deref(), args.mesh.ascii)?
    } else {
        output_format(&output, args.mesh.format.as_deref(), args.mesh.ascii)?
    };
    format_takes(format, args.mesh.normals, frame)?;
    if args.mesh.color.is_some() && labels.as_ref().is_some_and(|l| !l.one_file) {
        return Err(
            "--color colours the parts of one file (-o organs.3mf); a folder's label files hold no colour"
                .into(),
        );
    }
    let colour = colour(args.mesh.color.as_deref(), format, args.estimate)?;
    let to_terminal = output == Output::Stdout && labels.is_none() && !args.estimate && !format.text();
    if to_terminal && !args.force && std::io::stdout().is_terminal() {
        return Err(format!(
            "-o - would write {} to the terminal; redirect standard output (-o - > mesh.{}, or into a pipe), or pass --force",
            format.name(),
            format.extension()
        ));
    }
    let report = args.report.map(|p| if p.as_os_str() == "-" { Output::Stdout } else { Output::File(p) });
    if report == Some(Output::Stdout) && output == Output::Stdout && !args.estimate {
        return Err(
            "--report - and -o - would both write to standard output; send one of them to a file".into()
        );
    }
    let preview = match args.preview {
        Some(path) if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) => {
            return Err(format!(
                "--preview {}: the picture is a PNG file; give it a name that ends in .png",
                path.display()
            ));
        }
        Some(path) => Some((path, (args.preview_size.0, args.preview_size.1))),
        None => None,
    };
    let destination = match (&labels, args.estimate, &output) {
        (Some(l), _, _) if l.one_file => Destination::Mesh(Output::File(l.output.clone())),
        (Some(l), _, _) => Destination::Folder(l.output.clone()),
        (None, true, _) => Destination::Estimate,
        (None, false, o) => Destination::Mesh(o.clone()),
    };
    Ok(Request {
        settings: Settings {
            labels: labels.map(|l| l.selection),
            // An estimate has no output to keep its work files beside.
            scratch_folder: args.estimate.then(std::env::temp_dir),
            input_format: args.input_format.map(|f| match f {
                FormatArg::Dicom => InputFormat::Dicom,
                FormatArg::Nifti => InputFormat::Nifti,
                FormatArg::Nrrd => InputFormat::Nrrd,
                FormatArg::Metaimage => InputFormat::MetaImage,
                FormatArg::Raw if stack.raw.is_some() => InputFormat::Stack,
                FormatArg::Raw => InputFormat::Raw,
                FormatArg::Stack => InputFormat::Stack,
            }),
            raw,
            stack,
            nifti: NiftiOptions { frame_index: args.mesh.frame_index },
            dicom: DicomOptions { series: args.series, allow_gaps: args.mesh.allow_gaps },
            max_memory: args.mesh.max_memory,
            stream: args.mesh.stream,
            data_files: if args.mesh.allow_outside_data {
                DataFiles::Anywhere
            } else {
                DataFiles::BesideTheHeader
            },
            iso,
            cap: !args.mesh.no_cap,
            frame,
            format,
            center: args.mesh.center,
            normals: args.mesh.normals,
            colour,
            allow_empty: args.mesh.allow_empty,
            check: !args.mesh.no_check,
            strict,
            check_intersections: args.mesh.check_intersections,
            prep,
        },
        input,
        destination,
        report,
        preview,
        threads: args.mesh.threads.map(usize::from),
        quiet: args.mesh.quiet,
        verbose: args.mesh.verbose,
    })
}

/// The settings every job of a batch shares, from the mesh options. `iso` may be missing
/// only when a manifest gives each row its own (`manifest`); it is then NaN until a row
/// sets it.
pub fn batch_settings(mesh: &MeshArgs, manifest: bool) -> Result<Settings, String> {
    let iso = match mesh.iso {
        Some(iso) if iso.is_finite() => iso,
        Some(iso) => return Err(format!("--iso must be a finite number, found {iso}")),
        None if manifest => f64::NAN,
        None => return Err("--iso is required (or a manifest with an iso column)".into()),
    };
    let frame = match mesh.frame {
        FrameArg::Lps => Frame::Lps,
        FrameArg::Ras => Frame::Ras,
        FrameArg::Voxel => Frame::Voxel,
    };
    let format = output_format(&Output::Stdout, mesh.format.as_deref(), mesh.ascii)?;
    format_takes(format, mesh.normals, frame)?;
    Ok(Settings {
        stack: StackOptions { spacing_mm: mesh.spacing, raw: None },
        nifti: NiftiOptions { frame_index: mesh.frame_index },
        dicom: DicomOptions { series: None, allow_gaps: mesh.allow_gaps },
        max_memory: mesh.max_memory,
        stream: mesh.stream,
        data_files: if mesh.allow_outside_data { DataFiles::Anywhere } else { DataFiles::BesideTheHeader },
        iso,
        cap: !mesh.no_cap,
        frame,
        format,
        center: mesh.center,
        normals: mesh.normals,
        colour: colour(mesh.color.as_deref(), format, false)?,
        allow_empty: mesh.allow_empty,
        check: !mesh.no_check,
        strict: mesh.strict || (mesh.preset == Some(PresetArg::Print) && !mesh.no_check),
        check_intersections: mesh.check_intersections,
        prep: prep(mesh, frame)?,
        ..Settings::default()
    })
}
