//! The JSON report of a run's outcome: what was read, what each stage did and how long it
//! took, what the mesh is (counts, area, volume, bounding box, components, the validation
//! gate's findings) and what was written. It is built from the outcome alone (no mesh, no
//! file); `run` writes it. The schema is documented in docs/report.md,
//! docs/report.schema.json and docs/report-labels.schema.json; `schema_version` changes
//! when a field's meaning does.

use super::Outcome;
use super::{
    Accuracy, Error, InputInfo, Known, LabelsSummary, MeshOutcome, Settings, StageKind, StageRecord,
};
use crate::io::{self, MeshFormat};
use crate::mesh;
use serde_json::{json, Value};

/// Version of the report's layout.
pub const SCHEMA_VERSION: u32 = 4;

/// Where the mesh went.
#[derive(Clone, Debug)]
pub struct OutputInfo {
    /// The path, or "-" for standard output.
    pub path: String,
    /// The format written.
    pub format: MeshFormat,
    /// Whether the file was kept (false when the strict gate refused it).
    pub kept: bool,
}

fn bounding_box(bounds: Option<([f32; 3], [f32; 3])>) -> Value {
    bounds.map_or(Value::Null, |(lo, hi)| json!({ "min": lo, "max": hi }))
}

fn deviation(d: &mesh::Deviation) -> Value {
    json!({ "mean": d.mean, "max": d.max, "samples": d.samples })
}

