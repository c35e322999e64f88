//! The headed walker: a pedestrian whose speed and heading are continuous states. Speed relaxes
//! toward a target (the preferred speed plus an Ornstein–Uhlenbeck fluctuation) under bounded
//! acceleration, deceleration and jerk; heading turns toward the desired direction (plus its own
//! fluctuation) at a bounded yaw rate and yaw acceleration, so there are no snaps in speed or
//! heading; walkers stop now and then and stand for a while. The parameters are fitted to AV2
//! pedestrian tracks (`crossloop fit`, docs/realism.md).

use bevy_ecs::prelude::*;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::geometry::wrap_angle;

/// Relaxation time of the social force model (s; Helbing & Molnár 1995): a push `F` adds
/// `F × τ` to the velocity a walker wants, whatever its own speed's relaxation time.
const PUSH_RELAXATION_S: f64 = 0.5;

/// Below this speed (m/s) a walker counts as standing (for the fit and the take-over of a
/// logged pedestrian).
pub const STANDING_MPS: f64 = 0.2;

/// Parameters of the headed walker (a parameter file may leave keys out: they keep the built-in
/// values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WalkerParams {
    /// Mean of the preferred walking speed over pedestrians (m/s).
    pub speed_mean_mps: f64,
    /// Standard deviation of the preferred walking speed over pedestrians (m/s).
    pub speed_sd_mps: f64,
    /// Time constant of the speed's relaxation toward its target (s).
    pub speed_tau_s: f64,
    /// Standard deviation of the target speed's fluctuation around the preferred speed (m/s).
    pub speed_noise_mps: f64,
    /// Time constant of that fluctuation (s).
    pub speed_noise_tau_s: f64,
    /// Standard deviation of the heading target's fluctuation around the desired direction (rad).
    pub heading_noise_rad: f64,
    /// Time constant of that fluctuation (s).
    pub heading_noise_tau_s: f64,
    /// Time constant of turning toward the heading target (s).
    pub turn_tau_s: f64,
    /// Largest acceleration (m/s²).
    pub max_accel_mps2: f64,
    /// Largest deceleration (m/s², positive).
    pub max_decel_mps2: f64,
    /// Largest rate of change of the acceleration (m/s³).
    pub max_jerk_mps3: f64,
    /// Time constant of the yaw rate following the turn the heading target asks for (s): a
    /// walker's course is smooth to its second derivative, as the logs' tracks are.
    pub yaw_lag_s: f64,
    /// Largest yaw rate (rad/s).
    pub max_yaw_rate_radps: f64,
    /// Largest yaw acceleration (rad/s²).
    pub max_yaw_accel_radps2: f64,
    /// Rate at which a walking pedestrian decides to stop (1/s).
    pub stop_rate_per_s: f64,
    /// Mean time a stopped pedestrian stands before walking on (s; exponential).
    pub stand_mean_s: f64,
    /// Standard deviation of a standing pedestrian's sway about its spot, per axis (m): body
    /// sway and shifting weight as the logs' tracks show it.
    pub sway_m: f64,
    /// Time constant of the sway's target (s; Ornstein–Uhlenbeck).
    pub sway_tau_s: f64,
    /// Time constant of following that target (s).
    pub sway_lag_s: f64,
}

impl Default for WalkerParams {
    /// Fitted by `crossloop fit` to the pedestrians of the two AV2 logs in `../shared/av2`
    /// (7fab2350, Pittsburgh, and 0a1e6f0a; 29 tracks), rounded, but for the chosen yaw lag;
    /// docs/realism.md gives the run and the published values each number is checked against.
    fn default() -> Self {
        Self {
            speed_mean_mps: 1.41,
            speed_sd_mps: 0.354,
            speed_tau_s: 1.18,
            speed_noise_mps: 0.156,
            speed_noise_tau_s: 1.17,
            heading_noise_rad: 0.218,
            heading_noise_tau_s: 6.83,
            turn_tau_s: 0.683,
            max_accel_mps2: 2.33,
            max_decel_mps2: 2.78,
            max_jerk_mps3: 17.7,
            yaw_lag_s: 0.3,
            max_yaw_rate_radps: 1.6,
            max_yaw_accel_radps2: 12.9,
            stop_rate_per_s: 0.0092,
            stand_mean_s: 120.0,
            sway_m: 0.0928,
            sway_tau_s: 3.17,
            sway_lag_s: 1.08,
        }
    }
}

