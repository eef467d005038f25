//! The header pass: what one DICOM file says about the image slices it holds.
//!
//! Reads a file up to (not including) its Pixel Data and turns the tags mcube needs into
//! one `SliceHeader` per slice: one for a classic single-frame image, one per frame for an
//! enhanced multi-frame image (geometry and rescale from the per-frame functional groups,
//! falling back to the shared ones, then to the top level). Files that are not image
//! volumes' slices get a `Skip` reason instead of an error. It does not decode pixels and
//! does not group slices; see `series.rs` and `pixels.rs`.
//!
//! Tags and their meaning: DICOM PS3.3 C.7.6.2 (Image Plane), C.7.6.3 (Image Pixel),
//! C.11.1 (Modality LUT), C.7.6.16 (Multi-frame Functional Groups).

use dicom_core::header::HasLength;
use dicom_dictionary_std::tags;
use dicom_object::mem::InMemElement;
use dicom_object::InMemDicomObject;
use std::path::{Path, PathBuf};

/// Why a file found in the folder is not used as a slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[non_exhaustive]
pub enum Skip {
    /// Not a DICOM file (no DICM marker and no file meta header).
    NotDicom,
    /// A DICOM file whose header could not be parsed (damaged or truncated).
    Unreadable,
    /// A DICOMDIR (media directory), not an image.
    Dicomdir,
    /// A structured report.
    StructuredReport,
    /// A presentation state.
    PresentationState,
    /// A secondary capture (screenshot-like image without patient geometry).
    SecondaryCapture,
    /// An object without pixel rows and columns (documents, raw data, waveforms).
    NoImage,
    /// A colour image (more than one sample per pixel, or a colour photometric interpretation).
    Colour,
    /// An image without ImagePositionPatient, ImageOrientationPatient or PixelSpacing.
    NoGeometry,
    /// A multi-frame image without per-frame positions.
    MultiFrameWithoutGeometry,
}

impl Skip {
    /// Human-readable reason, plural-neutral ("secondary capture").
    pub fn describe(self) -> &'static str {
        match self {
            Skip::NotDicom => "not DICOM",
            Skip::Unreadable => "damaged DICOM header",
            Skip::Dicomdir => "DICOMDIR",
            Skip::StructuredReport => "structured report",
            Skip::PresentationState => "presentation state",
            Skip::SecondaryCapture => "secondary capture",
            Skip::NoImage => "no image (document or raw data)",
            Skip::Colour => "colour image",
            Skip::NoGeometry => "no patient geometry",
            Skip::MultiFrameWithoutGeometry => "multi-frame image without per-frame geometry",
        }
    }
}

/// What mcube reads about one slice, before decoding it.
#[derive(Clone, Debug)]
pub struct SliceHeader {
    /// The file.
    pub path: PathBuf,
    /// The frame within the file (0 for single-frame images).
    pub frame: u32,
    /// Frames in the file.
    pub frame_count: u32,
    /// Transfer syntax UID.
    pub transfer_syntax: String,
    /// The file has no meta group (ACR-NEMA style): the syntax was inferred.
    pub syntax_inferred: bool,
    /// SOP Class UID.
    pub sop_class: String,
    /// Modality (CT, MR, ...), empty when absent.
    pub modality: String,
    /// SeriesInstanceUID, empty when absent.
    pub series_uid: String,
    /// SeriesNumber.
    pub series_number: Option<i64>,
    /// SeriesDescription.
    pub series_description: String,
    /// The study and patient the slice belongs to (for naming and grouping outputs).
    pub study: Study,
    /// ImageType values (ORIGINAL, PRIMARY, AXIAL, LOCALIZER, ...).
    pub image_type: Vec<String>,
    /// InstanceNumber (for messages only; never used to order slices).
    pub instance_number: Option<i64>,
    /// Rows (samples along y).
    pub rows: u32,
    /// Columns (samples along x).
    pub columns: u32,
    /// BitsAllocated.
    pub bits_allocated: u16,
    /// BitsStored.
    pub bits_stored: u16,
    /// PixelRepresentation is 1 (two's complement).
    pub signed: bool,
    /// PhotometricInterpretation is MONOCHROME1 (low values bright).
    pub monochrome1: bool,
    /// ImagePositionPatient, mm (LPS).
    pub position: [f64; 3],
    /// ImageOrientationPatient: row direction, then column direction.
    pub orientation: [[f64; 3]; 2],
    /// PixelSpacing: [between rows, between columns], mm.
    pub pixel_spacing: [f64; 2],
    /// RescaleSlope (1 when absent, 0 or not finite).
    pub slope: f64,
    /// The RescaleSlope found when it was 0 or not finite (and read as 1).
    pub slope_replaced: Option<f64>,
    /// HighBit, when present.
    pub high_bit: Option<u16>,
    /// RescaleIntercept (0 when absent).
    pub intercept: f64,
    /// PixelPaddingValue and PixelPaddingRangeLimit, as stored values.
    pub padding: Option<(i64, Option<i64>)>,
    /// What tells repeated acquisitions of one position apart, in the order tried.
    pub acquisition: AcquisitionKeys,
}

