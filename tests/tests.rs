//! The integration suite: one binary, one module per subject.

// Index loops over parallel arrays read more plainly here than zipped iterators.
#![allow(clippy::needless_range_loop)]

mod util;

mod analytic;
mod batch;
mod cells;
mod cli;
mod contract;
mod damaged_dicom;
mod dicom;
mod dicom_fixtures;
mod formats;
mod front_door;
mod gate;
mod guide;
mod headers;
mod hostile;
mod labels;
mod malformed;
mod metamorphic;
mod nifti;
mod normals;
mod patients;
mod prep;
mod preview;
mod properties;
mod regression;
mod report;
mod stack;
mod stages;
mod stream;
mod tables;
mod write_failures;
