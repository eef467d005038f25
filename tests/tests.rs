//! The integration suite: one binary, one module per subject.

mod util;

mod analytic;
mod cells;
mod metamorphic;
mod nifti;
mod properties;
mod tables;
