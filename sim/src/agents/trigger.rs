//! Start triggers and scripted walks: a pedestrian with a trigger stands where it spawned until
//! the trigger fires; a scripted pedestrian (a Euro NCAP target on its propulsion system) then
//! follows its path on a fixed speed profile and reacts to nothing.

use glam::DVec2;

use crate::geometry::Path;

/// When a standing pedestrian starts walking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartTrigger {
    /// At this simulation time (s).
    AtTime {
        /// Start time (s).
        at_s: f64,
    },
    /// When the ego's centre comes within this distance of the pedestrian (m).
    EgoWithin {
        /// Distance (m).
        distance_m: f64,
    },
    /// When the ego's front, at its current speed, would reach `ego_s_m` (arc length along the
    /// ego's route) within `tta_s`.
    EgoTimeToArrival {
        /// Arc length of the conflict point along the ego's route (m).
        ego_s_m: f64,
        /// Time to arrival (s).
        tta_s: f64,
    },
    /// Synchronised (OpenSCENARIO's SynchronizeAction): the pedestrian, which needs `walk_s` from
    /// its start to its conflict point, starts so that it gets there when the ego's front would
    /// reach `ego_s_m` at its current speed.
    Sync {
        /// Arc length of the conflict point along the ego's route (m).
        ego_s_m: f64,
        /// Time the pedestrian needs from standing to the conflict point (s).
        walk_s: f64,
    },
}

/// What a trigger knows of the ego.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoView {
    /// Centre position (m).
    pub position: DVec2,
    /// Arc length of the ego's front along its route (m).
    pub front_s_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// Longitudinal acceleration during the last tick (m/s²).
    pub accel_mps2: f64,
}

impl EgoView {
    /// Time until the front reaches arc length `s` at the current speed (s; infinite when
    /// standing or past it).
    pub fn time_to(&self, s: f64) -> f64 {
        let ahead = s - self.front_s_m;
        if self.speed_mps > 1e-6 && ahead >= 0.0 {
            ahead / self.speed_mps
        } else {
            f64::INFINITY
        }
    }
}

impl StartTrigger {
    /// `Some(head start in s)` when the trigger fires at time `now_s` for a pedestrian at `p`
    /// (a synchronised start gets the part of the tick it is late by, at most `dt_s`).
    pub fn fires(&self, now_s: f64, dt_s: f64, p: DVec2, ego: Option<&EgoView>) -> Option<f64> {
        match *self {
            StartTrigger::AtTime { at_s } => (now_s + 1e-9 >= at_s).then_some(0.0),
            StartTrigger::EgoWithin { distance_m } => ego
                .filter(|e| e.position.distance(p) <= distance_m)
                .map(|_| 0.0),
            StartTrigger::EgoTimeToArrival { ego_s_m, tta_s } => {
                ego.filter(|e| e.time_to(ego_s_m) <= tta_s).map(|_| 0.0)
            }
            StartTrigger::Sync { ego_s_m, walk_s } => ego.and_then(|e| {
                let t = e.time_to(ego_s_m);
                (t <= walk_s).then(|| (walk_s - t).clamp(0.0, dt_s))
            }),
        }
    }
}

/// A fixed speed profile along the pedestrian's path: uniform acceleration from standing over
/// `accel_distance_m` to `speed_mps`, then constant speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedProfile {
    /// Speed after the acceleration (m/s).
    pub speed_mps: f64,
    /// Distance over which it accelerates from standing (m).
    pub accel_distance_m: f64,
}

impl SpeedProfile {
    fn accel_time_s(&self) -> f64 {
        2.0 * self.accel_distance_m / self.speed_mps.max(1e-9)
    }

    /// Distance covered `t` after the start (m).
    pub fn distance_at(&self, t: f64) -> f64 {
        let t = t.max(0.0);
        let ta = self.accel_time_s();
        if t < ta {
            0.5 * self.speed_mps / ta * t * t
        } else {
            self.accel_distance_m + self.speed_mps * (t - ta)
        }
    }

    /// Time after the start at which the distance `d` is covered (s).
    pub fn time_to_cover(&self, d: f64) -> f64 {
        let d = d.max(0.0);
        let ta = self.accel_time_s();
        if d < self.accel_distance_m {
            (2.0 * d * ta / self.speed_mps.max(1e-9)).sqrt()
        } else {
            ta + (d - self.accel_distance_m) / self.speed_mps.max(1e-9)
        }
    }
}

/// A scripted walk: the profile and how far along it the walk is (in profile time).
#[derive(Clone, Debug)]
pub struct ScriptedWalk {
    /// The path (the pedestrian's waypoints).
    pub path: Path,
    /// Its speed profile.
    pub profile: SpeedProfile,
    /// Profile time reached (s).
    pub elapsed_s: f64,
    /// Synchronised walk: the conflict point's arc length along the ego's route (m) and the
    /// profile time at which the pedestrian is there (s).
    pub sync: Option<(f64, f64)>,
    /// The rate of the last tick.
    pub last_rate: f64,
    /// Whether the ego has reacted (braked): from then on the rate no longer follows it.
    pub released: bool,
}

