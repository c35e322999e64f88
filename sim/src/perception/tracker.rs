//! The tracker: detections (truth + noise + bias, missed by drop-outs and bursts) become tracks
//! that start after a latency, coast through misses for a while, and then end; the published
//! state is the track's estimate.
//!
//! Estimates are kept as errors against the truth (estimate − truth). On a detection the error
//! follows an α–β filter driven by the measurement error (least-squares start-up gains, then the
//! model's), so with no noise it stays exactly zero; the filter is linear, so this is the
//! estimate an α–β tracker makes from the noisy positions except for its lag when the agent
//! speeds up, slows or turns, which is not modelled. The filter runs from the first detection,
//! through the start latency. While coasting the published state moves on at the estimated
//! velocity, and the error is what that guess really is against the truth.

use bevy_ecs::component::Component;
use glam::DVec2;
use rand::Rng;

use super::SensorModel;
use crate::components::{ObservedHistory, ObservedState};

/// One agent's track as the ego's tracker holds it.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Track {
    /// Whether a track exists (published to predictor and planner).
    pub tracked: bool,
    /// Consecutive detections while no track exists.
    pub streak: u32,
    /// Ticks since the last detection of an existing track.
    pub misses: u32,
    /// Ticks left in the current burst of misses.
    pub burst_left: u32,
    /// Position error of the estimate (m).
    pub err_position: DVec2,
    /// Velocity error of the estimate (m/s).
    pub err_velocity: DVec2,
    /// Detections the filter has taken since the (tentative) track began.
    pub updates: u32,
}

/// The α–β gains for the `k`-th detection of a track (k ≥ 2): the growing-memory (least-squares)
/// start-up gains 2(2k − 1)/(k(k + 1)) and 6/(k(k + 1)) until they fall to the model's steady
/// gains, so a new track's estimate is the straight-line fit of its detections so far.
pub fn gains(model: &SensorModel, k: u32) -> (f64, f64) {
    let k = f64::from(k);
    (
        (2.0 * (2.0 * k - 1.0) / (k * (k + 1.0))).max(model.tracker_alpha),
        (6.0 / (k * (k + 1.0))).max(model.tracker_beta),
    )
}

/// True state of an agent at the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    /// Position (m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
}

/// Whether a visible agent is missed this tick (burst or random drop-out); draws only for the
/// mechanisms that are on.
pub fn dropped(model: &SensorModel, track: &mut Track, dt_s: f64, rng: &mut impl Rng) -> bool {
    if track.burst_left > 0 {
        track.burst_left -= 1;
        return true;
    }
    if model.burst_p > 0.0 && rng.random::<f64>() < model.burst_p {
        // Geometric length with the configured mean (≥ 1 tick).
        let mean = (model.burst_mean_s / dt_s).max(1.0);
        let len = if mean <= 1.0 {
            1
        } else {
            let u: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
            1 + (u.ln() / (1.0 - 1.0 / mean).ln()).floor().min(1e6) as u32
        };
        track.burst_left = len - 1;
        return true;
    }
    model.dropout_p > 0.0 && rng.random::<f64>() < model.dropout_p
}

/// The error of one detection: bias along the heading plus Gaussian noise per axis.
pub fn measurement_error(model: &SensorModel, heading_rad: f64, rng: &mut impl Rng) -> DVec2 {
    let mut e = DVec2::ZERO;
    if model.bias_along_heading_m != 0.0 {
        e += DVec2::from_angle(heading_rad) * model.bias_along_heading_m;
    }
    if model.noise_sigma_m > 0.0 {
        let x: f64 = rng.sample(rand_distr::StandardNormal);
        let y: f64 = rng.sample(rand_distr::StandardNormal);
        e += DVec2::new(x, y) * model.noise_sigma_m;
    }
    e
}

fn plus(truth: DVec2, err: DVec2) -> DVec2 {
    if err == DVec2::ZERO {
        truth
    } else {
        truth + err
    }
}

