//! Anatomical orientation: how a file's voxel axes lie in the patient, and
//! the axis permutation and flips that show them upright.
//!
//! rtvg's display frame for oriented data is RAS+: x increases toward the
//! patient's Right, y toward Anterior, z toward Superior (NIfTI's world
//! frame; DICOM's LPS+ is converted by negating x and y). The default
//! camera's up is +z and it sits at azimuth 30° (+x, +y), so a head comes
//! out upright, seen from the front right.
//!
//! A file gives the world direction of each storage axis (i, j, k) —
//! NIfTI's sform or qform, DICOM's ImageOrientationPatient and slice
//! order. Each storage axis is rounded to the display axis it is most
//! nearly parallel to (greedily, largest cosine first, so the result is a
//! permutation), and the voxels are reordered so that display axis a
//! increases along that direction. Only permutations and flips are
//! applied: an oblique acquisition is shown in its nearest axis-aligned
//! orientation, with a note giving the angle it was rounded by. Spacing
//! follows its axis. The origin is not used (rtvg centres the volume).

use super::{Volume, VoxelData};
use glam::DVec3;

/// Where each storage axis points, and what reorienting does.
#[derive(Clone, Debug, PartialEq)]
pub struct Orientation {
    /// Per storage axis (i, j, k): the display axis (0 = x/R, 1 = y/A,
    /// 2 = z/S) it becomes and whether it runs against it.
    pub axes: [(usize, bool); 3],
    /// The largest angle, in degrees, by which a storage axis was rounded to
    /// its display axis (0 for axis-aligned data).
    pub oblique_deg: f64,
    /// What the orientation was read from ("sform", "qform",
    /// "ImageOrientationPatient").
    pub source: String,
    /// Whether the voxels were reordered into the display frame.
    pub applied: bool,
}

const POS: [char; 3] = ['R', 'A', 'S'];
const NEG: [char; 3] = ['L', 'P', 'I'];
const NAMES: [(&str, &str); 3] = [
    ("Right", "Left"),
    ("Anterior", "Posterior"),
    ("Superior", "Inferior"),
];

impl Orientation {
    /// From the RAS world directions of the storage axes i, j, k (any
    /// lengths). `None` when a direction is zero, not finite, or two are
    /// parallel (no orientation can be read).
    pub fn from_columns(cols: [DVec3; 3], source: &str) -> Option<Orientation> {
        let mut unit = [DVec3::ZERO; 3];
        for (u, c) in unit.iter_mut().zip(cols) {
            let l = c.length();
            if !(l.is_finite() && l > 0.0) {
                return None;
            }
            *u = c / l;
        }
        if unit[0].cross(unit[1]).dot(unit[2]).abs() < 1e-3 {
            return None;
        }
        let mut axes = [(usize::MAX, false); 3];
        let mut taken = [false; 3];
        let mut oblique = 0.0f64;
        for _ in 0..3 {
            // The largest remaining |cosine| between a free storage axis and
            // a free display axis.
            let mut best = (0usize, 0usize, -1.0f64);
            for (j, u) in unit.iter().enumerate() {
                if axes[j].0 != usize::MAX {
                    continue;
                }
                for (a, &t) in taken.iter().enumerate() {
                    if !t && u[a].abs() > best.2 {
                        best = (j, a, u[a].abs());
                    }
                }
            }
            let (j, a, c) = best;
            axes[j] = (a, unit[j][a] < 0.0);
            taken[a] = true;
            oblique = oblique.max(c.clamp(0.0, 1.0).acos().to_degrees());
        }
        Some(Orientation {
            axes,
            oblique_deg: oblique,
            source: source.to_string(),
            applied: false,
        })
    }

    /// The anatomical letters the storage axes increase toward, e.g. "LPS".
    pub fn codes(&self) -> String {
        self.axes
            .iter()
            .map(|&(a, flip)| if flip { NEG[a] } else { POS[a] })
            .collect()
    }

    /// Whether reorienting changes nothing (storage order is already RAS+).
    pub fn is_identity(&self) -> bool {
        self.axes
            .iter()
            .enumerate()
            .all(|(j, &(a, f))| a == j && !f)
    }

    /// One line for `rtvg info` and notes.
    pub fn describe(&self) -> String {
        let dirs: Vec<String> = self
            .axes
            .iter()
            .zip(["i", "j", "k"])
            .map(|(&(a, flip), n)| {
                let (p, m) = NAMES[a];
                format!("{n} → {}", if flip { m } else { p })
            })
            .collect();
        let mut s = format!(
            "{} (from the {}: {})",
            self.codes(),
            self.source,
            dirs.join(", ")
        );
        if self.is_identity() {
            s.push_str("; storage order is already RAS+");
        } else if self.applied {
            let mut what = Vec::new();
            let flips: Vec<&str> = self
                .axes
                .iter()
                .zip(["i", "j", "k"])
                .filter(|(x, _)| x.1)
                .map(|(_, n)| n)
                .collect();
            if self.axes.iter().enumerate().any(|(j, x)| x.0 != j) {
                what.push("axes permuted".to_string());
            }
            if !flips.is_empty() {
                what.push(format!("{} flipped", flips.join(", ")));
            }
            s.push_str(&format!(
                "; shown as RAS+ (x Right, y Anterior, z Superior): {}",
                what.join(", ")
            ));
        } else {
            s.push_str("; shown in storage order (orientation = \"storage\")");
        }
        if self.oblique_deg > 0.5 {
            s.push_str(&format!(
                "; oblique: axes rounded to the nearest anatomical axis by up to {:.1}°",
                self.oblique_deg
            ));
        }
        s
    }
}

