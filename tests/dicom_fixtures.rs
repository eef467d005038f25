//! DICOM files written in code (with dicom-object) for the DICOM tests: a classic CT/MR
//! slice with every attribute the loader reads, and a sampled analytic ball.

#![allow(dead_code)]

use dicom_core::{DataElement, PrimitiveValue, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
use std::path::Path;

/// One slice to write.
#[derive(Clone, Debug)]
pub struct Slice {
    pub series_uid: String,
    pub series_number: i32,
    pub instance: i32,
    pub modality: &'static str,
    pub position: [f64; 3],
    /// Row direction, then column direction.
    pub orientation: [[f64; 3]; 2],
    /// [between rows, between columns], mm.
    pub pixel_spacing: [f64; 2],
    pub rows: u16,
    pub columns: u16,
    /// Stored values, row by row.
    pub stored: Vec<i32>,
    pub signed: bool,
    pub bits_stored: u16,
    pub slope: f64,
    pub intercept: f64,
    pub photometric: &'static str,
    pub padding: Option<i32>,
    pub acquisition: Option<i32>,
    pub description: String,
    /// PatientID, StudyInstanceUID, StudyDate, AccessionNumber (none written when `None`).
    pub study: Option<[String; 4]>,
}

impl Slice {
    /// An axial 4x3 signed CT slice at z, values 0.
    pub fn axial(z: f64) -> Slice {
        Slice {
            series_uid: "1.2.826.0.1.3680043.10.1041.1".into(),
            series_number: 3,
            instance: 1,
            modality: "CT",
            position: [-10.0, -20.0, z],
            orientation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            pixel_spacing: [0.5, 0.75],
            rows: 3,
            columns: 4,
            stored: vec![0; 12],
            signed: true,
            bits_stored: 16,
            slope: 1.0,
            intercept: 0.0,
            photometric: "MONOCHROME2",
            padding: None,
            acquisition: None,
            description: "fixture".into(),
            study: None,
        }
    }
}

/// A decimal string (VR DS, at most 16 characters) for `v`.
pub fn ds(v: f64) -> String {
    for decimals in (0..=8).rev() {
        let s = format!("{v:.decimals$}");
        if s.len() <= 16 {
            return s;
        }
    }
    format!("{v:.0}")
}

/// The value a DS string written for `v` reads back as.
pub fn ds_value(v: f64) -> f64 {
    ds(v).parse().unwrap()
}

fn strings(values: &[f64]) -> PrimitiveValue {
    PrimitiveValue::Strs(values.iter().map(|v| ds(*v)).collect::<Vec<_>>().into())
}

/// Writes `s` as an explicit VR little endian Part 10 file.
pub fn write_slice(path: &Path, s: &Slice) {
    write_slice_encoded(path, s, None);
}

/// Writes `s`, with its pixels as `(transfer syntax UID, one compressed frame)` when given,
/// else native.
pub fn write_slice_encoded(path: &Path, s: &Slice, encoded: Option<(&str, Vec<u8>)>) {
    let mut obj = InMemDicomObject::new_empty();
    let class = if s.modality == "MR" { uids::MR_IMAGE_STORAGE } else { uids::CT_IMAGE_STORAGE };
    let instance_uid = format!("{}.{}.{}", s.series_uid, s.acquisition.unwrap_or(0), s.instance);
    let put_str = |obj: &mut InMemDicomObject, tag, vr, v: &str| {
        obj.put(DataElement::new(tag, vr, PrimitiveValue::from(v)));
    };
    put_str(&mut obj, tags::SOP_CLASS_UID, VR::UI, class);
    put_str(&mut obj, tags::SOP_INSTANCE_UID, VR::UI, &instance_uid);
    put_str(&mut obj, tags::MODALITY, VR::CS, s.modality);
    put_str(&mut obj, tags::SERIES_INSTANCE_UID, VR::UI, &s.series_uid);
    put_str(&mut obj, tags::SERIES_NUMBER, VR::IS, &s.series_number.to_string());
    put_str(&mut obj, tags::INSTANCE_NUMBER, VR::IS, &s.instance.to_string());
    put_str(&mut obj, tags::SERIES_DESCRIPTION, VR::LO, &s.description);
    if let Some([patient, study, date, accession]) = &s.study {
        put_str(&mut obj, tags::PATIENT_ID, VR::LO, patient);
        put_str(&mut obj, tags::STUDY_INSTANCE_UID, VR::UI, study);
        put_str(&mut obj, tags::STUDY_DATE, VR::DA, date);
        put_str(&mut obj, tags::ACCESSION_NUMBER, VR::SH, accession);
    }
    if let Some(a) = s.acquisition {
        put_str(&mut obj, tags::ACQUISITION_NUMBER, VR::IS, &a.to_string());
    }
    obj.put(DataElement::new(tags::IMAGE_POSITION_PATIENT, VR::DS, strings(&s.position)));
    let [r, c] = s.orientation;
    obj.put(DataElement::new(
        tags::IMAGE_ORIENTATION_PATIENT,
        VR::DS,
        strings(&[r[0], r[1], r[2], c[0], c[1], c[2]]),
    ));
    obj.put(DataElement::new(tags::PIXEL_SPACING, VR::DS, strings(&s.pixel_spacing)));
    obj.put(DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(s.rows)));
    obj.put(DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(s.columns)));
    obj.put(DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)));
    put_str(&mut obj, tags::PHOTOMETRIC_INTERPRETATION, VR::CS, s.photometric);
    obj.put(DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)));
    obj.put(DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(s.bits_stored)));
    obj.put(DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(s.bits_stored - 1)));
    obj.put(DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, PrimitiveValue::from(u16::from(s.signed))));
    obj.put(DataElement::new(tags::RESCALE_SLOPE, VR::DS, strings(&[s.slope])));
    obj.put(DataElement::new(tags::RESCALE_INTERCEPT, VR::DS, strings(&[s.intercept])));
    if let Some(p) = s.padding {
        let value = if s.signed { PrimitiveValue::from(p as i16) } else { PrimitiveValue::from(p as u16) };
        obj.put(DataElement::new(tags::PIXEL_PADDING_VALUE, if s.signed { VR::SS } else { VR::US }, value));
    }
    // Fewer stored values than rows x columns make a lying header (tests/malformed.rs).
    assert!(s.stored.len() <= s.rows as usize * s.columns as usize);
    let syntax = match encoded {
        Some((syntax, frame)) => {
            let fragments = dicom_core::value::PixelFragmentSequence::new_fragments(vec![frame]);
            obj.put(DataElement::new(tags::PIXEL_DATA, VR::OB, fragments));
            syntax
        }
        None => {
            let words: Vec<u16> = s.stored.iter().map(|&v| v as u16).collect();
            obj.put(DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(words.into())));
            uids::EXPLICIT_VR_LITTLE_ENDIAN
        }
    };
    let file = obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(syntax)).unwrap();
    file.write_to_file(path).unwrap();
}

