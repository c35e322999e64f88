//! Placing a scenario's crowds (`[[crowd]]`): members on the sidewalks of their area, each
//! with its own distance from the road's edge, direction, pace and length of walk.

use crossloop_sim::agents::sidewalk::{LOOKAHEAD_M, SidewalkWalk, draw_from_edge_m};
use crossloop_sim::agents::trigger::StartTrigger;
use crossloop_sim::agents::walker::WalkerParams;
use crossloop_sim::map::road_edge::RoadEdges;
use crossloop_sim::world::spawn::PedestrianSpec;
use glam::DVec2;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::format::crowd::CrowdEntry;

/// Draws at placing one member before the area counts as full.
const ATTEMPTS: usize = 200;
/// Least distance between two members' starts (m).
const SPACING_M: f64 = 1.0;
/// How far a start may lie from its own line's distance to the road (m): a start nearer to
/// another stretch of road (a narrow island, a corner) is drawn again.
const LINE_TOLERANCE_M: f64 = 0.3;
/// The slowest and fastest drawn pace (m/s).
const PACE_MPS: (f64, f64) = (0.5, 2.2);
/// Median of a member's critical gap at the kerb (s): the middle of the 5.5–6 s that
/// observations of pedestrians' accepted gaps give (issue 34's brief); lognormal.
const CRITICAL_GAP_MEDIAN_S: f64 = 5.75;
/// Standard deviation of its logarithm (assumed, not fitted: the logs hold no crossing).
const CRITICAL_GAP_LOG_SD: f64 = 0.25;

