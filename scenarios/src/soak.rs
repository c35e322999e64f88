//! Soak variants: randomly drawn scenarios (map, ego route and speed, pedestrians with speeds,
//! spawn times, kerb waits, hesitations and jitter, vehicles attentive or not, tick length) written in the
//! scenario format, so every variant passes through the same validation as a user's file.

use glam::DVec2;
use rand::Rng;
use rand::seq::IndexedRandom;

use crate::format::ScenarioError;

/// A map variants are drawn on: its source and the places worth driving and crossing.
#[derive(Clone, Debug)]
pub struct SoakMap {
    /// `builtin:NAME` or a path to an AV2 map JSON.
    pub source: String,
    /// Start and end of every vehicle lane (world, m), and the indices of its successors.
    lanes: Vec<(DVec2, DVec2, Vec<usize>)>,
    /// The two kerb ends of every crossing (world, m).
    crossings: Vec<[DVec2; 2]>,
}

impl SoakMap {
    /// Loads `source` (`builtin:NAME` or an AV2 map path) and collects its lanes and crossings.
    pub fn load(source: &str) -> Result<Self, ScenarioError> {
        let map = crate::runner::load_map_at(
            source,
            std::path::Path::new(""),
            std::path::Path::new(source),
        )?;
        let index: std::collections::BTreeMap<i64, usize> = map
            .lanes
            .iter()
            .enumerate()
            .map(|(i, l)| (l.id, i))
            .collect();
        let lanes = map
            .lanes
            .iter()
            .map(|l| {
                let next = l
                    .successors
                    .iter()
                    .filter_map(|id| index.get(id).copied())
                    .collect();
                // A metre inside each end, so the point snaps to this lane, not its neighbours.
                let path = l.path();
                let inset = (0.5 * path.length()).min(1.0);
                (
                    path.sample(inset).0,
                    path.sample(path.length() - inset).0,
                    next,
                )
            })
            .collect();
        let crossings = map.crosswalks.iter().map(|c| c.centerline()).collect();
        Ok(Self {
            source: source.into(),
            lanes,
            crossings,
        })
    }
}

/// One drawn variant: scenario text and the index of the predictor to put in the loop.
#[derive(Clone, Debug)]
pub struct Variant {
    /// Scenario TOML.
    pub toml: String,
    /// Index into the caller's predictor list.
    pub predictor: usize,
}

/// A route on the lane graph: a random lane, then up to six random successors; its start and end.
fn lane_walk(map: &SoakMap, rng: &mut impl Rng) -> Option<(DVec2, DVec2)> {
    let mut i = rng.random_range(0..map.lanes.len().max(1));
    let start = map.lanes.get(i)?.0;
    for _ in 0..rng.random_range(0..7) {
        match map.lanes[i].2.choose(rng) {
            Some(&n) => i = n,
            None => break,
        }
    }
    Some((start, map.lanes[i].1))
}

fn pt(p: DVec2) -> String {
    format!("[{:.3}, {:.3}]", p.x, p.y)
}

/// Draws variant `index` of a soak from `rng` (`None` without maps); `predictors` is the number
/// of predictors to pick from (index 0 must tolerate any tick length; the others run at 10 Hz).
pub fn draw(
    maps: &[SoakMap],
    predictors: usize,
    rng: &mut impl Rng,
    index: u64,
) -> Option<Variant> {
    let map = maps.choose(rng)?;
    let predictor = rng.random_range(0..predictors.max(1));
    let dt = if predictor == 0 {
        [0.05, 0.1, 0.2, 0.5][rng.random_range(0..4)]
    } else {
        0.1
    };
    let mut s = format!(
        "name = \"soak_{index}\"\nmap = {:?}\nduration_s = {:.1}\nseed = {}\ndt_s = {dt}\n",
        map.source,
        rng.random_range(3.0..8.0),
        rng.random::<u32>()
    );
    if let Some((a, b)) = lane_walk(map, rng) {
        s += &format!(
            "\n[ego]\nstart = {}\ngoal = {}\nspeed_kmh = {:.1}\n",
            pt(a),
            pt(b),
            rng.random_range(5.0..70.0)
        );
    }
    for _ in 0..rng.random_range(0..5) {
        let Some(c) = map.crossings.choose(rng) else {
            break;
        };
        let (from, to) = if rng.random() {
            (c[0], c[1])
        } else {
            (c[1], c[0])
        };
        let dir = (to - from).normalize_or(DVec2::X);
        let start =
            from - dir * rng.random_range(0.5..3.0) + dir.perp() * rng.random_range(-1.5..1.5);
        let end = to + dir * rng.random_range(0.5..3.0);
        s += &format!(
            "\n[[pedestrian]]\nwaypoints = [{}, {}, {}]\nspeed_kmh = {:.1}\nspawn_s = {:.1}\nspeed_jitter_kmh = {:.1}\nspawn_jitter_s = {:.1}\n",
            pt(start),
            pt(from),
            pt(end),
            rng.random_range(1.0..16.0),
            rng.random_range(0.0..3.0),
            rng.random_range(0.0..1.5),
            rng.random_range(0.0..1.0),
        );
        if rng.random_bool(0.3) {
            s += &format!(
                "kerb_wait = {{ at_waypoint = 1, min_gap_s = {:.1} }}\n",
                rng.random_range(1.0..6.0)
            );
        }
        if rng.random_bool(0.2) {
            s += &format!(
                "hesitate = {{ at_waypoint = 1, wait_s = {:.1}, then = \"{}\" }}\n",
                rng.random_range(0.0..4.0),
                if rng.random_bool(0.5) {
                    "return"
                } else {
                    "continue"
                }
            );
        }
    }
    for _ in 0..rng.random_range(0..3) {
        if let Some((a, b)) = lane_walk(map, rng) {
            s += &format!(
                "\n[[vehicle]]\nstart = {}\ngoal = {}\nspeed_kmh = {:.1}\nspawn_s = {:.1}\nattentive = {}\n",
                pt(a),
                pt(b),
                rng.random_range(10.0..60.0),
                rng.random_range(0.0..4.0),
                rng.random_bool(0.7)
            );
        }
    }
    Some(Variant { toml: s, predictor })
}

/// Whether a run error is one a drawn variant may legitimately meet (the draw asked for
/// something the map cannot give), rather than a failure of the simulator.
pub fn is_refusal(message: &str) -> bool {
    message.contains("no lane route") || message.contains("overlapping")
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn drawn_variants_are_valid_scenarios_and_repeat_with_the_seed() {
        let maps: Vec<SoakMap> = crossloop_sim::map::builtin::NAMES
            .iter()
            .map(|n| SoakMap::load(&format!("builtin:{n}")).expect("map"))
            .collect();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for i in 0..200 {
            let v = draw(&maps, 4, &mut a, i).expect("maps to draw on");
            assert_eq!(v.toml, draw(&maps, 4, &mut b, i).expect("maps").toml);
            crate::format::Scenario::parse(&v.toml, std::path::Path::new("soak.toml"))
                .unwrap_or_else(|e| panic!("{e}\n{}", v.toml));
        }
    }
}
