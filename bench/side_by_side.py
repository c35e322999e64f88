#!/usr/bin/env python3
"""Snapshot inference side by side on this machine: PyTorch, ONNX Runtime and crossloop.

Run it through bench/side_by_side.sh, which makes a throw-away venv with torch, onnxruntime and
numpy from pip. The network is defined here in PyTorch (the official architecture and state-dict
names), loaded from a .pth file, checked against the golden outputs when ../shared has them,
exported to ONNX and timed with one thread at each batch size, interleaved with
`crossloop bench predict` on the same weights, for several rounds; the best round of each counts.
The machine's single-core sgemm peak (1024³ products through PyTorch and NumPy) is printed with them.
"""

import os

# One thread for every library, set before they load (NumPy's BLAS reads these at import).
for var in ["OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"]:
    os.environ[var] = "1"

import argparse
import json
import platform
import subprocess
import sys
import tempfile

import numpy as np
import torch
import onnxruntime as ort

from snapshot_torch import Snapshot, inputs, masks, timed


def golden_check(model, golden, key):
    """Largest raw-output error against the official pipeline's outputs, or None."""
    if not os.path.exists(golden):
        return None
    cases = json.load(open(golden))["cases"]
    social = torch.tensor([c["social_matrix"] for c in cases], dtype=torch.float32)
    map_ = torch.tensor([c["map_matrix"] for c in cases], dtype=torch.float32)
    with torch.inference_mode():
        out = model(social, map_, *masks(social, map_)).numpy()
    want = np.array([c["outputs"][key]["raw"] for c in cases], np.float32)
    return float(np.abs(out.reshape(want.shape) - want).max())


def sgemm_peak(seconds):
    """Best single-thread GFLOP/s of 1024×1024 float32 products (PyTorch and NumPy)."""
    a = np.random.default_rng(0).standard_normal((1024, 1024)).astype(np.float32)
    ta = torch.from_numpy(a)
    flop = 2 * 1024**3
    best = {}
    best["torch"] = timed(lambda: torch.mm(ta, ta), seconds) * flop / 1e9
    best["numpy"] = timed(lambda: a @ a, seconds) * flop / 1e9
    return best


def crossloop(binary, weights, batch, threads, seconds):
    cmd = [binary, "bench", "predict", "--batch", str(batch), "--threads", str(threads),
           "--seconds", str(seconds), "--json"]
    if weights:
        cmd += ["--weights", weights]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["samples_per_s"]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", default=os.path.join(root, "..", "shared", "snapshot", "weights", "snapshot_main.pth"),
                   help="official .pth (default: ../shared's snapshot_main; random weights when absent)")
    p.add_argument("--golden", default=os.path.join(root, "..", "shared", "snapshot", "golden", "model_cases.json"))
    p.add_argument("--crossloop", default=os.path.join(root, "target", "release", "crossloop"))
    p.add_argument("--batches", default="1,64")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args()
    batches = [int(b) for b in args.batches.split(",")]

    torch.set_num_threads(1)
    model = Snapshot().eval()
    weights = args.weights if os.path.exists(args.weights) else None
    if weights:
        model.load_state_dict(torch.load(weights, map_location="cpu"))
        err = golden_check(model, args.golden, "main") if "snapshot_main" in weights else None
        print(f"weights: {weights}" + (f" (PyTorch definition vs golden outputs: max raw error {err:.2e})" if err is not None else ""))
        if err is not None and err > 1e-4:
            sys.exit("the PyTorch definition does not reproduce the golden outputs")
    else:
        print("weights: random (no .pth found); crossloop uses its embedded weights")

    tmp = tempfile.mkdtemp()
    onnx_path = os.path.join(tmp, "snapshot.onnx")
    s0, m0 = inputs(2, np.random.default_rng(1))
    ts, tm = torch.from_numpy(s0), torch.from_numpy(m0)
    torch.onnx.export(model, (ts, tm, *masks(ts, tm)), onnx_path, dynamo=False, opset_version=17,
                      input_names=["social", "map", "social_mask", "map_mask"], output_names=["out"],
                      dynamic_axes={k: {0: "n"} for k in ["social", "map", "social_mask", "map_mask", "out"]})
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(onnx_path, so, providers=["CPUExecutionProvider"])

    rng = np.random.default_rng(2)
    feeds = {}
    for b in batches:
        s, m = inputs(b, rng)
        ts, tm = torch.from_numpy(s), torch.from_numpy(m)
        sm, mm = masks(ts, tm)
        feeds[b] = (ts, tm, sm, mm, {"social": s, "map": m, "social_mask": sm.numpy(), "map_mask": mm.numpy()})
        with torch.inference_mode():
            want = model(ts, tm, sm, mm).numpy()
        got = sess.run(None, feeds[b][4])[0]
        assert np.abs(want - got).max() < 1e-4, "ONNX Runtime disagrees with PyTorch"

    best = {}
    def keep(name, b, v):
        best[(name, b)] = max(best.get((name, b), 0.0), v)
    for r in range(args.rounds):
        for b in batches:
            ts, tm, sm, mm, feed = feeds[b]
            with torch.inference_mode():
                keep("pytorch", b, b * timed(lambda: model(ts, tm, sm, mm), args.seconds))
            keep("onnxruntime", b, b * timed(lambda: sess.run(None, feed), args.seconds))
            keep("crossloop", b, crossloop(args.crossloop, weights, b, 1, args.seconds))
            keep("crossloop 2 threads", b, crossloop(args.crossloop, weights, b, 2, args.seconds))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    peak = sgemm_peak(args.seconds)

    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print(f"machine: {cpu}, {os.cpu_count()} logical CPUs; torch {torch.__version__}, onnxruntime {ort.__version__}")
    print(f"single-core sgemm peak (1024³): PyTorch {peak['torch']:.1f} GFLOP/s, NumPy {peak['numpy']:.1f} GFLOP/s")
    print(f"best of {args.rounds} rounds × {args.seconds} s, one thread unless named; samples/s (ms per batch)")
    print(f"{'engine':<22}" + "".join(f"{'batch ' + str(b):>22}" for b in batches))
    for name in ["pytorch", "onnxruntime", "crossloop", "crossloop 2 threads"]:
        print(f"{name:<22}" + "".join(f"{best[(name, b)]:>12.0f} ({1e3 * b / best[(name, b)]:6.3f})" for b in batches))
    for b in batches:
        c, o, t = best[("crossloop", b)], best[("onnxruntime", b)], best[("pytorch", b)]
        print(f"batch {b}: crossloop / ONNX Runtime {c / o:.2f}×, crossloop / PyTorch {c / t:.2f}×, "
              f"latency vs ONNX Runtime {o / c:.2f}; 2 threads / 1 thread {best[('crossloop 2 threads', b)] / c:.2f}×")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": cpu, "sgemm_gflops": peak,
                       "samples_per_s": {f"{n}@{b}": v for (n, b), v in best.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
