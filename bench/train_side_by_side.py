#!/usr/bin/env python3
"""Snapshot training steps side by side on this machine: PyTorch and `crossloop bench train`.

Run it through bench/train_side_by_side.sh, which makes a throw-away venv with torch and numpy
from pip. One training step is what `crossloop train` does per batch: the forward pass of the
official network (bench/snapshot_torch.py) on a batch of synthetic windows, the ADE of the 60
positions decoded from its 30 (heading, speed) steps, the backward pass and an Adam step with L2
weight decay. Both run the same batch shape at one and at two threads, interleaved, for several
rounds; the best round of each counts.
"""

import argparse
import json
import os
import subprocess
import sys

import numpy as np
import torch

from snapshot_torch import Snapshot, inputs, masks, timed

FUTURE_STEPS = 60


def ade_loss(out, future):
    """ADE of the positions decoded from `out` (N, 30, 2): each step two 0.1 s sub-steps."""
    heading = out[..., 0] * np.pi
    speed = out[..., 1] * 0.1
    d = torch.stack([heading.cos() * speed, heading.sin() * speed], 2)
    positions = d.repeat_interleave(2, 1).cumsum(1)
    return (((positions - future) ** 2).sum(2) + 1e-9).sqrt().mean()


def torch_steps_per_s(batch, threads, seconds):
    """Training steps per second of PyTorch on `threads` threads (after a warm-up)."""
    torch.set_num_threads(threads)
    torch.manual_seed(1)
    model = Snapshot().train()
    optim = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=5e-4)
    s, m = inputs(batch, np.random.default_rng(3))
    ts, tm = torch.from_numpy(s), torch.from_numpy(m)
    sm, mm = masks(ts, tm)
    t = 0.13 * torch.arange(1, FUTURE_STEPS + 1, dtype=torch.float32)
    future = torch.stack([t, torch.zeros_like(t)], 1).expand(batch, FUTURE_STEPS, 2)

    def step():
        optim.zero_grad(set_to_none=True)
        loss = ade_loss(model(ts, tm, sm, mm), future)
        loss.backward()
        optim.step()

    return timed(step, seconds)


def crossloop(binary, batch, threads, seconds):
    cmd = [binary, "bench", "train", "--batch", str(batch), "--threads", str(threads),
           "--seconds", str(seconds), "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["windows_per_s"]


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crossloop", default=os.path.join(root, "target", "release", "crossloop"))
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--threads", default="1,2")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args()
    threads = [int(t) for t in args.threads.split(",")]

    best = {}
    for r in range(args.rounds):
        for t in threads:
            key = ("pytorch", t)
            best[key] = max(best.get(key, 0.0), args.batch * torch_steps_per_s(args.batch, t, args.seconds))
            key = ("crossloop", t)
            best[key] = max(best.get(key, 0.0), crossloop(args.crossloop, args.batch, t, args.seconds))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)

    cpu = "unknown CPU"
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print(f"machine: {cpu}, {os.cpu_count()} logical CPUs; torch {torch.__version__}")
    print(f"training steps, batch {args.batch}, best of {args.rounds} rounds × {args.seconds} s; windows/s (ms per step)")
    print(f"{'engine':<12}" + "".join(f"{str(t) + ' thread(s)':>22}" for t in threads))
    for name in ["pytorch", "crossloop"]:
        print(f"{name:<12}" + "".join(
            f"{best[(name, t)]:>12.1f} ({1e3 * args.batch / best[(name, t)]:7.1f})" for t in threads))
    for t in threads:
        print(f"{t} thread(s): crossloop / PyTorch {best[('crossloop', t)] / best[('pytorch', t)]:.2f}×")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": cpu, "batch": args.batch,
                       "windows_per_s": {f"{n}@{t}": v for (n, t), v in best.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
