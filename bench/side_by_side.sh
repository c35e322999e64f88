#!/usr/bin/env bash
# Snapshot inference side by side (PyTorch, ONNX Runtime, crossloop) on this machine, in a
# throw-away venv. Arguments go to side_by_side.py (--rounds, --seconds, --batches, --weights, --json).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${CROSSLOOP_BENCH_VENV:-$(mktemp -d)/venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q torch onnx onnxruntime numpy
fi
(cd "$here/.." && cargo build --release -q)
exec "$venv/bin/python" "$here/side_by_side.py" "$@"
