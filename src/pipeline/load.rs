//! Loading: detect the input's format, refuse options that do not apply to it, read it into
//! a `Volume`, and say what was read (`InputInfo`). The readers are in `io`; this only
//! chooses among them and logs what it chose (the DICOM series, the stack's slices), and
//! whether the volume is read whole or streamed (opened to be read in windows of planes:
//! when asked, or when a volume that can be streamed does not fit the memory limit).

use super::{DicomInfo, Error, InputInfo, Observer, Settings};
use crate::io::{self, InputFormat, StackInfo};
use crate::volume::Volume;
use std::path::Path;

/// The input: read whole, or opened to be read in windows of planes.
pub(crate) enum Source {
    Whole(Volume),
    Planes(io::PlaneSource),
}

/// Loads the input volume, and says what it was.
///
/// # Errors
/// `Read` for any reader error; `MissingRawLayout` for raw input without a layout;
/// `NotDicom` for DICOM options on another format.
pub fn load(
    settings: &Settings,
    input: &Path,
    observer: &dyn Observer,
) -> Result<(Volume, InputInfo), Error> {
    load_scanned(settings, input, None, observer)
}

/// As `load`, with the DICOM folder's scan made by the caller (`Job::scanned`).
fn load_scanned(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    observer: &dyn Observer,
) -> Result<(Volume, InputInfo), Error> {
    match open_scanned(settings, input, scanned, observer, false)? {
        (Source::Whole(volume), info) => Ok((volume, info)),
        (Source::Planes(_), _) => unreachable!("planes only when asked for"),
    }
}

/// As `load_scanned`, but a volume that can be read in windows (raw, NIfTI, NRRD,
/// MetaImage, a slice stack) is opened to be streamed (`Source::Planes`) when `settings.stream`
/// asks for it, or when its samples do not fit the memory limit (or one buffer's cap);
/// with `allow_planes` false it is always read whole.
///
/// # Errors
/// As `load`.
pub(crate) fn open_scanned(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    observer: &dyn Observer,
    allow_planes: bool,
) -> Result<(Source, InputInfo), Error> {
    let format = match settings.input_format {
        _ if scanned.is_some() => InputFormat::Dicom,
        Some(f) => f,
        None if settings.raw.is_some() => InputFormat::Raw,
        None if settings.stack.raw.is_some() => InputFormat::Stack,
        None => io::detect_format(input)?,
    };
    if format != InputFormat::Dicom && (settings.dicom.series.is_some() || settings.dicom.allow_gaps) {
        return Err(Error::NotDicom { path: input.to_path_buf() });
    }
    if format != InputFormat::Stack && (settings.stack.raw.is_some() || settings.stack.spacing_mm.is_some()) {
        return Err(Error::NotAStack { path: input.to_path_buf() });
    }
    let mut info = InputInfo { path: input.to_path_buf(), ..InputInfo::default() };
    // A source that can be read in windows is opened as one: streamed when asked, or when
    // its samples do not fit the limit; read whole from it otherwise.
    let mut opened = None;
    if allow_planes {
        let planes = match (format, settings.raw.as_ref()) {
            (InputFormat::Raw, Some(layout)) => Some((io::open_raw_planes(input, layout)?, "raw", None)),
            (InputFormat::Nifti, _) => {
                let (planes, version) = io::open_nifti_planes(input, &settings.nifti)?;
                Some((planes, version, None))
            }
            (InputFormat::Nrrd, _) => Some((io::open_nrrd_planes(input, settings.data_files)?, "NRRD", None)),
            (InputFormat::MetaImage, _) => {
                Some((io::open_metaimage_planes(input, settings.data_files)?, "MetaImage", None))
            }
            (InputFormat::Dicom, _) => {
                // Chosen first: whether it is streamed depends on the series' size. Read
                // whole here when it is not.
                let (scan, chosen) = choose_dicom(settings, input, scanned.clone(), observer)?;
                let c = &scan.candidates[chosen];
                info.format = "DICOM";
                info.dicom = Some(dicom_info(&scan, chosen));
                let limit = io::memory_limit().min(io::MAX_SAMPLE_BYTES);
                if settings.stream || io::dicom::candidate_bytes(c) > limit {
                    observer.stage("decode");
                    let progress = |done, total| observer.advance(done, total);
                    let planes = io::dicom::open_candidate_planes(c, settings.dicom.allow_gaps, &progress)?;
                    info.per_slice_geometry = per_slice(planes.geometry());
                    return Ok((Source::Planes(planes), info));
                }
                opened = Some(read_chosen(settings, c, observer)?);
                None
            }
            (InputFormat::Stack, _) => {
                let (planes, stack) = io::open_stack_planes(input, &settings.stack)?;
                Some((planes, "stack", Some(stack)))
            }
            (InputFormat::Raw, None) => None,
        };
        if let Some((planes, name, stack)) = planes {
            if let Some(stack) = &stack {
                log::info!("{}", describe_stack(stack));
            }
            info.format = name;
            info.stack = stack;
            let limit = io::memory_limit().min(io::MAX_SAMPLE_BYTES);
            if settings.stream || planes.volume_bytes() > limit {
                info.per_slice_geometry = per_slice(planes.geometry());
                return Ok((Source::Planes(planes), info));
            }
            opened = Some(planes.into_volume()?);
        }
    }
    let volume = match (opened, format) {
        (Some(volume), _) => volume,
        (None, format) => read_whole(settings, input, scanned, observer, format, &mut info)?,
    };
    info.per_slice_geometry = per_slice(volume.geometry());
    // NaN samples count as outside (NaN > iso is false): say how many there are.
    let nan = volume.samples().nan_count();
    if nan > 0 {
        log::warn!("{}: {nan} samples are NaN; they count as outside the surface", input.display());
    }
    Ok((Source::Whole(volume), info))
}

