//! What a run does to any input: how to read it, the iso value, the mesh stages, the check
//! and the output format. One `Settings` serves every job of a batch; what differs per job
//! (the input, where the mesh and the report go) is a `Job`.

use crate::io::{
    DataFiles, DicomOptions, Frame, InputFormat, MeshFormat, NiftiOptions, RawOptions, StackOptions,
};
use crate::mesh;
use std::path::PathBuf;

/// What to do with an input, fully resolved and typed. `Settings::default()` is what the
/// command does when given only an iso value of 0: capped, LPS mm, binary STL, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The input format; `None` detects it from the name and content.
    pub input_format: Option<InputFormat>,
    /// Layout of a raw input (required for raw).
    pub raw: Option<RawOptions>,
    /// Slice-stack options: the spacing, and the layout of raw slices.
    pub stack: StackOptions,
    /// NIfTI options.
    pub nifti: NiftiOptions,
    /// DICOM options.
    pub dicom: DicomOptions,
    /// Where the data files of a detached NRRD or MetaImage header may be.
    pub data_files: DataFiles,
    /// The most bytes the volume's samples may take (`io::set_memory_limit`); `None`: the
    /// memory available when the run starts.
    pub max_memory: Option<u64>,
    /// Read the volume in windows of z-planes and drop each once it is swept, even when
    /// the whole volume would fit the memory limit (a volume that does not fit is streamed
    /// without asking, whatever its format and the options).
    pub stream: bool,
    /// Where an estimate keeps the work files it has no output to put beside (the copy of
    /// a streamed mesh that component selection reads again); `None`: such an estimate
    /// holds the mesh whole.
    pub scratch_folder: Option<std::path::PathBuf>,
    /// Iso value in physical units (HU for CT); unused for label maps (each label is meshed
    /// at 0.5 of its indicator).
    pub iso: f64,
    /// Close objects at the volume border.
    pub cap: bool,
    /// Output frame.
    pub frame: Frame,
    /// Output format.
    pub format: MeshFormat,
    /// Translate the mesh so its bounding box is centred at the origin of the output frame.
    pub center: bool,
    /// Write per-vertex normals (PLY, OBJ, GLB): from the field's gradient for an extracted
    /// mesh, from the mesh once a stage has moved its vertices.
    pub normals: bool,
    /// Write the mesh as one part of this colour (3MF's base material, PLY's vertex colours,
    /// OBJ's material), in a format that `stores_parts`; a mesh of this colour is held whole
    /// before it is written (the chunk writers write no colour). For one file of labels,
    /// the colour of the labels that come without one; a folder of label files holds none.
    pub colour: Option<crate::io::Rgba>,
    /// The empty-surface policy: accept an empty surface (an iso at or above every sample)
    /// instead of failing with `IsoOutOfRange` or `EmptySurface`.
    pub allow_empty: bool,
    /// Run the invariant checker on the mesh (closed, manifold, oriented, clean).
    pub check: bool,
    /// A mesh with a defect is refused: no file is kept (the outcome says why).
    pub strict: bool,
    /// With `check`, also look for triangles that cross each other
    /// (`mesh::self_intersections`) in the mesh as written; a crossing is a defect of the
    /// gate. Such a mesh is held whole, and decimated with `DecimateOptions::keep_apart`.
    pub check_intersections: bool,
    /// Print preparation: the mesh stages between extraction and writing.
    pub prep: Prep,
    /// Mesh each label of a label map on its own instead of one isosurface; the job's output
    /// is then a folder.
    pub labels: Option<LabelSelection>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            input_format: None,
            raw: None,
            stack: StackOptions::default(),
            nifti: NiftiOptions::default(),
            dicom: DicomOptions::default(),
            data_files: DataFiles::default(),
            max_memory: None,
            stream: false,
            scratch_folder: None,
            iso: 0.0,
            cap: true,
            frame: Frame::Lps,
            format: crate::io::stl::BINARY,
            center: false,
            normals: false,
            colour: None,
            allow_empty: false,
            check: true,
            strict: false,
            check_intersections: false,
            prep: Prep::default(),
            labels: None,
        }
    }
}

impl Settings {
    /// The defaults, at `iso` (physical units: HU for CT).
    pub fn at_iso(iso: f64) -> Settings {
        Settings { iso, ..Settings::default() }
    }

    /// The space the mesh is extracted in: index units for the voxel frame, else patient mm.
    pub(crate) fn space(&self) -> crate::mc33::Space {
        if self.frame == Frame::Voxel {
            crate::mc33::Space::Index
        } else {
            crate::mc33::Space::Patient
        }
    }
}

/// The mesh stages, run in this order: components, smoothing, decimation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prep {
    /// Which components to keep.
    pub select: mesh::SelectOptions,
    /// Smoothing; `None` is off.
    pub smooth: Option<mesh::SmoothOptions>,
    /// Decimation; `None` is off.
    pub decimate: Option<Decimation>,
}

impl Prep {
    /// Whether any stage runs.
    pub fn is_active(&self) -> bool {
        self.select.is_active() || self.smooth.is_some() || self.decimate.is_some()
    }
}

/// How far to decimate: to a fraction or a count of triangles, within an error budget;
/// whichever limit comes first stops it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Decimation {
    /// Keep this fraction of the triangles, in (0, 1].
    pub ratio: Option<f64>,
    /// Keep at most this many triangles.
    pub target_triangles: Option<usize>,
    /// Largest distance (mm) from the surface decimation starts from.
    pub max_error_mm: Option<f64>,
}

/// Which labels of a label map to mesh and what to call their files.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelSelection {
    /// Only these labels, in this order (every label but 0 when `None`); a label given
    /// twice is meshed once.
    pub only: Option<Vec<i64>>,
    /// A file of `<label> <name>` lines naming the meshes (`io::read_label_names`); a label
    /// without a name is `label_<n>`.
    pub names_file: Option<PathBuf>,
    /// The most meshes one run writes: more labels than this is refused before any is
    /// meshed (an intensity image read as a label map has thousands).
    pub max_labels: usize,
}

/// The default `LabelSelection::max_labels`.
pub const DEFAULT_MAX_LABELS: usize = 1000;

impl Default for LabelSelection {
    fn default() -> Self {
        LabelSelection { only: None, names_file: None, max_labels: DEFAULT_MAX_LABELS }
    }
}
