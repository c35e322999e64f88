//! Fitting the headed walker's parameters to logged pedestrian tracks by moments: the preferred
//! speed over pedestrians, the spread and time constant of speed and heading fluctuations,
//! acceleration, jerk and yaw bounds from high percentiles (never below the published start-up
//! and turning values), and stop and standing rates from the walking and standing runs.

use glam::DVec2;

use super::features::{DT_S, kinematics, on_course};
use crate::agents::walker::{STANDING_MPS, WalkerParams};
use crate::geometry::wrap_angle;
use crate::tracks::av2::{ObjectType, TrackLog};

/// Walking samples a track needs for its own preferred speed.
const MIN_WALKING_SAMPLES: usize = 10;
/// Steps a walking stretch needs for its own fluctuations (3 s).
const MIN_STRETCH_STEPS: usize = 30;
/// A track whose median walking speed is above this is a runner or a mislabelled cyclist, not
/// a walker (m/s; the top of the speed bins).
const MAX_WALKER_MPS: f64 = 3.0;
/// A run of walking or standing shorter than this (steps) does not count as a stop or a start.
const MIN_RUN_STEPS: usize = 5;
/// A run above the standing speed whose median speed is below this is a standing pedestrian's
/// sway or its tracker's jitter, not a walk (m/s): on 7fab2350 a pedestrian of median speed
/// 0.17 m/s crosses 0.2 m/s three times and counted as three stops and three starts.
const MIN_WALK_MEDIAN_MPS: f64 = 0.5;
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
    /// Tracks left out as runners or mislabelled cyclists (median walking speed above 3 m/s).
    pub runners: usize,
    /// Tracks with enough walking for their own preferred speed.
    pub walkers: usize,
    /// Walking stretches of at least 3 s (the fluctuations are their medians).
    pub stretches: usize,
    /// Standing stretches of at least 3 s (the sway's lag is their median, its target fitted to
    /// them pooled).
    pub standing_stretches: usize,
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

/// The `q`-th percentile (0…100) of the finite values of `v`, interpolated linearly between
/// ranks (`None` when there is none).
fn percentile(v: &[f64], q: f64) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let pos = (q / 100.0).clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(s[lo] + (s[hi] - s[lo]) * (pos - lo as f64))
}

fn median(v: &[f64]) -> Option<f64> {
    percentile(v, 50.0)
}

/// Largest lag of the structure functions (steps; the 6 s of a rollout).
const MAX_LAG: usize = 60;

/// Standard deviation σ and time constant τ of an Ornstein–Uhlenbeck process fitted to the
/// structure function of `runs` (runs of consecutive values): D(h), the mean of
/// (x(t+h) − x(t))² at lags of 0.1…6 s, fitted by least squares with 2σ²(1 − e^(−h/τ)) over a
/// log grid of τ in 0.2…20 s. `diff` is the difference of two values (wrapped for angles).
fn ou_fit(runs: &[Vec<f64>], diff: impl Fn(f64, f64) -> f64) -> Option<(f64, f64)> {
    let lags = structure_function(runs, diff)?;
    tau_grid(0.2, 20.0)
        .map(|tau| {
            let g: Vec<f64> = lags
                .iter()
                .map(|(h, _)| 2.0 * (1.0 - (-h / tau).exp()))
                .collect();
            let (err, var) = scale_fit(&lags, &g);
            (err, var.sqrt(), tau)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, sd, tau)| (sd, tau))
}

/// A log grid of 61 time constants from `lo` to `hi` (s).
fn tau_grid(lo: f64, hi: f64) -> impl Iterator<Item = f64> + Clone {
    (0..=60).map(move |k| lo * (hi / lo).powf(k as f64 / 60.0))
}

/// The least-squares scale of the shape `g` to the structure function `lags`: (squared error,
/// scale ≥ 0).
fn scale_fit(lags: &[(f64, f64)], g: &[f64]) -> (f64, f64) {
    let var = lags.iter().zip(g).map(|((_, d), g)| d * g).sum::<f64>()
        / g.iter().map(|g| g * g).sum::<f64>().max(1e-300);
    let err = lags
        .iter()
        .zip(g)
        .map(|((_, d), g)| (d - var * g).powi(2))
        .sum();
    (err, var.max(0.0))
}

