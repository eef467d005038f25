//! The map from a fractional sample index `[x, y, z]` to LPS patient coordinates in mm.
//!
//! Two forms: one affine map (NIfTI, raw, evenly spaced untilted DICOM), or a stack of
//! slices that share in-plane axes but each keep their own origin (gantry tilt, uneven
//! slice spacing), interpolated linearly between slices. Both are exact descriptions of
//! the input; nothing is resampled. Frames other than LPS exist only in the writers.

use super::Error;
use crate::geom::{add, cross, dot, norm, scale, sub};

/// Largest coordinate, in mm, a grid may reach: far beyond any scanner (1000 km), and far
/// inside f32, so that edge lengths, cross products and areas of the mesh stay finite.
pub const MAX_COORDINATE_MM: f64 = 1e9;

/// Index-to-patient map. Positions are LPS+ millimetres (DICOM patient coordinates).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Geometry {
    /// `p = origin + x * axes[0] + y * axes[1] + z * axes[2]`.
    Affine {
        /// Position of sample `[0, 0, 0]`, mm.
        origin: [f64; 3],
        /// Displacement per unit step along x, y and z, mm.
        axes: [[f64; 3]; 3],
    },
    /// `p = origins[z] + x * axes[0] + y * axes[1]`, linear in z between (and beyond) slices.
    Slices {
        /// Displacement per unit step along x and y (within a slice), mm.
        axes: [[f64; 3]; 2],
        /// Position of sample `[0, 0, z]` for every slice z, mm.
        origins: Vec<[f64; 3]>,
    },
}

impl Geometry {
    /// Axis-aligned grid at the origin with the given spacing in mm.
    pub fn scaled(spacing_mm: [f64; 3]) -> Geometry {
        Geometry::Affine {
            origin: [0.0; 3],
            axes: [[spacing_mm[0], 0.0, 0.0], [0.0, spacing_mm[1], 0.0], [0.0, 0.0, spacing_mm[2]]],
        }
    }

    /// Position in mm of the fractional index `[x, y, z]`.
    #[inline]
    pub fn index_to_patient(&self, [x, y, z]: [f64; 3]) -> [f64; 3] {
        match self {
            Geometry::Affine { origin, axes } => {
                add(add(*origin, scale(axes[0], x)), add(scale(axes[1], y), scale(axes[2], z)))
            }
            Geometry::Slices { axes, origins } => {
                let last = origins.len() - 2;
                let k = (z.floor().max(0.0) as usize).min(last);
                let frac = z - k as f64;
                let o = add(origins[k], scale(sub(origins[k + 1], origins[k]), frac));
                add(o, add(scale(axes[0], x), scale(axes[1], y)))
            }
        }
    }

    /// Step along z from slice `k` to `k + 1` (for an affine map, the z axis).
    fn z_step(&self, k: usize) -> [f64; 3] {
        match self {
            Geometry::Affine { axes, .. } => axes[2],
            Geometry::Slices { origins, .. } => sub(origins[k + 1], origins[k]),
        }
    }

    fn in_plane_axes(&self) -> [[f64; 3]; 2] {
        match self {
            Geometry::Affine { axes, .. } => [axes[0], axes[1]],
            Geometry::Slices { axes, .. } => *axes,
        }
    }

    /// Sample distance along x, y and z in mm; along z, the mean distance between slice
    /// planes (measured along their normal, so a tilted stack reports its true spacing).
    pub fn spacing_mm(&self) -> [f64; 3] {
        let [ax, ay] = self.in_plane_axes();
        let normal = cross(ax, ay);
        let normal = scale(normal, 1.0 / norm(normal));
        let z = match self {
            Geometry::Affine { axes, .. } => dot(axes[2], normal).abs(),
            Geometry::Slices { origins, .. } => {
                let n = origins.len();
                dot(sub(origins[n - 1], origins[0]), normal).abs() / (n - 1) as f64
            }
        };
        [norm(ax), norm(ay), z]
    }

