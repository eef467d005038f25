//! Decoding: the stored pixels of each slice, through every transfer syntax dicom-pixeldata
//! decodes, into one buffer of physical values (Hounsfield units for CT).
//!
//! Per slice: stored values are taken from the decoded bytes with BitsStored applied (high
//! bits masked, or sign-extended for PixelRepresentation 1), MONOCHROME1 is inverted
//! within the stored range (so high values are bright, as for MONOCHROME2), and that
//! slice's RescaleSlope/Intercept is applied (DICOM PS3.3 C.11.1.1.2). PixelPaddingValue
//! samples (and the PixelPaddingRangeLimit range) are set to the smallest non-padding
//! value of the volume, so the border of the scanned field is never a surface. The result
//! is i16 when every rescaled value is an integer that fits, else f32.
//!
//! dicom-pixeldata's own conversion to i16 is not used: its lookup table overflows for
//! signed CT with intercept -1024 (dicom-rs issue 680); the arithmetic here is in i64/f64.
//! Files are decoded in parallel, each opened once (all frames of an enhanced file), and
//! only once `prove.rs` has checked the layouts, the file lengths and each compressed
//! frame; bytes after a file's pixel data are left out with one warning (`open.rs`).
//!
//! For a series read in windows of slices, `plan` decides before any window what the
//! whole series decides (the type, and the padding value, which depends on every slice),
//! from the layouts when they prove it, else from one decoding pass that keeps nothing
//! else; `decode_window` then decodes any run of slices by that plan.

use super::header::SliceHeader;
use super::open::OpenError;
use super::prove::{self, can_decode, HTJ2K};
use crate::io::ReadError;
use crate::volume::{SampleType, Samples};
use dicom_pixeldata::PixelDecoder;
use rayon::prelude::*;
use std::path::Path;

/// How one slice's stored bytes become physical values.
#[derive(Clone, Copy, Debug)]
struct Layout {
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
    monochrome1: bool,
    slope: f64,
    intercept: f64,
    padding: Option<(i64, Option<i64>)>,
}

impl Layout {
    fn of(s: &SliceHeader) -> Layout {
        Layout {
            bits_allocated: s.bits_allocated,
            bits_stored: s.bits_stored.clamp(1, s.bits_allocated.max(1)),
            signed: s.signed,
            monochrome1: s.monochrome1,
            slope: s.slope,
            intercept: s.intercept,
            padding: s.padding,
        }
    }

    /// Smallest and largest stored value BitsStored allows.
    fn stored_range(&self) -> (i64, i64) {
        let b = self.bits_stored as u32;
        if self.signed {
            (-(1i64 << (b - 1)), (1i64 << (b - 1)) - 1)
        } else {
            (0, (1i64 << b) - 1)
        }
    }

    /// The stored value of raw sample bits `raw` (masked or sign-extended to BitsStored).
    #[inline]
    fn stored(&self, raw: u64) -> i64 {
        let b = self.bits_stored as u32;
        let masked = raw & ((1u64 << b) - 1);
        if self.signed && masked >> (b - 1) & 1 == 1 {
            masked as i64 - (1i64 << b)
        } else {
            masked as i64
        }
    }

    fn is_padding(&self, stored: i64) -> bool {
        match self.padding {
            None => false,
            Some((value, None)) => stored == value,
            Some((value, Some(limit))) => stored >= value.min(limit) && stored <= value.max(limit),
        }
    }

    /// Integral slope and intercept, when both are.
    fn integral(&self) -> Option<(i64, i64)> {
        let whole = |v: f64| (v.fract() == 0.0 && v.abs() < 1e15).then_some(v as i64);
        Some((whole(self.slope)?, whole(self.intercept)?))
    }
}

/// A sample type the decoder writes.
trait Target: Copy + Send + Sync + Default + bytemuck::Zeroable {
    /// The value for `stored` under `layout`, or `None` when it does not fit this type.
    fn from_stored(stored: i64, layout: &Layout, integral: Option<(i64, i64)>) -> Option<Self>;
    /// `convert` without a branch per sample, where this type has such a path for
    /// `layout`; `None` where it has not.
    fn convert_plain(_: &[u8], _: &Layout, _: Option<(i64, i64)>, _: &mut [Self]) -> Option<SliceResult> {
        None
    }
    fn to_f64(self) -> f64;
    fn from_f64(v: f64) -> Self;
}

