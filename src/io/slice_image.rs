//! PNG and TIFF slices: one grayscale image per slice file, or one multi-page TIFF file
//! per volume, decoded to samples in their stored type (8 or 16 bit; TIFF also signed and
//! 32-bit integers and floats).
//!
//! Decoding goes through the `png` and `tiff` crates, not `image`: `image` refuses signed
//! 16-bit TIFF and has no API for the pages of a multi-page TIFF (docs/formats.md). Colour,
//! palette, alpha, 1- to 4-bit and white-is-zero images are refused with a message, never
//! converted: a converted value would not be the value that was measured.
//! An ImageJ hyperstack (channels or time points between the slices) is refused too.
//!
//! Spacing: the caller's when given (`StackOptions::spacing_mm`). Otherwise TIFF says it: the pixel size from
//! XResolution/YResolution in the ResolutionUnit (inch or centimetre), or in the `unit=` of
//! an ImageJ description, whose `spacing=` gives the slice distance. Without a slice
//! distance the caller must give the spacing. The source is reported.

use super::slices::{fill_slices, SliceFiles, StackInfo};
use super::{open, ReadError};
use crate::volume::{Geometry, Rescale, Samples, Volume};
use std::io::{BufReader, Read, Seek};
use std::path::Path;
use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

/// A decoded slice.
struct Slice {
    width: usize,
    height: usize,
    samples: Samples,
}

/// The image formats a slice can be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum ImageKind {
    Png,
    Tiff,
}

/// Recognises PNG or TIFF (classic or BigTIFF) from a file's first bytes.
pub(super) fn image_kind(head: &[u8]) -> Option<ImageKind> {
    if head.starts_with(b"\x89PNG\r\n\x1a\n") {
        return Some(ImageKind::Png);
    }
    let tiff = [b"II*\0", b"MM\0*", b"II+\0", b"MM\0+"];
    tiff.iter().any(|m| head.starts_with(*m)).then_some(ImageKind::Tiff)
}

pub(super) fn kind_of_file(path: &Path) -> Result<ImageKind, ReadError> {
    image_kind(&super::file_head(path, 8)?).ok_or_else(|| ReadError::UnsupportedImage {
        path: path.to_path_buf(),
        found: "not a PNG or TIFF file (by its first bytes)".into(),
    })
}

fn unsupported(path: &Path, found: String) -> ReadError {
    ReadError::UnsupportedImage { path: path.to_path_buf(), found }
}

/// The most deflate can expand its input (a run of one byte value, 258 bytes per 2 bits).
const DEFLATE_MAX_RATIO: u64 = 1032;

fn decode_png(path: &Path) -> Result<Slice, ReadError> {
    let decode_error = |source| ReadError::PngDecode { path: path.to_path_buf(), source };
    let mut decoder = png::Decoder::new(BufReader::new(open(path)?));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(decode_error)?;
    let info = reader.info();
    let (width, height) = (info.width as usize, info.height as usize);
    let (color, depth) = (info.color_type, info.bit_depth);
    if color != png::ColorType::Grayscale {
        return Err(unsupported(path, format!("a {color:?} PNG; mcube reads grayscale slices")));
    }
    // Deflate expands at most 1032-fold, so a header that claims more pixels than its file
    // could hold is refused before the frame buffer is allocated.
    let file_len = std::fs::metadata(path)
        .map_err(|source| ReadError::ReadFile { path: path.to_path_buf(), source })?
        .len();
    let size = reader.output_buffer_size().unwrap_or(usize::MAX) as u64;
    if size > DEFLATE_MAX_RATIO * file_len + 4096 {
        let found = format!("a PNG whose header claims {width}x{height} pixels in {file_len} bytes");
        return Err(unsupported(path, found));
    }
    let mut buf = vec![0; size as usize];
    reader.next_frame(&mut buf).map_err(decode_error)?;
    let samples = match depth {
        png::BitDepth::Eight => Samples::U8(buf),
        // PNG stores 16-bit samples big-endian.
        png::BitDepth::Sixteen => {
            Samples::U16(buf.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect())
        }
        other => {
            return Err(unsupported(path, format!("a {other:?}-bit grayscale PNG; mcube reads 8 and 16 bit")))
        }
    };
    Ok(Slice { width, height, samples })
}

fn tiff_error(path: &Path, source: tiff::TiffError) -> ReadError {
    ReadError::TiffDecode { path: path.to_path_buf(), source }
}

fn open_tiff(path: &Path) -> Result<Decoder<BufReader<std::fs::File>>, ReadError> {
    Decoder::new(BufReader::new(open(path)?)).map_err(|e| tiff_error(path, e))
}