/// Slowest and fastest a synchronised walk runs against its profile.
const SYNC_RATE: (f64, f64) = (0.5, 1.5);

/// Ego deceleration that counts as a reaction and ends the synchronisation (m/s²).
pub const SYNC_RELEASE_DECEL_MPS2: f64 = 1.0;

impl ScriptedWalk {
    /// How fast the profile runs this tick: 1, or for a synchronised walk before its conflict
    /// point the rate that brings it there when the ego's front would get there at its current
    /// speed (OpenSCENARIO's SynchronizeAction keeps adjusting the same way) — until the ego
    /// brakes harder than [`SYNC_RELEASE_DECEL_MPS2`]: then the walk keeps its last rate, as a
    /// test target's motion does not depend on the vehicle's reaction.
    pub fn rate(&mut self, ego: Option<&EgoView>) -> f64 {
        if self.sync.is_some() && ego.is_some_and(|e| e.accel_mps2 < -SYNC_RELEASE_DECEL_MPS2) {
            self.released = true;
        }
        if self.released {
            return self.last_rate;
        }
        self.last_rate = self.sync_rate(ego);
        self.last_rate
    }

    fn sync_rate(&self, ego: Option<&EgoView>) -> f64 {
        match (self.sync, ego) {
            (Some((ego_s_m, walk_s)), Some(e)) if self.elapsed_s < walk_s => {
                let t = e.time_to(ego_s_m);
                if t.is_finite() && t > 1e-3 {
                    ((walk_s - self.elapsed_s) / t).clamp(SYNC_RATE.0, SYNC_RATE.1)
                } else {
                    1.0
                }
            }
            _ => 1.0,
        }
    }

    /// The velocity that takes a pedestrian at `p` to its scripted position one tick on, with
    /// the profile running at `rate`, and whether the walk is over then.
    pub fn step(&mut self, p: DVec2, dt_s: f64, rate: f64) -> (DVec2, bool) {
        self.elapsed_s += dt_s * rate;
        let s = self.profile.distance_at(self.elapsed_s);
        let (target, _) = self.path.sample(s);
        ((target - p) / dt_s, s >= self.path.length())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_accelerates_over_its_distance_then_holds_speed() {
        let p = SpeedProfile {
            speed_mps: 5.0 / 3.6,
            accel_distance_m: 1.0,
        };
        let ta = 2.0 / p.speed_mps;
        assert!((p.distance_at(ta) - 1.0).abs() < 1e-12);
        assert!((p.distance_at(ta + 2.0) - (1.0 + 2.0 * p.speed_mps)).abs() < 1e-12);
        for d in [0.0, 0.3, 1.0, 4.0] {
            assert!((p.distance_at(p.time_to_cover(d)) - d).abs() < 1e-9, "{d}");
        }
        let instant = SpeedProfile {
            speed_mps: 1.0,
            accel_distance_m: 0.0,
        };
        assert!((instant.distance_at(3.0) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn sync_fires_when_the_ego_is_no_further_than_the_walk_and_gives_the_late_part() {
        let ego = |front| EgoView {
            position: DVec2::ZERO,
            front_s_m: front,
            speed_mps: 10.0,
            accel_mps2: 0.0,
        };
        let t = StartTrigger::Sync {
            ego_s_m: 100.0,
            walk_s: 4.0,
        };
        assert_eq!(t.fires(0.0, 0.1, DVec2::ZERO, Some(&ego(50.0))), None);
        let head = t
            .fires(0.0, 0.1, DVec2::ZERO, Some(&ego(60.5)))
            .expect("fires");
        assert!((head - 0.05).abs() < 1e-9, "{head}");
        assert_eq!(t.fires(0.0, 0.1, DVec2::ZERO, None), None);
        assert_eq!(t.fires(0.0, 0.1, DVec2::ZERO, Some(&ego(120.0))), None);
    }

    #[test]
    fn a_synchronised_walk_stops_following_the_ego_once_it_brakes() {
        let mut walk = ScriptedWalk {
            path: Path::new(vec![DVec2::ZERO, DVec2::new(0.0, 10.0)]),
            profile: SpeedProfile {
                speed_mps: 1.0,
                accel_distance_m: 0.0,
            },
            elapsed_s: 0.0,
            sync: Some((50.0, 5.0)),
            last_rate: 1.0,
            released: false,
        };
        let ego = |front_s_m, speed_mps, accel_mps2| EgoView {
            position: DVec2::ZERO,
            front_s_m,
            speed_mps,
            accel_mps2,
        };
        // 40 m at 10 m/s: 4 s for 5 s of walk, so the walk runs at 1.25.
        assert!((walk.rate(Some(&ego(10.0, 10.0, 0.0))) - 1.25).abs() < 1e-9);
        // The ego brakes: slower arrival, but the walk keeps its rate.
        assert!((walk.rate(Some(&ego(11.0, 5.0, -6.0))) - 1.25).abs() < 1e-9);
        assert!((walk.rate(Some(&ego(11.5, 4.0, 0.0))) - 1.25).abs() < 1e-9);
    }
}