/// Updates the track with this tick's outcome and appends what it publishes to `history`
/// (cleared when a track ends or starts anew). Returns whether a track exists after the tick.
#[allow(clippy::too_many_arguments)]
pub fn update(
    model: &SensorModel,
    track: &mut Track,
    history: &mut ObservedHistory,
    tick: u64,
    dt_s: f64,
    truth: Truth,
    detected: bool,
    rng: &mut impl Rng,
) -> bool {
    if detected {
        let meas = measurement_error(model, truth.heading_rad, rng);
        let heading_rad = if model.heading_sigma_rad > 0.0 {
            let z: f64 = rng.sample(rand_distr::StandardNormal);
            truth.heading_rad + z * model.heading_sigma_rad
        } else {
            truth.heading_rad
        };
        if track.updates == 0 {
            // The first detection: the position as measured; no velocity error yet (the
            // second detection replaces it with the two-point estimate's).
            track.err_position = meas;
            track.err_velocity = DVec2::ZERO;
        } else {
            let (a, b) = gains(model, track.updates + 1);
            let predicted = track.err_position + track.err_velocity * dt_s;
            let r = meas - predicted;
            track.err_position = predicted + r * a;
            track.err_velocity += r * (b / dt_s);
        }
        track.updates += 1;
        track.misses = 0;
        if !track.tracked {
            track.streak += 1;
            let latency = (model.start_latency_s / dt_s).round() as u32;
            if track.streak <= latency {
                return false;
            }
            // A new track: its history starts now (re-detection gives a short history).
            track.tracked = true;
            history.clear();
        }
        history.push(ObservedState {
            tick,
            position: plus(truth.position, track.err_position),
            heading_rad,
            velocity_mps: plus(truth.velocity_mps, track.err_velocity),
        });
        return true;
    }
    if !track.tracked {
        // A tentative track ends at its first miss.
        track.streak = 0;
        track.updates = 0;
        return false;
    }
    track.misses += 1;
    let Some(last) = history.latest().copied() else {
        *track = Track::default();
        return false;
    };
    if f64::from(track.misses) * dt_s > model.keep_s + 1e-9 {
        *track = Track {
            burst_left: track.burst_left,
            ..Track::default()
        };
        history.clear();
        return false;
    }
    let position = last.position + last.velocity_mps * dt_s;
    track.err_position = position - truth.position;
    track.err_velocity = last.velocity_mps - truth.velocity_mps;
    history.push(ObservedState {
        tick,
        position,
        ..last
    });
    true
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A new track, an empty history and a seeded generator.
    fn fresh(seed: u64) -> (Track, ObservedHistory, ChaCha8Rng) {
        (
            Track::default(),
            ObservedHistory::default(),
            ChaCha8Rng::seed_from_u64(seed),
        )
    }

    fn walking(t: u64) -> Truth {
        Truth {
            position: DVec2::new(1.4 * 0.1 * t as f64, 0.0),
            heading_rad: 0.0,
            velocity_mps: DVec2::new(1.4, 0.0),
        }
    }

    #[test]
    fn a_perfect_sensor_publishes_the_truth_from_the_first_tick() {
        let model = SensorModel::perfect();
        let (mut track, mut hist, mut rng) = fresh(1);
        let before = rng.clone();
        for t in 0..12 {
            assert!(update(
                &model,
                &mut track,
                &mut hist,
                t,
                0.1,
                walking(t),
                true,
                &mut rng
            ));
            let s = hist.latest().expect("published");
            assert_eq!(s.position, walking(t).position);
            assert_eq!(s.velocity_mps, walking(t).velocity_mps);
        }
        assert_eq!(hist.states().len(), 10);
        assert_eq!(rng, before, "no draws without noise");
    }

    #[test]
    fn latency_coasting_deletion_and_a_fresh_short_history() {
        let model = SensorModel {
            start_latency_s: 0.2,
            keep_s: 0.3,
            ..SensorModel::perfect()
        };
        let (mut track, mut hist, mut rng) = fresh(1);
        let mut step = |t: u64, det: bool, track: &mut Track, hist: &mut ObservedHistory| {
            update(&model, track, hist, t, 0.1, walking(t), det, &mut rng)
        };
        // Two ticks of latency, then a track with a history of 1, 2, ...
        assert!(!step(0, true, &mut track, &mut hist));
        assert!(!step(1, true, &mut track, &mut hist));
        for (t, len) in (2..5).zip(1..) {
            assert!(step(t, true, &mut track, &mut hist));
            assert_eq!(hist.states().len(), len);
        }
        // Three misses coast at the estimated velocity, the fourth ends the track.
        for t in 5..8 {
            assert!(step(t, false, &mut track, &mut hist));
            let s = hist.latest().expect("coasted");
            assert!((s.position - walking(t).position).length() < 1e-9);
        }
        assert!(!step(8, false, &mut track, &mut hist));
        assert!(hist.states().is_empty());
        // Re-detection: latency again, then a short history.
        assert!(!step(9, true, &mut track, &mut hist));
        assert!(!step(10, true, &mut track, &mut hist));
        assert!(step(11, true, &mut track, &mut hist));
        assert_eq!(hist.states().len(), 1);
        assert_eq!(hist.states()[0].tick, 11);
    }

    #[test]
    fn a_miss_during_latency_restarts_it() {
        let model = SensorModel {
            start_latency_s: 0.2,
            ..SensorModel::perfect()
        };
        let (mut track, mut hist, mut rng) = fresh(1);
        let outcomes = [true, true, false, true, true, true];
        let tracked: Vec<bool> = outcomes
            .iter()
            .enumerate()
            .map(|(t, &d)| {
                let t = t as u64;
                update(
                    &model,
                    &mut track,
                    &mut hist,
                    t,
                    0.1,
                    walking(t),
                    d,
                    &mut rng,
                )
            })
            .collect();
        assert_eq!(tracked, [false, false, false, false, false, true]);
    }

    #[test]
    fn start_up_gains_fit_a_line_then_settle_on_the_model_gains() {
        let model = SensorModel::perfect();
        assert_eq!(gains(&model, 2), (1.0, 1.0));
        let (a, b) = gains(&model, 3);
        assert!((a - 5.0 / 6.0).abs() < 1e-12 && (b - 0.5).abs() < 1e-12);
        assert_eq!(gains(&model, 20), (0.5, 0.1));
        // Two detections: the velocity error is the two-point difference of their errors.
        let noisy = SensorModel {
            noise_sigma_m: 0.1,
            ..SensorModel::perfect()
        };
        let (mut track, mut hist, mut rng) = fresh(5);
        for t in 0..2 {
            update(
                &noisy,
                &mut track,
                &mut hist,
                t,
                0.1,
                walking(t),
                true,
                &mut rng,
            );
        }
        let e0 = hist.states()[0].position - walking(0).position;
        let e1 = hist.states()[1].position - walking(1).position;
        let v = hist.states()[1].velocity_mps - walking(1).velocity_mps;
        assert!(
            (v - (e1 - e0) / 0.1).length() < 1e-9,
            "{v} vs {}",
            (e1 - e0) / 0.1
        );
    }

    #[test]
    fn bursts_have_the_configured_mean_length() {
        let model = SensorModel {
            burst_p: 0.05,
            burst_mean_s: 0.5,
            ..SensorModel::perfect()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut track = Track::default();
        let (mut bursts, mut missed, mut prev) = (0u32, 0u32, false);
        for _ in 0..200_000 {
            let d = dropped(&model, &mut track, 0.1, &mut rng);
            if d && !prev {
                bursts += 1;
            }
            missed += u32::from(d);
            prev = d;
        }
        let mean_ticks = f64::from(missed) / f64::from(bursts);
        assert!((mean_ticks - 5.0).abs() < 0.5, "{mean_ticks}");
    }

    #[test]
    fn the_alpha_beta_filter_shrinks_velocity_noise_as_kalata_predicts() {
        let model = SensorModel {
            noise_sigma_m: 0.1,
            ..SensorModel::perfect()
        };
        let (mut track, mut hist, mut rng) = fresh(3);
        let (mut sum2, mut n) = (0.0, 0.0);
        for t in 0..50_000 {
            update(
                &model,
                &mut track,
                &mut hist,
                t,
                0.1,
                walking(t),
                true,
                &mut rng,
            );
            if t > 100 {
                sum2 += (hist.latest().expect("tracked").velocity_mps.x - 1.4).powi(2);
                n += 1.0;
            }
        }
        let (a, b) = (model.tracker_alpha, model.tracker_beta);
        // Steady-state velocity variance of an α–β filter (Kalata 1984).
        let expected = 0.1 / 0.1 * (2.0 * b * b / (a * (4.0 - 2.0 * a - b))).sqrt();
        let got = (sum2 / n).sqrt();
        assert!((got / expected - 1.0).abs() < 0.05, "{got} vs {expected}");
    }
}
