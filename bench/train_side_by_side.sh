#!/usr/bin/env bash
# Snapshot training steps side by side (PyTorch, crossloop) on this machine, in a throw-away
# venv. Arguments go to train_side_by_side.py (--batch, --threads, --rounds, --seconds, --json).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${CROSSLOOP_BENCH_VENV:-$(mktemp -d)/venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q torch numpy
fi
(cd "$here/.." && cargo build --release -q)
exec "$venv/bin/python" "$here/train_side_by_side.py" "$@"