/// What is wrong with a parameter set: the key and why.
pub type ParamError = (&'static str, String);

impl WalkerParams {
    /// Checks that every parameter is physical: positive time constants and bounds, speeds
    /// below 45 km/h, non-negative spreads and rates.
    pub fn check(&self) -> Result<(), ParamError> {
        let positive = [
            ("speed_tau_s", self.speed_tau_s),
            ("speed_noise_tau_s", self.speed_noise_tau_s),
            ("heading_noise_tau_s", self.heading_noise_tau_s),
            ("turn_tau_s", self.turn_tau_s),
            ("yaw_lag_s", self.yaw_lag_s),
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_decel_mps2", self.max_decel_mps2),
            ("max_jerk_mps3", self.max_jerk_mps3),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("max_yaw_accel_radps2", self.max_yaw_accel_radps2),
            ("stand_mean_s", self.stand_mean_s),
            ("sway_tau_s", self.sway_tau_s),
            ("sway_lag_s", self.sway_lag_s),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0 && v <= 1e3) {
                return Err((key, format!("{v:?} must be a positive number up to 1000")));
            }
        }
        let non_negative = [
            ("speed_sd_mps", self.speed_sd_mps),
            ("speed_noise_mps", self.speed_noise_mps),
            ("heading_noise_rad", self.heading_noise_rad),
            ("stop_rate_per_s", self.stop_rate_per_s),
            ("sway_m", self.sway_m),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && (0.0..=1e3).contains(&v)) {
                return Err((key, format!("{v:?} must be a number in 0…1000")));
            }
        }
        let top = crate::limits::MAX_PEDESTRIAN_SPEED_MPS;
        if !(self.speed_mean_mps.is_finite()
            && self.speed_mean_mps > 0.0
            && self.speed_mean_mps <= top)
        {
            return Err((
                "speed_mean_mps",
                format!(
                    "{:?} must be above 0 and at most {top:.2} m/s (45 km/h)",
                    self.speed_mean_mps
                ),
            ));
        }
        Ok(())
    }

    /// A preferred speed drawn for one pedestrian (m/s), kept within 0.3 m/s and 45 km/h.
    pub fn draw_speed_mps(&self, rng: &mut impl Rng) -> f64 {
        let z: f64 = rng.sample(rand_distr::StandardNormal);
        (self.speed_mean_mps + self.speed_sd_mps * z)
            .clamp(0.3, crate::limits::MAX_PEDESTRIAN_SPEED_MPS)
    }

    /// A standing time drawn for one stand (s): exponential with mean `stand_mean_s`.
    pub fn draw_stand_s(&self, rng: &mut impl Rng) -> f64 {
        let u: f64 = rng.random();
        self.stand_mean_s * -(1.0 - u).ln()
    }
}

/// Which model moves the scenario pedestrians that walk waypoints (a scripted pedestrian keeps
/// its exact profile under either); the headed walker with its fitted parameters by default.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub enum PedestrianModel {
    /// The straight-leg walker of `agents::pedestrian` (constant speed along straight legs).
    Legs,
    /// The headed walker with these parameters, steered by the same decisions (waypoints, kerb
    /// waits, gap acceptance, hesitations).
    Headed(WalkerParams),
}

impl Default for PedestrianModel {
    fn default() -> Self {
        Self::Headed(WalkerParams::default())
    }
}

/// A pedestrian the headed walker moves: its state and its own seeded generator.
#[derive(Component, Clone, Debug)]
pub struct HeadedWalker {
    /// Speed, heading and fluctuations.
    pub state: WalkerState,
    /// The generator of its fluctuations (one stream per pedestrian, so adding one pedestrian
    /// changes no other's draws).
    pub rng: ChaCha8Rng,
}

impl HeadedWalker {
    /// A walker at `position` facing `heading_rad` at `speed_mps` with preferred speed
    /// `preferred_mps`; its generator stream `stream` of the run's `seed`.
    pub fn new(
        position: DVec2,
        heading_rad: f64,
        speed_mps: f64,
        preferred_mps: f64,
        seed: u64,
        stream: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self {
            state: WalkerState {
                position,
                heading_rad,
                speed_mps,
                accel_mps2: 0.0,
                yaw_rate_radps: 0.0,
                preferred_mps,
                speed_noise_mps: 0.0,
                heading_noise_rad: 0.0,
                gait: Gait::Walking,
                sway: Sway::default(),
            },
            rng,
        }
    }

