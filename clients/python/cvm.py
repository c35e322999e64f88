"""Constant velocity over the protocol: the same arithmetic as crossloop's built-in `cvm`
(each step adds the last observed displacement), so both give the same runs.

    crossloop compare builtin:crossing_demo --predictors "cvm,exec:python3 clients/python/cvm.py"

With ``--json`` the trajectories go back as JSON numbers instead of base64 f64 (same values).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from crossloop_predictor import serve  # noqa: E402


def predict(hello, tick, tracks, pedestrians):
    steps = hello["steps"]
    out = []
    for pid in pedestrians:
        history = tracks[pid]["history"]
        (px, py), (lx, ly) = history[-2], history[-1]
        sx, sy = lx - px, ly - py
        out.append([[lx + sx * k, ly + sy * k] for k in range(1, steps + 1)])
    return out


if __name__ == "__main__":
    serve(predict, "python-cvm", binary="--json" not in sys.argv[1:])
