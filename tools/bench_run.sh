#!/usr/bin/env bash
# End-to-end throughput and memory of `roadtwin run` on the simulated 1080p scene (two cameras
# at 30 fps, the default background model, every output including scene.rrd with quarter-size
# frames): for each scene length (seconds, default 20 and 120) it simulates the bundle, runs the
# pipeline under /usr/bin/time and prints frames per second per camera, milliseconds per frame
# per stage and peak memory. Peak memory should not grow with the length (frames are streamed).
# Then the first camera alone on the same machine (--camera cam1, calibrations reused).
# Needs about 18 MB of disk per second of scene per camera (Motion-JPEG); each bundle is removed
# after its run.
# Usage: tools/bench_run.sh [SECONDS ...]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
[ -f tools/env.sh ] && . tools/env.sh
durations=("$@")
((${#durations[@]})) || durations=(20 120)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cargo build --release --locked --quiet
bin="${CARGO_TARGET_DIR:-target}/release/roadtwin"
py="${ROADTWIN_PYTHON:-python3}"
for d in "${durations[@]}"; do
  "$bin" simulate --out "$work/b$d" --seed 1 --duration-s "$d" >/dev/null
  /usr/bin/time -f "%e %M" -o "$work/time" "$bin" run "$work/b$d" --out "$work/o$d" --quiet >/dev/null
  read -r wall kb < "$work/time"
  "$py" - "$work/o$d/run.json" "$d" "$wall" "$kb" "$(nproc)" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
d, wall, kb, cores = sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
frames = max(c["frames"] for c in r["cameras"])
fps = frames / r["dynamic_wall_s"]
print(f"{d} s scene, {len(r['cameras'])} cameras x {frames} frames (1080p), {cores} cores: "
      f"{fps:.1f} frames/s per camera ({len(r['cameras']) * fps:.1f} camera frames/s) over the dynamic stage "
      f"({r['dynamic_wall_s']:.1f} s); whole run {wall:.1f} s wall (static {r['static_s']:.1f} s, "
      f"calibration {r['calibration_s']:.1f} s, final outputs {r['final_outputs_s']:.1f} s); peak memory {kb // 1024} MB; "
      f"{r['road_users']} road users")
for c in r["cameras"]:
    n = max(c["frames"], 1)
    t = c["times"]
    print(f"  {c['camera']}: ms per frame: decode {1e3 * t['decode_s'] / n:.1f}, masks {1e3 * t['masks_s'] / n:.1f}, "
          f"preview {1e3 * t['preview_s'] / n:.1f} (camera thread); boxes+tracking {1e3 * t['boxes_tracking_s'] / n:.1f}, "
          f"outputs {1e3 * t['outputs_s'] / n:.1f} (main thread)")
PY
  "$bin" run "$work/b$d" --out "$work/o$d" --camera cam1 --quiet >/dev/null
  "$py" - "$work/o$d/run.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
c = r["cameras"][0]
print(f"  {c['camera']} alone: {c['frames'] / r['dynamic_wall_s']:.1f} frames/s over the dynamic stage ({r['dynamic_wall_s']:.1f} s)")
PY
  rm -rf "$work/b$d" "$work/o$d"
done