/// The autocovariance at lag `h` of a unit Ornstein–Uhlenbeck target of time constant `tau`
/// followed by a first-order lag of time constant `lag`.
fn lagged_cov(tau: f64, lag: f64, h: f64) -> f64 {
    tau * (tau * (-h / tau).exp() - lag * (-h / lag).exp()) / (tau * tau - lag * lag)
}

/// The least-squares scale of the shape `g` to the structure function `lags` plus a constant
/// (the nugget: a tracker's white position noise adds the same to every lag): (squared error,
/// scale ≥ 0), the nugget kept ≥ 0.
fn scale_fit_with_nugget(lags: &[(f64, f64)], g: &[f64]) -> (f64, f64) {
    let n = lags.len() as f64;
    let (sg, sd) = (g.iter().sum::<f64>(), lags.iter().map(|l| l.1).sum::<f64>());
    let sgg = g.iter().map(|g| g * g).sum::<f64>();
    let sgd = lags.iter().zip(g).map(|((_, d), g)| d * g).sum::<f64>();
    let det = n * sgg - sg * sg;
    let (var, nugget) = if det.abs() > 1e-300 {
        ((n * sgd - sg * sd) / det, (sgg * sd - sg * sgd) / det)
    } else {
        (0.0, -1.0)
    };
    if var < 0.0 || nugget < 0.0 {
        return scale_fit(lags, g);
    }
    let err = lags
        .iter()
        .zip(g)
        .map(|((_, d), g)| (d - var * g - nugget).powi(2))
        .sum();
    (err, var)
}

/// Squared error and spread σ of the structure function of an Ornstein–Uhlenbeck target of time
/// constant `tau` followed by a first-order lag of time constant `lag` (the series'
/// autocovariance is σ² τ (τ e^(−h/τ) − τ_l e^(−h/τ_l)) / (τ² − τ_l²)) against `lags`.
fn lagged_shape_fit(lags: &[(f64, f64)], tau: f64, lag: f64) -> (f64, f64) {
    let (err, var) = scale_fit(lags, &lagged_shape(lags, tau, lag));
    (err, var.sqrt())
}

/// The structure function of a unit lagged OU series (`tau`, `lag`) at the lags of `lags`.
fn lagged_shape(lags: &[(f64, f64)], tau: f64, lag: f64) -> Vec<f64> {
    lags.iter()
        .map(|(h, _)| 2.0 * (lagged_cov(tau, lag, 0.0) - lagged_cov(tau, lag, *h)))
        .collect()
}

/// Standard deviation σ and time constant τ of an Ornstein–Uhlenbeck target followed by a
/// first-order lag of time constant τ_l, fitted to the structure function of the lagged series
/// `runs` over a log grid of τ in 0.2…20 s, τ_l given (the time constant of the series' rate of
/// change: the shape alone is symmetric in τ and τ_l).
fn lagged_ou_fit(runs: &[Vec<f64>], lag: f64) -> Option<(f64, f64, f64)> {
    let lags = structure_function(runs, |a, b| a - b)?;
    tau_grid(0.2, 20.0)
        .filter(|tau| (tau - lag).abs() > 1e-3)
        .map(|tau| {
            let (err, sd) = lagged_shape_fit(&lags, tau, lag);
            (err, sd, tau, lag)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, sd, tau, lag)| (sd, tau, lag))
}

/// σ and τ of an Ornstein–Uhlenbeck target followed by a first-order lag of time constant
/// `lag`, fitted with a nugget to the robust structure function of `runs` over a log grid of τ
/// in 0.2…20 s.
fn lagged_ou_fit_robust(runs: &[Vec<f64>], lag: f64) -> Option<(f64, f64)> {
    let lags = robust_structure_function(runs)?;
    tau_grid(0.2, 20.0)
        .filter(|tau| (tau - lag).abs() > 1e-3)
        .map(|tau| {
            let (err, var) = scale_fit_with_nugget(&lags, &lagged_shape(&lags, tau, lag));
            (err, var.sqrt(), tau)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, sd, tau)| (sd, tau))
}

