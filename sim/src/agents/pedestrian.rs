//! Pedestrians: holonomic walkers following waypoints, with social-force avoidance of other
//! pedestrians, repulsion from vehicle footprints, and (for those that wait at a kerb) gap
//! acceptance at the conflict point with every approaching vehicle. Numbers and their sources:
//! `docs/traffic.md`.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::sidewalk::{Ahead, DRIFT_CORRECTION, LOOKAHEAD_M, SidewalkWalk, Sidewalks};
use super::trigger::{EgoView, ScriptedWalk, StartTrigger};
use super::walker::{self, HeadedWalker, Intent, PedestrianModel, WalkerParams};
use super::{AgentGrid, GridEntry};
use crate::components::{AgentId, AgentKind, Ego, Footprint, Pose, RoutePath, Velocity};
use crate::map::RoadMap;
use crate::map::road_edge::RoadEdges;
use crate::record::{ReplayStarts, RunLog, TriggerStart};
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
/// A pedestrian's radius against vehicle footprints (m).
const BODY_RADIUS_M: f64 = 0.3;
/// Repulsion from a vehicle footprint: strength (m/s²) and range (m).
const VEHICLE_A_MPS2: f64 = 4.0;
const VEHICLE_B_M: f64 = 0.2;
/// Vehicles whose footprint is nearer than this repel (m).
const VEHICLE_RANGE_M: f64 = 4.0;
/// Closer than this to a footprint, a pedestrian cannot step toward it (m).
const CONTACT_GUARD_M: f64 = 0.15;
/// Vehicles within this distance take part in gap acceptance (m; 7 s at 50 km/h).
const GAP_RANGE_M: f64 = 100.0;
/// A vehicle slower than this is not approaching (m/s).
const MOVING_MPS: f64 = 0.5;
/// Lateral margin each side of a vehicle's footprint that a pedestrian must clear (m).
const LANE_MARGIN_M: f64 = 0.5;

/// Gap acceptance at a kerb: before leaving waypoint `at_waypoint`, wait until every approaching
/// vehicle leaves a gap at the conflict point of at least the critical gap: the time to clear
/// that vehicle's path plus the start-up time, and never less than `min_gap_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KerbWait {
    /// Index of the kerb waypoint.
    pub at_waypoint: usize,
    /// Smallest accepted gap (s).
    pub min_gap_s: f64,
    /// Start-up and safety time added to the clearance time (s); drawn per pedestrian when
    /// `None` ([`draw_startup_s`]).
    pub startup_s: Option<f64>,
}

/// Mean start-up time (s): HCM 2010 uses t_s = 2 s in the pedestrian critical gap
/// t_c = L/S_p + t_s.
const STARTUP_MEAN_S: f64 = 2.0;

/// Start-up time distribution: normal, mean 2.0 s, s.d. 0.5 s, kept within 0.5…4 s.
pub fn draw_startup_s(rng: &mut impl rand::Rng) -> f64 {
    normal(rng, STARTUP_MEAN_S, 0.5).clamp(0.5, 4.0)
}

/// A draw from the normal distribution of `mean` and `sd`.
fn normal(rng: &mut impl rand::Rng, mean: f64, sd: f64) -> f64 {
    let z: f64 = rng.sample(rand_distr::StandardNormal);
    mean + sd * z
}

/// A kind of walker, whose speed is drawn per pedestrian (`docs/traffic.md` gives the sources).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Walker {
    /// Adult: normal, 1.34 ± 0.26 m/s (Weidmann 1993, free walking speed).
    Adult,
    /// Child: normal, 1.1 ± 0.2 m/s (an assumption within the range reported for children).
    Child,
    /// Older pedestrian: normal, 1.25 ± 0.27 m/s (Knoblauch, Pietrucha & Nitzburg 1996: mean
    /// 1.25 m/s, 15th percentile 0.97 m/s).
    Elderly,
    /// Running: uniform 2.5…3.0 m/s.
    Runner,
}

impl Walker {
    /// A speed drawn for one pedestrian (m/s), kept within 0.3…4 m/s.
    pub fn draw_speed_mps(self, rng: &mut impl rand::Rng) -> f64 {
        let v = match self {
            Walker::Adult => normal(rng, 1.34, 0.26),
            Walker::Child => normal(rng, 1.1, 0.2),
            Walker::Elderly => normal(rng, 1.25, 0.27),
            Walker::Runner => rng.random_range(2.5..=3.0),
        };
        v.clamp(0.3, 4.0)
    }
}

