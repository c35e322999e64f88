//! Fitting the headed walker's parameters to logged pedestrian tracks by moments: the preferred
//! speed over pedestrians, the spread and time constant of speed and heading fluctuations,
//! acceleration, jerk and yaw bounds from high percentiles (never below the published start-up
//! and turning values), and stop and standing rates from the walking and standing runs.

use glam::DVec2;

use super::features::{DT_S, kinematics};
use crate::agents::walker::{STANDING_MPS, WalkerParams};
use crate::geometry::wrap_angle;
use crate::tracks::av2::{ObjectType, TrackLog};

/// Walking samples a track needs for its own preferred speed.
const MIN_WALKING_SAMPLES: usize = 10;
/// A run of walking or standing shorter than this (steps) does not count as a stop or a start.
const MIN_RUN_STEPS: usize = 5;
/// Half-width of the moving average a heading fluctuation is measured against (steps; 1 s).
const HEADING_WINDOW: usize = 10;
/// Percentile of the bounds.
const BOUND_PERCENTILE: f64 = 99.5;
/// Floors of the bounds (published values; docs/realism.md): start-up ≈ 0.14 g, a planned stop
/// over ≈ 1 s from walking speed, and turning rates of walkers.
const MIN_ACCEL_MPS2: f64 = 1.4;
const MIN_DECEL_MPS2: f64 = 1.4;
const MIN_JERK_MPS3: f64 = 3.0;
const MIN_YAW_RATE_RADPS: f64 = 1.0;
const MIN_YAW_ACCEL_RADPS2: f64 = 3.0;

/// What a fit saw: how many pedestrians and samples each number rests on.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FitReport {
    /// Pedestrian tracks read.
    pub tracks: usize,
    /// Tracks with enough walking for their own preferred speed.
    pub walkers: usize,
    /// Walking samples (10 Hz).
    pub walking_samples: usize,
    /// Standing samples.
    pub standing_samples: usize,
    /// Walking → standing changes seen.
    pub stops: usize,
    /// Standing → walking changes seen.
    pub starts: usize,
}

/// Why a fit is impossible.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than two pedestrians walk long enough to estimate the spread of preferred speeds.
    #[error("{0} pedestrians walk for at least {min} steps; the fit needs 2", min = MIN_WALKING_SAMPLES)]
    TooFewWalkers(usize),
}

/// The `q`-th percentile (0…100) of `v` (nearest rank; `None` when empty).
fn percentile(v: &[f64], q: f64) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let i = ((q / 100.0) * (s.len() - 1) as f64).round() as usize;
    Some(s[i.min(s.len() - 1)])
}

fn median(v: &[f64]) -> Option<f64> {
    percentile(v, 50.0)
}

/// Standard deviation and time constant (from the lag-1 autocorrelation ρ = exp(−Δt/τ)) of
/// fluctuations given as runs of consecutive values.
fn spread_and_time(runs: &[Vec<f64>]) -> Option<(f64, f64)> {
    let (mut n, mut s2, mut lag) = (0usize, 0.0, 0.0);
    for r in runs {
        for (i, x) in r.iter().enumerate() {
            n += 1;
            s2 += x * x;
            if let Some(next) = r.get(i + 1) {
                lag += x * next;
            }
        }
    }
    if n < 2 || s2 <= 0.0 {
        return None;
    }
    let rho = (lag / s2).clamp(1e-3, 0.999);
    Some(((s2 / n as f64).sqrt(), (-DT_S / rho.ln()).clamp(0.2, 20.0)))
}

/// Runs of equal `flags`, as (flag, length).
fn runs(flags: &[bool]) -> Vec<(bool, usize)> {
    let mut out: Vec<(bool, usize)> = Vec::new();
    for &f in flags {
        match out.last_mut() {
            Some((g, n)) if *g == f => *n += 1,
            _ => out.push((f, 1)),
        }
    }
    out
}