/// σ, τ and τ_l of an Ornstein–Uhlenbeck target followed by a first-order lag, both time
/// constants fitted to the structure function of `runs` over log grids in 0.2…20 s; the shape is
/// symmetric in the two, so the lag is taken to be the shorter (a heading that turns toward its
/// target within a second or two, the target wandering more slowly).
fn lagged_ou_fit_both(runs: &[Vec<f64>]) -> Option<(f64, f64, f64)> {
    let lags = robust_structure_function(runs)?;
    tau_grid(0.2, 20.0)
        .flat_map(|tau| tau_grid(0.2, 20.0).map(move |lag| (tau, lag)))
        .filter(|(tau, lag)| tau - lag > 1e-3)
        .map(|(tau, lag)| {
            let (err, var) = scale_fit_with_nugget(&lags, &lagged_shape(&lags, tau, lag));
            (err, var.sqrt(), tau, lag)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, sd, tau, lag)| (sd, tau, lag))
}

/// The structure function of `runs` at lags of 0.1…6 s estimated robustly, as (h, D(h)): D(h)
/// = (median |x(t+h) − x(t)| / 0.6745)², the mean square of a normal increment with that
/// median, so that the few corners turned in a log do not set a walker's wander.
fn robust_structure_function(runs: &[Vec<f64>]) -> Option<Vec<(f64, f64)>> {
    let lags: Vec<(f64, f64)> = (1..=MAX_LAG)
        .filter_map(|h| {
            let inc: Vec<f64> = runs
                .iter()
                .filter(|r| r.len() > h)
                .flat_map(|r| (0..r.len() - h).map(move |t| (r[t + h] - r[t]).abs()))
                .collect();
            median(&inc).map(|m| (h as f64 * DT_S, (m / 0.6745).powi(2)))
        })
        .collect();
    (!lags.is_empty()).then_some(lags)
}

/// `headings` unwrapped: each step's wrapped change added to the last value.
fn unwrapped(headings: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(headings.len());
    for &h in headings {
        let next = out.last().map_or(h, |&last| last + wrap_angle(h - last));
        out.push(next);
    }
    out
}

/// The structure function D(h) of `runs` at lags of 0.1…6 s, as (h, D(h)); `diff` is the
/// difference of two values.
fn structure_function(
    runs: &[Vec<f64>],
    diff: impl Fn(f64, f64) -> f64,
) -> Option<Vec<(f64, f64)>> {
    let mut d = vec![(0.0, 0usize); MAX_LAG + 1];
    for r in runs {
        for h in 1..=MAX_LAG.min(r.len().saturating_sub(1)) {
            for t in 0..r.len() - h {
                let x = diff(r[t + h], r[t]);
                d[h].0 += x * x;
                d[h].1 += 1;
            }
        }
    }
    let lags: Vec<(f64, f64)> = d
        .iter()
        .enumerate()
        .filter(|(_, (_, n))| *n > 0)
        .map(|(h, (sum, n))| (h as f64 * DT_S, sum / *n as f64))
        .collect();
    (!lags.is_empty()).then_some(lags)
}

/// The relaxation time τ_r of a first-order lag that follows an Ornstein–Uhlenbeck target of
/// spread `sd` and time constant `tau` with a rate of change of spread `rate_sd`: the positive
/// root of τ_r (τ_r + τ) = sd² / rate_sd² (the rate is (target − state) / τ_r), in 0.1…10 s.
fn relaxation_s(sd: f64, tau: f64, rate_sd: f64) -> Option<f64> {
    if !(rate_sd > 1e-9 && sd > 1e-9) {
        return None;
    }
    let c = (sd / rate_sd).powi(2);
    Some(((-tau + (tau * tau + 4.0 * c).sqrt()) / 2.0).clamp(0.1, 10.0))
}

