//! The peak memory of a run, as `--estimate` tells it: for the volume read whole and for
//! it read in windows of planes, so that a user can choose (`--stream`, `--max-memory`)
//! before a long run.
//!
//! What the estimate runs is measured: it extracts the surface (and prepares it for
//! printing) as the run would, so the peak of those stages is the process's resident peak
//! (`VmHWM` on Linux) at their end, the preparation's taken apart from the extraction's
//! (`io::reset_peak_resident_memory`). What it does not run is modelled, from the counts it
//! found and the figures measured in docs/benchmarks.md:
//! - the check of a whole mesh: the mesh (12 bytes per vertex and per triangle) and the
//!   checker's scratch beside it (27 bytes per triangle, measured on the gyroid) once the
//!   volume is freed, above the memory the process held before any work (its resident
//!   memory then; 64 MiB where the system does not say);
//! - a volume read whole, when the estimate streamed it: its samples and its mesh at once
//!   (samples + 1.2 x mesh above that memory: the budget of docs/benchmarks.md, within 13 %
//!   of the measured peaks there);
//! - what a mesh streamed out adds to the extraction's windows: the components' union-find
//!   (4 bytes per vertex), the checker's scratch for the largest window's triangles (16
//!   bytes each: fitted to streamed runs at 512^3 and 1024^3 with and without the check,
//!   15 to 28 bytes there) and the writer's buffer;
//! - where the system does not say its peak, the extraction too: two windows of samples
//!   and 76 bytes per triangle of the largest window (the sweep and the window's mesh:
//!   fitted to the streamed runs at 1024^3 and 2048^3 there);
//! - the print preparation of a whole mesh, when the estimate prepared it in windows: per
//!   triangle extracted, 105 bytes for smoothing, 185 for decimation, 220 for both (the
//!   adjacency, the quadrics and candidates, the surface indexes; measured on the 512^3
//!   trabecular volume: 104, 170 to 184 and 220, and 200 for both at 1024^3).
//!
//! The measured figures are the process's: they hold for a process that runs one job (the
//! command), not for jobs that share a process. Not modelled: the allocator's retained
//! pages and the page cache (which is not the process's memory).

use crate::io;

/// The program itself (code, stacks, the thread pool) where it cannot be measured.
const BASE: u64 = 64 << 20;

/// The checker's scratch per triangle of the whole mesh it checks.
const CHECK_PER_TRIANGLE: u64 = 27;

/// The streamed checker's scratch per triangle of the largest window.
const WINDOW_CHECK_PER_TRIANGLE: u64 = 16;

/// The sweep's and the window mesh's bytes per triangle of a window, where the peak
/// cannot be measured.
const WINDOW_PER_TRIANGLE: u64 = 76;

/// Bytes per extracted triangle of whole-mesh smoothing, decimation, and both.
const SMOOTH_PER_TRIANGLE: u64 = 105;
const DECIMATE_PER_TRIANGLE: u64 = 185;
const PREPARE_PER_TRIANGLE: u64 = 220;

/// The modelled peak of print preparation on a whole mesh of `triangles` (extracted)
/// above `base` (`None` when the process's memory before any work is not known), with
/// smoothing and decimation as given; selection alone takes no more than the extraction.
pub(crate) fn whole_preparation_peak(
    base: Option<u64>,
    triangles: usize,
    smooth: bool,
    decimate: bool,
) -> u64 {
    let per_triangle = match (smooth, decimate) {
        (true, true) => PREPARE_PER_TRIANGLE,
        (true, false) => SMOOTH_PER_TRIANGLE,
        (false, true) => DECIMATE_PER_TRIANGLE,
        (false, false) => 0,
    };
    base.unwrap_or(BASE) + per_triangle * triangles as u64
}

