#!/usr/bin/env bash
# The test command: installs what is missing, builds every binary (release), and runs every
# test of the workspace: unit tests, and end-to-end tests that start the real stage processes
# over real iceoryx2 shared memory with real OpenCV detection.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install-deps.sh
cargo build --release --workspace --bins
cargo test --release --workspace
