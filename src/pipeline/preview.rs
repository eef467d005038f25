//! The preview picture of a run (`Job::preview`): the final mesh, or every label's mesh in
//! its colour, drawn by `render::Preview` and written as a PNG beside the mesh, with a
//! caption that says what was read, what was written and what the check found.
//!
//! A refused mesh is drawn too (the picture is how a batch's meshes are looked at, and a
//! refused one most needs looking at); the caption says it was refused. A label map's
//! picture is framed on the chosen labels' voxel boxes before any is meshed, so each label
//! is drawn as it is made and freed (`labels.rs`), on whatever thread made it, and named
//! in a legend on the title's line (its name, or "label N", beside a swatch of its colour).
//! Not done here: a picture of a mesh streamed to its file (`run` holds the mesh whole when
//! a picture is asked for).

use super::{Error, LabelsSummary, MeshOutcome, Settings};
use crate::io::{self, short_number, OutputFile, Pending};
use crate::mesh::Mesh;
use crate::render::{self, Image, Units};
use crate::volume::labels::LabelBox;
use crate::volume::Geometry;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The preview picture a run drew.
#[derive(Clone, Debug, PartialEq)]
pub struct PreviewInfo {
    /// The PNG file.
    pub path: PathBuf,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixels per mm (per sample in index units) in every view, what the scale bar shows.
    pub pixels_per_unit: f64,
    /// Bytes of the file.
    pub bytes: u64,
    /// Time to draw and encode it, seconds.
    pub seconds: f64,
}

/// What the pictures' units are with `settings`.
pub(super) fn units(settings: &Settings) -> Units {
    if settings.space() == crate::mc33::Space::Index {
        Units::Voxels
    } else {
        Units::Millimetres
    }
}

/// Draws `mesh` (the run's final mesh, in the internal frame) into a picture of `size`,
/// captions it from `outcome` and writes it to `file`: the file not yet in place, and what
/// the outcome records of it.
///
/// # Errors
/// `Preview` when the file cannot be written.
pub(super) fn mesh_picture(
    settings: &Settings,
    size: (usize, usize),
    mesh: &Mesh,
    outcome: &MeshOutcome,
    output: Option<&str>,
    file: OutputFile,
) -> Result<(Pending, PreviewInfo), Error> {
    let started = Instant::now();
    let mut preview = render::Preview::new(size.0, size.1, render::bounds(mesh), units(settings));
    // The parts the file holds apart, each in its colour, with a legend of their names.
    let parts = &outcome.summary.parts;
    let split = (!parts.is_empty()).then(|| crate::mesh::split_parts(mesh)).flatten();
    let legend = match split {
        Some((split, ranges, _)) if ranges.len() == parts.len() => {
            for (k, (r, part)) in ranges.iter().zip(parts).enumerate() {
                let first = r.vertices.start as u32;
                let piece = Mesh {
                    positions: split.positions[r.vertices.clone()].to_vec(),
                    triangles: split.triangles[r.triangles.clone()]
                        .iter()
                        .map(|t| t.map(|v| v - first))
                        .collect(),
                };
                preview.draw(&piece, k as u32, part.colour.map_or(render::DEFAULT_COLOUR, rgb));
            }
            parts
                .iter()
                .map(|p| render::LegendEntry {
                    name: p.name.clone(),
                    colour: p.colour.map_or(render::DEFAULT_COLOUR, rgb),
                })
                .collect()
        }
        _ => {
            preview.draw(mesh, 0, settings.colour.map_or(render::DEFAULT_COLOUR, rgb));
            Vec::new()
        }
    };
    let title = title(&outcome.summary.input.path, output);
    let caption = mesh_caption(settings, outcome);
    let scale = preview.scale();
    write(preview.finish(&title, &caption, &legend), scale, &title, &caption, file, started)
}