fn accuracy(a: &Accuracy) -> [(&'static str, Value); 3] {
    [
        ("volume_change_pct", json!(a.volume_change_pct)),
        ("area_change_pct", json!(a.area_change_pct)),
        ("deviation", deviation(&a.deviation)),
    ]
}

/// What was read: path, format, and the DICOM series or slice stack.
fn input_json(input: &InputInfo) -> Value {
    let dicom = input.dicom.as_ref().map(|d| {
        json!({
            "series": d.label,
            "series_instance_uid": d.series_uid,
            "series_number": d.series_number,
            "modality": d.modality,
            "description": d.description,
            "slices": d.slices,
            "tilt_deg": d.tilt_deg,
            "slice_step_mm": d.step_mm.map(|(lo, med, hi)| json!({"min": lo, "median": med, "max": hi})),
            "gaps": d.gaps,
            "transfer_syntaxes": d.transfer_syntaxes,
            "other_candidates": d.others,
            "skipped": d.skipped.iter().map(|(why, n)| json!({"reason": why, "count": n})).collect::<Vec<_>>(),
        })
    });
    json!({
        "path": input.path.display().to_string(),
        "format": input.format,
        "dicom": dicom,
        "stack": input.stack.as_ref().map(|s| json!({
            "kind": s.kind,
            "pattern": s.pattern,
            "slices": s.slices,
            "skipped": s.skipped,
            "spacing_source": s.spacing_source,
        })),
        "streamed": input.streamed.map(|s| json!({
            "window_planes": s.window_planes,
            "windows": s.windows,
            "mesh_streamed": s.mesh_streamed,
        })),
    })
}

/// The report of a label run (`Job` on a label map): the input, the label map, and per label its
/// file, region, counts, measures, stages and check (docs/report.md, "Label runs").
pub fn build_labels(settings: &Settings, summary: &LabelsSummary, command_line: &[String]) -> Value {
    let unit = settings.frame.unit();
    let labels: Vec<Value> = summary
        .labels
        .iter()
        .map(|l| {
            let s = &l.summary;
            let r = s.findings.as_ref();
            json!({
                "label": l.label,
                "name": l.name,
                "colour": l.colour.map(io::Rgba::hex),
                "path": l.path.display().to_string(),
                "kept": l.kept,
                "voxels": l.region.voxels,
                "index_box": { "min": l.region.min, "max": l.region.max },
                "seconds": l.seconds,
                "extracted": { "triangles": s.extracted.0, "vertices": s.extracted.1 },
                "stages": s.prep.iter().map(|r| prep_stage(settings, r)).collect::<Vec<_>>(),
                "triangles": s.triangle_count,
                "vertices": s.vertex_count,
                "area": s.area,
                "volume": s.volume,
                "volume_ml": if unit == "mm" { Some(s.volume / 1000.0) } else { None },
                "bounding_box": bounding_box(s.bounding_box),
                "checks": r.map(|r| json!({
                    "passed": s.defects.is_empty(),
                    "defects": s.defects,
                    "closed": r.is_closed(),
                    "manifold": r.is_manifold(),
                    "oriented": r.is_oriented(),
                    "components": r.components,
                    "euler_characteristic": r.euler_characteristic,
                    "intersections": intersections_json(s),
                })),
                "bytes": s.bytes_written,
            })
        })
        .collect();
    json!({
        "schema_version": SCHEMA_VERSION,
        "mcube": { "version": env!("CARGO_PKG_VERSION"), "command_line": command_line },
        "status": Outcome::Labels(summary.clone()).status().name(),
        "error": null,
        "input": input_json(&summary.input),
        "volume": {
            "dims": summary.dims,
            "sample_type": summary.sample_type,
            "spacing_mm": summary.spacing_mm,
            "geometry": if summary.input.per_slice_geometry { "per-slice" } else { "affine" },
        },
        "seconds": { "load": summary.load_seconds, "scan": summary.scan_seconds, "mesh": summary.mesh_seconds },
        "frame": settings.frame.space_name(),
        "unit": unit,
        "format": settings.format.name(),
        "output": {
            "path": summary.output.display().to_string(),
            "kind": if summary.one_file { "file" } else { "folder" },
            "bytes": summary.file_bytes,
        },
        "preview": summary.preview.as_ref().map(preview),
        "joint": summary.joint.map(|j| json!({
            "smooth": j.smooth.map(|s| json!({
                "shared_vertices": s.shared_vertices,
                "curve_vertices": s.curve_vertices,
                "fixed_vertices": s.fixed_vertices,
            })),
            "decimate": j.decimate.map(|d| json!({
                "interfaces": d.interfaces,
                "shared_triangles_before": d.before,
                "shared_triangles_after": d.after,
            })),
        })),
        "labels_present": summary.labels_present,
        "labels": labels,
    })
}

/// The preview picture: its file, size in pixels, bytes and time.
fn preview(p: &super::PreviewInfo) -> Value {
    json!({
        "path": p.path.display().to_string(),
        "width": p.width,
        "height": p.height,
        "pixels_per_unit": p.pixels_per_unit,
        "bytes": p.bytes,
        "seconds": p.seconds,
    })
}

/// One print-preparation stage: what it was asked, what it did, what the gate found.
fn prep_stage(settings: &Settings, r: &StageRecord) -> Value {
    let mut v = json!({
        "name": r.kind.name(),
        "seconds": r.seconds,
        "triangles_before": r.triangles.0,
        "triangles": r.triangles.1,
    });
    let o = v.as_object_mut().expect("an object");
    match &r.kind {
        StageKind::Components(list) => {
            let s = &settings.prep.select;
            o.insert(
                "options".into(),
                json!({ "keep_largest": s.keep_largest, "min_volume": s.min_volume, "drop_inner": s.drop_inner }),
            );
            let kept = list.iter().filter(|c| c.verdict == mesh::Verdict::Kept).count();
            o.insert("kept".into(), json!(kept));
            o.insert("dropped".into(), json!(list.len() - kept));
            let all: Vec<Value> = list
                .iter()
                .map(|c| {
                    json!({
                        "triangles": c.component.triangles,
                        "vertices": c.component.vertices,
                        "area": c.component.area,
                        "volume": c.component.volume,
                        "genus": c.component.genus,
                        "closed": c.closed,
                        "inside": c.inside,
                        "part": c.part,
                        "verdict": c.verdict.describe(),
                    })
                })
                .collect();
            o.insert("component_list".into(), Value::Array(all));
        }
        StageKind::Smooth { options, stats, accuracy: a } => {
            o.insert("method".into(), json!(if options.mu == 0.0 { "laplacian" } else { "taubin" }));
            o.insert("iterations".into(), json!(stats.iterations));
            o.insert("lambda".into(), json!(options.lambda));
            o.insert("mu".into(), json!(options.mu));
            o.insert("pass_band".into(), json!(options.pass_band()));
            o.insert("max_displacement".into(), json!(options.max_displacement));
            o.insert("clamped_vertices".into(), json!(stats.clamped_vertices));
            o.insert("held_vertices".into(), json!(stats.held_vertices));
            o.insert("flips_repaired".into(), json!(stats.flips_repaired));
            o.insert("degenerate_repaired".into(), json!(stats.degenerate_repaired));
            let crossings = options.keep_apart.then_some(stats.crossings_repaired);
            o.insert("crossings_repaired".into(), json!(crossings));
            o.insert("max_moved".into(), json!(stats.max_moved));
            for (k, val) in accuracy(a) {
                o.insert(k.into(), val);
            }
        }
        StageKind::Decimate { target_triangles, max_error_mm, stats, accuracy: a, from_input } => {
            o.insert("target_triangles".into(), json!(target_triangles));
            o.insert("max_error".into(), json!(max_error_mm));
            o.insert("collapses".into(), json!(stats.collapses));
            o.insert(
                "refused".into(),
                json!({
                    "topology": stats.refused_topology,
                    "flip": stats.refused_flip,
                    "error": stats.refused_error,
                    "crossing": stats.refused_crossing,
                }),
            );
            o.insert("locked_vertices".into(), json!(stats.locked_vertices));
            let stop = match stats.stop {
                mesh::Stop::Target => "target",
                mesh::Stop::NoCollapse => "no collapse",
            };
            o.insert("stopped_by".into(), json!(stop));
            for (k, val) in accuracy(a) {
                o.insert(k.into(), val);
            }
            o.insert("deviation_from_input".into(), deviation(from_input));
        }
    }
    o.insert("defects".into(), json!(r.defects));
    v
}

/// What `mesh::self_intersections` found, for the report's checks: null when not looked
/// for.
pub(crate) fn intersections_json(summary: &super::Summary) -> Value {
    let Some(found) = summary.intersections.as_ref() else {
        return Value::Null;
    };
    let located: Vec<Value> =
        found.first.iter().map(|c| json!({ "triangles": c.triangles, "point": c.point })).collect();
    json!({
        "pairs": found.pairs,
        "triangles": found.triangles,
        "located": located,
        "seconds": summary.timings.intersections.as_secs_f64(),
    })
}

/// The report of a single-mesh run as JSON. `command_line` is the program's arguments as
/// given; `summary.components` and `summary.bounding_box` are what `run` measured on the
/// final mesh; `output` is `None` for an estimate (whose sizes the report then carries).
pub fn build(
    settings: &Settings,
    outcome: &MeshOutcome,
    output: Option<&OutputInfo>,
    command_line: &[String],
) -> Value {
    let summary = &outcome.summary;
    let frame = settings.frame;
    let unit = frame.unit();
    let r = summary.findings.as_ref();
    let closed_manifold = r.is_some_and(|r| r.is_closed() && r.is_manifold());
    let components: Vec<Value> = summary
        .components
        .iter()
        .map(|c| {
            json!({
                "triangles": c.triangles, "vertices": c.vertices,
                "area": c.area, "volume": c.volume, "genus": c.genus,
            })
        })
        .collect();
    let input = input_json(&summary.input);
    let t = &summary.timings;
    let extracted = summary.extracted;
    let mut stages = vec![
        json!({ "name": "load", "seconds": t.load.as_secs_f64() }),
        json!({ "name": "extract", "seconds": t.extract.as_secs_f64(),
                "triangles": extracted.0, "vertices": extracted.1, "capped": settings.cap }),
    ];
    stages.extend(summary.prep.iter().map(|r| prep_stage(settings, r)));
    stages.push(json!({ "name": "check", "seconds": t.check.as_secs_f64(), "ran": r.is_some() }));
    stages.push(json!({ "name": "write", "seconds": t.write.as_secs_f64(), "bytes": summary.bytes_written }));
    let checks = r.map(|r| {
        json!({
            "passed": summary.defects.is_empty(),
            "defects": summary.defects,
            "closed": r.is_closed(),
            "manifold": r.is_manifold(),
            "oriented": r.is_oriented(),
            "clean": r.is_clean(),
            "boundary_edges": r.boundary_edges,
            "non_manifold_edges": r.non_manifold_edges,
            "non_manifold_vertices": r.non_manifold_vertices,
            "misoriented_edges": r.misoriented_edges,
            "zero_area_triangles": r.zero_area_triangles,
            "duplicate_triangles": r.duplicate_triangles,
            "coincident_vertices": r.coincident_vertices,
            "unused_vertices": r.unused_vertices,
            "invalid_triangles": r.invalid_triangles,
            "non_finite_positions": r.non_finite_positions,
            "edges": r.edge_count,
            "euler_characteristic": r.euler_characteristic,
            "genus": closed_manifold.then(|| r.genus()),
            "intersections": intersections_json(summary),
        })
    });
    let estimate = outcome.estimate.as_ref().map(|e| {
        e.sizes
            .iter()
            .map(|e| json!({ "format": e.format.name(), "bytes": e.bytes, "exact": e.exact }))
            .collect::<Vec<_>>()
    });
    let peak = outcome.estimate.as_ref().map(|e| {
        json!({
            "in_memory_bytes": e.peak.in_memory,
            "streamed_bytes": e.peak.streamed,
            "run_streams": e.peak.run_streams,
        })
    });
    json!({
        "schema_version": SCHEMA_VERSION,
        "mcube": { "version": env!("CARGO_PKG_VERSION"), "command_line": command_line },
        "status": Outcome::Mesh(outcome.clone()).status().name(),
        "error": null,
        "input": input,
        "volume": {
            "dims": summary.dims,
            "sample_type": summary.sample_type,
            "spacing_mm": summary.spacing_mm,
            "geometry": if summary.input.per_slice_geometry { "per-slice" } else { "affine" },
            "value_range": [summary.value_range.0, summary.value_range.1],
        },
        "iso": summary.iso,
        "stages": stages,
        "mesh": {
            "frame": frame.space_name(),
            "unit": unit,
            "triangles": summary.triangle_count,
            "vertices": summary.vertex_count,
            "area": summary.area,
            "volume": summary.volume,
            "volume_ml": if unit == "mm" { Some(summary.volume / 1000.0) } else { None },
            "bounding_box": bounding_box(summary.bounding_box),
            "center_offset": summary.center_offset,
            "components": components.len(),
            "component_list": components,
            "checks": checks,
        },
        "output": output.map(|output| json!({
            "path": output.path,
            "format": output.format.name(),
            "bytes": summary.bytes_written,
            "kept": output.kept,
            "colour": settings.colour.map(io::Rgba::hex),
            "parts": (!summary.parts.is_empty()).then(|| summary.parts.iter().map(|p| json!({
                "name": p.name,
                "colour": p.colour.map(io::Rgba::hex),
                "triangles": p.triangles,
                "vertices": p.vertices,
                "volume": p.volume,
            })).collect::<Vec<_>>()),
        })),
        "preview": outcome.preview.as_ref().map(preview),
        "estimate": estimate,
        "estimated_peak_memory": peak,
    })
}

/// The report of a run that failed with `error` during `stage` ("load", "extract",
/// "smooth", ...; "start" before the first): its class and message, and what was known
/// by then (docs/report.md, "Failed runs").
pub(crate) fn build_failed(
    settings: &Settings,
    input: &std::path::Path,
    known: &Known,
    stage: &str,
    error: &Error,
    command_line: &[String],
) -> Value {
    let input = known.input.as_ref().map_or_else(
        || json!({ "path": input.display().to_string(), "format": null, "dicom": null, "stack": null }),
        input_json,
    );
    let volume = known.volume.map(|(dims, sample_type, spacing)| {
        json!({
            "dims": dims,
            "sample_type": sample_type,
            "spacing_mm": spacing,
            "value_range": known.value_range.map(|(lo, hi)| [lo, hi]),
        })
    });
    json!({
        "schema_version": SCHEMA_VERSION,
        "mcube": { "version": env!("CARGO_PKG_VERSION"), "command_line": command_line },
        "status": "failed",
        "error": { "kind": error.status().name(), "message": super::error::message(error), "stage": stage },
        "input": input,
        "volume": volume,
        "iso": settings.labels.is_none().then_some(settings.iso),
        "mesh": known.mesh.map(|(t, v)| json!({ "triangles": t, "vertices": v })),
    })
}