/// The page's layout in the words of its tags ("4 samples per pixel of 16 bits, RGB"),
/// not the decoder's colour-type guess.
fn tiff_layout<R: Read + Seek>(decoder: &mut Decoder<R>) -> String {
    let samples = decoder.find_tag_unsigned::<u16>(Tag::SamplesPerPixel).ok().flatten().unwrap_or(1);
    let bits = decoder.find_tag_unsigned_vec::<u16>(Tag::BitsPerSample).ok().flatten().unwrap_or_default();
    let bits = bits.first().map_or_else(|| "unknown bits".to_string(), |b| format!("{b} bits"));
    let photometric = match decoder.find_tag_unsigned::<u16>(Tag::PhotometricInterpretation).ok().flatten() {
        Some(0) => "white is zero".to_string(),
        Some(1) => "black is zero".to_string(),
        Some(2) => "RGB".to_string(),
        Some(3) => "palette colour".to_string(),
        Some(4) => "transparency mask".to_string(),
        Some(5) => "CMYK".to_string(),
        Some(6) => "YCbCr".to_string(),
        Some(8) => "CIE L*a*b*".to_string(),
        Some(other) => format!("photometric interpretation {other}"),
        None => "no photometric interpretation".to_string(),
    };
    let per_pixel =
        if samples == 1 { "1 sample per pixel".to_string() } else { format!("{samples} samples per pixel") };
    format!("{per_pixel} of {bits}, {photometric}")
}

/// Decodes the decoder's current page.
fn decode_tiff_page<R: Read + Seek>(
    decoder: &mut Decoder<R>,
    path: &Path,
    page: usize,
) -> Result<Slice, ReadError> {
    let err = |e| tiff_error(path, e);
    let (width, height) = decoder.dimensions().map_err(err)?;
    let color = decoder.colortype().map_err(err)?;
    let at = if page > 0 { format!(" (page {})", page + 1) } else { String::new() };
    if !matches!(color, tiff::ColorType::Gray(8 | 16 | 32 | 64)) {
        let layout = tiff_layout(decoder);
        return Err(unsupported(
            path,
            format!("a TIFF of {layout}{at}; mcube reads 8- to 64-bit grayscale slices"),
        ));
    }
    if decoder.find_tag_unsigned::<u16>(Tag::PhotometricInterpretation).map_err(err)? == Some(0) {
        return Err(unsupported(path, format!("a white-is-zero TIFF{at}; save it as black-is-zero")));
    }
    let samples = match decoder.read_image().map_err(err)? {
        DecodingResult::U8(v) => Samples::U8(v),
        DecodingResult::I8(v) => Samples::I8(v),
        DecodingResult::U16(v) => Samples::U16(v),
        DecodingResult::I16(v) => Samples::I16(v),
        DecodingResult::U32(v) => Samples::U32(v),
        DecodingResult::I32(v) => Samples::I32(v),
        DecodingResult::F32(v) => Samples::F32(v),
        DecodingResult::F64(v) => Samples::F64(v),
        other => {
            let name = match other {
                DecodingResult::U64(_) => "u64",
                DecodingResult::I64(_) => "i64",
                _ => "f16",
            };
            return Err(ReadError::UnsupportedSampleType {
                path: path.to_path_buf(),
                found: format!("{name} (TIFF{at})"),
            });
        }
    };
    Ok(Slice { width: width as usize, height: height as usize, samples })
}

/// Decodes one slice file; a TIFF must have a single page.
fn decode_slice(path: &Path, kind: ImageKind) -> Result<Slice, ReadError> {
    match kind {
        ImageKind::Png => decode_png(path),
        ImageKind::Tiff => {
            let mut decoder = open_tiff(path)?;
            if decoder.more_images() {
                return Err(unsupported(
                    path,
                    "a multi-page TIFF inside a folder of slices; give the file itself to read its pages as one volume"
                        .into(),
                ));
            }
            decode_tiff_page(&mut decoder, path, 0)
        }
    }
}

/// What the TIFF tags say about spacing: the pixel size (mm) and, from an ImageJ
/// description, the slice distance (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
struct TaggedSpacing {
    pixel_mm: [f64; 2],
    slice_mm: Option<f64>,
    imagej: bool,
}

