#!/usr/bin/env bash
# The test suite, as CI runs it: set-up, the release build (the integration tests drive the
# real release binaries and scripts), then every test of the workspace.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup.sh --readers --netns
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
cargo build --release --locked --bins
cargo test --release --locked --workspace
