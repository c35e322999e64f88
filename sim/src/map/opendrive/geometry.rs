//! OpenDRIVE reference lines (lines, arcs, spirals, parametric cubics) and cubic polynomials in s.

use glam::DVec2;

/// The shape of one `<geometry>` record.
#[derive(Clone, Debug, PartialEq)]
pub enum Curve {
    /// `<line/>`.
    Line,
    /// `<arc curvature>` (1/m, positive to the left).
    Arc(f64),
    /// `<spiral curvStart curvEnd>`: curvature linear in s.
    Spiral(f64, f64),
    /// `<paramPoly3>`: u(p), v(p) cubics in the record's local frame; `normalized` when p runs 0…1
    /// instead of 0…length.
    ParamPoly3 {
        /// aU, bU, cU, dU.
        u: [f64; 4],
        /// aV, bV, cV, dV.
        v: [f64; 4],
        /// `pRange="normalized"`.
        normalized: bool,
    },
}

/// One `<geometry>` record of a plan view.
#[derive(Clone, Debug)]
pub struct Geometry {
    /// Start s along the road (m).
    pub s: f64,
    /// Start point (m).
    pub start: DVec2,
    /// Start heading (rad).
    pub hdg: f64,
    /// Length (m).
    pub length: f64,
    /// The shape.
    pub curve: Curve,
}

impl Geometry {
    /// Point and heading at `ds` metres into the record (clamped to it).
    pub fn pose(&self, ds: f64) -> (DVec2, f64) {
        let ds = ds.clamp(0.0, self.length);
        match self.curve {
            Curve::Line => (self.start + DVec2::from_angle(self.hdg) * ds, self.hdg),
            Curve::Arc(k) if k.abs() < 1e-12 => {
                (self.start + DVec2::from_angle(self.hdg) * ds, self.hdg)
            }
            Curve::Arc(k) => {
                let h = self.hdg + k * ds;
                let local = DVec2::new(h.sin() - self.hdg.sin(), self.hdg.cos() - h.cos()) / k;
                (self.start + local, h)
            }
            Curve::Spiral(k0, k1) => {
                let c = if self.length > 0.0 {
                    (k1 - k0) / self.length
                } else {
                    0.0
                };
                let heading = |x: f64| self.hdg + k0 * x + 0.5 * c * x * x;
                (self.start + integrate_heading(heading, ds), heading(ds))
            }
            Curve::ParamPoly3 { u, v, normalized } => {
                let p = if normalized && self.length > 0.0 {
                    ds / self.length
                } else {
                    ds
                };
                let (pu, pv) = (cubic(&u, p), cubic(&v, p));
                let (du, dv) = (cubic_slope(&u, p), cubic_slope(&v, p));
                let local = DVec2::new(pu, pv);
                let rot = DVec2::from_angle(self.hdg);
                let h = if du == 0.0 && dv == 0.0 {
                    self.hdg
                } else {
                    self.hdg + dv.atan2(du)
                };
                (self.start + rot.rotate(local), h)
            }
        }
    }

    /// Largest |curvature| on the record (1/m); paramPoly3 reports `None` (sampled densely).
    pub fn max_curvature(&self) -> Option<f64> {
        match self.curve {
            Curve::Line => Some(0.0),
            Curve::Arc(k) => Some(k.abs()),
            Curve::Spiral(k0, k1) => Some(k0.abs().max(k1.abs())),
            Curve::ParamPoly3 { .. } => None,
        }
    }
}

/// ∫₀^len (cos θ(x), sin θ(x)) dx by composite Simpson's rule on ≤ 0.1 m steps.
fn integrate_heading(theta: impl Fn(f64) -> f64, len: f64) -> DVec2 {
    if len <= 0.0 {
        return DVec2::ZERO;
    }
    let n = (((len / 0.1).ceil() as usize).max(1)) * 2;
    let h = len / n as f64;
    let f = |x: f64| DVec2::from_angle(theta(x));
    let mut sum = f(0.0) + f(len);
    for i in 1..n {
        let w = if i % 2 == 1 { 4.0 } else { 2.0 };
        sum += f(i as f64 * h) * w;
    }
    sum * (h / 3.0)
}

fn cubic(c: &[f64; 4], p: f64) -> f64 {
    c[0] + p * (c[1] + p * (c[2] + p * c[3]))
}

fn cubic_slope(c: &[f64; 4], p: f64) -> f64 {
    c[1] + p * (2.0 * c[2] + p * 3.0 * c[3])
}

/// A road's plan view: its geometry records in s order.
#[derive(Clone, Debug, Default)]
pub struct PlanView(pub Vec<Geometry>);

impl PlanView {
    /// Reference-line point and heading at `s` (clamped to the plan view).
    pub fn pose(&self, s: f64) -> (DVec2, f64) {
        let i = self
            .0
            .partition_point(|g| g.s <= s)
            .saturating_sub(1)
            .min(self.0.len().saturating_sub(1));
        match self.0.get(i) {
            Some(g) => g.pose(s - g.s),
            None => (DVec2::ZERO, 0.0),
        }
    }

    /// The record that holds `s`.
    pub fn at(&self, s: f64) -> Option<&Geometry> {
        let i = self.0.partition_point(|g| g.s <= s).checked_sub(1)?;
        self.0.get(i)
    }
}

