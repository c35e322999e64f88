"""A peer that goes wrong on purpose at tick FROM (argv[2]): crash, hang, garbage, short, endless
(a line that never ends), far (finite points beyond the coordinate limit)."""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python"))

import cvm  # noqa: E402
from crossloop_predictor import serve  # noqa: E402

MODE, FROM = sys.argv[1], int(sys.argv[2])


def predict(hello, tick, tracks, pedestrians):
    if tick >= FROM:
        if MODE == "crash":
            sys.stderr.write("faulty peer: crashing on purpose\n")
            sys.stderr.flush()
            os._exit(3)
        if MODE == "hang":
            time.sleep(3600)
        if MODE == "garbage":
            sys.stdout.write("this is not json\n")
            sys.stdout.flush()
            time.sleep(3600)
        if MODE == "endless":
            chunk = "x" * 65536
            while True:
                sys.stdout.write(chunk)
        if MODE == "far":
            return [[[1e300, 0.0]] * 60 for _ in pedestrians]
        if MODE == "short":
            return [[[0.0, 0.0]] * 5 for _ in pedestrians]
    return cvm.predict(hello, tick, tracks, pedestrians)


serve(predict, "faulty-" + MODE, binary=False)