/// A stop on the way: on reaching waypoint `at_waypoint` the pedestrian stands for `wait_s`,
/// then walks on, or turns back along the way it came.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hesitation {
    /// Index of the waypoint where it stops.
    pub at_waypoint: usize,
    /// How long it stands (s).
    pub wait_s: f64,
    /// Whether it then returns to its start instead of going on.
    pub turn_back: bool,
}

/// A change of pace on the way: from waypoint `at_waypoint` on, the pedestrian walks (or runs)
/// at `speed_mps`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedChange {
    /// Index of the waypoint where the new pace starts.
    pub at_waypoint: usize,
    /// The new desired speed (m/s).
    pub speed_mps: f64,
}

/// A hesitation's stand time when the scenario does not give one: uniform 1…3 s (our choice).
pub fn draw_hesitation_s(rng: &mut impl rand::Rng) -> f64 {
    rng.random_range(1.0..=3.0)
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
    /// Optional gap acceptance (pedestrians without one ignore traffic).
    pub kerb_wait: Option<KerbWait>,
    /// Whether the gap at the kerb was accepted.
    pub gap_accepted: bool,
    /// Whether it leaves the world at its last waypoint (the path ends off the road).
    pub leaves_at_end: bool,
    /// A stop still to come.
    pub hesitation: Option<Hesitation>,
    /// A change of pace still to come.
    pub speed_change: Option<SpeedChange>,
    /// Time until which it stands for its hesitation (s).
    pub standing_until_s: Option<f64>,
    /// A start trigger that has not fired yet (it stands until then).
    pub trigger: Option<StartTrigger>,
    /// A scripted walk, which replaces every reaction.
    pub script: Option<ScriptedWalk>,
    /// A walk along the sidewalk, which sets the way ahead every tick (while `crossing`, from
    /// where the waypoints end); then it stands.
    pub sidewalk: Option<SidewalkWalk>,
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
            leaves_at_end: false,
            hesitation: None,
            speed_change: None,
            standing_until_s: None,
            trigger: None,
            script: None,
            sidewalk: None,
        }
    }

    /// Whether the last waypoint has been reached.
    pub fn finished(&self) -> bool {
        self.next >= self.waypoints.len()
    }
}

/// Where a vehicle's path meets a pedestrian's crossing leg, and the times that decide the gap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conflict {
    /// Time until the vehicle's front reaches the pedestrian's path (s).
    pub vehicle_s: f64,
    /// Time the pedestrian needs to clear the vehicle's path (s).
    pub clear_s: f64,
    /// Distance along the leg before the pedestrian enters the vehicle's path (m, ≤ 0 inside).
    pub entry_m: f64,
}

/// The conflict between a pedestrian at `p` walking at `speed` toward `to` and vehicle `e` (its
/// straight-ahead path), or `None` if the vehicle is not approaching a point of the leg.
pub fn conflict(p: DVec2, to: DVec2, speed: f64, e: &GridEntry) -> Option<Conflict> {
    let h = DVec2::from_angle(e.heading_rad);
    let v = e.velocity_mps.dot(h);
    let leg = to - p;
    let len = leg.length();
    if v < MOVING_MPS || len < 1e-6 {
        return None;
    }
    let u = leg / len;
    let sin = h.perp_dot(u);
    if sin.abs() < 0.2 {
        return None;
    }
    // p + u·x = e + h·t  ⇒  x along the leg, t along the vehicle's heading.
    let rel = e.position - p;
    let x = rel.perp_dot(h) / u.perp_dot(h);
    let t = -rel.perp_dot(u) / h.perp_dot(u);
    let band = (0.5 * e.footprint.width_m + LANE_MARGIN_M) / sin.abs() + BODY_RADIUS_M;
    let front_to_path = t - 0.5 * e.footprint.length_m - BODY_RADIUS_M;
    if x + band < 0.0 || x - band > len || front_to_path < -e.footprint.length_m {
        return None;
    }
    Some(Conflict {
        vehicle_s: front_to_path.max(0.0) / v,
        clear_s: (x + band) / speed.max(0.1),
        entry_m: x - band,
    })
}

/// Whether every conflict leaves at least the critical gap of `k`.
fn gap_is_acceptable(conflicts: &[Conflict], k: &KerbWait) -> bool {
    let startup = k.startup_s.unwrap_or(STARTUP_MEAN_S);
    conflicts
        .iter()
        .all(|c| c.vehicle_s >= (c.clear_s + startup).max(k.min_gap_s))
}

