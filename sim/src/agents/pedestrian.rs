//! Pedestrians: holonomic walkers following waypoints, with social-force avoidance of other
//! pedestrians and optional wait-at-kerb gap acceptance.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::AgentGrid;
use crate::components::{AgentId, AgentKind, Pose, Velocity};
use crate::world::Clock;

/// Distance at which a waypoint counts as reached (m).
const WAYPOINT_RADIUS_M: f64 = 0.3;
/// Relaxation time toward the desired velocity (s).
const RELAXATION_S: f64 = 0.5;
/// Social-force strength (m/s²) and range (m) (Helbing & Molnár 1995).
const SOCIAL_A_MPS2: f64 = 2.0;
const SOCIAL_B_M: f64 = 0.3;
/// Sum of two pedestrians' radii (m).
const BODY_DIAMETER_M: f64 = 0.6;
/// Neighbours considered by the social force (m).
const SOCIAL_RANGE_M: f64 = 2.0;

/// Gap acceptance at a kerb: before leaving waypoint `at_waypoint`, wait until every approaching
/// vehicle is at least `min_gap_s` away from the pedestrian's crossing line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KerbWait {
    /// Index of the kerb waypoint.
    pub at_waypoint: usize,
    /// Smallest accepted time gap (s).
    pub min_gap_s: f64,
}

/// Walking state of a pedestrian.
#[derive(Component, Clone, Debug)]
pub struct PedestrianBehaviour {
    /// Waypoints (world frame, m).
    pub waypoints: Vec<DVec2>,
    /// Index of the waypoint walked toward.
    pub next: usize,
    /// Desired speed (m/s).
    pub desired_speed_mps: f64,
    /// Top speed (m/s).
    pub max_speed_mps: f64,
    /// Largest acceleration magnitude (m/s²).
    pub max_accel_mps2: f64,
    /// Optional gap acceptance.
    pub kerb_wait: Option<KerbWait>,
    /// Whether the gap at the kerb was accepted.
    pub gap_accepted: bool,
}

impl PedestrianBehaviour {
    /// A walker at `speed_mps` along `waypoints`.
    pub fn new(waypoints: Vec<DVec2>, speed_mps: f64, kerb_wait: Option<KerbWait>) -> Self {
        Self {
            next: usize::from(waypoints.len() > 1),
            waypoints,
            desired_speed_mps: speed_mps,
            max_speed_mps: (speed_mps * 1.5).max(2.5),
            max_accel_mps2: 3.0,
            kerb_wait,
            gap_accepted: false,
        }
    }

    /// Whether the last waypoint has been reached.
    pub fn finished(&self) -> bool {
        self.next >= self.waypoints.len()
    }
}

/// Whether every vehicle approaching `p` will take at least `min_gap_s` to get there.
fn gap_is_acceptable(grid: &AgentGrid, p: DVec2, min_gap_s: f64) -> bool {
    grid.near(p, 80.0).filter(|e| e.kind.is_vehicle()).all(|e| {
        let h = DVec2::from_angle(e.heading_rad);
        let rel = p - e.position;
        let lon = rel.dot(h) - e.footprint.length_m * 0.5;
        let lat = rel.perp_dot(h).abs();
        let speed = e.velocity_mps.dot(h);
        lat > 6.0 || lon < -e.footprint.length_m || speed < 0.5 || lon / speed >= min_gap_s
    })
}

/// Sets each pedestrian's velocity for this tick.
pub fn walk(
    clock: Res<Clock>,
    grid: Res<AgentGrid>,
    mut peds: Query<(&AgentId, &Pose, &mut Velocity, &mut PedestrianBehaviour)>,
) {
    let dt = clock.dt_s;
    for (id, pose, mut vel, mut b) in &mut peds {
        let p = pose.position;
        while !b.finished() && b.waypoints[b.next].distance(p) < WAYPOINT_RADIUS_M {
            b.next += 1;
        }
        let mut desired = DVec2::ZERO;
        if !b.finished() {
            let waiting = match b.kerb_wait {
                Some(k) if !b.gap_accepted && b.next == k.at_waypoint + 1 => {
                    if gap_is_acceptable(&grid, p, k.min_gap_s) {
                        b.gap_accepted = true;
                        false
                    } else {
                        true
                    }
                }
                _ => false,
            };
            if !waiting {
                let to = b.waypoints[b.next] - p;
                let dist = to.length();
                // Slow down on the last approach instead of overshooting.
                let speed = if b.next + 1 == b.waypoints.len() {
                    b.desired_speed_mps.min(dist / RELAXATION_S)
                } else {
                    b.desired_speed_mps
                };
                desired = to / dist.max(1e-9) * speed;
            }
        }
        let mut accel = (desired - vel.linear_mps) / RELAXATION_S;
        for other in grid.near(p, SOCIAL_RANGE_M) {
            if other.id == *id || other.kind != AgentKind::Pedestrian {
                continue;
            }
            let d = p - other.position;
            let dist = d.length();
            if dist > 1e-6 {
                accel += d / dist * SOCIAL_A_MPS2 * ((BODY_DIAMETER_M - dist) / SOCIAL_B_M).exp();
            }
        }
        let accel = accel.clamp_length_max(b.max_accel_mps2);
        vel.linear_mps = (vel.linear_mps + accel * dt).clamp_length_max(b.max_speed_mps);
        vel.accel_mps2 = accel.length();
    }
}