/// The study and patient attributes of a slice, as written (trimmed; empty when absent).
/// mcube reads them only to group series by study and to name outputs when asked.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Study {
    /// PatientID.
    pub patient_id: String,
    /// StudyInstanceUID.
    pub study_uid: String,
    /// StudyDate (YYYYMMDD).
    pub study_date: String,
    /// AccessionNumber.
    pub accession_number: String,
}

/// Attributes that distinguish repeated scans of the same positions within a series.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AcquisitionKeys {
    /// TemporalPositionIndex (enhanced) or TemporalPositionIdentifier.
    pub temporal_position: Option<i64>,
    /// AcquisitionNumber.
    pub acquisition_number: Option<i64>,
    /// EchoNumbers.
    pub echo_number: Option<i64>,
    /// TriggerTime, ms.
    pub trigger_time: Option<String>,
    /// StackID (enhanced).
    pub stack: Option<String>,
}

/// The result of reading one file's header.
#[derive(Debug)]
pub enum FileHeader {
    /// One slice per frame.
    Slices(Vec<SliceHeader>),
    /// Not used, and why.
    Skipped(Skip),
    /// A damaged header (`Skip::Unreadable`), and what is wrong with it.
    Unreadable(String),
}

const DICOMDIR_CLASS: &str = "1.2.840.10008.1.3.10";
const SECONDARY_CAPTURE_CLASS: &str = "1.2.840.10008.5.1.4.1.1.7";
const STRUCTURED_REPORT_CLASSES: &str = "1.2.840.10008.5.1.4.1.1.88.";
const PRESENTATION_STATE_CLASSES: &str = "1.2.840.10008.5.1.4.1.1.11.";

/// Whether the file's first bytes look like DICOM: a 128-byte preamble and "DICM", a
/// file meta group (0002,xxxx) at the very start (a file written without the preamble),
/// or an ACR-NEMA style data set: an element of group 0008 first, with a VR code after
/// its tag or a short implicit-VR length.
pub fn looks_like_dicom(head: &[u8]) -> bool {
    let acr_nema = head.len() >= 8 && head[0..2] == [8, 0] && {
        let vr = &head[4..6];
        let implicit_len = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
        (vr[0].is_ascii_uppercase() && vr[1].is_ascii_uppercase()) || implicit_len < 1024
    };
    (head.len() >= 132 && &head[128..132] == b"DICM")
        || (head.len() >= 4 && head[0..2] == [2, 0] && head[3] == 0)
        || acr_nema
}

/// Reads the header of `path` (stopping before Pixel Data).
pub fn read_file_header(path: &Path) -> FileHeader {
    let mut head = [0u8; 132];
    let n = match std::fs::File::open(path).and_then(|mut f| read_up_to(&mut f, &mut head)) {
        Ok(n) => n,
        Err(e) => return FileHeader::Unreadable(e.to_string()),
    };
    if !looks_like_dicom(&head[..n]) {
        return FileHeader::Skipped(Skip::NotDicom);
    }
    match super::open::open(path, true) {
        Ok(opened) => {
            let meta = opened.obj.meta();
            let ts = meta.transfer_syntax().trim_end_matches(['\0', ' ']).to_string();
            let class = meta.media_storage_sop_class_uid().trim_end_matches(['\0', ' ']).to_string();
            let mut header = headers_of(path, &opened.obj, ts, class);
            if let FileHeader::Slices(slices) = &mut header {
                slices.iter_mut().for_each(|s| s.syntax_inferred = opened.inferred);
            }
            header
        }
        Err(super::open::OpenError::Io(e)) => FileHeader::Unreadable(e.to_string()),
        Err(super::open::OpenError::Damaged(why)) => FileHeader::Unreadable(why),
        Err(super::open::OpenError::Parse(e)) => FileHeader::Unreadable(e.to_string()),
    }
}