/// Distance (m) from `p` to the footprint of `e`, the outward unit normal there, and the way
/// around it: along the nearest face toward that face's nearer end.
fn footprint_distance(p: DVec2, e: &GridEntry) -> (f64, DVec2, DVec2) {
    let h = DVec2::from_angle(e.heading_rad);
    let local = DVec2::new((p - e.position).dot(h), (p - e.position).dot(h.perp()));
    let half = DVec2::new(0.5 * e.footprint.length_m, 0.5 * e.footprint.width_m);
    let outside = (local.abs() - half).max(DVec2::ZERO);
    let dist = outside.length();
    let n_local = if dist > 1e-9 {
        outside * local.signum() / dist
    } else {
        // Inside: out through the nearest side.
        let depth = half - local.abs();
        if depth.x < depth.y {
            DVec2::new(local.x.signum(), 0.0)
        } else {
            DVec2::new(0.0, local.y.signum())
        }
    };
    let side = |x: f64| if x >= 0.0 { 1.0 } else { -1.0 };
    let around_local = if n_local.y.abs() >= n_local.x.abs() {
        DVec2::new(side(local.x), 0.0)
    } else {
        DVec2::new(0.0, side(local.y))
    };
    let world = |v: DVec2| h * v.x + h.perp() * v.y;
    (dist, world(n_local), world(around_local))
}

/// The velocity a waiting-at-the-kerb pedestrian wants this tick (`None`: walk on as planned).
/// Committed pedestrians re-check every vehicle: one that would reach their path before they
/// clear it makes them stop short of its path if they have not entered it, or run if they have.
fn traffic_response(grid: &AgentGrid, p: DVec2, b: &mut PedestrianBehaviour) -> Option<DVec2> {
    let k = b.kerb_wait?;
    if b.next != k.at_waypoint + 1 || b.finished() {
        return None;
    }
    let to = b.waypoints[b.next];
    let conflicts: Vec<Conflict> = grid
        .near_vehicles(p, GAP_RANGE_M)
        .filter_map(|e| conflict(p, to, b.desired_speed_mps, e))
        .collect();
    if !b.gap_accepted {
        if !gap_is_acceptable(&conflicts, &k) {
            return Some(DVec2::ZERO);
        }
        b.gap_accepted = true;
    }
    let mut run = false;
    for c in conflicts.iter().filter(|c| c.vehicle_s < c.clear_s) {
        if c.entry_m > 0.3 {
            return Some(DVec2::ZERO);
        }
        run = true;
    }
    run.then(|| (to - p).normalize_or_zero() * b.max_speed_mps)
}

/// Whether the pedestrian stands for its hesitation at `now`; when the stand is over it walks
/// on, or turns back (its remaining way becomes the way it came, reversed).
fn hesitating(b: &mut PedestrianBehaviour, now: f64) -> bool {
    let Some(h) = b.hesitation else {
        return false;
    };
    if b.next <= h.at_waypoint {
        return false;
    }
    let until = *b.standing_until_s.get_or_insert(now + h.wait_s);
    if now < until {
        return true;
    }
    b.hesitation = None;
    if h.turn_back {
        b.waypoints = b.waypoints[..=h.at_waypoint]
            .iter()
            .rev()
            .copied()
            .collect();
        b.next = usize::from(b.waypoints.len() > 1);
        b.kerb_wait = None;
    }
    false
}

/// Takes up a change of pace once its waypoint is passed.
fn change_pace(b: &mut PedestrianBehaviour) {
    if let Some(c) = b.speed_change.filter(|c| b.next > c.at_waypoint) {
        b.desired_speed_mps = c.speed_mps;
        b.max_speed_mps = b.max_speed_mps.max(c.speed_mps * 1.2);
        b.speed_change = None;
    }
}

/// Whether the pedestrian may move this tick: its trigger has fired (now or before), or, when
/// starts are replayed, its recorded start has come; a scripted walk starts with the trigger's
/// head start. A start is recorded in `starts`.
#[allow(clippy::too_many_arguments)]
fn started(
    b: &mut PedestrianBehaviour,
    id: AgentId,
    clock: &Clock,
    p: DVec2,
    ego: Option<&EgoView>,
    replay: Option<&ReplayStarts>,
    starts: &mut Vec<TriggerStart>,
) -> bool {
    let Some(trigger) = b.trigger else {
        return true;
    };
    let head = match replay.map(|r| r.0.get(&id)) {
        Some(Some(s)) => (clock.tick >= s.tick).then_some(s.head_s),
        Some(None) => None,
        None => trigger.fires(clock.time_s(), clock.dt_s, p, ego),
    };
    let Some(head_s) = head else {
        return false;
    };
    b.trigger = None;
    starts.push(TriggerStart {
        id,
        tick: clock.tick,
        head_s,
    });
    if let Some(script) = &mut b.script {
        script.elapsed_s = head_s;
    }
    true
}

