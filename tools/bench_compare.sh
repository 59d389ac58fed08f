#!/usr/bin/env bash
# `roadtwin run` throughput of two builds, alternated on one simulated bundle so that the shared
# machine's drift (a quarter of its speed within an hour) falls on both alike: for each round,
# each binary runs the bundle (two 1080p cameras, default background model, every output) and
# prints frames per second per camera over the dynamic stage and the run's user CPU seconds.
# Each binary has its own output folder, warmed by one run first (static stage and calibration
# cached, as in later runs of a site).
# Usage: tools/bench_compare.sh OLD_BINARY NEW_BINARY [ROUNDS (3)] [SECONDS (20)]
#   e.g. git worktree add /tmp/prev <commit> && (cd /tmp/prev && cargo build --release)
#        tools/bench_compare.sh /tmp/prev/target/release/roadtwin target/release/roadtwin
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
[ -f tools/env.sh ] && . tools/env.sh
(($# >= 2)) || { sed -n 2,10p "$0"; exit 2; }
bins=("$1" "$2")
rounds="${3:-3}"
seconds="${4:-20}"
for b in "${bins[@]}"; do
  [ -x "$b" ] || { echo "bench_compare: $b is not an executable" >&2; exit 2; }
done
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
py="${ROADTWIN_PYTHON:-python3}"
"${bins[1]}" simulate --out "$work/bundle" --seed 1 --duration-s "$seconds" >/dev/null
for k in 0 1; do
  "${bins[$k]}" run "$work/bundle" --out "$work/o$k" --quiet >/dev/null
done
for r in $(seq "$rounds"); do
  for k in 0 1; do
    /usr/bin/time -f "%U" -o "$work/user" "${bins[$k]}" run "$work/bundle" --out "$work/o$k" --quiet >/dev/null
    "$py" - "$work/o$k/run.json" "$(cat "$work/user")" "$r" "${bins[$k]}" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
frames = max(c["frames"] for c in r["cameras"])
print(f"round {sys.argv[3]}  {sys.argv[4]}: {frames / r['dynamic_wall_s']:.1f} frames/s per camera, "
      f"user CPU {float(sys.argv[2]):.1f} s, {r['road_users']} road users")
PY
  done
done