/// The members of crowd `entry` around `center`, drawn from `rng`, as (spawn time, spec); an
/// error message when the area's sidewalks have no room for them all.
pub fn members(
    entry: &CrowdEntry,
    center: DVec2,
    edges: &RoadEdges,
    rng: &mut impl Rng,
) -> Result<Vec<(f64, PedestrianSpec)>, String> {
    let params = WalkerParams::default();
    let pace =
        Normal::new(params.speed_mean_mps, params.speed_sd_mps).map_err(|e| e.to_string())?;
    let standing = rand_distr::Exp::new(1.0 / params.stand_mean_s).map_err(|e| e.to_string())?;
    let critical_gap = rand_distr::LogNormal::new(CRITICAL_GAP_MEDIAN_S.ln(), CRITICAL_GAP_LOG_SD)
        .map_err(|e| e.to_string())?;
    let mut starts: Vec<DVec2> = Vec::with_capacity(entry.count);
    let mut out = Vec::with_capacity(entry.count);
    for k in 0..entry.count {
        let placed = (0..ATTEMPTS).find_map(|_| {
            let r = entry.radius_m * rng.random::<f64>().sqrt();
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            let offset = draw_from_edge_m(rng);
            let (p, normal) =
                SidewalkWalk::start_near(center + DVec2::from_angle(a) * r, offset, edges)?;
            let on_line = edges
                .signed_distance(p)
                .is_some_and(|d| (d + offset).abs() < LINE_TOLERANCE_M);
            let clear = starts.iter().all(|q| q.distance(p) >= SPACING_M);
            (on_line && clear).then_some((p, normal, offset))
        });
        let Some((p, normal, offset)) = placed else {
            return Err(format!(
                "room on the sidewalks within {} m of the centre for only {k} of {} members",
                entry.radius_m, entry.count
            ));
        };
        starts.push(p);
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let speed_mps = entry.speed_kmh.map_or_else(
            || pace.sample(rng).clamp(PACE_MPS.0, PACE_MPS.1),
            |v| v / 3.6,
        );
        let [lo, hi] = entry.walk_m;
        let walk_m = rng.random_range(lo..=hi);
        let trigger = rng
            .random_bool(entry.standing_share)
            .then(|| StartTrigger::AtTime {
                at_s: entry.spawn_s + standing.sample(rng),
            });
        let walk = SidewalkWalk::new(offset, side, walk_m).crossing_at_crosswalks(
            entry.cross_share,
            critical_gap.sample(rng),
            rng.random(),
        );
        let ahead = p + walk.tangent(normal) * LOOKAHEAD_M;
        out.push((
            entry.spawn_s,
            PedestrianSpec {
                trigger,
                sidewalk: Some(walk),
                ..PedestrianSpec::walking(vec![p, ahead], speed_mps)
            },
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::Position;
    use crossloop_sim::map::builtin;
    use rand::SeedableRng;

    fn crowd(count: usize, radius_m: f64) -> CrowdEntry {
        CrowdEntry {
            count,
            center: Position::Point([100.0, 0.0]),
            radius_m,
            speed_kmh: None,
            walk_m: [30.0, 300.0],
            standing_share: 0.5,
            spawn_s: 1.0,
            cross_share: 0.0,
        }
    }

    #[test]
    fn members_start_on_their_sidewalk_lines_apart_and_seeded() {
        let map = builtin::load("builtin:straight_crosswalk").expect("map");
        let edges = RoadEdges::of(&map);
        let draw = |seed| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            members(&crowd(30, 40.0), DVec2::new(100.0, 0.0), &edges, &mut rng).expect("room")
        };
        let m = draw(7);
        assert_eq!(m.len(), 30);
        for (spawn, s) in &m {
            let p = s.waypoints[0];
            let d = -edges.signed_distance(p).expect("road");
            assert!(
                (0.5 - 0.31..=6.0 + 0.31).contains(&d),
                "{p}: {d} m off the road"
            );
            assert!(p.distance(DVec2::new(100.0, 0.0)) < 40.0 + 6.5, "{p}");
            assert_eq!(*spawn, 1.0);
            let walk = s.sidewalk.expect("a sidewalk walk");
            assert!((30.0..=300.0).contains(&walk.remaining_m));
            assert!((0.5..=2.2).contains(&s.speed_mps));
        }
        for (i, a) in m.iter().enumerate() {
            for b in &m[i + 1..] {
                assert!(a.1.waypoints[0].distance(b.1.waypoints[0]) >= SPACING_M);
            }
        }
        let standing = m.iter().filter(|(_, s)| s.trigger.is_some()).count();
        assert!(
            (5..=25).contains(&standing),
            "{standing} of 30 standing at a share of 0.5"
        );

        let again = draw(7);
        assert!(
            m.iter()
                .zip(&again)
                .all(|(a, b)| a.1.waypoints == b.1.waypoints && a.1.speed_mps == b.1.speed_mps)
        );
        assert!(draw(8)[0].1.waypoints != m[0].1.waypoints);
    }

    #[test]
    fn standing_members_stand_for_the_fitted_standing_time() {
        let map = builtin::load("builtin:straight_crosswalk").expect("map");
        let edges = RoadEdges::of(&map);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let entry = CrowdEntry {
            standing_share: 1.0,
            ..crowd(150, 90.0)
        };
        let m = members(&entry, DVec2::new(100.0, 0.0), &edges, &mut rng).expect("room");
        let stood: Vec<f64> = m
            .iter()
            .map(|(spawn, s)| match s.trigger {
                Some(StartTrigger::AtTime { at_s }) => at_s - spawn,
                _ => f64::NAN,
            })
            .collect();
        // Exponential with the fitted mean (120 s): the mean of 150 draws within ±25 %, and
        // longer than a 60 s run for ≈ 61 % of them (not all starting within the run).
        let mean = stood.iter().sum::<f64>() / stood.len() as f64;
        let fitted = WalkerParams::default().stand_mean_s;
        assert!((mean / fitted - 1.0).abs() < 0.25, "{mean}");
        let beyond = stood.iter().filter(|t| **t > 60.0).count();
        assert!((70..=110).contains(&beyond), "{beyond} of 150");
    }

    #[test]
    fn a_crowd_too_big_for_its_area_is_refused_with_how_many_fit() {
        let map = builtin::load("builtin:straight_crosswalk").expect("map");
        let edges = RoadEdges::of(&map);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let e = members(&crowd(200, 2.0), DVec2::new(100.0, 0.0), &edges, &mut rng)
            .expect_err("too many");
        assert!(e.contains("of 200 members"), "{e}");
    }
}