/// A vehicle footprint near a pedestrian: distance, outward normal, the way around it and the
/// vehicle's velocity.
pub type NearCar = (f64, DVec2, DVec2, DVec2);

/// Each vehicle footprint near `p` ([`NearCar`]).
pub fn vehicle_contacts(p: DVec2, grid: &AgentGrid, out: &mut Vec<NearCar>) {
    out.clear();
    out.extend(grid.near_vehicles(p, VEHICLE_RANGE_M).map(|e| {
        let (dist, n, around) = footprint_distance(p, e);
        (dist, n, around, e.velocity_mps)
    }));
}

/// The social force on a pedestrian at offset `d` (length `dist`) from another (m/s²;
/// Helbing & Molnár 1995).
fn social_force(d: DVec2, dist: f64) -> DVec2 {
    d / dist * SOCIAL_A_MPS2 * ((BODY_DIAMETER_M - dist) / SOCIAL_B_M).exp()
}

/// The repulsion of a vehicle footprint at distance `dist` along outward normal `n` (m/s²).
fn vehicle_force(dist: f64, n: DVec2) -> DVec2 {
    n * VEHICLE_A_MPS2 * ((BODY_RADIUS_M - dist) / VEHICLE_B_M).exp()
}

/// Adds to `accel` the push of the surroundings on a pedestrian at `p` (m/s²): the social force
/// of the other pedestrians in `grid` (Helbing & Molnár 1995), then the repulsion of the vehicle
/// footprints `near_cars` ([`vehicle_contacts`]), of those for which `pushes(offset or normal,
/// velocity)` holds.
fn push_of(
    accel: &mut DVec2,
    id: AgentId,
    p: DVec2,
    grid: &AgentGrid,
    near_cars: &[NearCar],
    pushes: impl Fn(DVec2, DVec2) -> bool,
) {
    for other in grid.near(p, SOCIAL_RANGE_M) {
        if other.id == id || other.kind != AgentKind::Pedestrian {
            continue;
        }
        let d = p - other.position;
        let dist = d.length();
        if dist > 1e-6 && pushes(d, other.velocity_mps) {
            *accel += social_force(d, dist);
        }
    }
    for &(dist, n, _, car_v) in near_cars {
        if pushes(n, car_v) {
            *accel += vehicle_force(dist, n);
        }
    }
}

/// Adds to `accel` the push of everything around a pedestrian at `p` (m/s²; [`push_of`]).
pub fn add_push(accel: &mut DVec2, id: AgentId, p: DVec2, grid: &AgentGrid, near_cars: &[NearCar]) {
    push_of(accel, id, p, grid, near_cars, |_, _| true);
}

/// The push on a pedestrian at `p` moving at `v` of only what it closes in on (m/s²): the same
/// forces as [`add_push`], from each pedestrian in `grid` and each vehicle footprint of
/// `near_cars` ([`vehicle_contacts`]) whose distance to it shrinks. Those it walks beside or
/// stands with, and a parked car it stands at, do not push it (in AV2 logs groups keep 0.5–1 m
/// and people stand at cars for seconds).
pub fn closing_push(
    id: AgentId,
    p: DVec2,
    v: DVec2,
    grid: &AgentGrid,
    near_cars: &[NearCar],
) -> DVec2 {
    let mut accel = DVec2::ZERO;
    push_of(&mut accel, id, p, grid, near_cars, |away, other_v| {
        away.dot(v - other_v) < 0.0
    });
    accel
}

/// Lists one pedestrian's step needs, kept across pedestrians to reuse their allocations.
#[derive(Default)]
pub struct Scratch {
    /// Distance, outward normal and way around of each vehicle footprint near the pedestrian.
    near_cars: Vec<NearCar>,
}

/// `v` less its part into each footprint of `near_cars` the pedestrian touches, and whether any
/// was taken off: a pedestrian never walks into a car.
fn off_footprints(mut v: DVec2, near_cars: &[NearCar]) -> (DVec2, bool) {
    let mut guarded = false;
    for c in near_cars
        .iter()
        .filter(|c| c.0 < BODY_RADIUS_M + CONTACT_GUARD_M)
    {
        let into = v.dot(c.1);
        if into < 0.0 {
            v -= c.1 * into;
            guarded = true;
        }
    }
    (v, guarded)
}

/// How a walking pedestrian heads for its next waypoint.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Aim {
    /// Straight at it (the straight legs).
    Waypoint,
    /// Along the leg to it, taking back a share of its drift off the leg ([`along_leg`]: the
    /// headed walker, whose heading wanders).
    Leg,
}

