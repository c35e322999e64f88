"""Reference client of the crossloop planner protocol (crossloop-planner/1).

crossloop starts the peer once per run (``--planner "exec:python3 my_planner.py"``) and talks to
it over stdin/stdout, one JSON object per line (docs/protocol.md):

    crossloop -> {"type": "hello", "protocol": "crossloop-planner/1", "dt_s": 0.1, "steps": 60,
                  "map": "<path or builtin:NAME>"}
    peer      -> {"type": "hello", "protocol": "crossloop-planner/1", "name": "..."}
    crossloop -> {"type": "plan", "tick": 0,
                  "ego": {"id": 0, "position": [x, y], "heading_rad": h, "speed_mps": v,
                          "accel_mps2": a, "steer_rad": d, "progress_m": s,
                          "route_length_m": L, "target_speed_mps": vt, "length_m": 4.6,
                          "width_m": 1.9, "wheelbase_m": 2.8, "max_accel_mps2": 3,
                          "max_decel_mps2": 8},
                  "route": {"points": [[x, y], ...], "crossings": [[enter_m, leave_m], ...]},
                  "agents": [{"id": 3, "kind": "pedestrian", "length_m": 0.5, "width_m": 0.6,
                              "position": [x, y], "heading_rad": h, "velocity_mps": [vx, vy],
                              "history": [[x, y], ...], "prediction": [[x, y] * 60] or null},
                             ...]}
                 ("route" only in the first request and when the route changes; a peer whose
                 hello says "binary": true gets "history_b64" and "prediction_b64" instead of
                 "history" and "prediction": base64 of little-endian f64, x then y per point;
                 serve() decodes them, so plan() sees the same lists either way)
    peer      -> {"type": "command", "tick": 0, "accel_mps2": a}
                 (optional "steer_rad": without it the ego follows its route; optional
                 "speeds_mps": the planned speed at each of the next 60 steps, for the record)
    ...
    crossloop -> {"type": "bye"}

Standard library only. Write nothing else on stdout (use stderr for logs).
"""

import base64
import json
import struct
import sys

PROTOCOL = "crossloop-planner/1"


def points(text):
    """[[x, y], ...] from base64 of little-endian f64, x then y."""
    raw = base64.b64decode(text)
    values = struct.unpack("<%dd" % (len(raw) // 8), raw)
    return [list(values[i:i + 2]) for i in range(0, len(values), 2)]


def decode(agents):
    """Agents as plan() sees them: binary histories and predictions turned into lists."""
    for a in agents:
        if "history_b64" in a:
            a["history"] = points(a.pop("history_b64"))
        if "prediction_b64" in a:
            text = a.pop("prediction_b64")
            a["prediction"] = points(text) if text is not None else None
    return agents


def serve(plan, name, binary=True):
    """Answers crossloop until it says bye (asking for binary histories and predictions unless
    ``binary`` is false).

    ``plan(hello, tick, ego, route, agents)`` returns a dict with ``accel_mps2`` (m/s²) and,
    optionally, ``steer_rad`` and ``speeds_mps``. ``route`` is the latest route sent
    (``{"points": ..., "crossings": ...}``). An exception is reported to crossloop as an error
    of the run.
    """
    hello, route = None, None
    for line in sys.stdin:
        message = json.loads(line)
        kind = message.get("type")
        if kind == "hello":
            if message.get("protocol") != PROTOCOL:
                answer = {"type": "error", "message": "this client speaks " + PROTOCOL}
            else:
                hello = message
                answer = {"type": "hello", "protocol": PROTOCOL, "name": name, "binary": binary}
        elif kind == "plan":
            route = message.get("route", route)
            try:
                agents = decode(message["agents"])
                command = plan(hello, message["tick"], message["ego"], route, agents)
                answer = {"type": "command", "tick": message["tick"]}
                answer.update(command)
            except Exception as e:  # the run stops with this message
                answer = {"type": "error", "message": "%s: %s" % (type(e).__name__, e)}
        elif kind == "bye":
            return
        else:
            answer = {"type": "error", "message": "unknown message type %r" % kind}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()
