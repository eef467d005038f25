//! Where written positions go: the output frame, the centring translation, and any further
//! affine map a format needs (glTF wants metres and +Y up), composed into one affine map
//! from the internal frame (LPS mm, or sample indices) to the file's coordinates.
//!
//! Directions (vertex normals) go through the inverse transpose of the linear part and are
//! renormalised, which is right for any invertible map. Maps that mirror (negative
//! determinant) are refused: they would turn every triangle's winding inside out.

use crate::mesh::Mesh;

/// The coordinate frame positions are written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// DICOM patient coordinates, mm: x toward the patient's left, y posterior, z superior.
    Lps,
    /// NIfTI world coordinates, mm: x toward the right, y anterior, z superior.
    Ras,
    /// Sample index units, no scaling (the mesh must have been extracted in index space).
    Voxel,
}

impl Frame {
    /// The name used in file headers (`SPACE=...`).
    pub fn space_name(self) -> &'static str {
        match self {
            Frame::Lps => "LPS",
            Frame::Ras => "RAS",
            Frame::Voxel => "IJK",
        }
    }

    /// The unit positions are in: "mm", or "voxel" for `Voxel`.
    pub fn unit(self) -> &'static str {
        if self == Frame::Voxel {
            "voxel"
        } else {
            "mm"
        }
    }

    /// The map from internal positions (LPS mm, or index units for `Voxel`) to this frame.
    pub fn affine(self) -> Affine {
        match self {
            Frame::Lps | Frame::Voxel => Affine::IDENTITY,
            Frame::Ras => Affine::diagonal([-1.0, -1.0, 1.0]),
        }
    }
}

/// `p -> linear * p + translation`, in f32.
///
/// A diagonal map (every frame and unit change mcube makes but axis swaps) multiplies each
/// coordinate by its own factor only, so that -0.0 stays -0.0 and a factor of 1 or -1 is
/// exact; a general map sums all three products.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    linear: [[f32; 3]; 3],
    translation: [f32; 3],
    diagonal: bool,
}

impl Affine {
    /// The map that changes nothing.
    pub const IDENTITY: Affine = Affine::diagonal([1.0; 3]);

    /// Scales axis k by `factors[k]`.
    pub const fn diagonal(factors: [f32; 3]) -> Affine {
        let [a, b, c] = factors;
        Affine {
            linear: [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]],
            translation: [-0.0; 3],
            diagonal: true,
        }
    }

    /// `linear` (rows) then `translation`.
    pub fn new(linear: [[f32; 3]; 3], translation: [f32; 3]) -> Affine {
        let diagonal = (0..3).all(|r| (0..3).all(|c| r == c || linear[r][c] == 0.0));
        Affine { linear, translation, diagonal }
    }

    /// This map, then a translation by `t`.
    pub fn translated(self, t: [f32; 3]) -> Affine {
        let translation = [0, 1, 2].map(|k| self.translation[k] + t[k]);
        Affine { translation, ..self }
    }

    /// This map, then `next`.
    pub fn then(self, next: Affine) -> Affine {
        let (a, b) = (&next.linear, &self.linear);
        let linear = [0, 1, 2].map(|r| [0, 1, 2].map(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum::<f32>()));
        let translation = next.apply(self.translation);
        Affine { linear, translation, diagonal: self.diagonal && next.diagonal }
    }

    /// Whether the map gives back every point bit for bit: the identity matrix and a
    /// translation of -0.0 (adding -0.0 keeps both zeros' signs; adding +0.0 would turn
    /// -0.0 into +0.0).
    pub fn is_identity(&self) -> bool {
        self.diagonal
            && (0..3).all(|k| self.linear[k][k] == 1.0)
            && self.translation.iter().all(|t| t.to_bits() == (-0.0f32).to_bits())
    }

    /// The determinant of the linear part.
    pub fn determinant(&self) -> f32 {
        let m = &self.linear;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// The image of point `p`.
    #[inline]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let (m, t) = (&self.linear, &self.translation);
        if self.diagonal {
            [m[0][0] * p[0] + t[0], m[1][1] * p[1] + t[1], m[2][2] * p[2] + t[2]]
        } else {
            [0, 1, 2].map(|r| m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + t[r])
        }
    }

    /// The image of unit direction `n` (a surface normal): the inverse transpose of the
    /// linear part, renormalised; the translation does not apply.
    #[inline]
    pub fn apply_direction(&self, n: [f32; 3]) -> [f32; 3] {
        let m = &self.linear;
        if self.diagonal {
            let d = [m[0][0], m[1][1], m[2][2]];
            if d.iter().all(|x| x.abs() == 1.0) {
                // A sign change per axis: the inverse transpose is the map itself, exactly.
                return [d[0] * n[0], d[1] * n[1], d[2] * n[2]];
            }
        }
        // The cofactor matrix is the inverse transpose times the (positive) determinant,
        // which the renormalisation removes.
        let m = m.map(|row| row.map(f64::from));
        let cof = |r: usize, c: usize| {
            let (r1, r2, c1, c2) = ((r + 1) % 3, (r + 2) % 3, (c + 1) % 3, (c + 2) % 3);
            m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
        };
        let n = n.map(f64::from);
        crate::geom::unit_f32([0, 1, 2].map(|r| cof(r, 0) * n[0] + cof(r, 1) * n[1] + cof(r, 2) * n[2]))
    }
}