impl Target for i16 {
    #[inline]
    fn from_stored(stored: i64, _: &Layout, integral: Option<(i64, i64)>) -> Option<i16> {
        let (slope, intercept) = integral?;
        i16::try_from(stored.checked_mul(slope)?.checked_add(intercept)?).ok()
    }
    fn convert_plain(
        bytes: &[u8],
        layout: &Layout,
        integral: Option<(i64, i64)>,
        out: &mut [i16],
    ) -> Option<SliceResult> {
        convert_16_to_i16(bytes, layout, integral?, out)
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> i16 {
        v as i16
    }
}

impl Target for f32 {
    #[inline]
    fn from_stored(stored: i64, layout: &Layout, _: Option<(i64, i64)>) -> Option<f32> {
        Some((stored as f64 * layout.slope + layout.intercept) as f32)
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> f32 {
        v as f32
    }
}

/// What decoding one slice found.
#[derive(Default)]
struct SliceResult {
    /// Every value fitted the target type.
    fits: bool,
    /// Smallest non-padding value.
    min: Option<f64>,
    /// One bit per sample: padding.
    padding: Option<Vec<u64>>,
}

/// Converts one frame's decoded bytes into `out`.
fn convert<T: Target>(bytes: &[u8], layout: &Layout, out: &mut [T]) -> SliceResult {
    let (lo, hi) = layout.stored_range();
    let integral = layout.integral();
    if let Some(result) = T::convert_plain(bytes, layout, integral, out) {
        return result;
    }
    convert_each(bytes, layout, (lo, hi), integral, out)
}

/// `convert` sample by sample, for every layout.
fn convert_each<T: Target>(
    bytes: &[u8],
    layout: &Layout,
    (lo, hi): (i64, i64),
    integral: Option<(i64, i64)>,
    out: &mut [T],
) -> SliceResult {
    let width = (layout.bits_allocated as usize).div_ceil(8);
    let mut result = SliceResult { fits: true, ..SliceResult::default() };
    let mut min = f64::INFINITY;
    for (i, o) in out.iter_mut().enumerate() {
        let raw = match width {
            1 => u64::from(bytes[i]),
            2 => u64::from(u16::from_ne_bytes([bytes[2 * i], bytes[2 * i + 1]])),
            _ => u64::from(u32::from_ne_bytes([
                bytes[4 * i],
                bytes[4 * i + 1],
                bytes[4 * i + 2],
                bytes[4 * i + 3],
            ])),
        };
        let stored = layout.stored(raw);
        if layout.is_padding(stored) {
            let bits = result.padding.get_or_insert_with(|| vec![0u64; out_len_words(bytes.len() / width)]);
            bits[i / 64] |= 1 << (i % 64);
            continue;
        }
        let stored = if layout.monochrome1 { lo + hi - stored } else { stored };
        match T::from_stored(stored, layout, integral) {
            Some(v) => {
                *o = v;
                min = min.min(v.to_f64());
            }
            None => {
                result.fits = false;
                return result;
            }
        }
    }
    result.min = min.is_finite().then_some(min);
    result
}

/// `convert` for the common CT case, 16-bit samples into i16 with a whole slope and
/// intercept and no padding value, with no branch per sample (with it, loading the
/// phantom series took 0.2 s instead of 0.5 to 0.7, docs/benchmarks.md): the same stored values (BitsStored masked or sign-extended, MONOCHROME1 inverted), the
/// same rescale, in i32, which holds every result for the slopes and intercepts taken
/// here; whether all fit i16 is gathered over the frame. `None` for anything else.
fn convert_16_to_i16(
    bytes: &[u8],
    layout: &Layout,
    (slope, intercept): (i64, i64),
    out: &mut [i16],
) -> Option<SliceResult> {
    // |stored| < 2^16, so |stored * slope + intercept| < 2^29 + 2^29 fits i32.
    let plain = layout.bits_allocated == 16
        && layout.bits_stored <= 16
        && layout.padding.is_none()
        && slope.abs() <= 1 << 13
        && intercept.abs() <= 1 << 29
        && bytes.len() >= 2 * out.len();
    if !plain {
        return None;
    }
    let (lo, hi) = layout.stored_range();
    let (slope, intercept, flip) = (slope as i32, intercept as i32, (lo + hi) as i32);
    let bits = u32::from(layout.bits_stored);
    let mask = ((1u32 << bits) - 1) as u16;
    let shift = 16 - bits;
    let (signed, inverted) = (layout.signed, layout.monochrome1);
    let (mut min, mut max) = (i32::MAX, i32::MIN);
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
        let raw = u16::from_ne_bytes([b[0], b[1]]) & mask;
        let stored = if signed { i32::from(((raw << shift) as i16) >> shift) } else { i32::from(raw) };
        let stored = if inverted { flip - stored } else { stored };
        let v = stored * slope + intercept;
        min = min.min(v);
        max = max.max(v);
        *o = v as i16;
    }
    let fits = out.is_empty() || (min >= i32::from(i16::MIN) && max <= i32::from(i16::MAX));
    Some(SliceResult { fits, min: (!out.is_empty()).then_some(f64::from(min)), padding: None })
}

fn out_len_words(samples: usize) -> usize {
    samples.div_ceil(64)
}

/// One file's share of the work: its frames and where each goes.
struct FileJob<'a, T> {
    path: &'a Path,
    transfer_syntax: &'a str,
    frames: Vec<(u32, Layout, &'a mut [T])>,
    /// Files whose bytes after the pixel data were left out (`open.rs`).
    tails: &'a Tails,
}

/// Files whose bytes after the pixel data were left out (`open.rs`).
pub(super) type Tails = std::sync::Mutex<Vec<std::path::PathBuf>>;

/// Decodes `slices` (in this order) into one buffer of `rows * columns` samples per slice.
/// `done` is called with the number of slices decoded so far. Files with bytes after
/// their pixel data that are not whole elements are read, with one warning.
pub fn decode(slices: &[&SliceHeader], done: &(dyn Fn(usize) + Sync)) -> Result<Samples, ReadError> {
    slices.iter().try_for_each(|s| prove::layout(s))?;
    let tails = Tails::default();
    let samples = decode_with(slices, done, &tails)?;
    warn_tails(tails, slices);
    Ok(samples)
}

/// Says once which files had bytes after their pixel data left out, of `slices`' files.
pub(super) fn warn_tails(tails: Tails, slices: &[&SliceHeader]) {
    let mut tails = tails.into_inner().unwrap_or_else(|e| e.into_inner());
    tails.sort();
    tails.dedup();
    if let Some(first) = tails.first() {
        log::warn!(
            "{} of {} files end with bytes after their pixel data that are not whole DICOM elements (first: {}); they were left out",
            tails.len(),
            slices.iter().map(|s| &s.path).collect::<std::collections::HashSet<_>>().len(),
            first.display()
        );
    }
}

fn decode_with(
    slices: &[&SliceHeader],
    done: &(dyn Fn(usize) + Sync),
    tails: &Tails,
) -> Result<Samples, ReadError> {
    let integral = slices.iter().all(|s| Layout::of(s).integral().is_some());
    if integral {
        if let Some(samples) = decode_as::<i16>(slices, done, tails)? {
            return Ok(Samples::I16(samples));
        }
        tails.lock().unwrap_or_else(|e| e.into_inner()).clear(); // decoded again as f32
    }
    let samples = decode_as::<f32>(slices, done, tails)?.expect("every value fits f32");
    Ok(Samples::F32(samples))
}

/// `None` when some value does not fit `T`.
fn decode_as<T: Target>(
    slices: &[&SliceHeader],
    done: &(dyn Fn(usize) + Sync),
    tails: &Tails,
) -> Result<Option<Vec<T>>, ReadError> {
    let total = slices[0].rows as usize * slices[0].columns as usize * slices.len();
    crate::io::samples::sample_bytes(&slices[0].path, &[total], std::mem::size_of::<T>())?;
    let (mut out, results) = decode_unfilled::<T>(slices, done, tails)?;
    if !results.iter().all(|r| r.fits) {
        return Ok(None);
    }
    let per_slice = slices[0].rows as usize * slices[0].columns as usize;
    fill_padding(&mut out, per_slice, &results, floor(&results));
    Ok(Some(out))
}

/// Decodes `slices` into `T`, with what each slice's conversion found; padding samples
/// are left to be filled, and a slice whose values do not all fit is left part decoded.
/// The memory limit is the caller's to check (a window's share of it is, by its size).
fn decode_unfilled<T: Target>(
    slices: &[&SliceHeader],
    done: &(dyn Fn(usize) + Sync),
    tails: &Tails,
) -> Result<(Vec<T>, Vec<SliceResult>), ReadError> {
    let per_slice = slices[0].rows as usize * slices[0].columns as usize;
    prove::pixels_fit(slices)?;
    let total = per_slice * slices.len();
    // Zeroed pages from the system: the workers fault them in as they fill their slices.
    let mut out: Vec<T> =
        bytemuck::allocation::try_zeroed_vec(total).map_err(|()| ReadError::OutOfMemory {
            path: slices[0].path.clone(),
            bytes: (total * std::mem::size_of::<T>()) as u64,
        })?;
    let mut jobs: Vec<FileJob<T>> = Vec::new();
    let mut by_path: std::collections::HashMap<&Path, usize> = Default::default();
    for (s, chunk) in slices.iter().zip(out.chunks_mut(per_slice)) {
        let job = *by_path.entry(s.path.as_path()).or_insert_with(|| {
            jobs.push(FileJob {
                path: &s.path,
                transfer_syntax: &s.transfer_syntax,
                frames: Vec::new(),
                tails,
            });
            jobs.len() - 1
        });
        jobs[job].frames.push((s.frame, Layout::of(s), chunk));
    }
    let counter = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Vec<SliceResult>, ReadError>> = jobs
        .into_par_iter()
        .map(|job| {
            let r = decode_file(job);
            if let Ok(r) = &r {
                done(counter.fetch_add(r.len(), std::sync::atomic::Ordering::Relaxed) + r.len());
            }
            r
        })
        .collect();
    // The first failing file in slice order, whichever worker failed first: the same
    // message on every run.
    let results: Vec<Vec<SliceResult>> = results.into_iter().collect::<Result<_, _>>()?;
    let results: Vec<SliceResult> = results.into_iter().flatten().collect();
    Ok((out, results))
}

/// The smallest non-padding value of the slices `results` are of (0 when there is none):
/// what padding samples become.
fn floor(results: &[SliceResult]) -> f64 {
    floor_or(results, 0.0)
}

/// The smallest non-padding value of the slices `results` are of, `none` when there is none.
fn floor_or(results: &[SliceResult], none: f64) -> f64 {
    let floor = results.iter().filter_map(|r| r.min).fold(f64::INFINITY, f64::min);
    if floor.is_finite() {
        floor
    } else {
        none
    }
}

/// What decoding a series whole decides for all of its slices, known before a window of
/// them is decoded: the sample type (i16 when every rescaled value is an integer that
/// fits, else f32) and the value padding samples become (the smallest non-padding value
/// of the series), when a slice declares padding.
#[derive(Clone, Copy, Debug)]
pub(super) struct Plan {
    pub sample_type: SampleType,
    floor: Option<f64>,
}

/// The plan for `slices`: from their layouts alone when those prove every value fits i16
/// (or cannot be integers) and no slice declares padding; else from a pass that decodes
/// every slice, `chunk` at a time, and keeps nothing but the type and the floor (the
/// samples of a window cannot be decided without the whole series). `done` counts the
/// slices of the pass. The layouts and file lengths are checked first, as `decode` does.
pub(super) fn plan(
    slices: &[&SliceHeader],
    chunk: usize,
    done: &(dyn Fn(usize) + Sync),
) -> Result<Plan, ReadError> {
    slices.iter().try_for_each(|s| prove::layout(s))?;
    prove::pixels_fit(slices)?;
    let layouts: Vec<Layout> = slices.iter().map(|s| Layout::of(s)).collect();
    let integral = layouts.iter().all(|l| l.integral().is_some());
    let padded = layouts.iter().any(|l| l.padding.is_some());
    let proven = layouts.iter().all(|l| {
        let (Some((slope, intercept)), (lo, hi)) = (l.integral(), l.stored_range()) else { return false };
        let ends = [lo, hi].map(|v| v.checked_mul(slope).and_then(|v| v.checked_add(intercept)));
        ends.iter().all(|v| v.is_some_and(|v| i16::try_from(v).is_ok()))
    });
    let (i16_plan, f32_plan) = (SampleType::I16, SampleType::F32);
    if !padded && (proven || !integral) {
        let sample_type = if proven { i16_plan } else { f32_plan };
        return Ok(Plan { sample_type, floor: None });
    }
    // A pass as i16 while every value fits; then, for the floor, one as f32.
    let pass = |as_i16: bool| -> Result<Option<f64>, ReadError> {
        let mut floor = f64::INFINITY;
        for (k, part) in slices.chunks(chunk.max(1)).enumerate() {
            let decoded = k * chunk.max(1);
            let counted = |n| done(decoded + n);
            let tails = Tails::default();
            let results = match as_i16 {
                true => decode_unfilled::<i16>(part, &counted, &tails)?.1,
                false => decode_unfilled::<f32>(part, &counted, &tails)?.1,
            };
            if !results.iter().all(|r| r.fits) {
                return Ok(None);
            }
            floor = floor.min(floor_or(&results, f64::INFINITY));
        }
        Ok(Some(if floor.is_finite() { floor } else { 0.0 }))
    };
    if integral {
        if let Some(floor) = pass(true)? {
            return Ok(Plan { sample_type: i16_plan, floor: padded.then_some(floor) });
        }
    }
    if !padded {
        return Ok(Plan { sample_type: f32_plan, floor: None });
    }
    let floor = pass(false)?.expect("every value fits f32");
    Ok(Plan { sample_type: f32_plan, floor: Some(floor) })
}

/// Decodes a window of `slices` as the series decoded whole holds them, by `plan`.
///
/// # Errors
/// As `decode`; `DicomMismatch` when a value no longer fits the planned type (a file
/// changed since the plan was made).
pub(super) fn decode_window(
    slices: &[&SliceHeader],
    plan: &Plan,
    tails: &Tails,
) -> Result<Samples, ReadError> {
    fn window<T: Target>(slices: &[&SliceHeader], plan: &Plan, tails: &Tails) -> Result<Vec<T>, ReadError> {
        let (mut out, results) = decode_unfilled::<T>(slices, &|_| {}, tails)?;
        if let Some(k) = results.iter().position(|r| !r.fits) {
            let detail = "its pixels changed while the series was read: a value no longer fits".to_string();
            return Err(ReadError::DicomMismatch { path: slices[k].path.clone(), detail });
        }
        let per_slice = slices[0].rows as usize * slices[0].columns as usize;
        fill_padding(&mut out, per_slice, &results, plan.floor.unwrap_or(0.0));
        Ok(out)
    }
    Ok(match plan.sample_type {
        SampleType::I16 => Samples::I16(window(slices, plan, tails)?),
        _ => Samples::F32(window(slices, plan, tails)?),
    })
}

/// Sets padding samples to `floor`, the smallest non-padding value of the whole volume.
fn fill_padding<T: Target>(out: &mut [T], per_slice: usize, results: &[SliceResult], floor: f64) {
    if results.iter().all(|r| r.padding.is_none()) {
        return;
    }
    let floor = T::from_f64(floor);
    out.par_chunks_mut(per_slice).zip(results).for_each(|(slice, r)| {
        if let Some(bits) = &r.padding {
            for (i, v) in slice.iter_mut().enumerate() {
                if bits[i / 64] >> (i % 64) & 1 == 1 {
                    *v = floor;
                }
            }
        }
    });
}

/// Results come back in the order of `job.frames`.
fn decode_file<T: Target>(job: FileJob<'_, T>) -> Result<Vec<SliceResult>, ReadError> {
    let path = job.path;
    if HTJ2K.contains(&job.transfer_syntax) && job.frames.iter().any(|(_, layout, _)| layout.signed) {
        // Measured: OpenJPEG's Rust port (openjp2 0.6) returns 32767 for every negative
        // sample of a signed 16-bit HTJ2K codestream that OpenJPH round-trips exactly.
        return Err(ReadError::DicomMismatch {
            path: path.to_path_buf(),
            detail: format!(
                "signed samples in {} are not decoded correctly by mcube's JPEG 2000 decoder; convert the series to uncompressed or JPEG 2000 (for example with gdcmconv --raw)", // layering: gdcmconv's flag, not ours
                transfer_syntax_name(job.transfer_syntax)
            ),
        });
    }
    let opened = super::open::open(path, false).map_err(|e| match e {
        OpenError::Io(source) => ReadError::ReadFile { path: path.to_path_buf(), source },
        OpenError::Damaged(detail) => ReadError::DicomMismatch { path: path.to_path_buf(), detail },
        OpenError::Parse(source) => ReadError::DicomOpen { path: path.to_path_buf(), source },
    })?;
    if opened.damaged_tail {
        job.tails.lock().unwrap_or_else(|e| e.into_inner()).push(path.to_path_buf());
    }
    let obj = opened.obj;
    let decode_error = |source| ReadError::DicomDecode {
        path: path.to_path_buf(),
        transfer_syntax: transfer_syntax_name(job.transfer_syntax),
        source: Box::new(source),
    };
    job.frames
        .into_par_iter()
        .map(|(frame, layout, out)| {
            prove::frame(&obj, job.transfer_syntax, frame)
                .map_err(|detail| ReadError::DicomMismatch { path: path.to_path_buf(), detail })?;
            match obj.decode_pixel_data_frame(frame) {
                Ok(decoded) => {
                    let bytes = decoded.frame_data(0).map_err(decode_error)?;
                    check_decoded(path, &decoded, &layout, out.len(), bytes.len())?;
                    let layout = Layout { bits_allocated: decoded.bits_allocated(), ..layout };
                    Ok(convert(bytes, &layout, out))
                }
                Err(e) => {
                    let retry = JPEG_LS
                        .contains(&job.transfer_syntax)
                        .then(|| jpeg_ls_without_stray_zeros(&obj, frame));
                    let Some(Some(bytes)) = retry else { return Err(decode_error(e)) };
                    let width = (layout.bits_allocated as usize).div_ceil(8);
                    if bytes.len() != out.len() * width {
                        return Err(decode_error(e));
                    }
                    Ok(convert(&bytes, &layout, out))
                }
            }
        })
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}

const JPEG_EXTENDED: &str = "1.2.840.10008.1.2.4.51";

const JPEG_LS: [&str; 2] = ["1.2.840.10008.1.2.4.80", "1.2.840.10008.1.2.4.81"];

/// Decodes a JPEG-LS frame after removing zero bytes between the entropy-coded data and
/// the EOI marker, which some encoders wrote (the WG04 MR1 sample) and CharLS 2.4 rejects
/// (charls issue 437); `None` when that does not help.
fn jpeg_ls_without_stray_zeros(obj: &dicom_object::DefaultDicomObject, frame: u32) -> Option<Vec<u8>> {
    use dicom_encoding::adapters::PixelDataObject;
    let mut data = obj.frame_pixel_data(frame)?.into_owned();
    while data.len() > 2 && data.ends_with(&[0]) {
        data.pop(); // fragment padding to an even length
    }
    if !data.ends_with(&[0xFF, 0xD9]) {
        return None;
    }
    let eoi = data.len() - 2;
    let mut start = eoi;
    while start > 0 && data[start - 1] == 0 {
        start -= 1;
    }
    if start == eoi {
        return None;
    }
    data.drain(start..eoi);
    charls::CharLS::default().decode(&data).ok()
}

fn check_decoded(
    path: &Path,
    decoded: &dicom_pixeldata::DecodedPixelData<'_>,
    layout: &Layout,
    samples: usize,
    bytes: usize,
) -> Result<(), ReadError> {
    let width = (decoded.bits_allocated() as usize).div_ceil(8);
    let mismatch = |detail: String| Err(ReadError::DicomMismatch { path: path.to_path_buf(), detail });
    if decoded.samples_per_pixel() != 1 {
        return mismatch(format!(
            "{} samples per pixel, expected 1 (grayscale)",
            decoded.samples_per_pixel()
        ));
    }
    if !matches!(width, 1 | 2 | 4) || layout.bits_stored > decoded.bits_allocated() {
        return mismatch(format!(
            "BitsAllocated {} with BitsStored {}; mcube reads 8, 16 and 32-bit samples",
            decoded.bits_allocated(),
            layout.bits_stored
        ));
    }
    if decoded.rows() as usize * decoded.columns() as usize != samples || bytes < samples * width {
        return mismatch(format!(
            "the pixel data holds {} bytes for {}x{} samples; expected {} samples of {} bytes",
            bytes,
            decoded.columns(),
            decoded.rows(),
            samples,
            width
        ));
    }
    Ok(())
}

/// "JPEG 2000 Image Compression (1.2.840.10008.1.2.4.91)", or the UID alone when unknown.
pub fn transfer_syntax_name(uid: &str) -> String {
    use dicom_encoding::TransferSyntaxIndex;
    match dicom_transfer_syntax_registry::TransferSyntaxRegistry.get(uid) {
        Some(ts) => format!("{} ({uid})", ts.name()),
        None => format!("unknown transfer syntax {uid}"),
    }
}

/// Why the pixels of slice `s` cannot be decoded, when its header already tells.
pub fn decode_problem(s: &SliceHeader) -> Option<&'static str> {
    if !can_decode(&s.transfer_syntax) {
        Some("no decoder for this transfer syntax")
    } else if JPEG_EXTENDED == s.transfer_syntax && s.bits_stored > 8 {
        Some("12-bit JPEG extended is not supported by the JPEG decoder")
    } else if HTJ2K.contains(&s.transfer_syntax.as_str()) && s.signed {
        Some("signed samples in HTJ2K are not decoded correctly by the JPEG 2000 decoder")
    } else {
        None
    }
}