impl Volume {
    /// Reorders the voxels into the RAS+ display frame given by
    /// `self.orientation` (a permutation and flips); dims and spacing follow
    /// their axes. Nothing happens without an orientation, when it is the
    /// identity, or when already applied.
    pub fn reorient(&mut self) {
        let Some(o) = self.orientation.as_mut() else {
            return;
        };
        if o.applied {
            return;
        }
        o.applied = true;
        if o.is_identity() {
            return;
        }
        let axes = o.axes;
        let old = self.dims;
        let mut dims = [0usize; 3];
        let mut spacing = [0f64; 3];
        for j in 0..3 {
            dims[axes[j].0] = old[j];
            spacing[axes[j].0] = self.spacing[j];
        }
        // The old linear index of new voxel (x, y, z) is
        // base + x * step[0] + y * step[1] + z * step[2].
        let old_stride = [1i64, old[0] as i64, (old[0] * old[1]) as i64];
        let mut step = [0i64; 3];
        let mut base = 0i64;
        for j in 0..3 {
            let (a, flip) = axes[j];
            if flip {
                step[a] = -old_stride[j];
                base += (old[j] as i64 - 1) * old_stride[j];
            } else {
                step[a] = old_stride[j];
            }
        }
        fn permute<T: Copy>(src: &[T], dims: [usize; 3], base: i64, step: [i64; 3]) -> Vec<T> {
            let mut out = Vec::with_capacity(src.len());
            for z in 0..dims[2] as i64 {
                for y in 0..dims[1] as i64 {
                    let row = base + y * step[1] + z * step[2];
                    out.extend((0..dims[0] as i64).map(|x| src[(row + x * step[0]) as usize]));
                }
            }
            out
        }
        self.data = match &self.data {
            VoxelData::U8(v) => VoxelData::U8(permute(v, dims, base, step)),
            VoxelData::U16(v) => VoxelData::U16(permute(v, dims, base, step)),
            VoxelData::I16(v) => VoxelData::I16(permute(v, dims, base, step)),
            VoxelData::F32(v) => VoxelData::F32(permute(v, dims, base, step)),
        };
        self.dims = dims;
        self.spacing = spacing;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_a_permutation_with_flips() {
        // LPS storage (DICOM axial): i → Left, j → Posterior, k → Superior.
        let o = Orientation::from_columns([-DVec3::X, -DVec3::Y, DVec3::Z], "t").unwrap();
        assert_eq!(o.codes(), "LPS");
        assert_eq!(o.axes, [(0, true), (1, true), (2, false)]);
        // Sagittal: i → Anterior, j → Inferior, k → Right, tilted 10°.
        let t = 10f64.to_radians();
        let o = Orientation::from_columns(
            [
                DVec3::new(0.0, t.cos(), t.sin()),
                DVec3::new(0.0, t.sin(), -t.cos()),
                DVec3::X,
            ],
            "t",
        )
        .unwrap();
        assert_eq!(o.codes(), "AIR");
        assert!((o.oblique_deg - 10.0).abs() < 1e-9, "{}", o.oblique_deg);
        // Degenerate directions give no orientation.
        assert!(Orientation::from_columns([DVec3::X, DVec3::X, DVec3::Z], "t").is_none());
        assert!(Orientation::from_columns([DVec3::ZERO, DVec3::Y, DVec3::Z], "t").is_none());
    }

    #[test]
    fn reorient_moves_every_voxel_to_its_display_position() {
        let dims = [4usize, 3, 2];
        let data: Vec<f32> = (0..24).map(|v| v as f32).collect();
        let mut v = Volume::new(
            std::path::Path::new("t"),
            dims,
            [1.0, 2.0, 3.0],
            VoxelData::F32(data),
        )
        .unwrap();
        // i → Posterior, j → Left, k → Inferior.
        v.orientation = Orientation::from_columns([-DVec3::Y, -DVec3::X, -DVec3::Z], "t");
        v.reorient();
        assert_eq!(v.dims, [3, 4, 2]);
        assert_eq!(v.spacing, [2.0, 1.0, 3.0]);
        for k in 0..2 {
            for j in 0..3 {
                for i in 0..4 {
                    let old = (i + 4 * (j + 3 * k)) as f64;
                    // Display x (Right) runs against j, y against i, z against k.
                    assert_eq!(v.voxel(2 - j, 3 - i, 1 - k), old);
                }
            }
        }
    }
}
