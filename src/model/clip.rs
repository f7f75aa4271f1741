//! The clip state: up to six clip planes and an axis-aligned crop box, in
//! world coordinates. Everything that needs to know what is clipped reads it
//! from here: brick classification (bricks and skipping cells wholly
//! outside are inactive, never uploaded), the proxy geometry (active-brick
//! boxes are cut to the crop box), the ray setup (ray start and ray length
//! are clamped to the clip interval) and the CPU reference; light passes
//! will read the same state for shadow rays (`interval` takes any origin).
//!
//! The kept region (volume box ∩ crop box ∩ half-spaces) is convex, so a
//! ray meets it in one interval, computed in closed form per ray. A
//! clipped-open brick therefore needs no cap polygons: the ray start image
//! is filled with the interval's entry like the near plane, so there are no
//! holes at any cut.

use glam::DVec3;

/// Most clip planes a scene may have.
pub const MAX_CLIP_PLANES: usize = 6;

/// A half-space: keeps points p with dot(normal, p - point) >= 0 (the side
/// the normal points into).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    /// Unit normal.
    pub normal: DVec3,
    /// Plane offset: the plane is dot(normal, p) + offset = 0.
    pub offset: f64,
}

impl ClipPlane {
    pub fn new(point: DVec3, normal: DVec3) -> Result<ClipPlane, String> {
        if !point.is_finite() || !normal.is_finite() || normal.length() < 1e-12 {
            return Err("a clip plane needs a finite point and a non-zero finite normal".into());
        }
        let n = normal.normalize();
        Ok(ClipPlane {
            normal: n,
            offset: -n.dot(point),
        })
    }
    /// Signed distance (positive: kept side).
    pub fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) + self.offset
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClipState {
    pub planes: Vec<ClipPlane>,
    /// World-space crop box (min, max).
    pub crop: Option<(DVec3, DVec3)>,
}

impl ClipState {
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty() && self.crop.is_none()
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.planes.len() > MAX_CLIP_PLANES {
            return Err(format!(
                "{} clip planes; at most {MAX_CLIP_PLANES} are supported",
                self.planes.len()
            ));
        }
        if let Some((lo, hi)) = self.crop {
            if !lo.is_finite() || !hi.is_finite() || (0..3).any(|a| lo[a] > hi[a]) {
                return Err(format!(
                    "crop box min {:?} and max {:?} must be finite with min <= max",
                    lo.to_array(),
                    hi.to_array()
                ));
            }
        }
        Ok(())
    }

    /// The parameter interval [t0, t1] of the ray origin + t dir inside the
    /// kept region (empty when t0 >= t1); unbounded sides are +-inf.
    pub fn interval(&self, origin: DVec3, dir: DVec3) -> (f64, f64) {
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        if let Some((lo, hi)) = self.crop {
            for a in 0..3 {
                if dir[a] == 0.0 {
                    if origin[a] < lo[a] || origin[a] > hi[a] {
                        return (f64::INFINITY, f64::NEG_INFINITY);
                    }
                    continue;
                }
                let (mut ta, mut tb) = ((lo[a] - origin[a]) / dir[a], (hi[a] - origin[a]) / dir[a]);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
            }
        }
        for p in &self.planes {
            let dn = p.normal.dot(dir);
            let s = p.distance(origin);
            if dn > 0.0 {
                t0 = t0.max(-s / dn);
            } else if dn < 0.0 {
                t1 = t1.min(-s / dn);
            } else if s < 0.0 {
                return (f64::INFINITY, f64::NEG_INFINITY);
            }
        }
        (t0, t1)
    }

    pub fn contains(&self, p: DVec3) -> bool {
        if let Some((lo, hi)) = self.crop {
            if (0..3).any(|a| p[a] < lo[a] || p[a] > hi[a]) {
                return false;
            }
        }
        self.planes.iter().all(|pl| pl.distance(p) >= 0.0)
    }

    /// Whether any part of box [lo, hi] may be kept (conservative: false
    /// only when the box is wholly outside the crop box or wholly on the
    /// clipped side of one plane).
    pub fn box_may_be_kept(&self, lo: DVec3, hi: DVec3) -> bool {
        if let Some((a, b)) = self.crop {
            if (0..3).any(|k| hi[k] < a[k] || lo[k] > b[k]) {
                return false;
            }
        }
        self.planes.iter().all(|pl| {
            // The box corner farthest along the normal.
            let c = DVec3::new(
                if pl.normal.x >= 0.0 { hi.x } else { lo.x },
                if pl.normal.y >= 0.0 { hi.y } else { lo.y },
                if pl.normal.z >= 0.0 { hi.z } else { lo.z },
            );
            pl.distance(c) >= 0.0
        })
    }

    /// Box [lo, hi] cut to the crop box, if anything is left.
    pub fn crop_box(&self, lo: DVec3, hi: DVec3) -> Option<(DVec3, DVec3)> {
        let (l, h) = match self.crop {
            Some((a, b)) => (lo.max(a), hi.min(b)),
            None => (lo, hi),
        };
        (0..3).all(|k| l[k] <= h[k]).then_some((l, h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_matches_membership() {
        let c = ClipState {
            planes: vec![
                ClipPlane::new(DVec3::new(0.1, 0.0, 0.0), DVec3::new(1.0, 0.3, 0.0)).unwrap(),
                ClipPlane::new(DVec3::new(0.0, 0.5, 0.0), DVec3::new(0.0, -1.0, 0.2)).unwrap(),
            ],
            crop: Some((DVec3::splat(-1.0), DVec3::new(1.0, 0.8, 0.6))),
        };
        let o = DVec3::new(-2.0, -1.5, -0.3);
        for i in 0..200 {
            let a = i as f64 * 0.37;
            let d = DVec3::new(1.0, 0.6 * a.sin(), 0.3 * a.cos()).normalize();
            let (t0, t1) = c.interval(o, d);
            for k in 0..400 {
                let t = k as f64 * 0.01;
                let inside = c.contains(o + d * t);
                let pred = t >= t0 && t <= t1;
                // Away from the boundaries membership and interval agree.
                if (t - t0).abs() > 1e-9 && (t - t1).abs() > 1e-9 {
                    assert_eq!(inside, pred, "ray {i} t {t}: [{t0}, {t1}]");
                }
            }
        }
    }
}
