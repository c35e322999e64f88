"""Reference client of the crossloop predictor protocol (crossloop-predictor/1).

crossloop starts the peer once per run (``--predictor "exec:python3 my_predictor.py"``) and
talks to it over stdin/stdout, one JSON object per line (docs/protocol.md):

    crossloop -> {"type": "hello", "protocol": "crossloop-predictor/1", "dt_s": 0.1,
                  "steps": 60, "history": 10, "map": "<path or builtin:NAME>"}
    peer      -> {"type": "hello", "protocol": "crossloop-predictor/1", "name": "..."}
    crossloop -> {"type": "predict", "tick": 12, "pedestrians": [3, 5],
                  "tracks": [{"id": 3, "kind": "pedestrian", "history": [[x, y], ...]}, ...]}
    peer      -> {"type": "prediction", "tick": 12, "trajectories": [[[x, y] * 60], ...]}
                 (or "trajectories_b64": base64 of little-endian f64, pedestrian, step, x then y:
                 the same numbers, ten times cheaper to write from Python)
    ...
    crossloop -> {"type": "bye"}

Standard library only. Write nothing else on stdout (use stderr for logs).
"""

import base64
import json
import struct
import sys

PROTOCOL = "crossloop-predictor/1"


def encode(trajectories, binary):
    """The trajectories field of an answer: JSON numbers, or base64 of little-endian f64."""
    if not binary:
        return {"trajectories": [[[float(x), float(y)] for x, y in t] for t in trajectories]}
    flat = [v for t in trajectories for p in t for v in p]
    packed = struct.pack("<%dd" % len(flat), *flat)
    return {"trajectories_b64": base64.b64encode(packed).decode("ascii")}


def serve(predict, name, binary=True):
    """Answers crossloop until it says bye (trajectories sent in binary unless ``binary`` is
    false).

    ``predict(hello, tick, tracks, pedestrians)`` returns one trajectory per id in
    ``pedestrians``, in order, each ``hello["steps"]`` points ``[x, y]`` (world frame, m), the
    first ``hello["dt_s"]`` after the newest observation. ``tracks`` maps every observed agent's
    id to ``{"kind": ..., "history": [[x, y], ...]}`` (oldest first, at most ``hello["history"]``).
    An exception is reported to crossloop as an error of the run.
    """
    hello = None
    for line in sys.stdin:
        message = json.loads(line)
        kind = message.get("type")
        if kind == "hello":
            if message.get("protocol") != PROTOCOL:
                answer = {"type": "error", "message": "this client speaks " + PROTOCOL}
            else:
                hello = message
                answer = {"type": "hello", "protocol": PROTOCOL, "name": name}
        elif kind == "predict":
            tracks = {t["id"]: t for t in message["tracks"]}
            try:
                trajectories = predict(hello, message["tick"], tracks, message["pedestrians"])
                answer = {"type": "prediction", "tick": message["tick"]}
                answer.update(encode(trajectories, binary))
            except Exception as e:  # the run stops with this message
                answer = {"type": "error", "message": "%s: %s" % (type(e).__name__, e)}
        elif kind == "bye":
            return
        else:
            answer = {"type": "error", "message": "unknown message type %r" % kind}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()
