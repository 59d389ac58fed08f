#!/usr/bin/env bash
# The whole pipeline's tracking figures over several short simulated scenes: for each seed
# (default 1-12) it simulates a 4 s bundle (`roadtwin simulate --seed N --duration-s 4
# --cloud-points 10000`), runs `roadtwin run` on it with the default background model (any extra
# arguments after `--` go to `run`, e.g. `-- --no-colour-boundaries`), scores it with `roadtwin eval`
# and prints each scene's MOTA, IDF1, HOTA, false positives and misses, then their means and sums.
# One scene's MOTA moves by several points with any change of the masks (a few pixels in one frame
# change what the background model learns, and every later split), so judge a change of the masks
# by the means over all the scenes, not by one; six were too few (the colour boundaries read
# 4 points of MOTA worse over seeds 1-6 and 0.5 over seeds 1-12).
# Bundles are kept in $ROADTWIN_EVAL_SCENES (default: a temporary folder, removed at the end), so
# that runs to compare can share them. About 2 minutes for the twelve on 2 cores once the bundles
# exist (simulating them takes 4 more).
# Usage: tools/eval_scenes.sh [SEED ...] [-- RUN-ARGS ...]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
[ -f tools/env.sh ] && . tools/env.sh
seeds=()
while (($#)) && [ "$1" != "--" ]; do
  seeds+=("$1")
  shift
done
(($#)) && shift
((${#seeds[@]})) || seeds=(1 2 3 4 5 6 7 8 9 10 11 12)
scenes="${ROADTWIN_EVAL_SCENES:-$(mktemp -d)}"
mkdir -p "$scenes"
out="$(mktemp -d)"
trap 'rm -rf "$out"; [ -n "${ROADTWIN_EVAL_SCENES:-}" ] || rm -rf "$scenes"' EXIT
cargo build --release --locked --quiet
bin="${CARGO_TARGET_DIR:-target}/release/roadtwin"
py="${ROADTWIN_PYTHON:-python3}"
for s in "${seeds[@]}"; do
  b="$scenes/seed$s"
  [ -f "$b/scene.toml" ] || "$bin" simulate --seed "$s" --duration-s 4 --cloud-points 10000 --out "$b" >/dev/null 2>&1
  "$bin" run "$b" --out "$out/$s" --quiet "$@" >/dev/null
  "$bin" eval "$b" --out "$out/$s" >/dev/null
done
"$py" - "$out" "${seeds[@]}" <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2:]
rows = []
for s in seeds:
    r = json.load(open(f"{out}/{s}/eval/report.json"))
    m = r["mot"]
    rows.append((s, 100 * m["mota"], 100 * m["idf1"], 100 * r["hota"]["hota"], m["false_positives"], m["misses"]))
    print(f"seed {s}: MOTA {rows[-1][1]:.1f} %, IDF1 {rows[-1][2]:.1f} %, HOTA {rows[-1][3]:.1f} %, "
          f"{rows[-1][4]} false positives, {rows[-1][5]} misses")
n = len(rows)
print(f"mean of {n}: MOTA {sum(r[1] for r in rows) / n:.1f} %, IDF1 {sum(r[2] for r in rows) / n:.1f} %, "
      f"HOTA {sum(r[3] for r in rows) / n:.1f} %; {sum(r[4] for r in rows)} false positives, "
      f"{sum(r[5] for r in rows)} misses")
PY
