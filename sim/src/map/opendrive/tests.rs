//! A two-road network joined by a junction, written out by hand.

use std::path::Path;

use glam::DVec2;

use super::*;

/// Road `a` (x 0…100), junction road `c` (x 100…110), road `b` (x 110…210) with a crosswalk;
/// each with a driving lane either side (3.5 m) and a sidewalk on the right of `a`.
fn network(rule: &str) -> String {
    format!(
        r#"<?xml version="1.0"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="8"/>
  <road id="a" junction="-1" length="100" rule="{rule}">
    <link><successor elementType="junction" elementId="j"/></link>
    <planView><geometry s="0" x="0" y="0" hdg="0" length="100"><line/></geometry></planView>
    <lanes><laneSection s="0">
      <left><lane id="1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <center><lane id="0" type="none"/></center>
      <right>
        <lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
        <lane id="-2" type="sidewalk"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane>
      </right>
    </laneSection></lanes>
  </road>
  <road id="c" junction="j" length="10" rule="{rule}">
    <link><predecessor elementType="road" elementId="a" contactPoint="end"/>
          <successor elementType="road" elementId="b" contactPoint="start"/></link>
    <planView><geometry s="0" x="100" y="0" hdg="0" length="10"><line/></geometry></planView>
    <lanes><laneSection s="0">
      <left><lane id="1" type="driving"><link><predecessor id="1"/><successor id="1"/></link>
        <width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <right><lane id="-1" type="driving"><link><predecessor id="-1"/><successor id="-1"/></link>
        <width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></right>
    </laneSection></lanes>
  </road>
  <road id="b" junction="-1" length="100" rule="{rule}">
    <link><predecessor elementType="junction" elementId="j"/></link>
    <planView><geometry s="0" x="110" y="0" hdg="0" length="100"><line/></geometry></planView>
    <lanes><laneSection s="0">
      <left><lane id="1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <right><lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></right>
    </laneSection></lanes>
    <objects>
      <object id="cw" type="crosswalk" s="20" t="0"><outline>
        <cornerRoad s="18" dt="-4"/><cornerRoad s="18" dt="4"/><cornerRoad s="22" dt="4"/><cornerRoad s="22" dt="-4"/>
      </outline></object>
      <object id="lamp" type="streetLamp" s="5" t="-6"/>
    </objects>
  </road>
  <junction id="j">
    <connection id="0" incomingRoad="a" connectingRoad="c" contactPoint="start"><laneLink from="-1" to="-1"/></connection>
    <connection id="1" incomingRoad="b" connectingRoad="c" contactPoint="end"><laneLink from="1" to="1"/></connection>
  </junction>
</OpenDRIVE>"#
    )
}

fn parsed(rule: &str) -> OpenDrive {
    OpenDrive::parse(&network(rule), Path::new("t.xodr")).expect("parses")
}

fn lane_near(map: &RoadMap, p: DVec2) -> i64 {
    map.nearest_lane(p, None).expect("a lane").0.id
}

#[test]
fn lanes_run_their_way_and_connect_through_the_junction() {
    let map = parsed("RHT").to_road_map();
    // a and b: 2 lanes × 2 pieces of 50 m; c: 2 lanes × 1 piece.
    assert_eq!(map.lanes.len(), 10);
    assert_eq!(map.lanes.iter().filter(|l| l.is_intersection).count(), 2);
    // Every successor starts where its predecessor ends.
    for l in &map.lanes {
        for s in &l.successors {
            let next = map.lane(*s).expect("successor");
            let gap = l
                .centerline
                .last()
                .expect("end")
                .distance(next.centerline[0]);
            assert!(gap < 1e-9, "{} → {}: {gap}", l.id, s);
        }
    }
    let east = lane_near(&map, DVec2::new(10.0, -1.75));
    let east_end = lane_near(&map, DVec2::new(200.0, -1.75));
    let route = map.lane_route(east, east_end).expect("a route east");
    assert_eq!(route.len(), 5, "{route:?}");
    let west = lane_near(&map, DVec2::new(200.0, 1.75));
    let west_end = lane_near(&map, DVec2::new(10.0, 1.75));
    assert!(map.lane_route(west, west_end).is_some());
    assert!(
        map.lane_route(east, west_end).is_none(),
        "no U-turn in the file"
    );
    // Right-hand traffic: the right lane runs along s, its left boundary is the centre line.
    let l = map.lane(east).expect("lane");
    assert!(l.centerline[1].x > l.centerline[0].x);
    assert!(l.left_boundary.iter().all(|p| p.y.abs() < 1e-9));
    assert!(l.right_boundary.iter().all(|p| (p.y + 3.5).abs() < 1e-9));
    let w = map.lane(west).expect("lane");
    assert!(w.centerline[1].x < w.centerline[0].x);
    assert!((w.width() - 3.5).abs() < 1e-9);
}