    /// The same walker with its fluctuations of speed and heading drawn from their stationary
    /// spread (a pedestrian who appears has been walking a while, not just started fluctuating).
    pub fn settled(mut self, params: &WalkerParams) -> Self {
        let mut draw = |sd: f64| sd * self.rng.sample::<f64, _>(rand_distr::StandardNormal);
        self.state.speed_noise_mps = draw(params.speed_noise_mps);
        self.state.heading_noise_rad = draw(params.heading_noise_rad);
        self
    }
}

/// Whether a walker walks or stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gait {
    /// Walking toward its target speed.
    Walking,
    /// Standing until the given time (s).
    Standing {
        /// When it walks on (s).
        until_s: f64,
    },
}

/// The continuous state of a headed walker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WalkerState {
    /// Position (m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Speed along the heading (m/s, ≥ 0).
    pub speed_mps: f64,
    /// Rate of change of the speed (m/s²).
    pub accel_mps2: f64,
    /// Yaw rate (rad/s).
    pub yaw_rate_radps: f64,
    /// Its own preferred walking speed (m/s).
    pub preferred_mps: f64,
    /// Current fluctuation of the target speed (m/s).
    pub speed_noise_mps: f64,
    /// Current fluctuation of the heading target (rad).
    pub heading_noise_rad: f64,
    /// Walking or standing.
    pub gait: Gait,
    /// Its sway while it stands.
    pub sway: Sway,
}

/// A standing walker's sway about its spot: an offset that follows an Ornstein–Uhlenbeck
/// target with a lag, so it drifts smoothly and stays near the spot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sway {
    /// Offset from the spot (m).
    pub offset_m: DVec2,
    /// The offset's target (m).
    pub target_m: DVec2,
    /// The offset's rate of change this step (m/s).
    pub velocity_mps: DVec2,
}

impl Sway {
    /// A sway that starts at `velocity` (a standing pedestrian's logged drift) under `p`.
    pub fn moving_at(velocity: DVec2, p: &WalkerParams) -> Self {
        Self {
            offset_m: DVec2::ZERO,
            target_m: velocity * p.sway_lag_s,
            velocity_mps: velocity,
        }
    }
}

impl WalkerState {
    /// The velocity (m/s).
    pub fn velocity(&self) -> DVec2 {
        DVec2::from_angle(self.heading_rad) * self.speed_mps + self.sway.velocity_mps
    }
}

/// Advances the sway of a standing walker by `dt` (a walker that walks does not sway: its
/// offset stays where it is) and moves it by the change.
pub fn sway(s: &mut WalkerState, p: &WalkerParams, dt: f64, rng: &mut impl Rng) {
    let w = &mut s.sway;
    if s.speed_mps >= STANDING_MPS || p.sway_m <= 0.0 {
        w.velocity_mps = DVec2::ZERO;
        return;
    }
    w.target_m = DVec2::new(
        ou(w.target_m.x, p.sway_m, p.sway_tau_s, dt, rng),
        ou(w.target_m.y, p.sway_m, p.sway_tau_s, dt, rng),
    );
    let before = w.offset_m;
    w.offset_m += (w.target_m - w.offset_m) * (dt / p.sway_lag_s).min(1.0);
    w.velocity_mps = (w.offset_m - before) / dt;
    s.position += w.offset_m - before;
}

/// One step of an Ornstein–Uhlenbeck process of stationary s.d. `sd` and time constant `tau`.
fn ou(x: f64, sd: f64, tau: f64, dt: f64, rng: &mut impl Rng) -> f64 {
    let a = (-dt / tau).exp();
    let z: f64 = rng.sample(rand_distr::StandardNormal);
    x * a + sd * (1.0 - a * a).sqrt() * z
}

/// What the walker wants this step: the direction it heads for (unit, or zero for none) and
/// whether it must stand (a kerb wait, a hesitation, the end of its way).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intent {
    /// Desired direction of walking (unit vector; zero: keep the heading).
    pub direction: DVec2,
    /// A desired speed that caps the walker's own (m/s; e.g. slowing toward the last waypoint,
    /// zero to stand).
    pub speed_cap_mps: f64,
    /// Distance to the point it heads for (m; infinite for a direction without a goal).
    pub goal_m: f64,
    /// Accelerations from the surroundings (social forces, vehicle footprints; m/s²), added to
    /// the desired velocity over the social force model's relaxation time (0.5 s); a push
    /// turns and slows a walker, never speeds it up, and a standing walker is not pushed.
    pub push_mps2: DVec2,
}