/// Millimetres per unit, for the units ImageJ and TIFF write.
fn unit_mm(unit: &str) -> Option<f64> {
    match unit.trim() {
        "mm" | "millimeter" | "millimetre" => Some(1.0),
        "cm" | "centimeter" | "centimetre" => Some(10.0),
        "inch" | "in" => Some(25.4),
        "um" | "micron" | "\u{b5}m" | "\u{3bc}m" | "\\u00B5m" => Some(1e-3),
        "nm" => Some(1e-6),
        "m" | "meter" | "metre" => Some(1e3),
        _ => None,
    }
}

fn rational(value: tiff::decoder::ifd::Value) -> Option<f64> {
    use tiff::decoder::ifd::Value;
    let v = match value {
        Value::Rational(n, d) => n as f64 / d as f64,
        Value::Float(f) => f as f64,
        Value::Double(f) => f,
        Value::Unsigned(u) => u as f64,
        _ => return None,
    };
    (v.is_finite() && v > 0.0).then_some(v)
}

/// The ImageJ description of the current page (it starts with `ImageJ=`), if any.
fn imagej_description<R: Read + Seek>(decoder: &mut Decoder<R>) -> Option<String> {
    decoder
        .find_tag(Tag::ImageDescription)
        .ok()
        .flatten()
        .and_then(|v| v.into_string().ok())
        .filter(|d| d.starts_with("ImageJ="))
}

/// An ImageJ hyperstack holds channels or time points between its slices: refused, since its
/// pages are not one volume.
fn check_hyperstack<R: Read + Seek>(decoder: &mut Decoder<R>, path: &Path) -> Result<(), ReadError> {
    let Some(d) = imagej_description(decoder) else { return Ok(()) };
    let count = |key: &str| {
        d.lines().find_map(|l| l.strip_prefix(key)).and_then(|v| v.trim().parse::<u64>().ok()).unwrap_or(1)
    };
    let (channels, frames) = (count("channels="), count("frames="));
    if channels > 1 || frames > 1 {
        return Err(unsupported(
            path,
            format!(
                "an ImageJ hyperstack with {channels} channels and {frames} time points; save one channel at one time point as a stack"
            ),
        ));
    }
    Ok(())
}

fn tagged_spacing<R: Read + Seek>(decoder: &mut Decoder<R>) -> Option<TaggedSpacing> {
    let x = decoder.find_tag(Tag::XResolution).ok().flatten().and_then(rational)?;
    let y = decoder.find_tag(Tag::YResolution).ok().flatten().and_then(rational).unwrap_or(x);
    if let Some(d) = imagej_description(decoder) {
        let field = |key: &str| d.lines().find_map(|l| l.strip_prefix(key)).map(str::trim);
        let mm = field("unit=").and_then(unit_mm)?;
        let slice_mm =
            field("spacing=").and_then(|s| s.parse::<f64>().ok()).filter(|s| s.is_finite() && *s > 0.0);
        return Some(TaggedSpacing {
            pixel_mm: [mm / x, mm / y],
            slice_mm: slice_mm.map(|s| s * mm),
            imagej: true,
        });
    }
    // TIFF's default unit is the inch; 1 means "no absolute unit".
    let mm = match decoder.find_tag_unsigned::<u16>(Tag::ResolutionUnit).ok().flatten().unwrap_or(2) {
        2 => 25.4,
        3 => 10.0,
        _ => return None,
    };
    Some(TaggedSpacing { pixel_mm: [mm / x, mm / y], slice_mm: None, imagej: false })
}

/// The spacing to use and a description of where it came from.
fn choose_spacing(
    path: &Path,
    given: Option<[f64; 3]>,
    tagged: Option<TaggedSpacing>,
) -> Result<([f64; 3], String), ReadError> {
    let describe = |t: &TaggedSpacing| {
        let source = if t.imagej { "the ImageJ description" } else { "XResolution/YResolution" };
        format!("pixel {:.6} x {:.6} mm from {source}", t.pixel_mm[0], t.pixel_mm[1])
    };
    if let Some(s) = given {
        if let Some(t) = tagged.filter(|t| (t.pixel_mm[0] - s[0]).abs() > 1e-6 * s[0]) {
            log::info!("{}: using the given spacing; the file's tags say {}", path.display(), describe(&t));
        }
        return Ok((s, "given".into()));
    }
    let Some(t) = tagged else {
        return Err(ReadError::MissingSpacing {
            path: path.to_path_buf(),
            reason: "its slices carry no resolution",
        });
    };
    let Some(z) = t.slice_mm else {
        return Err(ReadError::MissingSpacing {
            path: path.to_path_buf(),
            reason: "its TIFF tags give the pixel size but not the distance between slices",
        });
    };
    // 72 and 96 dots per inch are what many programs write when they know nothing.
    let dpi = 25.4 / t.pixel_mm[0];
    if !t.imagej && ((dpi - 72.0).abs() < 1e-6 || (dpi - 96.0).abs() < 1e-6) {
        log::warn!(
            "{}: the TIFF resolution is {dpi} dpi, a common default; check the pixel size",
            path.display()
        );
    }
    let spacing = [t.pixel_mm[0], t.pixel_mm[1], z];
    let source = format!("{}, slice distance {z:.6} mm from the ImageJ description", describe(&t));
    log::info!("{}: spacing {:?} mm ({source})", path.display(), spacing);
    Ok((spacing, source))
}

