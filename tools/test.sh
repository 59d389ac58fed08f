#!/usr/bin/env bash
# The test suite: installs what is needed, then formatting, lints and every test.
# Set CARGO_TARGET_DIR to reuse builds between runs.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
tools/setup.sh --test
. tools/env.sh
cargo fmt --check
cargo clippy --locked --all-targets --quiet -- -D warnings
cargo test --locked "$@"