/// Whether the pedestrian means to stand at its next waypoint for a hesitation (its stand is
/// timed from the waypoint, so a walker that took seconds to stop would hardly stand).
fn stands_at_next(b: &PedestrianBehaviour) -> bool {
    !b.finished() && b.hesitation.is_some_and(|h| h.at_waypoint == b.next)
}

/// The direction a walker at `p` takes along its leg (from the waypoint it left to the next):
/// toward the point [`LOOKAHEAD_M`] ahead on the leg, taking back [`DRIFT_CORRECTION`] of its
/// drift off it, as a sidewalk walker does; `None` (straight at the waypoint) within a lookahead
/// of the waypoint or without a leg.
fn along_leg(b: &PedestrianBehaviour, p: DVec2) -> Option<DVec2> {
    let a = *b.waypoints.get(b.next.checked_sub(1)?)?;
    let c = *b.waypoints.get(b.next)?;
    let len = a.distance(c);
    if len < 1e-6 {
        return None;
    }
    let d = (c - a) / len;
    let s = (p - a).dot(d);
    if len - s <= LOOKAHEAD_M {
        return None;
    }
    let drift = (p - a) - d * s;
    Some((d * LOOKAHEAD_M - drift * DRIFT_CORRECTION).normalize())
}

/// Moves `next` past the waypoints a pedestrian at `p` has reached.
fn pass_waypoints(waypoints: &[DVec2], next: &mut usize, p: DVec2) {
    while waypoints
        .get(*next)
        .is_some_and(|w| w.distance(p) < WAYPOINT_RADIUS_M)
    {
        *next += 1;
    }
}

/// The velocity a pedestrian at `p` wants this tick: toward its next waypoint (as `aim` says) at its desired
/// speed (slowing on the last approach) unless traffic or a hesitation holds it, around a
/// vehicle footprint it touches rather than into it. Lists the vehicles near it in `near_cars`.
fn desired_velocity(
    b: &mut PedestrianBehaviour,
    p: DVec2,
    grid: &AgentGrid,
    sidewalks: Option<Sidewalks>,
    now_s: f64,
    near_cars: &mut Vec<NearCar>,
    aim: Aim,
) -> DVec2 {
    if let (Some(walk), Some(map)) = (&mut b.sidewalk, sidewalks) {
        // Its way across (or its own path) done, it walks on along the sidewalk at once: the
        // tick its last waypoint is reached, before it would count as finished and leave.
        pass_waypoints(b.waypoints.as_slice(), &mut b.next, p);
        if walk.crossing && b.next >= b.waypoints.len() {
            walk.rejoin(p, map.edges);
        }
        if let Some([kerb, far, line]) = walk.crossing_from(p, map) {
            b.waypoints.clear();
            b.waypoints.extend([p, kerb, far, line]);
            b.next = 1;
            b.kerb_wait = Some(KerbWait {
                at_waypoint: 1,
                min_gap_s: walk.min_gap_s,
                startup_s: None,
            });
            b.gap_accepted = false;
        } else if !walk.crossing {
            let ahead = walk.goal(p, map.edges);
            b.waypoints.clear();
            b.waypoints.push(p);
            b.next = 1;
            match ahead {
                Ahead::To(goal) => b.waypoints.push(goal),
                Ahead::Done => {
                    // It stands where it has walked its distance (its path's end is not the
                    // road's: it does not leave there).
                    b.sidewalk = None;
                    b.leaves_at_end = false;
                }
                Ahead::Leaves => {
                    b.sidewalk = None;
                    b.leaves_at_end = true;
                }
            }
        }
    }
    pass_waypoints(b.waypoints.as_slice(), &mut b.next, p);
    change_pace(b);
    let mut desired = DVec2::ZERO;
    if hesitating(b, now_s) {
        // Standing.
    } else if !b.finished() {
        desired = match traffic_response(grid, p, b) {
            Some(d) => d,
            None => {
                let to = b.waypoints[b.next] - p;
                let dist = to.length();
                // Slow down on the last approach instead of overshooting (unless it walks on
                // along the sidewalk from there).
                let walks_on = b.sidewalk.is_some_and(|w| w.crossing);
                let speed = if b.next + 1 == b.waypoints.len() && !walks_on {
                    b.desired_speed_mps.min(dist / RELAXATION_S)
                } else {
                    b.desired_speed_mps
                };
                let toward = match aim {
                    Aim::Waypoint => None,
                    Aim::Leg => along_leg(b, p),
                };
                toward.unwrap_or(to / dist.max(1e-9)) * speed
            }
        };
    }
    vehicle_contacts(p, grid, near_cars);
    // Walking into a footprint it touches: walk around it instead, along its side toward
    // the nearer end.
    for &(dist, n, around, _) in near_cars.iter() {
        if dist < BODY_RADIUS_M + CONTACT_GUARD_M && desired.dot(n) < 0.0 {
            desired = around * desired.length();
        }
    }
    desired
}

