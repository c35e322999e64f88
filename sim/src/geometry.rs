//! Planar geometry helpers on `DVec2` (world frame, metres).

use glam::DVec2;

/// The point of the segment `a`–`b` nearest to `p`.
pub fn closest_on_segment(p: DVec2, a: DVec2, b: DVec2) -> DVec2 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + ab * t
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    closest_on_segment(p, a, b).distance(p)
}

/// Distance from `p` to an oriented box (centre, heading, half extents along and across the
/// heading); 0 inside it.
pub fn point_box_distance(p: DVec2, centre: DVec2, heading_rad: f64, half: DVec2) -> f64 {
    let u = DVec2::from_angle(heading_rad);
    let d = p - centre;
    let local = DVec2::new(d.dot(u), d.dot(u.perp()));
    (local.abs() - half).max(DVec2::ZERO).length()
}

/// Heading (rad, from +x, counter-clockwise) of the vector `v`.
pub fn heading_of(v: DVec2) -> f64 {
    v.y.atan2(v.x)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// Polyline length (m).
pub fn polyline_length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// `n ≥ 2` points spaced evenly by arc length along `points`.
pub fn resample(points: &[DVec2], n: usize) -> Vec<DVec2> {
    if points.len() < 2 || n < 2 {
        return points.to_vec();
    }
    let total = polyline_length(points);
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    let mut seg_start = 0.0;
    for i in 0..n {
        let s = total * i as f64 / (n - 1) as f64;
        while seg + 1 < points.len() - 1 && seg_start + points[seg].distance(points[seg + 1]) < s {
            seg_start += points[seg].distance(points[seg + 1]);
            seg += 1;
        }
        let len = points[seg].distance(points[seg + 1]);
        let t = if len > 0.0 {
            ((s - seg_start) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(points[seg].lerp(points[seg + 1], t));
    }
    out
}

/// A polyline with cumulative arc length, for projecting points and sampling by distance.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Path {
    /// Vertices (world frame, m).
    pub points: Vec<DVec2>,
    /// Arc length at each vertex (m).
    pub s: Vec<f64>,
}

impl Path {
    /// Builds a path, dropping consecutive duplicate vertices.
    pub fn new(points: Vec<DVec2>) -> Self {
        let mut pts: Vec<DVec2> = Vec::with_capacity(points.len());
        for p in points {
            if pts.last().is_none_or(|q| q.distance(p) > 1e-9) {
                pts.push(p);
            }
        }
        let mut s = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                acc += pts[i - 1].distance(*p);
            }
            s.push(acc);
        }
        Self { points: pts, s }
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Point and unit tangent at arc length `s` (clamped to the path).
    pub fn sample(&self, s: f64) -> (DVec2, DVec2) {
        match self.points.len() {
            0 => (DVec2::ZERO, DVec2::X),
            1 => (self.points[0], DVec2::X),
            n => {
                let s = s.clamp(0.0, self.length());
                let i = match self.s.binary_search_by(|v| v.total_cmp(&s)) {
                    Ok(i) => i.min(n - 2),
                    Err(i) => i.saturating_sub(1).min(n - 2),
                };
                let a = self.points[i];
                let b = self.points[i + 1];
                let len = self.s[i + 1] - self.s[i];
                let t = if len > 0.0 {
                    (s - self.s[i]) / len
                } else {
                    0.0
                };
                (a.lerp(b, t), (b - a).normalize_or(DVec2::X))
            }
        }
    }

    /// Arc length and signed lateral offset (left positive) of the closest point to `p`.
    pub fn project(&self, p: DVec2) -> (f64, f64) {
        self.project_range(p, 0, self.points.len().saturating_sub(1))
    }

    /// Like [`Path::project`], searching only the part of the path within
    /// `[s_hint − 2 m, s_hint + window_m]` (cost independent of the path's length).
    pub fn project_near(&self, p: DVec2, s_hint: f64, window_m: f64) -> (f64, f64) {
        let n = self.points.len().saturating_sub(1);
        let lo = self
            .s
            .partition_point(|&s| s < s_hint - 2.0)
            .saturating_sub(1);
        let hi = self.s.partition_point(|&s| s <= s_hint + window_m).min(n);
        self.project_range(p, lo, hi.max(lo + 1).min(n))
    }

    /// The part of the path from arc length `s` on.
    pub fn after(&self, s: f64) -> Path {
        let (start, _) = self.sample(s);
        let mut points = vec![start];
        points.extend(
            self.points
                .iter()
                .zip(&self.s)
                .filter(|(_, si)| **si > s)
                .map(|(p, _)| *p),
        );
        Path::new(points)
    }

    /// Where the polyline `other` first crosses this path shifted sideways by `offset_m` (left
    /// positive): arc lengths `(along this path, along other)`.
    pub fn crossing(&self, other: &[DVec2], offset_m: f64) -> Option<(f64, f64)> {
        let mut along_other = 0.0;
        for w in other.windows(2) {
            let (c, d) = (w[0], w[1]);
            let cd = d - c;
            let mut best: Option<(f64, f64)> = None;
            for (i, seg) in self.points.windows(2).enumerate() {
                let ab = seg[1] - seg[0];
                let n = ab.normalize_or_zero().perp() * offset_m;
                let a = seg[0] + n;
                let den = ab.perp_dot(cd);
                if den.abs() < 1e-12 {
                    continue;
                }
                let t = (c - a).perp_dot(cd) / den;
                let u = (c - a).perp_dot(ab) / den;
                if (-1e-9..=1.0 + 1e-9).contains(&t)
                    && (-1e-9..=1.0 + 1e-9).contains(&u)
                    && best.is_none_or(|(_, bu)| u < bu)
                {
                    best = Some((self.s[i] + t * ab.length(), u));
                }
            }
            if let Some((s, u)) = best {
                return Some((s, along_other + u * cd.length()));
            }
            along_other += cd.length();
        }
        None
    }

    fn project_range(&self, p: DVec2, lo: usize, hi: usize) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for i in lo..hi {
            let a = self.points[i];
            let b = self.points[i + 1];
            let ab = b - a;
            let len2 = ab.length_squared();
            let t = if len2 > 0.0 {
                ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + ab * t;
            let d = q.distance(p);
            if d < best.0 {
                let lat = ab.perp_dot(p - a).signum() * d;
                best = (d, self.s[i] + t * len2.sqrt(), lat);
            }
        }
        (best.1, best.2)
    }
}

/// Whether two oriented boxes (centre, heading, half extents along and across the heading)
/// overlap, by the separating-axis test; touching edges count as overlap.
pub fn boxes_overlap(a: (DVec2, f64, DVec2), b: (DVec2, f64, DVec2)) -> bool {
    let axes = |h: f64| {
        let u = DVec2::from_angle(h);
        [u, u.perp()]
    };
    let (ua, ub) = (axes(a.1), axes(b.1));
    let d = b.0 - a.0;
    let radius = |axes: [DVec2; 2], half: DVec2, n: DVec2| {
        half.x * axes[0].dot(n).abs() + half.y * axes[1].dot(n).abs()
    };
    ua.iter()
        .chain(&ub)
        .all(|&n| d.dot(n).abs() <= radius(ua, a.2, n) + radius(ub, b.2, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_box_distance_is_zero_inside_and_euclidean_outside() {
        let half = DVec2::new(2.0, 1.0);
        let h = std::f64::consts::FRAC_PI_2;
        // A 4 × 2 m box along +y at the origin.
        assert_eq!(
            point_box_distance(DVec2::new(0.5, 1.5), DVec2::ZERO, h, half),
            0.0
        );
        assert!(
            (point_box_distance(DVec2::new(3.0, 0.0), DVec2::ZERO, h, half) - 2.0).abs() < 1e-12
        );
        let corner = point_box_distance(DVec2::new(4.0, 6.0), DVec2::ZERO, h, half);
        assert!((corner - 5.0).abs() < 1e-12, "{corner}");
    }

    #[test]
    fn crossings_with_an_offset_path_and_tails() {
        let road = Path::new(vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(50.0, 0.0),
            DVec2::new(100.0, 0.0),
        ]);
        let walk = [DVec2::new(70.0, -5.0), DVec2::new(70.0, 5.0)];
        let (s, u) = road.crossing(&walk, 0.0).expect("crosses");
        assert!((s - 70.0).abs() < 1e-9 && (u - 5.0).abs() < 1e-9, "{s} {u}");
        let (s, u) = road.crossing(&walk, -0.95).expect("crosses");
        assert!(
            (s - 70.0).abs() < 1e-9 && (u - 4.05).abs() < 1e-9,
            "{s} {u}"
        );
        assert!(
            road.crossing(&[DVec2::new(0.0, 5.0), DVec2::new(9.0, 5.0)], 0.0)
                .is_none()
        );
        let tail = road.after(30.0);
        assert!((tail.length() - 70.0).abs() < 1e-9);
        assert!((tail.points[0] - DVec2::new(30.0, 0.0)).length() < 1e-12);
    }

    #[test]
    fn segment_distance_clamps_to_endpoints() {
        let a = DVec2::new(0.0, 0.0);
        let b = DVec2::new(10.0, 0.0);
        assert!((point_segment_distance(DVec2::new(5.0, 3.0), a, b) - 3.0).abs() < 1e-12);
        assert!((point_segment_distance(DVec2::new(-4.0, 3.0), a, b) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn path_project_and_sample_round_trip() {
        let p = Path::new(vec![
            DVec2::ZERO,
            DVec2::new(10.0, 0.0),
            DVec2::new(10.0, 10.0),
        ]);
        assert_eq!(p.length(), 20.0);
        let (s, lat) = p.project(DVec2::new(4.0, 1.0));
        assert!((s - 4.0).abs() < 1e-12 && (lat - 1.0).abs() < 1e-12);
        let (q, t) = p.sample(15.0);
        assert!(q.distance(DVec2::new(10.0, 5.0)) < 1e-12 && t.distance(DVec2::Y) < 1e-12);
    }

    #[test]
    fn oriented_boxes_overlap_by_separating_axes() {
        let unit = DVec2::splat(0.5);
        assert!(boxes_overlap(
            (DVec2::ZERO, 0.0, unit),
            (DVec2::new(0.9, 0.0), 0.0, unit)
        ));
        assert!(!boxes_overlap(
            (DVec2::ZERO, 0.0, unit),
            (DVec2::new(1.1, 0.0), 0.0, unit)
        ));
        // Rotated 45°: the corner reaches 0.5 + 0.707 along x.
        let q = std::f64::consts::FRAC_PI_4;
        assert!(boxes_overlap(
            (DVec2::ZERO, 0.0, unit),
            (DVec2::new(1.15, 0.0), q, unit)
        ));
        assert!(!boxes_overlap(
            (DVec2::ZERO, 0.0, unit),
            (DVec2::new(1.25, 0.0), q, unit)
        ));
        // Diagonal offset that the axis-aligned extents alone would call overlapping.
        assert!(!boxes_overlap(
            (DVec2::ZERO, q, unit),
            (DVec2::new(0.9, 0.9), q, unit)
        ));
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 10.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