/// Whether `geometry` places each slice on its own (tilt, uneven spacing).
fn per_slice(geometry: &crate::volume::Geometry) -> bool {
    matches!(geometry, crate::volume::Geometry::Slices { .. })
}

/// Reads the input whole with its format's reader.
fn read_whole(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    observer: &dyn Observer,
    format: InputFormat,
    info: &mut InputInfo,
) -> Result<Volume, Error> {
    Ok(match format {
        InputFormat::Dicom => {
            let (volume, dicom) = load_dicom(settings, input, scanned, observer)?;
            info.format = "DICOM";
            info.dicom = Some(dicom);
            volume
        }
        InputFormat::Nifti => {
            let (volume, version) = io::read_nifti_versioned(input, &settings.nifti)?;
            info.format = version;
            volume
        }
        InputFormat::Nrrd => {
            info.format = "NRRD";
            io::read_nrrd(input, settings.data_files)?
        }
        InputFormat::MetaImage => {
            info.format = "MetaImage";
            io::read_metaimage(input, settings.data_files)?
        }
        InputFormat::Raw => {
            let layout =
                settings.raw.as_ref().ok_or_else(|| Error::MissingRawLayout { path: input.to_path_buf() })?;
            info.format = "raw";
            io::read_raw(input, layout)?
        }
        InputFormat::Stack => {
            let (volume, stack) = io::read_stack(input, &settings.stack)?;
            log::info!("{}", describe_stack(&stack));
            info.format = "stack";
            info.stack = Some(stack);
            volume
        }
    })
}

/// "raw stack of 113 slices CThead.<n>; skipped: desc.txt".
fn describe_stack(stack: &StackInfo) -> String {
    let pattern = if stack.pattern.is_empty() { String::new() } else { format!(" {}", stack.pattern) };
    let mut line = format!(
        "{} stack of {} slices{pattern}, spacing from {}",
        stack.kind, stack.slices, stack.spacing_source
    );
    if !stack.skipped.is_empty() {
        const SHOWN: usize = 5;
        let mut names = stack.skipped.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
        if stack.skipped.len() > SHOWN {
            names += &format!(" and {} more", stack.skipped.len() - SHOWN);
        }
        line += &format!("; skipped (not slices of the stack): {names}");
    }
    line
}