/// The velocity a walking pedestrian at `p` moving at `v` takes this tick (after its trigger and
/// outside a scripted walk): the velocity it wants ([`desired_velocity`]), relaxed over
/// [`RELAXATION_S`], pushed by its neighbours in `grid` (other pedestrians, vehicle
/// footprints), never into a footprint it touches.
#[allow(clippy::too_many_arguments)]
pub fn step(
    b: &mut PedestrianBehaviour,
    id: AgentId,
    p: DVec2,
    v: DVec2,
    grid: &AgentGrid,
    sidewalks: Option<Sidewalks>,
    now_s: f64,
    dt: f64,
    scratch: &mut Scratch,
) -> DVec2 {
    let Scratch { near_cars } = scratch;
    let desired = desired_velocity(b, p, grid, sidewalks, now_s, near_cars, Aim::Waypoint);
    let mut accel = (desired - v) / RELAXATION_S;
    add_push(&mut accel, id, p, grid, near_cars);
    let accel = accel.clamp_length_max(b.max_accel_mps2);
    off_footprints(
        (v + accel * dt).clamp_length_max(b.max_speed_mps),
        near_cars,
    )
    .0
}

/// The velocity the headed walker `w` takes this tick at `p`, steered by the same decisions as
/// [`step`]: free walking at its own fluctuating speed (following the pace the pedestrian
/// wants) along the leg to its next waypoint, slowed or stopped where the decision asks less
/// (slowing toward a waypoint it hesitates at), pushed by what it closes in on, never into a
/// footprint it touches.
#[allow(clippy::too_many_arguments)]
pub fn step_headed(
    b: &mut PedestrianBehaviour,
    w: &mut HeadedWalker,
    params: &WalkerParams,
    id: AgentId,
    p: DVec2,
    grid: &AgentGrid,
    sidewalks: Option<Sidewalks>,
    now_s: f64,
    dt: f64,
    scratch: &mut Scratch,
) -> DVec2 {
    let desired = desired_velocity(
        b,
        p,
        grid,
        sidewalks,
        now_s,
        &mut scratch.near_cars,
        Aim::Leg,
    );
    let speed = desired.length();
    w.state.position = p;
    w.state.preferred_mps = b.desired_speed_mps;
    // Slowing toward a waypoint it hesitates at so that it comes to a stand there: the cap
    // falls with the distance over twice the walker's speed relaxation time (a stop over ≈ 3 s,
    // which the lag behind the cap turns into a near critically damped approach).
    let goal_m = if b.finished() {
        f64::INFINITY
    } else {
        b.waypoints[b.next].distance(p)
    };
    let stop_cap = if stands_at_next(b) {
        (goal_m - 0.5 * WAYPOINT_RADIUS_M).max(0.0) / (2.0 * params.speed_tau_s)
    } else {
        f64::INFINITY
    };
    let intent = Intent {
        direction: desired.normalize_or_zero(),
        // Walking freely (its own pace wanted): its own fluctuating speed; wanting less (a
        // decision to slow, or to stand: nothing wanted at all): at most that.
        speed_cap_mps: if speed > 0.0 && speed >= b.desired_speed_mps - 1e-9 {
            stop_cap
        } else {
            speed.min(stop_cap)
        },
        goal_m,
        push_mps2: closing_push(id, p, w.state.velocity(), grid, &scratch.near_cars),
    };
    walker::step(&mut w.state, params, &intent, now_s, dt, &mut w.rng);
    // Never into a footprint it touches (as the straight legs): the part of its velocity into
    // the car goes, and its speed and heading follow what is left.
    let (v, guarded) = off_footprints(w.state.velocity(), &scratch.near_cars);
    if guarded {
        w.state.speed_mps = v.length();
        if v.length() > 1e-9 {
            w.state.heading_rad = v.to_angle();
        }
        w.state.accel_mps2 = 0.0;
    }
    v
}

/// What [`walk`] reads and writes of a pedestrian.
type WalkingPedestrian<'a> = (
    &'a AgentId,
    &'a Pose,
    &'a mut Velocity,
    &'a mut PedestrianBehaviour,
    Option<&'a mut HeadedWalker>,
);