/// A ball of radius `radius` mm at `centre` as CT values: 1000 HU inside, -1000 outside,
/// a tanh edge 1.5 mm wide; iso 0 lies on the sphere.
pub fn ball_hu(p: [f64; 3], centre: [f64; 3], radius: f64) -> f64 {
    let d = ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2)).sqrt();
    -1000.0 * ((d - radius) / 1.5).tanh()
}

/// Writes one slice of the ball per entry of `origins` (ImagePositionPatient as written),
/// in-plane axes `orientation`, `n` x `n` pixels of `spacing` mm, stored as u16 with
/// intercept -1024 (values rounded to whole HU). Files are named in a shuffled order.
pub fn write_ball_series(
    dir: &Path,
    origins: &[[f64; 3]],
    orientation: [[f64; 3]; 2],
    n: u16,
    spacing: f64,
    centre: [f64; 3],
    radius: f64,
) {
    std::fs::create_dir_all(dir).unwrap();
    let [row, col] = orientation;
    for (k, o) in origins.iter().enumerate() {
        let o = o.map(ds_value);
        let mut stored = Vec::with_capacity(n as usize * n as usize);
        for y in 0..n {
            for x in 0..n {
                let (fx, fy) = (x as f64 * spacing, y as f64 * spacing);
                let p = [
                    o[0] + fx * row[0] + fy * col[0],
                    o[1] + fx * row[1] + fy * col[1],
                    o[2] + fx * row[2] + fy * col[2],
                ];
                stored.push((ball_hu(p, centre, radius).round() + 1024.0) as i32);
            }
        }
        let slice = Slice {
            series_uid: "1.2.826.0.1.3680043.10.1041.7".into(),
            series_number: 7,
            instance: k as i32 + 1,
            position: o,
            orientation,
            pixel_spacing: [spacing, spacing],
            rows: n,
            columns: n,
            stored,
            signed: false,
            intercept: -1024.0,
            ..Slice::axial(0.0)
        };
        // Names that sort in neither slice nor instance order.
        let name = format!("IM{:04}", (k * 7919) % 10007);
        write_slice(&dir.join(name), &slice);
    }
}