/// Root mean square of the finite values of `v` (`None` when there is none).
fn rms(v: &[f64]) -> Option<f64> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    (!f.is_empty()).then(|| (f.iter().map(|x| x * x).sum::<f64>() / f.len() as f64).sqrt())
}

/// One walking stretch: (σ, τ) of its speed's fluctuation, its speeds and its course unwrapped
/// (pooled over stretches for the speed's and the heading's fits), and the root mean square of
/// its acceleration.
#[derive(Clone, Debug)]
struct Stretch {
    speed: (f64, f64),
    speeds: Vec<f64>,
    heading: Vec<f64>,
    accel_rms: f64,
}

impl Stretch {
    /// The fluctuations of one stretch of (speed, heading, acceleration) samples.
    fn of(samples: &[(f64, f64, f64)]) -> Option<Self> {
        if samples.len() < MIN_STRETCH_STEPS {
            return None;
        }
        let pick = |f: fn(&(f64, f64, f64)) -> f64| samples.iter().map(f).collect::<Vec<_>>();
        Some(Self {
            speed: ou_fit(&[pick(|s| s.0)], |a, b| a - b)?,
            speeds: pick(|s| s.0),
            heading: unwrapped(&pick(|s| s.1)),
            accel_rms: rms(&pick(|s| s.2))?,
        })
    }
}

/// The two axes of a standing stretch of at least 3 s, as runs for the sway's structure
/// function (none for a shorter one).
fn standing_axes(positions: &[DVec2]) -> Vec<Vec<f64>> {
    if positions.len() < MIN_STRETCH_STEPS {
        return Vec::new();
    }
    vec![
        positions.iter().map(|p| p.x).collect(),
        positions.iter().map(|p| p.y).collect(),
    ]
}