/// The box, in the internal frame, that holds every mesh of `labels` (boxes of a map of
/// `dims` samples on `geometry`), meshed in `settings`' space: each vertex lies within half
/// a sample of its label's voxels, and inside the grid.
pub(super) fn labels_frame(
    settings: &Settings,
    geometry: &Geometry,
    dims: [usize; 3],
    labels: &[LabelBox],
) -> Option<([f32; 3], [f32; 3])> {
    let first = labels.first()?;
    let (mut lo, mut hi) = (first.min, first.max);
    for b in labels {
        for k in 0..3 {
            lo[k] = lo[k].min(b.min[k]);
            hi[k] = hi[k].max(b.max[k]);
        }
    }
    let range = |k: usize| {
        let last = dims[k].saturating_sub(1) as f64;
        ((lo[k] as f64 - 0.5).max(0.0), (hi[k] as f64 + 0.5).min(last))
    };
    let ([x0, x1], [y0, y1], (z0, z1)) = ([range(0).0, range(0).1], [range(1).0, range(1).1], range(2));
    // Slices may be spaced unevenly: their map is affine between whole slices, so the
    // extremes are at the corners of every whole slice between the ends.
    let mut planes = vec![z0];
    planes.extend((z0.floor() as usize + 1..).map(|k| k as f64).take_while(|&k| k < z1));
    planes.push(z1);
    let mut box_lo = [f64::INFINITY; 3];
    let mut box_hi = [f64::NEG_INFINITY; 3];
    for z in planes {
        for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            let p = if units(settings) == Units::Voxels {
                [x, y, z]
            } else {
                geometry.index_to_patient([x, y, z])
            };
            for k in 0..3 {
                box_lo[k] = box_lo[k].min(p[k]);
                box_hi[k] = box_hi[k].max(p[k]);
            }
        }
    }
    Some((box_lo.map(|c| c as f32), box_hi.map(|c| c as f32)))
}

/// A label's colour: from its names-file or segment entry, else the settings', else the
/// palette's (the colour of its part of one file, and of its mesh in the picture).
pub(super) fn label_colour(settings: &Settings, entry: Option<&io::LabelEntry>, label: i64) -> io::Rgba {
    entry.and_then(|e| e.colour).or(settings.colour).unwrap_or_else(|| io::palette(label))
}

/// The colour without its alpha (the picture draws every part opaque).
pub(super) fn rgb(colour: io::Rgba) -> [u8; 3] {
    let [r, g, b, _] = colour.0;
    [r, g, b]
}

/// Captions the picture every label was drawn into (in `drawn_seconds`, all told) and
/// writes it to `file`.
///
/// # Errors
/// `Preview` when the file cannot be written.
pub(super) fn labels_picture(
    settings: &Settings,
    preview: render::Preview,
    summary: &LabelsSummary,
    names: &BTreeMap<i64, io::LabelEntry>,
    file: OutputFile,
    drawn_seconds: f64,
) -> Result<(Pending, PreviewInfo), Error> {
    let started = Instant::now();
    let output = summary.output.display().to_string();
    let title = title(&summary.input.path, Some(&output));
    let caption = labels_caption(summary);
    let scale = preview.scale();
    // Each label's name (or number) in the colour it was drawn in, by label.
    let mut labels: Vec<&super::LabelResult> = summary.labels.iter().collect();
    labels.sort_by_key(|l| l.label);
    let legend: Vec<render::LegendEntry> = labels
        .iter()
        .map(|l| render::LegendEntry {
            name: l.name.clone().unwrap_or_else(|| format!("label {}", l.label)),
            colour: rgb(label_colour(settings, names.get(&l.label), l.label)),
        })
        .collect();
    let (pending, mut info) =
        write(preview.finish(&title, &caption, &legend), scale, &title, &caption, file, started)?;
    info.seconds += drawn_seconds;
    Ok((pending, info))
}