#[test]
fn drivable_areas_hold_the_carriageway_not_the_sidewalk() {
    let map = parsed("RHT").to_road_map();
    assert!(map.on_road(DVec2::new(50.0, 3.0)));
    assert!(map.on_road(DVec2::new(50.0, -3.0)));
    assert!(map.on_road(DVec2::new(105.0, 0.5)));
    assert!(
        !map.on_road(DVec2::new(50.0, -4.5)),
        "the sidewalk is off the road"
    );
    assert!(!map.on_road(DVec2::new(50.0, 3.6)));
}

#[test]
fn crosswalk_objects_become_crossings_and_other_objects_are_counted() {
    let d = parsed("RHT");
    let b = d.road("b").expect("b");
    assert_eq!((b.crosswalks.len(), b.other_objects), (1, 1));
    let map = d.to_road_map();
    assert_eq!(map.crosswalks.len(), 1);
    let [from, to] = map.crosswalks[0].centerline();
    // The crossing runs across the road (its long sides), 8 m, centred at x = 130.
    assert!((from.distance(to) - 8.0).abs() < 1e-9, "{from} {to}");
    assert!(((from.x + to.x) / 2.0 - 130.0).abs() < 1e-9);
    assert!(map.crosswalks[0].contains(DVec2::new(130.0, 3.0)));
}

#[test]
fn road_and_lane_positions() {
    let d = parsed("RHT");
    let (p, h) = d.lane_pose("a", -1, 30.0, 0.0).expect("lane pose");
    assert!(p.distance(DVec2::new(30.0, -1.75)) < 1e-12 && h.abs() < 1e-12);
    let (p, h) = d.lane_pose("a", 1, 30.0, 0.5).expect("lane pose");
    assert!(p.distance(DVec2::new(30.0, 2.25)) < 1e-12);
    assert!(
        (h - std::f64::consts::PI).abs() < 1e-12,
        "a left lane runs against s"
    );
    let (p, _) = d.road_pose("b", 10.0, -4.0).expect("road pose");
    assert!(p.distance(DVec2::new(120.0, -4.0)) < 1e-12);
    assert!(
        d.lane_pose("a", -3, 1.0, 0.0)
            .expect_err("no lane")
            .contains("no lane -3")
    );
    assert!(
        d.lane_pose("z", -1, 1.0, 0.0)
            .expect_err("no road")
            .contains("no road `z`")
    );
    assert!(
        d.road_pose("a", 100.5, 0.0)
            .expect_err("off")
            .contains("off road `a`")
    );
}

#[test]
fn left_hand_traffic_runs_the_left_lanes_along_s() {
    let map = parsed("LHT").to_road_map();
    let l = map
        .lane(lane_near(&map, DVec2::new(10.0, 1.75)))
        .expect("lane");
    assert!(l.centerline[1].x > l.centerline[0].x);
    // Its left boundary is the road's outer edge (t = 3.5).
    assert!(l.left_boundary.iter().all(|p| (p.y - 3.5).abs() < 1e-9));
    let east = lane_near(&map, DVec2::new(10.0, 1.75));
    let east_end = lane_near(&map, DVec2::new(200.0, 1.75));
    assert!(
        map.lane_route(east, east_end).is_none(),
        "the junction links only the RHT lanes"
    );
}

#[test]
fn what_the_reader_refuses_names_file_line_and_element() {
    let bad = |from: &str, to: &str| {
        let text = network("RHT").replacen(from, to, 1);
        assert_ne!(text, network("RHT"), "{from}");
        OpenDrive::parse(&text, Path::new("t.xodr"))
            .expect_err("must fail")
            .to_string()
    };
    let e = bad(
        "<line/></geometry></planView>",
        "<poly3 a=\"0\" b=\"0\" c=\"0\" d=\"0\"/></geometry></planView>",
    );
    assert!(
        e.starts_with("t.xodr:6:") && e.contains("<poly3>") && e.contains("not supported"),
        "{e}"
    );
    let e = bad(
        "<width sOffset=\"0\" a=\"2\"",
        "<border sOffset=\"0\" a=\"2\" b=\"0\" c=\"0\" d=\"0\"/><width sOffset=\"0\" a=\"2\"",
    );
    assert!(e.contains("<border> lane records: not supported"), "{e}");
    let e = bad(
        "elementId=\"b\" contactPoint",
        "elementId=\"q\" contactPoint",
    );
    assert!(e.contains("road `c` links to road `q`"), "{e}");
    let e = bad("lane id=\"-2\"", "lane id=\"-3\"");
    assert!(e.contains("without gaps; found -3"), "{e}");
    let e = bad("hdg=\"0\" length=\"100\"", "hdg=\"NaN\" length=\"100\"");
    assert!(e.contains("`hdg` = NaN is not finite"), "{e}");
    let e = bad("length=\"100\" rule", "length=\"2e5\" rule");
    assert!(e.contains("length 200000 m"), "{e}");
    let e = bad("<OpenDRIVE>", "<OpenSCENARIO>").replace("</OpenDRIVE>", "");
    assert!(e.contains("t.xodr:"), "{e}");
    let not = OpenDrive::parse("<OpenSCENARIO/>", Path::new("t.xodr")).expect_err("root");
    assert!(not.to_string().contains("not an OpenDRIVE file"), "{not}");
}