/// One cubic record `a + b·ds + c·ds² + d·ds³` starting at `s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Poly3 {
    /// Where the record starts (m; a road's s, or a lane section's sOffset).
    pub s: f64,
    /// Coefficients a, b, c, d.
    pub coef: [f64; 4],
}

/// A piecewise cubic in s (lane widths, lane offsets); zero before its first record.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Piecewise(pub Vec<Poly3>);

impl Piecewise {
    /// The value at `s`.
    pub fn at(&self, s: f64) -> f64 {
        let i = self.0.partition_point(|r| r.s <= s);
        match i.checked_sub(1).and_then(|i| self.0.get(i)) {
            Some(r) => cubic(&r.coef, s - r.s),
            None => 0.0,
        }
    }

    /// Whether every record is linear (c = d = 0).
    pub fn is_linear(&self) -> bool {
        self.0.iter().all(|r| r.coef[2] == 0.0 && r.coef[3] == 0.0)
    }

    /// Where records start (m).
    pub fn breaks(&self) -> impl Iterator<Item = f64> + '_ {
        self.0.iter().map(|r| r.s)
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;

    fn geo(curve: Curve, length: f64) -> Geometry {
        Geometry {
            s: 0.0,
            start: DVec2::new(1.0, 2.0),
            hdg: 0.3,
            length,
            curve,
        }
    }

    #[test]
    fn an_arc_is_a_circle() {
        // A quarter circle of radius 10 m to the left: centre 10 m left of the start.
        let g = geo(Curve::Arc(0.1), 10.0 * FRAC_PI_2);
        let centre = g.start + DVec2::from_angle(0.3 + FRAC_PI_2) * 10.0;
        for i in 0..=20 {
            let (p, h) = g.pose(g.length * i as f64 / 20.0);
            assert!((p.distance(centre) - 10.0).abs() < 1e-12, "{p}");
            assert!((h - (0.3 + 0.1 * g.length * i as f64 / 20.0)).abs() < 1e-12);
        }
        let (end, h) = g.pose(g.length);
        assert!((h - (0.3 + FRAC_PI_2)).abs() < 1e-12);
        assert!((end - (centre + DVec2::from_angle(0.3) * 10.0)).length() < 1e-12);
    }

    #[test]
    fn a_spiral_of_constant_curvature_matches_the_arc_and_a_clothoid_its_fresnel_value() {
        let arc = geo(Curve::Arc(0.05), 40.0);
        let spiral = geo(Curve::Spiral(0.05, 0.05), 40.0);
        for ds in [0.0, 7.3, 25.0, 40.0] {
            let (a, ha) = arc.pose(ds);
            let (s, hs) = spiral.pose(ds);
            assert!(
                a.distance(s) < 1e-9 && (ha - hs).abs() < 1e-12,
                "{ds}: {a} {s}"
            );
        }
        // Clothoid from zero curvature, k = s / A² with A² = L / k₁: its end point is
        // A·√π·(C(t), S(t)) with t = L / (A·√π); for t = 1, C(1) = 0.779893, S(1) = 0.438259.
        let a2 = 100.0 / PI;
        let len = a2.sqrt() * PI.sqrt();
        let mut g = geo(Curve::Spiral(0.0, len / a2), len);
        g.start = DVec2::ZERO;
        g.hdg = 0.0;
        let (p, h) = g.pose(len);
        let scale = a2.sqrt() * PI.sqrt();
        assert!((p.x - scale * 0.779_893_400_4).abs() < 1e-6, "{p}");
        assert!((p.y - scale * 0.438_259_147_4).abs() < 1e-6, "{p}");
        assert!((h - len * len / (2.0 * a2)).abs() < 1e-12);
    }

    #[test]
    fn a_param_poly3_line_and_the_plan_view_lookup() {
        let g = Geometry {
            s: 5.0,
            start: DVec2::new(10.0, 0.0),
            hdg: FRAC_PI_2,
            length: 4.0,
            curve: Curve::ParamPoly3 {
                u: [0.0, 1.0, 0.0, 0.0],
                v: [0.0, 0.0, 0.0, 0.0],
                normalized: false,
            },
        };
        let first = Geometry {
            s: 0.0,
            start: DVec2::new(5.0, 0.0),
            hdg: 0.0,
            length: 5.0,
            curve: Curve::Line,
        };
        let pv = PlanView(vec![first, g]);
        let (p, h) = pv.pose(7.0);
        assert!(p.distance(DVec2::new(10.0, 2.0)) < 1e-12 && (h - FRAC_PI_2).abs() < 1e-12);
        let (p, _) = pv.pose(2.0);
        assert!(p.distance(DVec2::new(7.0, 0.0)) < 1e-12);
        // Past the end: clamped to the last record's end.
        assert!(pv.pose(100.0).0.distance(DVec2::new(10.0, 4.0)) < 1e-12);
    }

    #[test]
    fn piecewise_cubics_pick_their_record() {
        let w = Piecewise(vec![
            Poly3 {
                s: 0.0,
                coef: [3.0, 0.0, 0.0, 0.0],
            },
            Poly3 {
                s: 10.0,
                coef: [3.0, 0.1, 0.0, 0.001],
            },
        ]);
        assert_eq!(w.at(-1.0), 0.0);
        assert_eq!(w.at(5.0), 3.0);
        assert!((w.at(12.0) - (3.0 + 0.2 + 0.008)).abs() < 1e-12);
        assert!(!w.is_linear());
    }
}