/// Where positions go: the frame, then a translation (`center`), then any further map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The output frame.
    pub frame: Frame,
    /// Subtracted from every position after the frame is applied.
    pub offset: [f32; 3],
    /// Frame, offset and any further map (`then`) composed.
    map: Affine,
}

impl Placement {
    /// The frame alone, no translation.
    pub fn new(frame: Frame) -> Placement {
        Placement::offset(frame, [0.0; 3])
    }

    /// The frame, then `offset` subtracted.
    pub fn offset(frame: Frame, offset: [f32; 3]) -> Placement {
        let map = frame.affine().translated(offset.map(|x| -x));
        Placement { frame, offset, map }
    }

    /// The frame, translated so that the bounding box of `mesh` in that frame is centred at
    /// the origin (the offset is the centre before the translation).
    pub fn centred(frame: Frame, mesh: &Mesh) -> Placement {
        Placement::centred_on(frame, Placement::new(frame).bounds(mesh))
    }

    /// `centred` for a mesh whose `bounds` in `frame` (`Placement::new(frame)`) are known
    /// (a mesh that is never whole).
    pub fn centred_on(frame: Frame, bounds: Option<([f32; 3], [f32; 3])>) -> Placement {
        let offset = match bounds {
            None => [0.0; 3],
            Some((lo, hi)) => [0, 1, 2].map(|k| ((f64::from(lo[k]) + f64::from(hi[k])) / 2.0) as f32),
        };
        Placement::offset(frame, offset)
    }

    /// This placement followed by `after` (a unit change or an axis convention the format
    /// needs); `None` when `after` mirrors (its determinant is not positive).
    pub fn then(self, after: Affine) -> Option<Placement> {
        // A NaN determinant (a map with NaN entries) is refused too.
        if after.determinant().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let map = self.map.then(after);
        Some(Placement { map, ..self })
    }

    /// The smallest and largest written coordinate per axis of `mesh`; `None` when it has
    /// no vertices.
    pub fn bounds(&self, mesh: &Mesh) -> Option<([f32; 3], [f32; 3])> {
        self.extend_bounds(None, &mesh.positions)
    }

    /// `bounds` grown by `positions` (placed), for a mesh that arrives in pieces: the
    /// pieces in order give what `bounds` gives of the whole.
    pub fn extend_bounds(
        &self,
        bounds: Option<([f32; 3], [f32; 3])>,
        positions: &[[f32; 3]],
    ) -> Option<([f32; 3], [f32; 3])> {
        let start = match bounds {
            Some(b) => b,
            None => {
                let first = self.apply(*positions.first()?);
                (first, first)
            }
        };
        Some(positions.iter().fold(start, |(mut lo, mut hi), p| {
            let q = self.apply(*p);
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
            (lo, hi)
        }))
    }

