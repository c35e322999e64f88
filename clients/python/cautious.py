"""A cautious planner over the protocol: cruise toward the target speed, and brake to stop 2 m
short of the nearest point where a pedestrian is, or is predicted within 3 s to be, in front of
the ego within its width plus 1 m each side; stop before the route's end. The same arithmetic as
the Rust `Cautious` of examples/shared/cautious.rs, so both give the same runs:

    cargo run --release --example custom_planner -- compare builtin:crossing_demo \
        --planner cautious --predictors cvm
    cargo run --release --example custom_planner -- compare builtin:crossing_demo \
        --planner "exec:python3 clients/python/cautious.py" --predictors cvm

With ``--json`` histories and predictions come as JSON numbers instead of base64 f64 (same
values).
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from crossloop_planner import serve  # noqa: E402

LOOKAHEAD_STEPS = 30
RANGE_M = 40.0
SIDE_MARGIN_M = 1.0
STOP_GAP_M = 2.0


def stop_accel(v, distance):
    """The deceleration that stops from speed v within distance (never nearer than 0.5 m)."""
    return -(v * v) / (2.0 * max(distance, 0.5))


def plan(hello, tick, ego, route, agents):
    v = ego["speed_mps"]
    accel = min(1.5, (ego["target_speed_mps"] - v) / 2.0)
    ex, ey = ego["position"]
    hx, hy = math.cos(ego["heading_rad"]), math.sin(ego["heading_rad"])
    half_width = 0.5 * ego["width_m"] + SIDE_MARGIN_M
    nose = 0.5 * ego["length_m"]
    nearest = None
    for a in agents:
        if a["kind"] != "pedestrian":
            continue
        points = [a["position"]] + (a["prediction"] or [])[:LOOKAHEAD_STEPS]
        for x, y in points:
            dx, dy = x - ex, y - ey
            along = dx * hx + dy * hy
            lateral = -dx * hy + dy * hx
            if 0.0 < along <= RANGE_M and abs(lateral) <= half_width:
                gap = along - nose - STOP_GAP_M
                nearest = gap if nearest is None else min(nearest, gap)
    if nearest is not None:
        accel = min(accel, stop_accel(v, nearest))
    remaining = ego["route_length_m"] - ego["progress_m"]
    if remaining < RANGE_M:
        accel = min(accel, stop_accel(v, remaining - nose - STOP_GAP_M))
    return {"accel_mps2": max(-ego["max_decel_mps2"], min(ego["max_accel_mps2"], accel))}


if __name__ == "__main__":
    serve(plan, "python-cautious", binary="--json" not in sys.argv[1:])