/// Sets each pedestrian's velocity for this tick.
pub fn walk(
    clock: Res<Clock>,
    grid: Res<AgentGrid>,
    ego: Query<(&Pose, &Velocity, &RoutePath, &Footprint), With<Ego>>,
    mut peds: Query<WalkingPedestrian, Without<Ego>>,
    replay: Option<Res<ReplayStarts>>,
    (model, edges, map): (Res<PedestrianModel>, Option<Res<RoadEdges>>, Res<RoadMap>),
    mut log: ResMut<RunLog>,
) {
    let dt = clock.dt_s;
    let ego = ego.iter().next().map(|(pose, vel, route, fp)| EgoView {
        position: pose.position,
        front_s_m: route.progress_m + 0.5 * fp.length_m,
        speed_mps: vel.linear_mps.length(),
        accel_mps2: vel.accel_mps2,
    });
    let mut scratch = Scratch::default();
    let sidewalks = edges.as_deref().map(|edges| Sidewalks {
        edges,
        crosswalks: &map.crosswalks,
    });
    // The fitted rate of random stops is not used for the pedestrians of a scenario's author:
    // their stops are the author's (hesitations, kerb waits, gaps). Those that choose their own
    // way along a sidewalk stop and stand as the logged pedestrians do.
    let fitted = match *model {
        PedestrianModel::Headed(p) => Some(p),
        PedestrianModel::Legs => None,
    };
    let headed = fitted.map(|p| WalkerParams {
        stop_rate_per_s: 0.0,
        ..p
    });
    for (id, pose, mut vel, mut b, walker) in &mut peds {
        let p = pose.position;
        if !started(
            &mut b,
            *id,
            &clock,
            p,
            ego.as_ref(),
            replay.as_deref(),
            &mut log.starts,
        ) {
            // Waiting for its start: still, or swaying on its spot under the headed walker.
            vel.linear_mps = match (walker, &headed) {
                (Some(mut w), Some(params)) => {
                    w.state.position = p;
                    let w = &mut *w;
                    walker::sway(&mut w.state, params, dt, &mut w.rng);
                    w.state.velocity()
                }
                _ => DVec2::ZERO,
            };
            vel.accel_mps2 = 0.0;
            continue;
        }
        if let Some(script) = &mut b.script {
            let rate = script.rate(ego.as_ref());
            let (v, done) = script.step(p, dt, rate);
            vel.accel_mps2 = (v - vel.linear_mps).length() / dt;
            vel.linear_mps = v;
            if done {
                b.next = b.waypoints.len();
            }
            continue;
        }
        let own_way = b.sidewalk.is_some_and(|w| !w.crossing);
        let params = if own_way { &fitted } else { &headed };
        let v = match (walker, params) {
            (Some(mut w), Some(params)) => step_headed(
                &mut b,
                &mut w,
                params,
                *id,
                p,
                &grid,
                sidewalks,
                clock.time_s(),
                dt,
                &mut scratch,
            ),
            _ => step(
                &mut b,
                *id,
                p,
                vel.linear_mps,
                &grid,
                sidewalks,
                clock.time_s(),
                dt,
                &mut scratch,
            ),
        };
        vel.accel_mps2 = (v - vel.linear_mps).length() / dt;
        vel.linear_mps = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::Footprint;

    fn car(x: f64, speed: f64) -> GridEntry {
        GridEntry {
            id: AgentId(1),
            kind: AgentKind::Vehicle,
            position: DVec2::new(x, -1.75),
            heading_rad: 0.0,
            velocity_mps: DVec2::new(speed, 0.0),
            footprint: Footprint::CAR,
        }
    }

    #[test]
    fn a_headed_walker_off_its_leg_heads_back_a_share_at_a_time_and_straight_at_a_near_waypoint() {
        let b = PedestrianBehaviour::new(vec![DVec2::ZERO, DVec2::new(20.0, 0.0)], 1.4, None);
        // On the leg: along it.
        let on = along_leg(&b, DVec2::new(5.0, 0.0)).expect("a leg");
        assert!(on.distance(DVec2::X) < 1e-12, "{on}");
        // 1 m off it: back toward it at atan(0.35 × 1 m / 2 m), not at the waypoint's bearing.
        let off = along_leg(&b, DVec2::new(5.0, 1.0)).expect("a leg");
        let angle = off.y.atan2(off.x);
        assert!(
            (angle + (DRIFT_CORRECTION / LOOKAHEAD_M).atan()).abs() < 1e-12,
            "{angle}"
        );
        // Within a lookahead of the waypoint, and on a walk's first waypoint: straight at it.
        assert_eq!(along_leg(&b, DVec2::new(18.5, 1.0)), None);
        let first = PedestrianBehaviour::new(vec![DVec2::ZERO], 1.4, None);
        assert_eq!(along_leg(&first, DVec2::ZERO), None);
    }

    #[test]
    fn only_what_a_pedestrian_closes_in_on_pushes_it() {
        let other = |x: f64, vx: f64| GridEntry {
            id: AgentId(2),
            kind: AgentKind::Pedestrian,
            position: DVec2::new(x, 0.0),
            heading_rad: 0.0,
            velocity_mps: DVec2::new(vx, 0.0),
            footprint: Footprint::PEDESTRIAN,
        };
        let push = |entries: Vec<GridEntry>, p: DVec2, v: DVec2| {
            let mut grid = AgentGrid::default();
            grid.extend(entries);
            let mut cars = Vec::new();
            vehicle_contacts(p, &grid, &mut cars);
            closing_push(AgentId(9), p, v, &grid, &cars)
        };
        let me = DVec2::new(0.0, 0.0);
        // Walking side by side, 0.8 m apart at the same velocity: no push; standing with a
        // standing friend: none; walking into a standing one ahead: pushed back.
        let beside = push(
            vec![other(0.0, 1.3)],
            DVec2::new(0.0, 0.8),
            DVec2::new(1.3, 0.0),
        );
        assert_eq!(beside, DVec2::ZERO);
        assert_eq!(push(vec![other(0.8, 0.0)], me, DVec2::ZERO), DVec2::ZERO);
        let ahead = push(vec![other(0.8, 0.0)], me, DVec2::new(1.3, 0.0));
        assert!(ahead.x < -0.5, "{ahead}");
        // A parked car beside a standing pedestrian does not push; one driving at it does.
        let at_kerb = DVec2::new(0.0, -0.4);
        assert_eq!(push(vec![car(0.0, 0.0)], at_kerb, DVec2::ZERO), DVec2::ZERO);
        let mut coming = car(-4.0, 8.0);
        coming.position.y = -0.4;
        assert!(push(vec![coming], DVec2::new(-0.9, -0.4), DVec2::ZERO).x > 0.0);
    }

    #[test]
    fn conflict_times_are_the_vehicle_arrival_and_the_clearance_of_its_path() {
        // Pedestrian at the kerb (y = −6) crossing north at 1.25 m/s; car 50 m west at 10 m/s.
        let p = DVec2::new(100.0, -6.0);
        let to = DVec2::new(100.0, 6.0);
        let c = conflict(p, to, 1.25, &car(50.0, 10.0)).expect("conflict");
        // Front reaches the pedestrian's path: 50 − 2.3 − 0.3 m at 10 m/s.
        assert!((c.vehicle_s - 4.74).abs() < 1e-9, "{c:?}");
        // Clear the car's band: from y = −6 to −1.75 + 0.95 + 0.5 + 0.3 = 0.0, 6 m at 1.25 m/s.
        assert!((c.clear_s - 4.8).abs() < 1e-9, "{c:?}");
        assert!((c.entry_m - (4.25 - 1.75)).abs() < 1e-9, "{c:?}");
        // A car that has passed, a stopped car, and one 60 m away on a parallel line: none.
        assert!(conflict(p, to, 1.25, &car(110.0, 10.0)).is_none());
        assert!(conflict(p, to, 1.25, &car(50.0, 0.0)).is_none());
        let along = GridEntry {
            heading_rad: std::f64::consts::FRAC_PI_2,
            velocity_mps: DVec2::new(0.0, 10.0),
            position: DVec2::new(60.0, -40.0),
            ..car(0.0, 0.0)
        };
        assert!(conflict(p, to, 1.25, &along).is_none());
    }

    #[test]
    fn footprint_distance_and_normal() {
        let e = car(0.0, 0.0);
        let (d, n, around) = footprint_distance(DVec2::new(-0.5, 1.0), &e);
        assert!((d - 1.8).abs() < 1e-9, "{d}");
        assert!((n - DVec2::Y).length() < 1e-9, "{n}");
        // Beside the long side, left of centre: around by the rear.
        assert!((around + DVec2::X).length() < 1e-9, "{around}");
        let (d, n, _) = footprint_distance(DVec2::new(3.3, -1.75), &e);
        assert!((d - 1.0).abs() < 1e-9 && (n - DVec2::X).length() < 1e-9);
    }

    #[test]
    fn startup_times_follow_the_documented_distribution() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let xs: Vec<f64> = (0..20_000).map(|_| draw_startup_s(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(
            (mean - 2.0).abs() < 0.02 && (sd - 0.5).abs() < 0.02,
            "{mean} {sd}"
        );
        assert!(xs.iter().all(|x| (0.5..=4.0).contains(x)));
    }
}