/// The peak resident memory a run would take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PeakEstimate {
    /// With the volume read whole, in bytes.
    pub in_memory: u64,
    /// With it read in windows of planes (`None`: this input, or these settings, read the
    /// volume whole).
    pub streamed: Option<u64>,
    /// Whether the run streams: asked to, or its samples do not fit the memory limit.
    pub run_streams: bool,
}

/// The bytes of a mesh of `vertices` and `triangles` held whole.
fn mesh_bytes(vertices: usize, triangles: usize) -> u64 {
    12 * (vertices as u64 + triangles as u64)
}

/// The peak of the check stage over a whole mesh of these counts, above `base`.
fn check_peak(base: u64, vertices: usize, triangles: usize) -> u64 {
    base + mesh_bytes(vertices, triangles) + CHECK_PER_TRIANGLE * triangles as u64
}

/// The peak of reading `samples` bytes whole and extracting a mesh of these counts, above
/// `base`.
fn whole_extraction_peak(base: u64, samples: u64, vertices: usize, triangles: usize) -> u64 {
    base + samples + mesh_bytes(vertices, triangles) * 6 / 5
}

/// What the estimate measured and counted, for `PeakEstimate::from_run`.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Measured {
    /// The memory the process held before any work (`None`: not known; 64 MiB is assumed).
    pub base: Option<u64>,
    /// The samples of the whole volume, in bytes (as read into memory).
    pub samples: u64,
    /// The extracted mesh's counts (vertices, triangles).
    pub extracted: (usize, usize),
    /// The final mesh's counts (after print preparation).
    pub prepared: (usize, usize),
    /// The resident peak at the end of the extraction.
    pub extraction: Option<u64>,
    /// The resident peak over the print preparation (`None`: none ran, or it could not be
    /// told apart).
    pub preparation: Option<u64>,
    /// The modelled peak of the print preparation on the whole mesh, where the estimate
    /// prepared it in windows (`whole_preparation_peak`; 0: none).
    pub whole_preparation: u64,
    /// How the estimate read the volume: whole (`None`), or in windows.
    pub windows: Option<Windows>,
    /// Whether the run streams.
    pub run_streams: bool,
}

/// How an estimate read the volume in windows.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Windows {
    /// The bytes of one window of samples.
    pub window_bytes: u64,
    /// Whether the mesh went out window by window (else it was held whole).
    pub mesh_streamed: bool,
    /// The most triangles one window made (when the mesh went out).
    pub largest_window_triangles: usize,
    /// Whether the components' union-find was built, so the measured peak holds it.
    pub union_find_measured: bool,
    /// Whether the mesh was checked as it went, so the measured peak holds the checker.
    pub check_measured: bool,
}

