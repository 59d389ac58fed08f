#!/usr/bin/env bash
# The static stage on a large cloud: simulates a bundle with N cloud points (default 5M; tiny
# video), then times `roadtwin georegister` and reports wall time and peak memory.
# Usage: tools/bench_static.sh [N]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
n="${1:-5000000}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cargo build --release --locked --quiet
bin="${CARGO_TARGET_DIR:-target}/release/roadtwin"
"$bin" simulate --out "$work/bundle" --cloud-points "$n" --scale 0.1 --duration-s 0.1 >/dev/null
size=$(du -h "$work/bundle/static/cloud.ply" | cut -f1)
/usr/bin/time -f "%e %M" -o "$work/time" "$bin" georegister "$work/bundle" --out "$work/out" >/dev/null
read -r wall kb < "$work/time"
echo "georegister: $n points (cloud.ply $size): ${wall} s wall, peak memory $((kb / 1024)) MB on $(nproc) cores"