/// Fits the headed walker to every pedestrian track of `logs`; parameters the tracks cannot
/// tell (the relaxation and turning time constants) are `base`'s.
pub fn fit(logs: &[TrackLog], base: &WalkerParams) -> Result<(WalkerParams, FitReport), FitError> {
    let mut preferred = Vec::new();
    let mut speed_runs: Vec<Vec<f64>> = Vec::new();
    let mut heading_runs: Vec<Vec<f64>> = Vec::new();
    let (mut accel, mut jerk, mut yaw_rate, mut yaw_accel) = (vec![], vec![], vec![], vec![]);
    let mut report = FitReport {
        tracks: 0,
        walkers: 0,
        walking_samples: 0,
        standing_samples: 0,
        stops: 0,
        starts: 0,
    };
    let (mut walking_s, mut standing_s) = (0.0, 0.0);
    for t in logs
        .iter()
        .flat_map(|l| &l.tracks)
        .filter(|t| t.object_type == ObjectType::Pedestrian)
    {
        // Contiguous pieces of the track (a missing step splits it).
        let mut pieces: Vec<Vec<(DVec2, f64)>> = Vec::new();
        let mut prev = None;
        for s in &t.states {
            if prev != Some(s.timestep - 1) {
                pieces.push(Vec::new());
            }
            if let Some(p) = pieces.last_mut() {
                p.push((s.position, s.heading_rad));
            }
            prev = Some(s.timestep);
        }
        report.tracks += 1;
        let mut track_walking = Vec::new();
        for states in pieces.iter().filter(|p| p.len() >= 5) {
            let [speed, acc, yr, ya] = kinematics(states);
            let walking: Vec<bool> = speed.iter().map(|&v| v >= STANDING_MPS).collect();
            for i in 0..speed.len() {
                if !speed[i].is_finite() {
                    continue;
                }
                if walking[i] {
                    report.walking_samples += 1;
                    walking_s += DT_S;
                    track_walking.push(speed[i]);
                    accel.push(acc[i]);
                    yaw_rate.push(yr[i].abs());
                    yaw_accel.push(ya[i].abs());
                    if i + 1 < acc.len() && acc[i].is_finite() && acc[i + 1].is_finite() {
                        jerk.push(((acc[i + 1] - acc[i]) / DT_S).abs());
                    }
                } else {
                    report.standing_samples += 1;
                    standing_s += DT_S;
                }
            }
            let finite: Vec<bool> = speed
                .iter()
                .zip(&walking)
                .filter(|(v, _)| v.is_finite())
                .map(|(_, &w)| w)
                .collect();
            let r = runs(&finite);
            for pair in r.windows(2) {
                if pair[0].1 >= MIN_RUN_STEPS && pair[1].1 >= MIN_RUN_STEPS {
                    if pair[0].0 {
                        report.stops += 1;
                    } else {
                        report.starts += 1;
                    }
                }
            }
            // Heading fluctuation: the logged heading against its 2 s moving average, over
            // walking stretches.
            let mut run = Vec::new();
            for i in HEADING_WINDOW..states.len().saturating_sub(HEADING_WINDOW) {
                if !walking[i] {
                    if run.len() > 1 {
                        heading_runs.push(std::mem::take(&mut run));
                    }
                    run.clear();
                    continue;
                }
                let (sx, sy) = states[i - HEADING_WINDOW..=i + HEADING_WINDOW]
                    .iter()
                    .fold((0.0, 0.0), |(x, y), s| (x + s.1.cos(), y + s.1.sin()));
                run.push(wrap_angle(states[i].1 - sy.atan2(sx)));
            }
            if run.len() > 1 {
                heading_runs.push(run);
            }
        }
        if track_walking.len() >= MIN_WALKING_SAMPLES {
            let m = median(&track_walking).unwrap_or(base.speed_mean_mps);
            preferred.push(m);
            speed_runs.push(track_walking.iter().map(|v| v - m).collect());
        }
    }
    report.walkers = preferred.len();
    if preferred.len() < 2 {
        return Err(FitError::TooFewWalkers(preferred.len()));
    }
    let mean = preferred.iter().sum::<f64>() / preferred.len() as f64;
    let sd = (preferred.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
        / (preferred.len() - 1) as f64)
        .sqrt();
    let (speed_noise, speed_tau) =
        spread_and_time(&speed_runs).unwrap_or((base.speed_noise_mps, base.speed_noise_tau_s));
    let (heading_noise, heading_tau) = spread_and_time(&heading_runs)
        .unwrap_or((base.heading_noise_rad, base.heading_noise_tau_s));
    let pos: Vec<f64> = accel.iter().copied().filter(|a| *a > 0.0).collect();
    let neg: Vec<f64> = accel.iter().filter(|a| **a < 0.0).map(|a| -a).collect();
    let bound = |v: &[f64], floor: f64| percentile(v, BOUND_PERCENTILE).unwrap_or(floor).max(floor);
    let params = WalkerParams {
        speed_mean_mps: mean,
        speed_sd_mps: sd,
        speed_noise_mps: speed_noise,
        speed_noise_tau_s: speed_tau,
        heading_noise_rad: heading_noise,
        heading_noise_tau_s: heading_tau,
        max_accel_mps2: bound(&pos, MIN_ACCEL_MPS2),
        max_decel_mps2: bound(&neg, MIN_DECEL_MPS2),
        max_jerk_mps3: bound(&jerk, MIN_JERK_MPS3),
        max_yaw_rate_radps: bound(&yaw_rate, MIN_YAW_RATE_RADPS),
        max_yaw_accel_radps2: bound(&yaw_accel, MIN_YAW_ACCEL_RADPS2),
        stop_rate_per_s: if walking_s > 0.0 {
            report.stops as f64 / walking_s
        } else {
            base.stop_rate_per_s
        },
        stand_mean_s: if report.starts > 0 {
            standing_s / report.starts as f64
        } else {
            standing_s.max(base.stand_mean_s)
        },
        ..*base
    };
    Ok((params, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracks::av2::{Track, TrackState};

    /// A walker at `speed` along x with a slow sinusoidal heading wobble.
    fn walker(id: &str, speed: f64, steps: i64) -> Track {
        Track {
            id: id.into(),
            object_type: ObjectType::Pedestrian,
            category: 0,
            states: (0..steps)
                .map(|k| TrackState {
                    timestep: k,
                    position: DVec2::new(speed * k as f64 * DT_S, 0.0),
                    heading_rad: 0.05 * (k as f64 * 0.3).sin(),
                    velocity_mps: DVec2::new(speed, 0.0),
                    observed: true,
                })
                .collect(),
        }
    }

    #[test]
    fn preferred_speeds_and_their_spread_come_from_the_tracks() {
        let log = TrackLog {
            scenario_id: "s".into(),
            city: None,
            tracks: vec![walker("a", 1.2, 80), walker("b", 1.6, 80)],
        };
        let (p, r) = fit(&[log], &WalkerParams::default()).expect("fit");
        assert_eq!((r.tracks, r.walkers), (2, 2));
        assert!((p.speed_mean_mps - 1.4).abs() < 1e-9, "{p:?}");
        // Sample s.d. of {1.2, 1.6}.
        assert!((p.speed_sd_mps - 0.2828427).abs() < 1e-6);
        // Steady walkers: no speed fluctuation, no stops, the bounds at their floors.
        assert!(p.speed_noise_mps < 1e-6 && p.stop_rate_per_s == 0.0);
        assert_eq!(p.max_accel_mps2, MIN_ACCEL_MPS2);
        assert!(p.heading_noise_rad > 0.0 && p.heading_noise_rad < 0.06);
        assert!(p.check().is_ok());
        let one = TrackLog {
            scenario_id: "s".into(),
            city: None,
            tracks: vec![walker("a", 1.2, 80)],
        };
        assert_eq!(
            fit(&[one], &WalkerParams::default()).map(|_| ()),
            Err(FitError::TooFewWalkers(1))
        );
    }

    #[test]
    fn an_ou_series_gives_back_its_spread_and_time_constant() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (sd, tau) = (0.1, 1.5);
        let a = (-DT_S / tau).exp();
        let mut x = 0.0;
        let run: Vec<f64> = (0..100_000)
            .map(|_| {
                let z: f64 = rng.sample(rand_distr::StandardNormal);
                x = a * x + sd * (1.0 - a * a).sqrt() * z;
                x
            })
            .collect();
        let (s, t) = spread_and_time(&[run]).expect("estimate");
        assert!((s - sd).abs() < 0.005 && (t - tau).abs() < 0.15, "{s} {t}");
    }
}