/// Advances a walker by `dt` at time `now_s` toward `intent`.
pub fn step(
    s: &mut WalkerState,
    p: &WalkerParams,
    intent: &Intent,
    now_s: f64,
    dt: f64,
    rng: &mut impl Rng,
) {
    s.speed_noise_mps = ou(
        s.speed_noise_mps,
        p.speed_noise_mps,
        p.speed_noise_tau_s,
        dt,
        rng,
    );
    s.heading_noise_rad = ou(
        s.heading_noise_rad,
        p.heading_noise_rad,
        p.heading_noise_tau_s,
        dt,
        rng,
    );
    let stop_draw: f64 = rng.random();
    s.gait = match s.gait {
        Gait::Walking if stop_draw < p.stop_rate_per_s * dt => Gait::Standing {
            until_s: now_s + p.draw_stand_s(rng),
        },
        Gait::Standing { until_s } if now_s >= until_s => Gait::Walking,
        g => g,
    };
    let own = match s.gait {
        Gait::Walking => (s.preferred_mps + s.speed_noise_mps).max(0.0),
        Gait::Standing { .. } => 0.0,
    };
    let target_speed = own.min(intent.speed_cap_mps);
    let dir = if intent.direction.length_squared() > 0.0 {
        DVec2::from_angle(wrap_angle(
            intent.direction.to_angle() + s.heading_noise_rad,
        ))
    } else {
        DVec2::from_angle(s.heading_rad)
    };
    let push = match s.gait {
        Gait::Walking => intent.push_mps2 * PUSH_RELAXATION_S,
        Gait::Standing { .. } => DVec2::ZERO,
    };
    let desired = dir * target_speed + push;
    // A push turns and slows a walker; it never makes it faster than it wants to walk.
    let (want_speed, want_heading) = if desired.length() > 1e-3 {
        (desired.length().min(target_speed), desired.to_angle())
    } else {
        (0.0, s.heading_rad)
    };
    // Slowing for a goal inside its turning circle at the largest yaw rate (a point at bearing
    // e and distance d lies on the circle of radius r when d = 2r·sin e), so that a walker
    // never circles it.
    let bearing_sin = wrap_angle(want_heading - s.heading_rad).sin().abs();
    let want_speed = if 2.0 * want_speed * bearing_sin > p.max_yaw_rate_radps * intent.goal_m {
        p.max_yaw_rate_radps * intent.goal_m / (2.0 * bearing_sin)
    } else {
        want_speed
    };
    // Speed: relax toward the target under bounded acceleration and jerk.
    let a_want =
        ((want_speed - s.speed_mps) / p.speed_tau_s).clamp(-p.max_decel_mps2, p.max_accel_mps2);
    let jerk = p.max_jerk_mps3 * dt;
    let a = s.accel_mps2 + (a_want - s.accel_mps2).clamp(-jerk, jerk);
    let v = (s.speed_mps + a * dt).max(0.0);
    s.accel_mps2 = (v - s.speed_mps) / dt;
    s.speed_mps = v;
    // Heading: turn toward the target, the yaw rate lagging the turn asked for, under bounded
    // yaw rate and yaw acceleration.
    let w_want = (wrap_angle(want_heading - s.heading_rad) / p.turn_tau_s)
        .clamp(-p.max_yaw_rate_radps, p.max_yaw_rate_radps);
    let w_lagged = s.yaw_rate_radps + (w_want - s.yaw_rate_radps) * (dt / p.yaw_lag_s).min(1.0);
    let dw = p.max_yaw_accel_radps2 * dt;
    s.yaw_rate_radps += (w_lagged - s.yaw_rate_radps).clamp(-dw, dw);
    s.heading_rad = wrap_angle(s.heading_rad + s.yaw_rate_radps * dt);
    s.position += DVec2::from_angle(s.heading_rad) * s.speed_mps * dt;
    sway(s, p, dt, rng);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn walker(speed: f64) -> WalkerState {
        WalkerState {
            position: DVec2::ZERO,
            heading_rad: 0.0,
            speed_mps: speed,
            accel_mps2: 0.0,
            yaw_rate_radps: 0.0,
            preferred_mps: 1.4,
            speed_noise_mps: 0.0,
            heading_noise_rad: 0.0,
            gait: Gait::Walking,
            sway: Sway::default(),
        }
    }

    fn calm() -> WalkerParams {
        WalkerParams {
            speed_noise_mps: 0.0,
            heading_noise_rad: 0.0,
            stop_rate_per_s: 0.0,
            ..WalkerParams::default()
        }
    }

    fn go(direction: DVec2, cap: f64) -> Intent {
        Intent {
            direction,
            speed_cap_mps: cap,
            goal_m: f64::INFINITY,
            push_mps2: DVec2::ZERO,
        }
    }

    #[test]
    fn a_settled_walker_starts_with_fluctuations_of_their_stationary_spread() {
        let p = WalkerParams::default();
        let (speeds, headings): (Vec<f64>, Vec<f64>) = (0..2000)
            .map(|k| {
                let w = HeadedWalker::new(DVec2::ZERO, 0.0, 1.4, 1.4, 5, k).settled(&p);
                (w.state.speed_noise_mps, w.state.heading_noise_rad)
            })
            .unzip();
        let sd = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        assert!((sd(&speeds) / p.speed_noise_mps - 1.0).abs() < 0.06);
        assert!((sd(&headings) / p.heading_noise_rad - 1.0).abs() < 0.06);
        // Unsettled, a walker starts on its way.
        let w = HeadedWalker::new(DVec2::ZERO, 0.0, 1.4, 1.4, 5, 0);
        assert_eq!(
            (w.state.speed_noise_mps, w.state.heading_noise_rad),
            (0.0, 0.0)
        );
    }

    #[test]
    fn a_walker_reaches_a_goal_inside_its_turning_circle() {
        // Walking east at 1.4 m/s with a goal 0.6 m to its left: at 1 rad/s its turning circle
        // has a radius of 1.4 m, so at full speed it would circle the goal.
        let p = calm();
        let mut s = walker(1.4);
        let goal = DVec2::new(0.0, 0.6);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let reached = (0..100).any(|k| {
            let to = goal - s.position;
            let intent = Intent {
                goal_m: to.length(),
                ..go(to.normalize(), 10.0)
            };
            step(&mut s, &p, &intent, k as f64 * 0.1, 0.1, &mut rng);
            s.position.distance(goal) < 0.3
        });
        assert!(reached, "circling at {:?}", s.position);
    }

    #[test]
    fn a_start_from_standing_is_bounded_by_acceleration_and_jerk() {
        let p = calm();
        let mut s = walker(0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut prev_a = 0.0;
        for k in 0..100 {
            step(
                &mut s,
                &p,
                &go(DVec2::X, 10.0),
                k as f64 * 0.1,
                0.1,
                &mut rng,
            );
            assert!(s.accel_mps2 <= p.max_accel_mps2 + 1e-9);
            assert!((s.accel_mps2 - prev_a).abs() <= p.max_jerk_mps3 * 0.1 + 1e-9);
            prev_a = s.accel_mps2;
        }
        assert!((s.speed_mps - 1.4).abs() < 0.01, "{}", s.speed_mps);
        // 1.4 m/s at ≤ 1.4 m/s² takes at least a second (≥ 1.35 s with the jerk bound).
        let mut t = walker(0.0);
        let mut n = 0;
        while t.speed_mps < 1.3 {
            step(&mut t, &p, &go(DVec2::X, 10.0), 0.0, 0.1, &mut rng);
            n += 1;
        }
        assert!(n >= 10, "{n} steps");
    }

    #[test]
    fn a_stop_is_spread_over_the_deceleration_bound_and_a_turn_over_the_yaw_bounds() {
        let p = calm();
        let mut s = walker(1.4);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut steps = 0;
        let mut prev_a = 0.0;
        while s.speed_mps > 0.05 {
            step(&mut s, &p, &go(DVec2::X, 0.0), 0.0, 0.1, &mut rng);
            assert!(s.accel_mps2 >= -p.max_decel_mps2 - 1e-9);
            assert!((s.accel_mps2 - prev_a).abs() <= p.max_jerk_mps3 * 0.1 + 1e-9);
            prev_a = s.accel_mps2;
            steps += 1;
        }
        // From 1.4 m/s: at least a second (the deceleration bound), never a snap to standing.
        assert!(steps >= 10, "stopped in {steps} steps");
        // A U-turn request: the heading moves at ≤ the yaw-rate bound, with no snap.
        let mut s = walker(1.4);
        let mut prev = (s.heading_rad, 0.0);
        for k in 0..40 {
            step(
                &mut s,
                &p,
                &go(-DVec2::X, 10.0),
                k as f64 * 0.1,
                0.1,
                &mut rng,
            );
            let rate = wrap_angle(s.heading_rad - prev.0) / 0.1;
            assert!(rate.abs() <= p.max_yaw_rate_radps + 1e-9, "{rate}");
            assert!((s.yaw_rate_radps - prev.1).abs() <= p.max_yaw_accel_radps2 * 0.1 + 1e-9);
            prev = (s.heading_rad, s.yaw_rate_radps);
        }
        assert!(s.heading_rad.abs() > 3.0, "turned round: {}", s.heading_rad);
    }

    #[test]
    fn fluctuations_have_their_stationary_spread() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut x = 0.0;
        let mut sum2 = 0.0;
        let n = 200_000;
        for _ in 0..n {
            x = ou(x, 0.2, 1.5, 0.1, &mut rng);
            sum2 += x * x;
        }
        let sd = (sum2 / n as f64).sqrt();
        assert!((sd - 0.2).abs() < 0.01, "{sd}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn no_walker_exceeds_its_acceleration_and_yaw_bounds(
            bounds in (0.3..3.0f64, 0.3..3.0f64, 0.5..10.0f64, 0.2..3.0f64, 0.5..10.0f64),
            noise in (0.0..0.5f64, 0.0..0.5f64, 0.0..0.5f64),
            start in (0.0..3.0f64, -3.2..3.2f64),
            intents in proptest::collection::vec(
                (-3.2..3.2f64, 0.0..4.0f64, (-20.0..20.0f64, -20.0..20.0f64)),
                1..12,
            ),
            seed in 0..1000u64,
        ) {
            let (accel, decel, jerk, yaw, yaw_accel) = bounds;
            let p = WalkerParams {
                max_accel_mps2: accel,
                max_decel_mps2: decel,
                max_jerk_mps3: jerk,
                max_yaw_rate_radps: yaw,
                max_yaw_accel_radps2: yaw_accel,
                speed_noise_mps: noise.0,
                heading_noise_rad: noise.1,
                stop_rate_per_s: noise.2,
                ..WalkerParams::default()
            };
            let mut s = WalkerState {
                speed_mps: start.0,
                heading_rad: start.1,
                ..walker(0.0)
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let dt = 0.1;
            for (k, &(angle, cap, push)) in intents.iter().cycle().take(120).enumerate() {
                let before = s;
                let intent = Intent {
                    direction: DVec2::from_angle(angle),
                    speed_cap_mps: cap,
                    goal_m: f64::INFINITY,
                    push_mps2: DVec2::new(push.0, push.1),
                };
                step(&mut s, &p, &intent, k as f64 * dt, dt, &mut rng);
                let a = (s.speed_mps - before.speed_mps) / dt;
                proptest::prop_assert!(s.speed_mps >= 0.0 && s.position.is_finite());
                proptest::prop_assert!(a <= accel + 1e-9 && a >= -decel - 1e-9, "accel {}", a);
                proptest::prop_assert!(s.yaw_rate_radps.abs() <= yaw + 1e-9);
                let turned = wrap_angle(s.heading_rad - before.heading_rad) / dt;
                proptest::prop_assert!(turned.abs() <= yaw + 1e-9, "yaw rate {}", turned);
                let dw = (s.yaw_rate_radps - before.yaw_rate_radps) / dt;
                proptest::prop_assert!(dw.abs() <= yaw_accel + 1e-9, "yaw accel {}", dw);
            }
        }
    }

    #[test]
    fn unphysical_parameters_are_named() {
        let bad = WalkerParams {
            turn_tau_s: -1.0,
            ..WalkerParams::default()
        };
        assert_eq!(bad.check().map_err(|e| e.0), Err("turn_tau_s"));
        let fast = WalkerParams {
            speed_mean_mps: 13.0,
            ..WalkerParams::default()
        };
        assert_eq!(fast.check().map_err(|e| e.0), Err("speed_mean_mps"));
        assert!(WalkerParams::default().check().is_ok());
    }
}
