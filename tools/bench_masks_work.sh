#!/usr/bin/env bash
# The work of the background model without this machine's timing noise: the instructions that
# `roadtwin masks` executes on a short simulated scene (two 1080p cameras, the default model at
# half resolution, GCP calibrations without video, traffic heading 0), counted by valgrind's
# callgrind, in all and inside the blob splitting (`BackgroundModel::blobs`, and the box
# decomposition within it, `Decomposer::split`), and in the edge refinement (`edges::refine` and
# the full-resolution background's `FullBackground::learn`). Same scene, same counts: compare two commits by
# running it on each. About 4 minutes on 2 cores for the default 1 s; installs valgrind by
# apt-get when missing.
# Usage: tools/bench_masks_work.sh [SEED [SECONDS [MASKS FLAGS...]]]   (default 3 and 1.0; flags
# go to `roadtwin masks`, e.g. `3 1.0 --no-edge-refinement`)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
[ -f tools/env.sh ] && . tools/env.sh
seed="${1:-3}"
seconds="${2:-1.0}"
shift $(( $# < 2 ? $# : 2 ))
if ! command -v valgrind >/dev/null 2>&1; then
  sudo_cmd=""
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd="sudo"; fi
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends valgrind >/dev/null
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cargo build --release --locked --quiet --bin roadtwin
bin="${CARGO_TARGET_DIR:-target}/release/roadtwin"
"$bin" simulate --out "$work/sim" --seed "$seed" --duration-s "$seconds" --cloud-points 10000 >/dev/null
"$bin" calibrate "$work/sim" --root "$work/root" --no-video --traffic-heading-deg 0 >/dev/null
valgrind --tool=callgrind --callgrind-out-file="$work/cg.out" \
  "$bin" masks "$work/sim" --root "$work/root" "$@" >"$work/log" 2>&1
total="$(sed -n 's/.*Collected : \([0-9]*\).*/\1/p' "$work/log")"
inclusive="$(callgrind_annotate --inclusive=yes "$work/cg.out" 2>/dev/null)"
# A function's inclusive count; 0 when it did not run (the refinement turned off).
part() { { grep -m1 "$1 \[" <<<"$inclusive" || true; } | awk '{gsub(",", "", $1); print $1}'; }
blobs="$(part 'background.rs:roadtwin::masks::background::BackgroundModel::blobs')"
split="$(part 'decompose.rs:roadtwin::masks::decompose::Decomposer::split')"
refine="$(part 'edges.rs:roadtwin::masks::edges::refine')"
learn="$(part 'edges.rs:roadtwin::masks::edges::FullBackground::learn')"
grep -E '^cam[0-9]+:' "$work/log" | sed 's/ in the source.*//'
awk -v t="$total" -v b="${blobs:-0}" -v s="${split:-0}" -v r="${refine:-0}" -v l="${learn:-0}" \
  -v seed="$seed" -v sec="$seconds" 'BEGIN {
  printf "roadtwin masks, seed %s, %s s: %.2f G instructions; blob splitting %.2f G, of it the box decomposition %.2f G; edge refinement %.2f G, its background %.2f G\n",
    seed, sec, t / 1e9, b / 1e9, s / 1e9, r / 1e9, l / 1e9 }'
