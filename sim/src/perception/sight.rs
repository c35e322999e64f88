//! Line of sight: detection range, field of view, and occlusion of an agent's outline by
//! vehicles, obstacles and static occluder polygons (parry2d ray casts over a BVH).
//!
//! Rule: an agent is visible when its centre is within range and field of view of the sensor
//! and at least `min_points` of its 8 outline points (4 corners, 4 edge midpoints) can be seen
//! along an unobstructed straight line from the sensor.

use glam::DVec2;
use parry2d::math::{Pose, Vector};
use parry2d::partitioning::{Bvh, BvhBuildStrategy, BvhNode};
use parry2d::query::{Ray, RayCast};
use parry2d::shape::{Cuboid, Polyline, Shape};

use crate::components::{AgentId, Footprint};
use crate::geometry::wrap_angle;

/// Where the sensor is and where it looks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    /// Sensor position (world, m).
    pub origin: DVec2,
    /// Direction the field of view is centred on (rad).
    pub heading_rad: f64,
}

/// The 8 outline points of a footprint at a pose: corners and edge midpoints, counter-clockwise
/// from the front-left corner.
pub fn outline(center: DVec2, heading_rad: f64, fp: &Footprint) -> [DVec2; 8] {
    let f = DVec2::from_angle(heading_rad) * 0.5 * fp.length_m;
    let l = DVec2::from_angle(heading_rad).perp() * 0.5 * fp.width_m;
    [
        center + f + l,
        center + l,
        center - f + l,
        center - f,
        center - f - l,
        center - l,
        center + f - l,
        center + f,
    ]
}

/// Whether `p` is within `range_m` of the sensor and inside its field of view `fov_rad`.
pub fn in_view(sensor: &Sensor, p: DVec2, range_m: f64, fov_rad: f64) -> bool {
    let d = p - sensor.origin;
    if d.length_squared() > range_m * range_m {
        return false;
    }
    fov_rad >= std::f64::consts::TAU
        || d.length_squared() == 0.0
        || wrap_angle(d.y.atan2(d.x) - sensor.heading_rad).abs() <= 0.5 * fov_rad
}

enum Occluder {
    Box(Cuboid, Pose),
    Outline(Polyline),
}

/// Everything that blocks the sensor's line of sight this tick, in a frame centred on the
/// sensor (so f32 keeps millimetres on city-scale maps).
pub struct Occluders {
    origin: DVec2,
    shapes: Vec<(Option<AgentId>, Occluder)>,
    bvh: Bvh,
}

fn local(origin: DVec2, p: DVec2) -> Vector {
    let d = p - origin;
    Vector::new(d.x as f32, d.y as f32)
}

impl Occluders {
    /// Occluders seen from `origin`: agent boxes `(id, centre, heading, footprint)` and static
    /// polygons (world vertices, closed implicitly).
    pub fn new(
        origin: DVec2,
        boxes: impl Iterator<Item = (AgentId, DVec2, f64, Footprint)>,
        polygons: &[Vec<DVec2>],
    ) -> Self {
        let mut shapes: Vec<(Option<AgentId>, Occluder)> = boxes
            .map(|(id, c, h, fp)| {
                let cuboid = Cuboid::new(Vector::new(
                    0.5 * fp.length_m as f32,
                    0.5 * fp.width_m as f32,
                ));
                (
                    Some(id),
                    Occluder::Box(cuboid, Pose::new(local(origin, c), h as f32)),
                )
            })
            .collect();
        for poly in polygons.iter().filter(|p| p.len() >= 2) {
            let vertices: Vec<Vector> = poly.iter().map(|p| local(origin, *p)).collect();
            let n = vertices.len() as u32;
            let indices = (0..n).map(|i| [i, (i + 1) % n]).collect();
            shapes.push((
                None,
                Occluder::Outline(Polyline::new(vertices, Some(indices))),
            ));
        }
        let aabbs = shapes.iter().map(|(_, s)| match s {
            Occluder::Box(c, pose) => c.compute_aabb(pose),
            Occluder::Outline(p) => p.local_aabb(),
        });
        let bvh = Bvh::from_iter(BvhBuildStrategy::Binned, aabbs.enumerate());
        Self {
            origin,
            shapes,
            bvh,
        }
    }

