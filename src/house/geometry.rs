//! Oriented rectangles on the floor plane: the footprints of walls and furniture.

/// An oriented rectangle in the floor plane (x, z): a centre, a yaw and half extents along
/// the yaw's forward axis `(cos yaw, −sin yaw)` and its right axis `(sin yaw, cos yaw)` (the
/// agent's convention: yaw 0 looks along +x, positive yaw turns left).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Obb {
    /// Centre (x, z) in metres.
    pub center: [f64; 2],
    /// Yaw in radians.
    pub yaw: f64,
    /// Half extents (forward, right) in metres.
    pub half: [f64; 2],
}

impl Obb {
    /// An axis-aligned rectangle from its corners.
    pub fn aligned(min: [f64; 2], max: [f64; 2]) -> Self {
        Obb {
            center: [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0],
            yaw: 0.0,
            half: [(max[0] - min[0]) / 2.0, (max[1] - min[1]) / 2.0],
        }
    }

    /// The forward and right unit axes (CORE-MATH's correctly rounded cos and sin).
    pub fn axes(&self) -> ([f64; 2], [f64; 2]) {
        let (c, s) = (core_math::cos(self.yaw), core_math::sin(self.yaw));
        ([c, -s], [s, c])
    }

    /// A point in the rectangle's frame: (along forward, along right) from its centre.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (f, r) = self.axes();
        let d = [p[0] - self.center[0], p[1] - self.center[1]];
        [d[0] * f[0] + d[1] * f[1], d[0] * r[0] + d[1] * r[1]]
    }

    /// A direction in the rectangle's frame.
    pub fn dir_to_local(&self, v: [f64; 2]) -> [f64; 2] {
        let (f, r) = self.axes();
        [v[0] * f[0] + v[1] * f[1], v[0] * r[0] + v[1] * r[1]]
    }

    /// A point of the rectangle's frame in the world.
    pub fn to_world(&self, local: [f64; 2]) -> [f64; 2] {
        let (f, r) = self.axes();
        [self.center[0] + local[0] * f[0] + local[1] * r[0], self.center[1] + local[0] * f[1] + local[1] * r[1]]
    }

    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let l = self.to_local(p);
        let dx = (l[0].abs() - self.half[0]).max(0.0);
        let dz = (l[1].abs() - self.half[1]).max(0.0);
        (dx * dx + dz * dz).sqrt()
    }

    /// The four corners, counter-clockwise from (back, left).
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let [a, b] = self.half;
        [[-a, -b], [a, -b], [a, b], [-a, b]].map(|l| self.to_world(l))
    }

    /// The axis-aligned bounds `(min, max)` of the rectangle grown by `margin`.
    pub fn bounds(&self, margin: f64) -> ([f64; 2], [f64; 2]) {
        let c = self.corners();
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for p in c {
            for k in 0..2 {
                min[k] = min[k].min(p[k] - margin);
                max[k] = max[k].max(p[k] + margin);
            }
        }
        (min, max)
    }

    /// Whether two rectangles overlap (separating-axis test on their four axes).
    pub fn overlaps(&self, other: &Obb) -> bool {
        let (a, b) = (self.corners(), other.corners());
        let axes = [self.axes().0, self.axes().1, other.axes().0, other.axes().1];
        axes.iter().all(|ax| {
            let project = |ps: &[[f64; 2]; 4]| {
                ps.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let v = p[0] * ax[0] + p[1] * ax[1];
                    (lo.min(v), hi.max(v))
                })
            };
            let ((alo, ahi), (blo, bhi)) = (project(&a), project(&b));
            ahi > blo && bhi > alo
        })
    }
}

/// Whether the segment `p → q` passes through the interior of `obb` (slab test in its frame).
pub fn segment_hits_obb(p: [f64; 2], q: [f64; 2], obb: &Obb) -> bool {
    let a = obb.to_local(p);
    let d = obb.dir_to_local([q[0] - p[0], q[1] - p[1]]);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..2 {
        let h = obb.half[k];
        if d[k] == 0.0 {
            if a[k].abs() >= h {
                return false;
            }
        } else {
            let (mut lo, mut hi) = ((-h - a[k]) / d[k], (h - a[k]) / d[k]);
            if lo > hi {
                std::mem::swap(&mut lo, &mut hi);
            }
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if t0 >= t1 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_and_overlap_of_a_turned_rectangle() {
        let r = Obb { center: [1.0, 1.0], yaw: std::f64::consts::FRAC_PI_2, half: [0.5, 0.25] };
        // Turned by 90°: forward is −z, so the rectangle spans x ± 0.25, z ± 0.5.
        assert!((r.distance([1.0, 2.0]) - 0.5).abs() < 1e-12);
        assert!((r.distance([2.0, 1.0]) - 0.75).abs() < 1e-12);
        assert_eq!(r.distance([1.1, 1.4]), 0.0);
        assert!(r.overlaps(&Obb::aligned([1.2, 0.0], [2.0, 0.6])));
        assert!(!r.overlaps(&Obb::aligned([1.3, 0.0], [2.0, 0.6])));
        assert!(segment_hits_obb([0.0, 1.0], [2.0, 1.0], &r));
        assert!(!segment_hits_obb([0.0, 0.4], [2.0, 0.4], &r));
    }
}