    /// The smallest distance between consecutive slice planes, measured along their
    /// normal, mm (for an affine map, the z spacing).
    pub fn min_slice_gap_mm(&self) -> f64 {
        let [ax, ay] = self.in_plane_axes();
        let normal = cross(ax, ay);
        let normal = scale(normal, 1.0 / norm(normal));
        match self {
            Geometry::Affine { axes, .. } => dot(axes[2], normal).abs(),
            Geometry::Slices { origins, .. } => {
                origins.windows(2).map(|w| dot(sub(w[1], w[0]), normal).abs()).fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// The largest absolute coordinate, mm, of a grid of `dims` samples and of the sample
    /// beyond each border (where caps lie).
    pub fn max_abs_coordinate_mm(&self, dims: [usize; 3]) -> f64 {
        let [dx, dy, dz] = dims.map(|d| d as f64);
        let corner = |x: f64, y: f64, z: f64| {
            let p = self.index_to_patient([x, y, z]);
            p.iter().fold(0.0f64, |m, c| m.max(c.abs()))
        };
        let in_plane = |z: f64| {
            [(-1.0, -1.0), (dx, -1.0), (-1.0, dy), (dx, dy)]
                .iter()
                .fold(0.0f64, |m, &(x, y)| m.max(corner(x, y, z)))
        };
        let mut largest = in_plane(-1.0).max(in_plane(dz));
        if let Geometry::Slices { origins, .. } = self {
            for z in 0..origins.len() {
                largest = largest.max(in_plane(z as f64));
            }
        }
        largest
    }

    /// Whether the map mirrors space (negative determinant); then triangle winding must be
    /// reversed so that normals still point outward.
    pub fn is_mirroring(&self) -> bool {
        let [ax, ay] = self.in_plane_axes();
        dot(cross(ax, ay), self.z_step(0)) < 0.0
    }

    /// Checks the map against the volume's dimensions: finite, positive spacing, slices in
    /// order, and every position of the grid (one sample beyond each border, where caps lie)
    /// within `MAX_COORDINATE_MM`.
    pub(super) fn validate(&self, dims: [usize; 3]) -> Result<(), Error> {
        let invalid = |reason: String| Err(Error::InvalidGeometry { reason });
        let [ax, ay] = self.in_plane_axes();
        let finite = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
        match self {
            Geometry::Affine { origin, axes } => {
                if !finite(origin) || !axes.iter().all(finite) {
                    return invalid(format!("affine {axes:?} + {origin:?} is not finite"));
                }
            }
            Geometry::Slices { origins, .. } => {
                if origins.len() != dims[2] {
                    return invalid(format!("{} slice origins for {} slices", origins.len(), dims[2]));
                }
                if !finite(&ax) || !finite(&ay) || !origins.iter().all(finite) {
                    return invalid("slice axes or origins are not finite".to_string());
                }
            }
        }
        let spacing = self.spacing_mm();
        if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return invalid(format!("spacing {spacing:?} mm must be finite and positive on every axis"));
        }
        // Every vertex lies in the box of the grid's corners (and the caps just outside):
        // its coordinates must stay far inside f32, where meshes are stored and measured.
        for corner in 0..8 {
            let index = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { dims[k] as f64 } else { -1.0 });
            let p = self.index_to_patient(index);
            if p.iter().any(|c| c.is_nan() || c.abs() > MAX_COORDINATE_MM) {
                return invalid(format!(
                    "the grid reaches {p:?} mm; coordinates must stay within {MAX_COORDINATE_MM:e} mm (check the spacing and origin)"
                ));
            }
        }
        let normal = cross(ax, ay);
        let steps = match self {
            Geometry::Affine { .. } => 1,
            Geometry::Slices { origins, .. } => origins.len() - 1,
        };
        let first = dot(self.z_step(0), normal);
        for k in 0..steps {
            let along = dot(self.z_step(k), normal);
            if along == 0.0 || along.signum() != first.signum() {
                return invalid(format!(
                    "slice {} does not advance along the slice normal from slice {k}; slices must be sorted and distinct",
                    k + 1
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slices_interpolate_and_extrapolate_origins() {
        let g = Geometry::Slices {
            axes: [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]],
            origins: vec![[0.0, 0.0, 0.0], [0.0, 1.0, 4.0], [0.0, 2.0, 11.0]],
        };
        assert_eq!(g.index_to_patient([2.0, 0.0, 0.5]), [1.0, 0.5, 2.0]);
        assert_eq!(g.index_to_patient([0.0, 0.0, 1.5]), [0.0, 1.5, 7.5]);
        assert_eq!(g.index_to_patient([0.0, 0.0, -1.0]), [0.0, -1.0, -4.0]);
        assert_eq!(g.index_to_patient([0.0, 0.0, 3.0]), [0.0, 3.0, 18.0]);
        assert_eq!(g.spacing_mm(), [0.5, 0.5, 5.5]);
        assert!(g.validate([2, 2, 3]).is_ok());
    }

    #[test]
    fn rejects_unsorted_slices_and_zero_spacing() {
        let g = Geometry::Slices {
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            origins: vec![[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 1.0]],
        };
        assert!(g.validate([2, 2, 3]).is_err());
        assert!(Geometry::scaled([1.0, 0.0, 1.0]).validate([2; 3]).is_err());
        assert!(Geometry::scaled([1.0, f64::NAN, 1.0]).validate([2; 3]).is_err());
    }

    #[test]
    fn mirroring_follows_the_determinant() {
        assert!(!Geometry::scaled([1.0; 3]).is_mirroring());
        assert!(Geometry::scaled([-1.0, 1.0, 1.0]).is_mirroring());
        assert!(!Geometry::scaled([-1.0, -1.0, 1.0]).is_mirroring());
    }
}