    /// Number of occluders.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Whether the straight line from the sensor to `p` (world) is clear of every occluder but
    /// the agent `skip` itself.
    pub fn clear(&self, p: DVec2, skip: AgentId) -> bool {
        if self.shapes.is_empty() {
            return true;
        }
        let ray = Ray::new(Vector::ZERO, local(self.origin, p));
        // Hits at the very end are the point touching an occluder's edge, not a blocked view.
        let max_toi = 1.0 - 1e-4;
        // Any hit blocks: visit the leaves whose box the ray crosses, stop at the first hit.
        !self
            .bvh
            .leaves(|node: &BvhNode| node.cast_ray(&ray, max_toi) < f32::MAX)
            .any(|leaf| {
                let (id, shape) = &self.shapes[leaf as usize];
                *id != Some(skip)
                    && match shape {
                        Occluder::Box(c, pose) => c.intersects_ray(pose, &ray, max_toi),
                        Occluder::Outline(poly) => {
                            poly.cast_local_ray(&ray, max_toi, true).is_some()
                        }
                    }
            })
    }

    /// Number of the outline points of `id` (footprint `fp` at `center`, `heading_rad`) in
    /// clear sight, stopping once `enough` are.
    pub fn points_in_sight(
        &self,
        id: AgentId,
        center: DVec2,
        heading_rad: f64,
        fp: &Footprint,
        enough: usize,
    ) -> usize {
        let mut seen = 0;
        for (i, p) in outline(center, heading_rad, fp).into_iter().enumerate() {
            if self.clear(p, id) {
                seen += 1;
            }
            // Enough seen, or too few points left to get there.
            if seen >= enough || seen + (8 - 1 - i) < enough {
                break;
            }
        }
        seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PED: Footprint = Footprint::PEDESTRIAN;

    #[test]
    fn range_and_field_of_view() {
        let s = Sensor {
            origin: DVec2::ZERO,
            heading_rad: 0.0,
        };
        assert!(in_view(&s, DVec2::new(50.0, 0.0), 60.0, 1.0));
        assert!(!in_view(&s, DVec2::new(70.0, 0.0), 60.0, 1.0));
        // 0.6 rad off the heading: outside a 1 rad field of view, inside 1.4 rad.
        let p = DVec2::from_angle(0.6) * 10.0;
        assert!(!in_view(&s, p, 60.0, 1.0));
        assert!(in_view(&s, p, 60.0, 1.4));
        assert!(in_view(&s, -p, 60.0, std::f64::consts::TAU));
    }

    #[test]
    fn a_parked_car_hides_what_is_behind_it_and_not_beside_it() {
        let car = Footprint::CAR;
        let occ = Occluders::new(
            DVec2::ZERO,
            std::iter::once((AgentId(1), DVec2::new(10.0, 0.0), 0.0, car)),
            &[],
        );
        assert_eq!(occ.len(), 1);
        let behind = DVec2::new(20.0, 0.0);
        assert!(!occ.clear(behind, AgentId(2)));
        assert_eq!(occ.points_in_sight(AgentId(2), behind, 0.0, &PED, 8), 0);
        // The car itself is not its own occluder.
        assert!(occ.clear(DVec2::new(10.0 - 2.3, 0.0), AgentId(1)));
        let beside = DVec2::new(20.0, 5.0);
        assert_eq!(occ.points_in_sight(AgentId(2), beside, 0.0, &PED, 8), 8);
        // Partly hidden: the car's edge at y = 0.95 seen from the origin, extended to x = 20.
        let edge = DVec2::new(20.0, 0.95 * 20.0 / 7.7);
        assert!(occ.points_in_sight(AgentId(2), edge, 0.0, &PED, 2) >= 2);
        assert!(occ.points_in_sight(AgentId(2), edge, 0.0, &PED, 8) < 8);
    }

    #[test]
    fn static_polygons_block_even_when_not_convex() {
        let wall = [
            DVec2::new(5.0, -5.0),
            DVec2::new(6.0, -5.0),
            DVec2::new(6.0, 5.0),
            DVec2::new(5.0, 5.0),
            DVec2::new(5.5, 0.0),
        ];
        let origin = DVec2::new(1000.0, -2000.0);
        let shifted: Vec<DVec2> = wall.iter().map(|p| *p + origin).collect();
        let occ = Occluders::new(origin, std::iter::empty(), &[shifted]);
        assert!(!occ.clear(origin + DVec2::new(10.0, 3.0), AgentId(0)));
        assert!(occ.clear(origin + DVec2::new(10.0, 12.5), AgentId(0)));
        assert!(occ.clear(origin + DVec2::new(4.0, 0.0), AgentId(0)));
    }
}
