#!/usr/bin/env bash
# The main job on the built-in simulated scene: installs what is needed, builds roadtwin in
# release mode and runs `roadtwin demo`, which writes everything under out/demo/.
# Extra arguments go to `roadtwin demo` (e.g. --duration-s 5 --scale 0.5).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
tools/setup.sh
. tools/env.sh
cargo run --release --locked --quiet -- demo "$@"
