//! The agent frame: origin at the focal pedestrian's last observed position p_T, rotated by
//! θ = π/2 − h (h = heading of p_T − p_{T−1}) so the pedestrian faces +y. Row-vector convention
//! as in the official code: v' = v·R, R = [[cos θ, sin θ], [−sin θ, cos θ]].

use glam::DVec2;

/// World ↔ agent frame transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentFrame {
    /// p_T (world, m).
    pub origin: DVec2,
    /// θ (rad).
    pub theta: f64,
    cos: f64,
    sin: f64,
}

impl AgentFrame {
    /// The frame at `last` with heading from `prev` to `last`.
    pub fn from_last_two(prev: DVec2, last: DVec2) -> Self {
        let d = last - prev;
        Self::new(last, std::f64::consts::FRAC_PI_2 - d.y.atan2(d.x))
    }

    /// A frame with the given origin and rotation.
    pub fn new(origin: DVec2, theta: f64) -> Self {
        Self {
            origin,
            theta,
            cos: theta.cos(),
            sin: theta.sin(),
        }
    }

    /// World point → agent frame.
    pub fn to_agent(&self, p: DVec2) -> DVec2 {
        let v = p - self.origin;
        DVec2::new(
            v.x * self.cos - v.y * self.sin,
            v.x * self.sin + v.y * self.cos,
        )
    }

    /// Agent-frame point → world.
    pub fn to_world(&self, q: DVec2) -> DVec2 {
        DVec2::new(
            q.x * self.cos + q.y * self.sin,
            -q.x * self.sin + q.y * self.cos,
        ) + self.origin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_maps_to_plus_y_and_round_trips() {
        let f = AgentFrame::from_last_two(DVec2::new(1.0, 1.0), DVec2::new(2.0, 2.0));
        let ahead = f.to_agent(DVec2::new(3.0, 3.0));
        assert!(ahead.x.abs() < 1e-12 && (ahead.y - 2f64.sqrt()).abs() < 1e-12);
        let p = DVec2::new(-4.0, 7.5);
        assert!(f.to_world(f.to_agent(p)).distance(p) < 1e-12);
    }
}
