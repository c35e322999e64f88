//! `Cautious`: cruise toward the target speed, and brake to stop 2 m short of the nearest point
//! where a pedestrian is, or is predicted within 3 s to be, in front of the ego within its width
//! plus 1 m each side; stop before the route's end. clients/python/cautious.py is its twin over
//! the planner protocol (the same arithmetic, so the same runs).

use crossloop_planner::{Plan, Planner, PlannerError, PlanningScene};
use crossloop_sim::components::AgentKind;

/// Prediction steps looked at (3 s).
const LOOKAHEAD_STEPS: usize = 30;
/// How far ahead pedestrians and the route end count (m).
const RANGE_M: f64 = 40.0;
/// Clearance each side of the ego's width (m).
const SIDE_MARGIN_M: f64 = 1.0;
/// Gap kept in front of the nose when stopping (m).
const STOP_GAP_M: f64 = 2.0;

/// The cautious planner (no settings, no memory).
pub struct Cautious;

/// The deceleration that stops from speed `v` within `distance` (never nearer than 0.5 m).
fn stop_accel(v: f64, distance: f64) -> f64 {
    -(v * v) / (2.0 * distance.max(0.5))
}

impl Planner for Cautious {
    fn name(&self) -> &str {
        "cautious"
    }

    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
        let ego = &scene.ego;
        let v = ego.speed_mps();
        let mut accel = ((ego.target_speed_mps - v) / 2.0).min(1.5);
        let e = ego.pose.position;
        let (hx, hy) = (ego.pose.heading_rad.cos(), ego.pose.heading_rad.sin());
        let half_width = 0.5 * ego.footprint.width_m + SIDE_MARGIN_M;
        let nose = 0.5 * ego.footprint.length_m;
        let mut nearest: Option<f64> = None;
        for a in scene
            .agents
            .iter()
            .filter(|a| a.kind == AgentKind::Pedestrian)
        {
            let predicted = a.fresh_prediction(scene.tick).unwrap_or_default();
            let ahead = predicted.iter().take(LOOKAHEAD_STEPS);
            for p in std::iter::once(&a.latest.position).chain(ahead) {
                let (dx, dy) = (p.x - e.x, p.y - e.y);
                let along = dx * hx + dy * hy;
                let lateral = -dx * hy + dy * hx;
                if 0.0 < along && along <= RANGE_M && lateral.abs() <= half_width {
                    let gap = along - nose - STOP_GAP_M;
                    nearest = Some(nearest.map_or(gap, |n| n.min(gap)));
                }
            }
        }
        if let Some(gap) = nearest {
            accel = accel.min(stop_accel(v, gap));
        }
        let remaining = ego.route.path.length() - ego.route.progress_m;
        if remaining < RANGE_M {
            accel = accel.min(stop_accel(v, remaining - nose - STOP_GAP_M));
        }
        let b = ego.bicycle;
        Ok(Plan::new(
            accel.clamp(-b.max_decel_mps2, b.max_accel_mps2),
            ego.follow_route(),
        ))
    }
}