/// Encodes `image` (drawn at `scale` pixels per unit) to `file`, its caption in the PNG's
/// text.
fn write(
    image: Image,
    scale: f32,
    title: &str,
    caption: &str,
    file: OutputFile,
    started: Instant,
) -> Result<(Pending, PreviewInfo), Error> {
    let path = file.target().to_path_buf();
    let software = format!("mcube {}", env!("CARGO_PKG_VERSION"));
    let text = [("Software", software.as_str()), ("Title", title), ("Description", caption)];
    let pending =
        io::write_png(file, image.width, image.height, &image.rgb, &text).map_err(Error::Preview)?;
    let info = PreviewInfo {
        path,
        width: image.width,
        height: image.height,
        pixels_per_unit: f64::from(scale),
        bytes: pending.bytes(),
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((pending, info))
}

/// "scan/ -> bone.stl": the input and where the mesh went ("-" for a stream; the input alone
/// when nothing was written).
fn title(input: &Path, output: Option<&str>) -> String {
    match output {
        Some(output) => format!("{} -> {output}", input.display()),
        None => input.display().to_string(),
    }
}

/// "iso 300 | 1,234,567 triangles | volume 812.3 mL | closed, manifold, oriented".
fn mesh_caption(settings: &Settings, outcome: &MeshOutcome) -> String {
    let s = &outcome.summary;
    let volume = volume(settings, s.volume);
    let check = if let Some(refusal) = &outcome.refused {
        format!("REFUSED after {}: {}", refusal.after, refusal.defects.join(", "))
    } else if !s.defects.is_empty() {
        format!("check failed: {}", s.defects.join(", "))
    } else if let Some(f) = &s.findings {
        let said = |holds: bool, yes: &'static str, no: &'static str| if holds { yes } else { no };
        format!(
            "{}, {}, {}",
            said(f.is_closed(), "closed", "open"),
            said(f.is_manifold(), "manifold", "not manifold"),
            said(f.is_oriented(), "oriented", "not oriented")
        )
    } else {
        "not checked".to_string()
    };
    let iso =
        if settings.labels.is_some() { String::new() } else { format!("iso {} | ", short_number(s.iso)) };
    format!("{iso}{} triangles | volume {volume} | {check}", thousands(s.triangle_count as u64))
}

/// "5 labels | 1,234,567 triangles | all passed their check" (or which did not).
fn labels_caption(summary: &LabelsSummary) -> String {
    let triangles: u64 = summary.labels.iter().map(|l| l.summary.triangle_count as u64).sum();
    let list = |labels: Vec<i64>| labels.iter().map(i64::to_string).collect::<Vec<_>>().join(", ");
    let failed: Vec<i64> =
        summary.labels.iter().filter(|l| l.kept && !l.summary.defects.is_empty()).map(|l| l.label).collect();
    let mut check = Vec::new();
    if !summary.refused.is_empty() {
        check.push(format!("REFUSED labels {}", list(summary.refused.clone())));
    }
    if !failed.is_empty() {
        check.push(format!("check failed: labels {}", list(failed)));
    }
    if check.is_empty() {
        check.push("every mesh passed its check".to_string());
    }
    let n = summary.labels.len();
    format!(
        "{n} {} | {} triangles | {}",
        if n == 1 { "label" } else { "labels" },
        thousands(triangles),
        check.join(" | ")
    )
}

/// A volume as the picture says it: mL (cm^3) in patient space, voxel^3 in index space.
fn volume(settings: &Settings, volume: f64) -> String {
    if units(settings) == Units::Voxels {
        format!("{volume:.0} voxel^3")
    } else {
        format!("{:.1} mL", volume / 1000.0)
    }
}

/// `n` with a comma between each group of three digits.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_have_a_comma_every_three_digits() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(12_345_678), "12,345,678");
    }

    #[test]
    fn a_label_frame_holds_every_vertex_of_its_labels() {
        let settings = Settings::default();
        let geometry = Geometry::scaled([0.5, 1.0, 2.0]);
        let boxes = [
            LabelBox { label: 1, min: [2, 3, 4], max: [5, 6, 7], voxels: 10 },
            LabelBox { label: 2, min: [0, 8, 1], max: [1, 9, 2], voxels: 4 },
        ];
        let (lo, hi) = labels_frame(&settings, &geometry, [10, 10, 10], &boxes).unwrap();
        // x 0 (the grid's first sample) to 5.5, y 2.5 to 9 (the last sample), z 0.5 to 7.5.
        assert_eq!(lo, [0.0, 2.5, 1.0]);
        assert_eq!(hi, [2.75, 9.0, 15.0]);
        assert_eq!(labels_frame(&settings, &geometry, [10, 10, 10], &[]), None);
    }
}
