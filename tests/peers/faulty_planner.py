"""A planner peer that goes wrong on purpose at tick FROM (argv[2]): crash, hang, garbage, nan,
short (a 5-step speed profile)."""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python"))

import cautious  # noqa: E402
from crossloop_planner import serve  # noqa: E402

MODE, FROM = sys.argv[1], int(sys.argv[2])


def plan(hello, tick, ego, route, agents):
    if tick >= FROM:
        if MODE == "crash":
            sys.stderr.write("faulty planner: crashing on purpose\n")
            sys.stderr.flush()
            os._exit(3)
        if MODE == "hang":
            time.sleep(3600)
        if MODE == "garbage":
            sys.stdout.write("{\"type\": \"command\", \"tick\": \n")
            sys.stdout.flush()
            time.sleep(3600)
        if MODE == "nan":
            return {"accel_mps2": float("nan")}
        if MODE == "short":
            return {"accel_mps2": 0.0, "speeds_mps": [1.0] * 5}
    return cautious.plan(hello, tick, ego, route, agents)


serve(plan, "faulty-" + MODE)
