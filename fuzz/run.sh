#!/usr/bin/env bash
# Runs every fuzz target for a bounded time (default 600 s each), one after another.
# Usage: fuzz/run.sh [SECONDS] [TARGET…]. Needs a nightly toolchain and `cargo install cargo-fuzz`.
# Seed corpora come from ../shared (AV2 maps and parquet, official weights) and the built-in
# maps, scenarios and a converted burnpack; they are made in fuzz/corpus (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-600}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(map_json track_parquet scenario_toml weights_pth weights_burnpack)
fi
shared=../shared
mkdir -p fuzz/corpus/{map_json,track_parquet,scenario_toml,weights_pth,weights_burnpack}
cargo build --release --quiet
bin=target/release/crossloop
for m in straight_crosswalk four_way; do
  "$bin" map export "$m" --out "fuzz/corpus/map_json/builtin_$m.json"
done
if [ -d "$shared" ]; then
  cp -f "$shared"/av2/*/log_map_archive_*.json fuzz/corpus/map_json/
  cp -f "$shared"/av2/*/scenario_*.parquet fuzz/corpus/track_parquet/
  cp -f "$shared"/snapshot/weights/*.pth fuzz/corpus/weights_pth/
  "$bin" model convert --weights "$shared/snapshot/weights/snapshot_main.pth" \
    --out fuzz/corpus/weights_burnpack/main.bpk > /dev/null
fi
cp -f tests/data/scenarios/*.toml fuzz/corpus/scenario_toml/ 2>/dev/null || true
sed -n '/^pub const CROSSING_DEMO: &str = r#"/,/^"#;/p' scenarios/src/library.rs \
  | sed '1d;$d' > fuzz/corpus/scenario_toml/crossing_demo.toml
for t in "${targets[@]}"; do
  echo "== $t: ${secs} s"
  (cd fuzz && cargo +nightly fuzz run --release "$t" "corpus/$t" -- \
      -max_total_time="$secs" -rss_limit_mb=4096 -max_len=8388608 -timeout=30 2>&1 \
    | grep -E "^#[0-9]+.*(DONE|pulse)|Done|ERROR|SUMMARY|crash-|timeout-|oom-" | tail -n 3)
done