/// Median and the standard deviation estimated from the median absolute deviation
/// (1.4826 × MAD), robust to the odd track a tracker got wrong.
fn robust_spread(v: &[f64]) -> Option<(f64, f64)> {
    let m = median(v)?;
    let dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    Some((m, 1.4826 * median(&dev)?))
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

/// Per sample of `speed`, whether the pedestrian walks (`None` where the speed is unknown): at
/// least the standing speed, in a run whose median speed is a walk's ([`MIN_WALK_MEDIAN_MPS`]).
fn walking_flags(speed: &[f64]) -> Vec<Option<bool>> {
    let mut out: Vec<Option<bool>> = speed
        .iter()
        .map(|v| v.is_finite().then_some(*v >= STANDING_MPS))
        .collect();
    let mut i = 0;
    while i < out.len() {
        let j = (i..out.len())
            .find(|&j| out[j] != Some(true))
            .unwrap_or(out.len());
        if j > i && median(&speed[i..j]).is_some_and(|m| m < MIN_WALK_MEDIAN_MPS) {
            out[i..j].fill(Some(false));
        }
        i = j + 1;
    }
    out
}

/// Steps each way of the central difference that gives the course of the heading fluctuation
/// (±0.2 s: over ±0.1 s a tracker's centimetres of jitter dominate a walker's turns).
const COURSE_SPAN: usize = 2;

/// A contiguous piece of a track (a missing step splits it): its states and their kinematics.
struct Piece {
    states: Vec<(DVec2, f64)>,
    kinematics: [Vec<f64>; 4],
}

/// The contiguous pieces of at least 5 steps of `track`: the states with headings on the course
/// over ±[`COURSE_SPAN`] steps, and the kinematic features (course over ±1 step, as the realism
/// score measures it).
fn pieces(track: &crate::tracks::av2::Track) -> Vec<Piece> {
    let mut out: Vec<Vec<(DVec2, f64)>> = Vec::new();
    let mut prev = None;
    for s in &track.states {
        if prev != Some(s.timestep - 1) {
            out.push(Vec::new());
        }
        if let Some(p) = out.last_mut() {
            p.push((s.position, s.heading_rad));
        }
        prev = Some(s.timestep);
    }
    out.into_iter()
        .filter(|p| p.len() >= 5)
        .map(|states| Piece {
            kinematics: kinematics(&on_course(&states, 1)),
            states: on_course(&states, COURSE_SPAN),
        })
        .collect()
}

/// Fits the headed walker to the pedestrian tracks of `logs` (runners left out; a shuffle
/// below a walk's median speed counts as standing): the preferred speed over walkers, the
/// relaxation time that gives the typical walking stretch's acceleration, the speed's and the
/// heading's fluctuations from the robust structure functions of every walking stretch's speed
/// and course pooled (so a few turning, starting or badly tracked pedestrians do not set
/// them), bounds from high percentiles, stop and standing rates, and the sway of the typical
/// standing stretch. Parameters the tracks cannot tell keep `base`'s values.
pub fn fit(logs: &[TrackLog], base: &WalkerParams) -> Result<(WalkerParams, FitReport), FitError> {
    let mut preferred = Vec::new();
    let mut stretches: Vec<Stretch> = Vec::new();
    let mut stands: Vec<Vec<f64>> = Vec::new();
    let (mut accel, mut jerk, mut yaw_rate, mut yaw_accel) = (vec![], vec![], vec![], vec![]);
    let mut report = FitReport {
        tracks: 0,
        runners: 0,
        walkers: 0,
        stretches: 0,
        standing_stretches: 0,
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
        report.tracks += 1;
        let pieces = pieces(t);
        let walks: Vec<Vec<Option<bool>>> = pieces
            .iter()
            .map(|p| walking_flags(&p.kinematics[0]))
            .collect();
        let track_walking: Vec<f64> = pieces
            .iter()
            .zip(&walks)
            .flat_map(|(p, w)| p.kinematics[0].iter().zip(w))
            .filter(|(_, w)| **w == Some(true))
            .map(|(v, _)| *v)
            .collect();
        if median(&track_walking).is_some_and(|m| m > MAX_WALKER_MPS) {
            report.runners += 1;
            continue;
        }
        for (piece, walks) in pieces.iter().zip(&walks) {
            let [speed, acc, yr, ya] = &piece.kinematics;
            let mut flags = Vec::new();
            let mut stretch = Vec::new();
            let mut standing = Vec::new();
            for i in 0..speed.len() {
                let Some(walking) = walks[i] else {
                    continue;
                };
                flags.push(walking);
                if walking {
                    report.walking_samples += 1;
                    walking_s += DT_S;
                    accel.push(acc[i]);
                    yaw_rate.push(yr[i].abs());
                    yaw_accel.push(ya[i].abs());
                    if i + 1 < acc.len() && acc[i].is_finite() && acc[i + 1].is_finite() {
                        jerk.push(((acc[i + 1] - acc[i]) / DT_S).abs());
                    }
                    stretch.push((speed[i], piece.states[i].1, acc[i]));
                    stands.extend(standing_axes(&std::mem::take(&mut standing)));
                    continue;
                }
                report.standing_samples += 1;
                standing_s += DT_S;
                stretches.extend(Stretch::of(&std::mem::take(&mut stretch)));
                // The sway is that of the still: a shuffle above the standing speed ends a
                // standing stretch as a walk does.
                if speed[i] >= STANDING_MPS {
                    stands.extend(standing_axes(&std::mem::take(&mut standing)));
                } else {
                    standing.push(piece.states[i].0);
                }
            }
            stretches.extend(Stretch::of(&stretch));
            stands.extend(standing_axes(&standing));
            for pair in runs(&flags).windows(2) {
                if pair[0].1 >= MIN_RUN_STEPS && pair[1].1 >= MIN_RUN_STEPS {
                    if pair[0].0 {
                        report.stops += 1;
                    } else {
                        report.starts += 1;
                    }
                }
            }
        }
        if track_walking.len() >= MIN_WALKING_SAMPLES {
            preferred.extend(median(&track_walking));
        }
    }
    report.walkers = preferred.len();
    report.stretches = stretches.len();
    report.standing_stretches = stands.len() / 2;
    if preferred.len() < 2 {
        return Err(FitError::TooFewWalkers(preferred.len()));
    }
    let (mean, sd) = robust_spread(&preferred).unwrap_or((base.speed_mean_mps, base.speed_sd_mps));
    let typical = |f: fn(&Stretch) -> f64| median(&stretches.iter().map(f).collect::<Vec<_>>());
    let stretch_noise = typical(|s| s.speed.0).unwrap_or(base.speed_noise_mps);
    let stretch_noise_tau = typical(|s| s.speed.1).unwrap_or(base.speed_noise_tau_s);
    let headings: Vec<Vec<f64>> = stretches.iter().map(|s| s.heading.clone()).collect();
    let (heading_noise, heading_tau, turn_tau) = lagged_ou_fit_both(&headings).unwrap_or((
        base.heading_noise_rad,
        base.heading_noise_tau_s,
        base.turn_tau_s,
    ));
    let speed_tau = typical(|s| s.accel_rms)
        .and_then(|a| relaxation_s(stretch_noise, stretch_noise_tau, a))
        .unwrap_or(base.speed_tau_s);
    // The walker's speed lags its fluctuating target by the relaxation time: the target's spread
    // and time constant are those that, behind that lag, give the robust structure function of
    // every walking stretch's speed pooled (as for the heading: a few starts, stops and badly
    // tracked stretches do not set everybody's fluctuation).
    let speeds: Vec<Vec<f64>> = stretches.iter().map(|s| s.speeds.clone()).collect();
    let (speed_noise, speed_noise_tau) =
        lagged_ou_fit_robust(&speeds, speed_tau).unwrap_or((stretch_noise, stretch_noise_tau));
    // The lag is the time constant of the typical standing stretch's velocity (the median over
    // stretches, as for walking: a few jumpy tracks do not set it); the target's spread and time
    // constant then follow from the pooled positions' structure function.
    let lag = median(
        &stands
            .chunks(2)
            .filter_map(|axes| {
                let rates: Vec<Vec<f64>> = axes
                    .iter()
                    .map(|a| a.windows(3).map(|w| (w[2] - w[0]) / (2.0 * DT_S)).collect())
                    .collect();
                ou_fit(&rates, |a, b| a - b).map(|(_, tau)| tau)
            })
            .collect::<Vec<_>>(),
    );
    let (sway, sway_tau, sway_lag) = lag.and_then(|lag| lagged_ou_fit(&stands, lag)).unwrap_or((
        base.sway_m,
        base.sway_tau_s,
        base.sway_lag_s,
    ));
    let pos: Vec<f64> = accel.iter().copied().filter(|a| *a > 0.0).collect();
    let neg: Vec<f64> = accel.iter().filter(|a| **a < 0.0).map(|a| -a).collect();
    let bound = |v: &[f64], floor: f64| percentile(v, BOUND_PERCENTILE).unwrap_or(floor).max(floor);
    let params = WalkerParams {
        speed_mean_mps: mean,
        speed_sd_mps: sd,
        speed_tau_s: speed_tau,
        speed_noise_mps: speed_noise,
        speed_noise_tau_s: speed_noise_tau,
        heading_noise_rad: heading_noise,
        heading_noise_tau_s: heading_tau,
        turn_tau_s: turn_tau,
        max_accel_mps2: bound(&pos, MIN_ACCEL_MPS2),
        max_decel_mps2: bound(&neg, MIN_DECEL_MPS2),
        max_jerk_mps3: bound(&jerk, MIN_JERK_MPS3),
        yaw_lag_s: base.yaw_lag_s,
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
        sway_m: sway,
        sway_tau_s: sway_tau,
        sway_lag_s: sway_lag,
    };
    Ok((params, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracks::av2::{Track, TrackState};

    /// A walker at `speed` along x with a slow sinusoidal wobble of its course (±0.05 rad; its
    /// box heading stays still, as AV2's do).
    fn walker(id: &str, speed: f64, steps: i64) -> Track {
        Track {
            id: id.into(),
            object_type: ObjectType::Pedestrian,
            category: 0,
            states: (0..steps)
                .map(|k| TrackState {
                    timestep: k,
                    position: DVec2::new(
                        speed * k as f64 * DT_S,
                        0.05 * speed * DT_S / 0.3 * (k as f64 * 0.3).sin(),
                    ),
                    heading_rad: 0.0,
                    velocity_mps: DVec2::new(speed, 0.0),
                    observed: true,
                })
                .collect(),
        }
    }

    #[test]
    fn the_relaxation_time_gives_back_the_spread_of_the_rate() {
        // A lag of τ_r = 1 s after an OU target of σ = 0.2, τ = 3 s: rate s.d. σ / √(τ_r (τ_r + τ))
        // = 0.1.
        let t = relaxation_s(0.2, 3.0, 0.1).expect("relaxation");
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        assert_eq!(relaxation_s(0.2, 3.0, 0.0), None);
        assert_eq!(relaxation_s(0.2, 3.0, 1e-6), Some(10.0));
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
        // The median of {1.2, 1.6} and 1.4826 × their median absolute deviation (0.2).
        // (The wobble adds ≈ 0.1 % to the speeds.)
        assert!((p.speed_mean_mps - 1.4).abs() < 3e-3, "{p:?}");
        assert!((p.speed_sd_mps - 1.4826 * 0.2).abs() < 3e-3, "{p:?}");
        // Steady walkers: no speed fluctuation, no stops, the bounds at their floors.
        assert!(
            p.speed_noise_mps < 1e-2 && p.stop_rate_per_s == 0.0,
            "{p:?}"
        );
        assert_eq!(p.max_accel_mps2, MIN_ACCEL_MPS2);
        // The course's wobble (s.d. 0.035 rad) is the heading's fluctuation; the box's stillness
        // is not.
        assert!(
            p.heading_noise_rad > 0.02 && p.heading_noise_rad < 0.1,
            "{p:?}"
        );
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
    fn the_sway_of_standing_pedestrians_comes_back_from_their_tracks() {
        use crate::agents::walker::{self, WalkerState};
        use rand::SeedableRng;
        let truth = WalkerParams {
            sway_m: 0.08,
            sway_tau_s: 3.0,
            sway_lag_s: 0.7,
            ..WalkerParams::default()
        };
        let stander = |k: u64| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k);
            let mut s = WalkerState {
                speed_mps: 0.0,
                ..walker::HeadedWalker::new(DVec2::ZERO, 0.0, 0.0, 1.0, 0, 0).state
            };
            Track {
                id: format!("s{k}"),
                object_type: ObjectType::Pedestrian,
                category: 0,
                states: (0..600)
                    .map(|t| {
                        walker::sway(&mut s, &truth, DT_S, &mut rng);
                        TrackState {
                            timestep: t,
                            position: s.position,
                            heading_rad: 0.0,
                            velocity_mps: s.velocity(),
                            observed: true,
                        }
                    })
                    .collect(),
            }
        };
        let mut tracks = vec![walker("a", 1.2, 80), walker("b", 1.6, 80)];
        tracks.extend((0..9).map(stander));
        let log = TrackLog {
            scenario_id: "s".into(),
            city: None,
            tracks,
        };
        let (p, r) = fit(&[log], &WalkerParams::default()).expect("fit");
        assert_eq!(r.standing_stretches, 9, "{r:?}");
        assert!((p.sway_lag_s - 0.7).abs() < 0.25, "{p:?}");
        assert!((p.sway_tau_s - 3.0).abs() < 1.5, "{p:?}");
        assert!((p.sway_m - 0.08).abs() < 0.025, "{p:?}");
    }

    #[test]
    fn the_robust_structure_function_is_the_median_increment_scaled_to_a_normal() {
        // Increments at lag 0.1 s: 1, 1, 1, 10 (a corner): the median 1, not the mean square.
        let run = vec![0.0, 1.0, 2.0, 3.0, 13.0];
        let d = robust_structure_function(&[run]).expect("lags");
        // Lags 0.1…0.4 s: a 5-step run has no longer ones.
        assert_eq!(d.len(), 4);
        assert!((d[0].0 - 0.1).abs() < 1e-12);
        assert!(
            (d[0].1 - (1.0 / 0.6745f64).powi(2)).abs() < 1e-12,
            "{:?}",
            d[0]
        );
        // Lag 0.2 s: 2, 2, 11 → median 2.
        assert!((d[1].1 - (2.0 / 0.6745f64).powi(2)).abs() < 1e-12);
        // A run of one value has no increment at all.
        assert!(robust_structure_function(&[vec![0.0]]).is_none());
    }

    /// 40 runs of 60 s of a series that follows an OU target (`sd`, `tau`) through a first-order
    /// lag, with white jitter, drawn from `seed`.
    fn lagged_ou_runs(seed: u64, sd: f64, tau: f64, lag: f64, jitter: f64) -> Vec<Vec<f64>> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let a = (-DT_S / tau).exp();
        (0..40)
            .map(|_| {
                let (mut target, mut x) = (0.0, 0.0);
                (0..600)
                    .map(|_| {
                        let z: f64 = rng.sample(rand_distr::StandardNormal);
                        target = a * target + sd * (1.0 - a * a).sqrt() * z;
                        x += (target - x) * DT_S / lag;
                        let n: f64 = rng.sample(rand_distr::StandardNormal);
                        x + jitter * n
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn a_lagged_ou_heading_with_tracker_jitter_gives_back_its_three_numbers() {
        let (sd, tau, lag) = (0.2, 4.0, 0.8);
        let runs = lagged_ou_runs(7, sd, tau, lag, 0.01);
        let (s, t, l) = lagged_ou_fit_both(&runs).expect("fit");
        // Over lags up to 6 s the two time constants trade off against each other and the
        // spread (here (0.2, 4, 0.8) comes back as ≈ (0.235, 1.85, 1.59)): what the fit gives
        // back is the structure function the walker's next 6 s depend on.
        assert!(l < t && (s - sd).abs() < 0.05, "σ {s}, τ {t}, lag {l}");
        let d = |s: f64, t: f64, l: f64, h: f64| {
            2.0 * s * s * (lagged_cov(t, l, 0.0) - lagged_cov(t, l, h))
        };
        for h in [0.5, 1.0, 2.0, 4.0, 6.0] {
            let (fit, truth) = (d(s, t, l, h), d(sd, tau, lag, h));
            assert!(
                (fit / truth - 1.0).abs() < 0.15,
                "D({h}) {fit} vs {truth} (σ {s}, τ {t}, lag {l})"
            );
        }
    }

    #[test]
    fn with_its_lag_given_a_lagged_speed_gives_back_its_target_spread_and_time_constant() {
        // The fitted walker's regime: a target about as quick as the lag behind it.
        let (sd, tau, lag) = (0.15, 1.2, 1.18);
        let runs: Vec<Vec<f64>> = lagged_ou_runs(11, sd, tau, lag, 0.02)
            .into_iter()
            .map(|r| r.into_iter().map(|v| 1.4 + v).collect())
            .collect();
        let (s, t) = lagged_ou_fit_robust(&runs, lag).expect("fit");
        assert!((s / sd - 1.0).abs() < 0.15, "σ {s}");
        assert!((t / tau - 1.0).abs() < 0.25, "τ {t}");
    }

    #[test]
    fn a_shuffle_above_the_standing_speed_is_standing_and_a_walk_is_walking() {
        // Standing at 0.1 m/s, a shuffle at 0.25 m/s, standing, a walk at 1.3 m/s, an unknown
        // sample, the walk on.
        let mut speed = vec![0.1; 10];
        speed.extend([0.25; 8]);
        speed.extend([0.1; 10]);
        speed.extend([1.3; 10]);
        speed.push(f64::NAN);
        speed.extend([1.3; 5]);
        let w = walking_flags(&speed);
        assert!(w[..28].iter().all(|f| *f == Some(false)), "{w:?}");
        assert!(w[28..38].iter().all(|f| *f == Some(true)), "{w:?}");
        assert_eq!(w[38], None);
        assert!(w[39..].iter().all(|f| *f == Some(true)), "{w:?}");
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
        let (s, t) = ou_fit(&[run], |a, b| a - b).expect("estimate");
        assert!((s - sd).abs() < 0.005 && (t - tau).abs() < 0.15, "{s} {t}");
    }
}