fn size_mismatch(path: &Path, slice: &Slice, first: &Slice, first_path: &Path) -> ReadError {
    ReadError::SliceSize {
        path: path.to_path_buf(),
        found: format!("{}x{} pixels of {}", slice.width, slice.height, slice.samples.sample_type().name()),
        expected: format!(
            "{}x{} pixels of {} like the first slice, {}",
            first.width,
            first.height,
            first.samples.sample_type().name(),
            first_path.display()
        ),
    }
}

fn build(input: &Path, dims: [usize; 3], samples: Samples, spacing: [f64; 3]) -> Result<Volume, ReadError> {
    Volume::new(dims, samples, Geometry::scaled(spacing), Rescale::IDENTITY)
        .map_err(|source| ReadError::InvalidVolume { path: input.to_path_buf(), source })
}

/// A folder of PNG or TIFF slices checked as far as its first slice, to be read in any
/// range of slices (`ImageSlices::read`).
pub(super) struct ImageSlices {
    files: Vec<std::path::PathBuf>,
    kind: ImageKind,
    /// The first slice: every other must have its size and sample type.
    first: Slice,
}

/// What `open_image_stack` found: the slices, the volume's dimensions and spacing, and
/// what the stack is.
pub(super) type OpenedStack = (ImageSlices, [usize; 3], [f64; 3], StackInfo);

/// Opens a folder (or pattern) of PNG or TIFF slices: the first slice decoded, the
/// spacing chosen, the layout checked, the memory limit too when it is to be read `whole`.
pub(super) fn open_image_stack(
    input: &Path,
    slices: SliceFiles,
    spacing: Option<[f64; 3]>,
    whole: bool,
) -> Result<OpenedStack, ReadError> {
    let files = &slices.files;
    let kind = kind_of_file(&files[0])?;
    let first = decode_slice(&files[0], kind)?;
    let tagged = match kind {
        ImageKind::Tiff => tagged_spacing(&mut open_tiff(&files[0])?),
        ImageKind::Png => None,
    };
    let (spacing, spacing_source) = choose_spacing(&files[0], spacing, tagged)?;
    let dims = [first.width, first.height, files.len()];
    Volume::check_layout(dims, &Geometry::scaled(spacing))
        .map_err(|source| ReadError::InvalidVolume { path: input.to_path_buf(), source })?;
    if whole {
        super::samples::sample_bytes(input, &dims, first.samples.width())?;
    }
    let info = StackInfo {
        kind: if kind == ImageKind::Png { "PNG" } else { "TIFF" },
        pattern: slices.pattern,
        slices: files.len(),
        skipped: slices.skipped,
        spacing_source,
    };
    Ok((ImageSlices { files: slices.files, kind, first }, dims, spacing, info))
}

impl ImageSlices {
    /// The sample type of every slice.
    pub(super) fn sample_type(&self) -> crate::volume::SampleType {
        self.first.samples.sample_type()
    }

    /// Slice `k`, refused unless it has the first slice's size and sample type.
    fn decode(&self, k: usize) -> Result<Samples, ReadError> {
        // Every slice shares the first one's extension (its name pattern), so its kind too.
        let slice = decode_slice(&self.files[k], self.kind)?;
        let first = &self.first;
        if slice.width != first.width
            || slice.height != first.height
            || slice.samples.sample_type().name() != first.samples.sample_type().name()
        {
            return Err(size_mismatch(&self.files[k], &slice, first, &self.files[0]));
        }
        Ok(slice.samples)
    }

    /// The samples of slices `planes`, decoded in parallel.
    pub(super) fn read(&self, planes: std::ops::Range<usize>) -> Result<Samples, ReadError> {
        let start = planes.start;
        let first = if start == 0 { self.first.samples.clone() } else { self.decode(start)? };
        fill_slices(first, &self.files[planes], &|k| self.decode(start + k))
    }
}