/// Compares the decoded values of two slices (duplicate positions).
pub fn same_pixels(a: &SliceHeader, b: &SliceHeader) -> Result<bool, ReadError> {
    // The series' own decoding warns about damaged tails, once.
    let sa = decode_with(&[a], &|_| {}, &Tails::default())?;
    let sb = decode_with(&[b], &|_| {}, &Tails::default())?;
    Ok(sa == sb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plain_path_converts_as_each_sample_does() {
        let mut x = 0x9E37_79B9u32;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        };
        let bytes: Vec<u8> = (0..3000).flat_map(|_| (next() as u16).to_ne_bytes()).collect();
        let (mut plain_fits, mut misfits) = (0, 0);
        for case in 0..640usize {
            let layout = Layout {
                bits_allocated: 16,
                bits_stored: 1 + (case % 16) as u16,
                signed: case / 16 % 2 == 1,
                monochrome1: case / 32 % 2 == 1,
                slope: [1.0, 2.0, -3.0, 8192.0, -1.0][case / 64 % 5],
                intercept: [-1024.0, 0.0, 37.0, -(1 << 29) as f64][case / 320 % 2 + case % 2 * 2],
                padding: None,
            };
            let integral = layout.integral();
            let mut fast = vec![0i16; 3000];
            let mut each = vec![0i16; 3000];
            let a = i16::convert_plain(&bytes, &layout, integral, &mut fast).expect("a plain layout");
            let b = convert_each(&bytes, &layout, layout.stored_range(), integral, &mut each);
            assert_eq!(a.fits, b.fits, "{layout:?}");
            if a.fits {
                plain_fits += 1;
                assert!(fast == each, "{layout:?}");
                assert_eq!(a.min, b.min, "{layout:?}");
            } else {
                misfits += 1;
            }
        }
        // Both outcomes were seen.
        assert!(plain_fits > 100 && misfits > 100, "{plain_fits} {misfits}");
        // Padding, 8-bit samples and large rescales take the sample-by-sample path.
        let padded = Layout {
            bits_allocated: 16,
            bits_stored: 12,
            signed: false,
            monochrome1: false,
            slope: 1.0,
            intercept: 0.0,
            padding: Some((0, None)),
        };
        let mut out = vec![0i16; 10];
        assert!(i16::convert_plain(&bytes, &padded, padded.integral(), &mut out).is_none());
        let eight = Layout { bits_allocated: 8, bits_stored: 8, padding: None, ..padded };
        assert!(i16::convert_plain(&bytes, &eight, eight.integral(), &mut out).is_none());
        let steep = Layout { slope: 16384.0, padding: None, ..padded };
        assert!(i16::convert_plain(&bytes, &steep, steep.integral(), &mut out).is_none());
    }
}