fn read_up_to(f: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    use std::io::Read;
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

fn element(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<&InMemElement> {
    obj.get(tag).filter(|e| !e.header().is_empty())
}

fn text(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<String> {
    element(obj, tag).and_then(|e| e.to_str().ok()).map(|s| s.trim_matches(['\0', ' ']).to_string())
}

fn int(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<i64> {
    element(obj, tag).and_then(|e| e.to_int::<i64>().ok())
}

fn floats(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<Vec<f64>> {
    element(obj, tag).and_then(|e| e.to_multi_float64().ok()).filter(|v| v.iter().all(|x| x.is_finite()))
}

fn float(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<f64> {
    floats(obj, tag).and_then(|v| v.first().copied())
}

/// The first item of sequence `tag` in `obj`.
fn item(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<&InMemDicomObject> {
    element(obj, tag).and_then(|e| e.items()).and_then(|items| items.first())
}

/// Looks an attribute up in functional-group sequence `group` of the per-frame item, then
/// of the shared item (enhanced images), then at the top level of the object (classic).
fn grouped<'a, T>(
    groups: [Option<&'a InMemDicomObject>; 2],
    top: &'a InMemDicomObject,
    group: dicom_core::Tag,
    get: impl Fn(&'a InMemDicomObject) -> Option<T>,
) -> Option<T> {
    groups.into_iter().flatten().find_map(|g| item(g, group).and_then(&get)).or_else(|| get(top))
}

fn headers_of(
    path: &Path,
    obj: &InMemDicomObject,
    transfer_syntax: String,
    media_class: String,
) -> FileHeader {
    let sop_class = text(obj, tags::SOP_CLASS_UID).unwrap_or(media_class);
    if sop_class == DICOMDIR_CLASS || element(obj, tags::DIRECTORY_RECORD_SEQUENCE).is_some() {
        return FileHeader::Skipped(Skip::Dicomdir);
    }
    if sop_class.starts_with(STRUCTURED_REPORT_CLASSES) {
        return FileHeader::Skipped(Skip::StructuredReport);
    }
    if sop_class.starts_with(PRESENTATION_STATE_CLASSES) {
        return FileHeader::Skipped(Skip::PresentationState);
    }
    if sop_class == SECONDARY_CAPTURE_CLASS || sop_class.starts_with("1.2.840.10008.5.1.4.1.1.7.") {
        return FileHeader::Skipped(Skip::SecondaryCapture);
    }
    let (Some(rows), Some(columns)) = (int(obj, tags::ROWS), int(obj, tags::COLUMNS)) else {
        return FileHeader::Skipped(Skip::NoImage);
    };
    // Rows or Columns of 0 hold no pixels (and more than u16 allows is not DICOM).
    if !(1..=i64::from(u16::MAX)).contains(&rows) || !(1..=i64::from(u16::MAX)).contains(&columns) {
        return FileHeader::Skipped(Skip::NoImage);
    }
    let photometric = text(obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default();
    let samples_per_pixel = int(obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    if samples_per_pixel != 1 || !photometric.starts_with("MONOCHROME") {
        return FileHeader::Skipped(Skip::Colour);
    }
    let frame_count = int(obj, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1);
    let shared = item(obj, tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE);
    let per_frame = element(obj, tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE).and_then(|e| e.items());
    if frame_count > 1 && per_frame.is_none_or(|p| p.len() as i64 != frame_count) {
        return FileHeader::Skipped(Skip::MultiFrameWithoutGeometry);
    }
    let base = SliceBase {
        path,
        obj,
        transfer_syntax: &transfer_syntax,
        sop_class: &sop_class,
        rows: rows as u32,
        columns: columns as u32,
        frame_count: frame_count as u32,
        monochrome1: photometric == "MONOCHROME1",
    };
    let mut slices = Vec::with_capacity(frame_count as usize);
    for frame in 0..frame_count as usize {
        let frame_item = per_frame.map(|p| &p[frame]);
        match base.slice(frame as u32, [frame_item, shared]) {
            Some(s) => slices.push(s),
            None => return FileHeader::Skipped(Skip::NoGeometry),
        }
    }
    FileHeader::Slices(slices)
}

/// What every frame of one file shares.
struct SliceBase<'a> {
    path: &'a Path,
    obj: &'a InMemDicomObject,
    transfer_syntax: &'a str,
    sop_class: &'a str,
    rows: u32,
    columns: u32,
    frame_count: u32,
    monochrome1: bool,
}

impl SliceBase<'_> {
    /// The header of frame `frame`, looking attributes up in `groups` (the per-frame and
    /// shared functional-group items) before the top level, or `None` without a complete
    /// geometry.
    fn slice(&self, frame: u32, groups: [Option<&InMemDicomObject>; 2]) -> Option<SliceHeader> {
        let obj = self.obj;
        let position =
            grouped(groups, obj, tags::PLANE_POSITION_SEQUENCE, |s| floats(s, tags::IMAGE_POSITION_PATIENT))?;
        let orientation = grouped(groups, obj, tags::PLANE_ORIENTATION_SEQUENCE, |s| {
            floats(s, tags::IMAGE_ORIENTATION_PATIENT)
        })?;
        let spacing =
            grouped(groups, obj, tags::PIXEL_MEASURES_SEQUENCE, |s| floats(s, tags::PIXEL_SPACING))?;
        if position.len() < 3 || orientation.len() < 6 || spacing.len() < 2 {
            return None;
        }
        let rescale = tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE;
        // A slope of 0 would make every value the intercept, and one that is not a number
        // every value NaN: both are read as 1 (as dcm2niix does), and the series warns.
        let found = grouped(groups, obj, rescale, |s| {
            element(s, tags::RESCALE_SLOPE)
                .and_then(|e| e.to_multi_float64().ok())
                .and_then(|v| v.first().copied())
        });
        let slope_replaced = found.filter(|s| *s == 0.0 || !s.is_finite());
        let slope = found.filter(|_| slope_replaced.is_none()).unwrap_or(1.0);
        let intercept = grouped(groups, obj, rescale, |s| float(s, tags::RESCALE_INTERCEPT)).unwrap_or(0.0);
        let content = groups[0].and_then(|f| item(f, tags::FRAME_CONTENT_SEQUENCE));
        let padding =
            int(obj, tags::PIXEL_PADDING_VALUE).map(|v| (v, int(obj, tags::PIXEL_PADDING_RANGE_LIMIT)));
        Some(SliceHeader {
            path: self.path.to_path_buf(),
            frame,
            frame_count: self.frame_count,
            transfer_syntax: self.transfer_syntax.to_string(),
            syntax_inferred: false,
            sop_class: self.sop_class.to_string(),
            modality: text(obj, tags::MODALITY).unwrap_or_default(),
            series_uid: text(obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
            series_number: int(obj, tags::SERIES_NUMBER),
            series_description: text(obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
            study: Study {
                patient_id: text(obj, tags::PATIENT_ID).unwrap_or_default(),
                study_uid: text(obj, tags::STUDY_INSTANCE_UID).unwrap_or_default(),
                study_date: text(obj, tags::STUDY_DATE).unwrap_or_default(),
                accession_number: text(obj, tags::ACCESSION_NUMBER).unwrap_or_default(),
            },
            image_type: element(obj, tags::IMAGE_TYPE)
                .and_then(|e| e.to_multi_str().ok())
                .map(|v| v.iter().map(|s| s.trim().to_ascii_uppercase()).collect())
                .unwrap_or_default(),
            instance_number: int(obj, tags::INSTANCE_NUMBER),
            rows: self.rows,
            columns: self.columns,
            bits_allocated: int(obj, tags::BITS_ALLOCATED).unwrap_or(16) as u16,
            bits_stored: int(obj, tags::BITS_STORED).or_else(|| int(obj, tags::BITS_ALLOCATED)).unwrap_or(16)
                as u16,
            signed: int(obj, tags::PIXEL_REPRESENTATION) == Some(1),
            monochrome1: self.monochrome1,
            position: [position[0], position[1], position[2]],
            orientation: [
                [orientation[0], orientation[1], orientation[2]],
                [orientation[3], orientation[4], orientation[5]],
            ],
            pixel_spacing: [spacing[0], spacing[1]],
            slope,
            slope_replaced,
            high_bit: int(obj, tags::HIGH_BIT).and_then(|v| u16::try_from(v).ok()),
            intercept,
            padding,
            acquisition: AcquisitionKeys {
                temporal_position: content
                    .and_then(|c| int(c, tags::TEMPORAL_POSITION_INDEX))
                    .or_else(|| int(obj, tags::TEMPORAL_POSITION_IDENTIFIER)),
                acquisition_number: int(obj, tags::ACQUISITION_NUMBER),
                echo_number: int(obj, tags::ECHO_NUMBERS),
                trigger_time: text(obj, tags::TRIGGER_TIME),
                stack: content.and_then(|c| text(c, tags::STACK_ID)),
            },
        })
    }
}