/// Reads a folder (or pattern) of PNG or TIFF slices, chosen by `select_slices`.
pub(super) fn read_image_stack(
    input: &Path,
    slices: SliceFiles,
    spacing: Option<[f64; 3]>,
) -> Result<(Volume, StackInfo), ReadError> {
    let (slices, dims, spacing, info) = open_image_stack(input, slices, spacing, true)?;
    let samples = slices.read(0..dims[2])?;
    let volume = build(input, dims, samples, spacing)?;
    Ok((volume, info))
}

/// The pages of a multi-page TIFF file, decoded in order, each checked against the first.
pub(super) struct TiffPages {
    path: std::path::PathBuf,
    decoder: Decoder<BufReader<std::fs::File>>,
    /// The first page, until it is taken.
    first: Option<Samples>,
    /// Its size and sample type: every page must have them.
    layout: Slice,
    /// Pages taken so far.
    taken: usize,
}

/// What `open_multipage_tiff` found: the pages, the volume's dimensions and spacing, and
/// what the stack is.
pub(super) type OpenedPages = (TiffPages, [usize; 3], [f64; 3], StackInfo);

/// Opens one multi-page TIFF file as a volume, one page per slice: the first page decoded,
/// the spacing chosen, and the pages counted (by walking the chain of image directories,
/// without decoding them).
pub(super) fn open_multipage_tiff(input: &Path, spacing: Option<[f64; 3]>) -> Result<OpenedPages, ReadError> {
    if kind_of_file(input)? == ImageKind::Png {
        return Err(ReadError::SingleImage { path: input.to_path_buf(), what: "PNG image" });
    }
    let mut decoder = open_tiff(input)?;
    check_hyperstack(&mut decoder, input)?;
    let tagged = tagged_spacing(&mut decoder);
    let first = decode_tiff_page(&mut decoder, input, 0)?;
    if !decoder.more_images() {
        return Err(ReadError::SingleImage { path: input.to_path_buf(), what: "single-page TIFF" });
    }
    let (spacing, spacing_source) = choose_spacing(input, spacing, tagged)?;
    let mut counter = open_tiff(input)?;
    let mut pages = 1;
    while counter.more_images() {
        counter.next_image().map_err(|e| tiff_error(input, e))?;
        pages += 1;
    }
    let dims = [first.width, first.height, pages];
    Volume::check_layout(dims, &Geometry::scaled(spacing))
        .map_err(|source| ReadError::InvalidVolume { path: input.to_path_buf(), source })?;
    let info = StackInfo {
        kind: "multi-page TIFF",
        pattern: String::new(),
        slices: pages,
        skipped: Vec::new(),
        spacing_source,
    };
    let layout = Slice {
        width: first.width,
        height: first.height,
        samples: Samples::empty(first.samples.sample_type()),
    };
    let pages =
        TiffPages { path: input.to_path_buf(), decoder, first: Some(first.samples), layout, taken: 0 };
    Ok((pages, dims, spacing, info))
}

impl TiffPages {
    /// The sample type of every page.
    pub(super) fn sample_type(&self) -> crate::volume::SampleType {
        self.layout.samples.sample_type()
    }

    /// The next page's samples, refused unless it has the first page's size and sample
    /// type.
    pub(super) fn next_page(&mut self) -> Result<Samples, ReadError> {
        let path = &self.path;
        let taken = self.taken;
        self.taken += 1;
        if let Some(first) = self.first.take() {
            return Ok(first);
        }
        // A page counted but gone (the file changed) is the decoder's error.
        self.decoder.next_image().map_err(|e| tiff_error(path, e))?;
        let page = decode_tiff_page(&mut self.decoder, path, taken)?;
        let first = &self.layout;
        if page.width != first.width
            || page.height != first.height
            || page.samples.sample_type().name() != first.samples.sample_type().name()
        {
            let mut e = size_mismatch(path, &page, first, path);
            if let ReadError::SliceSize { found, .. } = &mut e {
                *found = format!("page {}: {found}", taken + 1);
            }
            return Err(e);
        }
        Ok(page.samples)
    }
}

/// Reads one multi-page TIFF file as a volume, one page per slice.
pub(super) fn read_multipage_tiff(
    input: &Path,
    spacing: Option<[f64; 3]>,
) -> Result<(Volume, StackInfo), ReadError> {
    let (mut pages, dims, spacing, info) = open_multipage_tiff(input, spacing)?;
    super::samples::sample_bytes(input, &dims, pages.sample_type().width())?;
    let mut all = pages.next_page()?;
    for _ in 1..dims[2] {
        all.append(pages.next_page()?);
    }
    let volume = build(input, dims, all, spacing)?;
    Ok((volume, info))
}