/// Scans the DICOM folder, chooses a series (saying which, and what else was there) and
/// reads it.
fn load_dicom(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    observer: &dyn Observer,
) -> Result<(Volume, DicomInfo), Error> {
    let (scan, chosen) = choose_dicom(settings, input, scanned, observer)?;
    let volume = read_chosen(settings, &scan.candidates[chosen], observer)?;
    Ok((volume, dicom_info(&scan, chosen)))
}

/// Reads the chosen series `c` whole.
fn read_chosen(
    settings: &Settings,
    c: &io::dicom::Candidate,
    observer: &dyn Observer,
) -> Result<Volume, Error> {
    observer.stage("decode");
    let progress = |done, total| observer.advance(done, total);
    Ok(io::dicom::read_candidate(c, settings.dicom.allow_gaps, &progress)?)
}

/// Scans the DICOM folder (unless the caller did) and chooses a series, saying which and
/// what else was there.
fn choose_dicom(
    settings: &Settings,
    input: &Path,
    scanned: Option<std::sync::Arc<io::dicom::Scan>>,
    observer: &dyn Observer,
) -> Result<(std::sync::Arc<io::dicom::Scan>, usize), Error> {
    observer.stage("scan");
    let scan = match scanned {
        Some(scan) => scan,
        None => std::sync::Arc::new(io::dicom::scan(input, &|done, total| observer.advance(done, total))?),
    };
    let chosen = io::dicom::choose(&scan, settings.dicom.series.as_deref())?;
    log::info!("{}", describe_choice(&scan, chosen));
    Ok((scan, chosen))
}

/// What the report says of the chosen series.
fn dicom_info(scan: &io::dicom::Scan, chosen: usize) -> DicomInfo {
    let c = &scan.candidates[chosen];
    let positions = c.positions();
    DicomInfo {
        label: c.label.clone(),
        series_uid: c.series_uid.clone(),
        series_number: c.series_number,
        modality: c.modality.clone(),
        description: c.description.clone(),
        slices: c.slices.len(),
        tilt_deg: positions.tilt_deg,
        step_mm: positions.step_stats(),
        gaps: positions.gaps.len(),
        transfer_syntaxes: c.transfer_syntaxes().iter().map(|t| io::dicom::transfer_syntax_name(t)).collect(),
        others: scan.candidates.iter().filter(|o| o.label != c.label).map(|o| o.label.clone()).collect(),
        skipped: scan.skipped.iter().map(|s| (s.reason.describe().to_string(), s.count)).collect(),
    }
}

/// "DICOM series 2 (CT, "Head", 28 slices); also there: ...; skipped: ...".
fn describe_choice(scan: &io::dicom::Scan, chosen: usize) -> String {
    let c = &scan.candidates[chosen];
    let name = |c: &io::dicom::Candidate| {
        let desc = if c.description.is_empty() { String::new() } else { format!(" \"{}\"", c.description) };
        let part = c.part.as_deref().map(|p| format!(", {p}")).unwrap_or_default();
        let kind = if c.localizer { ", localizer" } else { "" };
        let n = c.slices.len();
        let slices = if n == 1 { "1 slice".to_string() } else { format!("{n} slices") };
        format!("series {} ({}{desc}, {slices}{part}{kind})", c.label, c.modality)
    };
    let others: Vec<String> =
        scan.candidates.iter().enumerate().filter(|(i, _)| *i != chosen).map(|(_, c)| name(c)).collect();
    let mut line = format!("DICOM {}", name(c));
    if !others.is_empty() {
        line += &format!("; also there: {}", others.join(", "));
    }
    if !scan.skipped.is_empty() {
        line += &format!("; skipped: {}", scan.skipped_summary());
    }
    line
}
