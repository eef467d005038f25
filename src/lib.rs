//! mcube turns medical volumes into closed, manifold, outward-oriented triangle meshes.
//!
//! The library is what the `mcube` command runs: `pipeline::run` takes typed settings and
//! one job (an input and its outputs) and returns the outcome; the modules below it can be
//! used on their own.
//!
//! - [`volume`]: samples in their native type and the index-to-patient geometry, label
//!   boxes;
//! - [`mc33`]: the Marching Cubes 33 extractor (isosurfaces and label indicators), and
//!   vertex normals from the field's gradient;
//! - [`mesh`]: the triangle mesh, its measures, the invariant checker and the
//!   print-preparation stages (component selection, smoothing, decimation, deviation);
//! - [`render`]: pictures of meshes drawn in software (three orthographic views with a
//!   caption and a scale bar), for the preview;
//! - [`io`]: readers (DICOM series, NIfTI-1 and -2, NRRD, MetaImage, raw volumes, PNG,
//!   TIFF and raw slice stacks) and writers (binary and ASCII STL, binary and ASCII PLY,
//!   OBJ, 3MF, GLB; PNG for the preview picture);
//! - [`pipeline`]: one job through load, extract, prepare, check and write, its preview
//!   picture and its JSON report ([`pipeline::report`]).
//!
//! ```no_run
//! use mcube::pipeline::{run, Job, Outcome, Output, Settings, Silent};
//! // What `mcube head.nii.gz --iso 300 -o bone.stl` does.
//! let outcome = run(&Settings::at_iso(300.0), Job::new("head.nii.gz", Output::file("bone.stl")), &Silent)?;
//! if let Outcome::Mesh(m) = outcome {
//!     assert!(m.refused.is_none() && m.summary.findings.is_some_and(|f| f.is_watertight()));
//! }
//! # Ok::<(), mcube::pipeline::Error>(())
//! ```
//!
//! The stages one by one, on a volume made in memory:
//!
//! ```
//! use mcube::{mc33, mesh, volume::{Geometry, Rescale, Samples, Volume}};
//! // A ball of radius 6 voxels.
//! let n = 16;
//! let mut v = Vec::with_capacity(n * n * n);
//! for z in 0..n { for y in 0..n { for x in 0..n {
//!     let d = [x, y, z].map(|c| c as f64 - 7.5);
//!     v.push(6.0 - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
//! }}}
//! let volume = Volume::new([n; 3], Samples::F64(v), Geometry::scaled([1.0; 3]), Rescale::IDENTITY)?;
//! let m = mc33::extract(&volume, &mc33::ExtractOptions::new().iso(0.0))?;
//! let findings = mesh::check::validate(&m);
//! assert!(findings.is_watertight() && findings.genus() == 0);
//! let exact = 4.0 / 3.0 * std::f64::consts::PI * 216.0;
//! assert!((mesh::enclosed_volume(&m) - exact).abs() / exact < 0.02);
//! // Smooth it without shrinking, then decimate to a third within 0.05 voxel units.
//! let mut smooth = m.clone();
//! mesh::smooth(&mut smooth, &mesh::SmoothOptions::taubin(10, mesh::DEFAULT_PASS_BAND));
//! let index = mesh::SurfaceIndex::new(&smooth);
//! let target = smooth.triangle_count() / 3;
//! let options = mesh::DecimateOptions { target_triangles: target, max_error: Some(0.05), keep_apart: false };
//! let (light, _) = mesh::decimate(&smooth, &options, Some(&index));
//! assert!(mesh::check::validate(&light).is_watertight());
//! assert!(mesh::deviation(&light, &index).max <= 0.05);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

pub mod geom;
pub mod io;
pub mod mc33;
pub mod mesh;
pub mod pipeline;
pub mod render;
pub mod volume;