impl PeakEstimate {
    /// The figures for what `m` measured (see the module comment).
    pub(crate) fn from_run(m: &Measured) -> PeakEstimate {
        let base = m.base.unwrap_or(BASE);
        let (ev, et) = m.extracted;
        let after = check_peak(base, m.prepared.0, m.prepared.1).max(m.preparation.unwrap_or(0));
        let whole = whole_extraction_peak(base, m.samples, ev, et);
        let (in_memory, streamed) = match m.windows {
            None => (m.extraction.unwrap_or(whole).max(after), None),
            Some(w) if !w.mesh_streamed => {
                let modelled = base + 2 * w.window_bytes + mesh_bytes(ev, et) * 6 / 5;
                (whole.max(after), Some(m.extraction.unwrap_or(modelled).max(after)))
            }
            Some(w) => {
                let window = w.largest_window_triangles as u64;
                let modelled = base + 2 * w.window_bytes + WINDOW_PER_TRIANGLE * window;
                let union_find = if w.union_find_measured { 0 } else { 4 * ev as u64 };
                let check = if w.check_measured { 0 } else { WINDOW_CHECK_PER_TRIANGLE * window };
                let consumer = union_find + check + io::WRITE_BUFFER_BYTES as u64;
                let in_memory = whole.max(after).max(m.whole_preparation);
                (in_memory, Some(m.extraction.unwrap_or(modelled) + consumer))
            }
        };
        PeakEstimate { in_memory, streamed, run_streams: m.run_streams }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_streamed_mesh_adds_its_union_find_and_one_window_of_check() {
        let m = Measured {
            base: None,
            samples: 16 << 30,
            extracted: (71_000_000, 142_000_000),
            prepared: (71_000_000, 142_000_000),
            extraction: Some(800 << 20),
            preparation: None,
            whole_preparation: 0,
            windows: Some(Windows {
                window_bytes: 256 << 20,
                mesh_streamed: true,
                largest_window_triangles: 2_200_000,
                union_find_measured: false,
                check_measured: false,
            }),
            run_streams: true,
        };
        let p = PeakEstimate::from_run(&m);
        let consumer = 4 * 71_000_000 + 16 * 2_200_000 + io::WRITE_BUFFER_BYTES as u64;
        assert_eq!(p.streamed, Some((800 << 20) + consumer));
        // Read whole: the samples and 1.2 times the mesh; the check after is smaller.
        assert_eq!(p.in_memory, (64 << 20) + (16 << 30) + 12 * 213_000_000 * 6 / 5);
    }

    #[test]
    fn a_preparation_heavier_than_the_extraction_sets_both_figures() {
        let m = Measured {
            base: Some(20 << 20),
            samples: 200 << 20,
            extracted: (3_000_000, 6_000_000),
            prepared: (1_000_000, 2_000_000),
            extraction: Some(300 << 20),
            preparation: Some(1 << 30),
            whole_preparation: 0,
            windows: Some(Windows {
                window_bytes: 64 << 20,
                mesh_streamed: false,
                largest_window_triangles: 0,
                union_find_measured: false,
                check_measured: false,
            }),
            run_streams: false,
        };
        let p = PeakEstimate::from_run(&m);
        assert_eq!((p.in_memory, p.streamed), (1 << 30, Some(1 << 30)));
    }

    #[test]
    fn a_preparation_done_in_windows_is_modelled_for_the_whole_mesh() {
        let windows = Windows {
            window_bytes: 256 << 20,
            mesh_streamed: true,
            largest_window_triangles: 500_000,
            union_find_measured: true,
            check_measured: true,
        };
        let whole_preparation = whole_preparation_peak(Some(10 << 20), 35_000_000, true, true);
        assert_eq!(whole_preparation, (10 << 20) + 220 * 35_000_000);
        let m = Measured {
            base: Some(10 << 20),
            samples: 2 << 30,
            extracted: (17_500_000, 35_000_000),
            prepared: (20_000, 40_000),
            extraction: Some(1800 << 20),
            whole_preparation,
            windows: Some(windows),
            run_streams: true,
            ..Measured::default()
        };
        let p = PeakEstimate::from_run(&m);
        // Read whole, the preparation (7.7 GB) outweighs the extraction (2.5 GB).
        assert_eq!(p.in_memory, whole_preparation);
        assert_eq!(p.streamed, Some((1800 << 20) + io::WRITE_BUFFER_BYTES as u64));
        // Smoothing alone, or selection alone, take less.
        assert!(
            whole_preparation_peak(None, 1000, true, false) < whole_preparation_peak(None, 1000, false, true)
        );
        assert_eq!(whole_preparation_peak(None, 1000, false, false), 64 << 20);
    }

    #[test]
    fn without_a_measured_peak_the_model_stands_in() {
        let m = Measured {
            samples: 100 << 20,
            extracted: (1_000_000, 2_000_000),
            prepared: (1_000_000, 2_000_000),
            ..Measured::default()
        };
        let p = PeakEstimate::from_run(&m);
        assert_eq!(p.in_memory, (64 << 20) + (100 << 20) + 12 * 3_000_000 * 6 / 5);
        assert_eq!(p.streamed, None);
    }
}
