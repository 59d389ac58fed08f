#!/usr/bin/env bash
# The box stage per body type, on the simulator's exact masks, the paper's way (Lu & Dai 2023,
# Tables 4 and 5): for each body family (standard and varied), preset and seed it simulates a
# short bundle, runs `roadtwin run --source coco` (the exact masks), scores it with
# `roadtwin eval`, and prints per body type (truth.json's `body`): road users, matches within
# 40 m of the camera (the boxes test's region, the paper's intersection; $ROADTWIN_MAX_RANGE_M),
# the localization error of the four bottom vertices (mean / max, cm, eval/matches.csv) and the
# relative length, width and height errors of each road user's most-matched track
# (tracks_summary.csv against truth.json), then the share of road users seen in at least 20
# camera frames whose three sizes are all within 3 % of the truth.
# Usage: tools/bodies.sh [SEED ...] [-- RUN-ARGS ...]   (default seeds 1 2 3; RUN-ARGS go to
# `run`). Bundles are kept in $ROADTWIN_BODY_SCENES when set (reused by later runs). About 1
# minute a bundle to simulate and 20 s to run on 2 cores in release mode.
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
((${#seeds[@]})) || seeds=(1 2 3)
scenes="${ROADTWIN_BODY_SCENES:-$(mktemp -d)}"
mkdir -p "$scenes"
out="$(mktemp -d)"
trap 'rm -rf "$out"; [ -n "${ROADTWIN_BODY_SCENES:-}" ] || rm -rf "$scenes"' EXIT
# ROADTWIN_BIN=PATH uses that binary; ROADTWIN_PROFILE=dev the dev build (optimised
# dependencies) instead of a release one.
if [ -n "${ROADTWIN_BIN:-}" ]; then
  bin="$ROADTWIN_BIN"
elif [ "${ROADTWIN_PROFILE:-release}" = dev ]; then
  cargo build --locked --quiet
  bin="${CARGO_TARGET_DIR:-target}/debug/roadtwin"
else
  cargo build --release --locked --quiet
  bin="${CARGO_TARGET_DIR:-target}/release/roadtwin"
fi
py="${ROADTWIN_PYTHON:-python3}"
runs=()
for family in standard varied; do
  for preset in intersection highway; do
    for s in "${seeds[@]}"; do
      name="$family-$preset-$s"
      b="$scenes/$name"
      [ -f "$b/scene.toml" ] || "$bin" simulate --seed "$s" --preset "$preset" --bodies "$family" \
        --duration-s 6 --cloud-points 20000 --out "$b" >/dev/null 2>&1
      "$bin" run "$b" --source coco --out "$out/$name" --quiet "$@" >/dev/null
      "$bin" eval "$b" --out "$out/$name" >/dev/null
      runs+=("$family:$b:$out/$name")
    done
  done
done
"$py" - "${ROADTWIN_MAX_RANGE_M:-40}" "${runs[@]}" <<'PY'
import csv, json, sys
from collections import defaultdict

rows = defaultdict(lambda: {"users": 0, "err": [], "rel": [], "whole": 0, "within": 0})
max_range_m = float(sys.argv[1])
for spec in sys.argv[2:]:
    family, bundle, out = spec.split(":")
    truth = {u["id"]: u for u in json.load(open(f"{bundle}/truth.json"))["road_users"]}
    report = json.load(open(f"{out}/eval/report.json"))
    tracks = {int(r["id"]): r for r in csv.DictReader(open(f"{out}/tracks_summary.csv"))}
    per_truth = defaultdict(list)
    for m in csv.DictReader(open(f"{out}/eval/matches.csv")):
        if float(m["distance_m"]) > max_range_m:
            continue
        per_truth[int(m["truth_id"])].append(float(m["error_cm"]))
    for truth_id, track_id, frames in report["best_tracks"]:
        u = truth[truth_id]
        r = rows[(family, u["class"], u["body"])]
        r["users"] += 1
        r["err"] += per_truth[truth_id]
        t = tracks.get(track_id)
        if t is None:
            continue
        rel = [abs(float(t[k]) - u[k]) / u[k] for k in ("length_m", "width_m", "height_m")]
        r["rel"].append(rel)
        if frames >= 20:
            r["whole"] += 1
            r["within"] += all(e <= 0.03 for e in rel)

print(f"{'family':<9}{'class':<13}{'body':<21}{'users':>5}{'matches':>8}{'mean cm':>9}{'max cm':>8}"
      f"{'length%':>9}{'width%':>8}{'height%':>9}{'  sizes<=3% (>=20 frames)'}")
for (family, cls, body), r in sorted(rows.items()):
    e, rel = r["err"], r["rel"]
    mean = sum(e) / len(e) if e else float("nan")
    mx = max(e) if e else float("nan")
    m = [100 * sum(x[k] for x in rel) / len(rel) if rel else float("nan") for k in range(3)]
    print(f"{family:<9}{cls:<13}{body:<21}{r['users']:>5}{len(e):>8}{mean:>9.1f}{mx:>8.1f}"
          f"{m[0]:>9.1f}{m[1]:>8.1f}{m[2]:>9.1f}   {r['within']}/{r['whole']}")
for family in ("standard", "varied"):
    for cls in ("car", "truck", "bus", "pedestrian"):
        e = [x for (f, c, _), r in rows.items() if f == family and c == cls for x in r["err"]]
        rel = [x for (f, c, _), r in rows.items() if f == family and c == cls for x in r["rel"]]
        if not e:
            continue
        m = [100 * sum(x[k] for x in rel) / max(len(rel), 1) for k in range(3)]
        print(f"{family:<9}{cls:<13}{'(all)':<21}{len(rel):>5}{len(e):>8}{sum(e) / len(e):>9.1f}"
              f"{max(e):>8.1f}{m[0]:>9.1f}{m[1]:>8.1f}{m[2]:>9.1f}")
PY