    /// The written position of internal position `p`.
    #[inline]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        self.map.apply(p)
    }

    /// Whether `apply` gives back every position bit for bit (LPS or voxel, not centred,
    /// no further map), so a writer may skip it.
    pub fn is_identity(&self) -> bool {
        self.map.is_identity()
    }

    /// The written direction of internal unit vector `n` (no translation).
    #[inline]
    pub fn apply_direction(&self, n: [f32; 3]) -> [f32; 3] {
        self.map.apply_direction(n)
    }

    /// "SPACE=LPS UNITS=mm", as every format states it, with `CENTERED_BY=x,y,z` when
    /// centred. A placement with a further map (`then`) is stated by the format that asked
    /// for it, in its own terms, after this.
    pub fn contract(&self) -> String {
        let mut s = format!("SPACE={} UNITS={}", self.frame.space_name(), self.frame.unit());
        if self.offset != [0.0; 3] {
            let [x, y, z] = self.offset;
            s += &format!(" CENTERED_BY={x},{y},{z}");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_change_signs_exactly() {
        let ras = Placement::new(Frame::Ras);
        assert_eq!(ras.apply([1.5, -2.0, 0.0]), [-1.5, 2.0, 0.0]);
        assert_eq!(ras.apply([0.0, 0.0, 3.0])[0].to_bits(), (-0.0f32).to_bits());
        assert_eq!(ras.apply_direction([0.6, 0.0, 0.8]), [-0.6, -0.0, 0.8]);
        let moved = Placement::offset(Frame::Lps, [1.0, 2.0, 3.0]);
        assert_eq!(moved.apply([1.0, 2.0, 3.0]), [0.0; 3]);
        assert!(Placement::new(Frame::Lps).is_identity() && Placement::new(Frame::Voxel).is_identity());
        assert!(!ras.is_identity() && !moved.is_identity());
        let lps = Placement::new(Frame::Lps);
        for p in [[-0.0, 0.0, -1.5], [f32::MIN_POSITIVE, -0.0, 3.0e38]] {
            assert_eq!(lps.apply(p).map(f32::to_bits), p.map(f32::to_bits));
        }
    }

    #[test]
    fn a_general_map_moves_points_and_normals() {
        // Metres, then +Z up to +Y up: (x, y, z) -> (x, z, -y) / 1000.
        let k = 0.001;
        let gltf = Affine::new([[k, 0.0, 0.0], [0.0, 0.0, k], [0.0, -k, 0.0]], [0.0; 3]);
        let p = Placement::offset(Frame::Lps, [10.0, 0.0, 0.0]).then(gltf).unwrap();
        let q = p.apply([1010.0, 2000.0, 3000.0]);
        for (got, want) in q.iter().zip([1.0, 3.0, -2.0]) {
            assert!((got - want).abs() < 1e-6, "{q:?}");
        }
        let n = p.apply_direction([0.0, 1.0, 0.0]);
        assert!((n[2] + 1.0).abs() < 1e-6 && n[0].abs() < 1e-6 && n[1].abs() < 1e-6, "{n:?}");
        // A shear: normals stay perpendicular to the sheared tangent plane.
        let shear = Affine::new([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0; 3]);
        let p = Placement::new(Frame::Lps).then(shear).unwrap();
        let tangent =
            crate::geom::sub(p.apply([1.0, 0.0, 0.0]).map(f64::from), p.apply([0.0; 3]).map(f64::from));
        let n = p.apply_direction([0.0, 1.0, 0.0]).map(f64::from);
        assert!(crate::geom::dot(tangent, n).abs() < 1e-6 && (crate::geom::norm(n) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn mirrors_are_refused() {
        assert!(Placement::new(Frame::Lps).then(Affine::diagonal([-1.0, 1.0, 1.0])).is_none());
        assert!(Placement::new(Frame::Lps).then(Affine::diagonal([0.0, 1.0, 1.0])).is_none());
    }
}
