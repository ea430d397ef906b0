#!/usr/bin/env bash
# The test suite, as CI runs it: set-up, one release build of every target of the workspace
# (the integration tests drive the real release binaries and scripts) with clippy's lints
# on our own crates, then every test.
#
# The lints ride on the build: clippy-driver is rustc plus clippy's lints, so with it as
# the workspace's compiler wrapper (what `cargo clippy` itself sets) our crates are linted
# while they are compiled for the tests, and no second, check-mode build of the whole
# dependency tree is needed (`cargo clippy` alone checks every dependency again).
# Dependencies are compiled by plain rustc, exactly as `cargo build --release` does.
# SWARM_TEST_NO_LINT=1 builds without the lints.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
scripts/setup.sh --readers --netns
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
if [ "${SWARM_TEST_NO_LINT:-0}" != 1 ]; then
  RUSTC_WORKSPACE_WRAPPER=$(rustup which clippy-driver 2> /dev/null || command -v clippy-driver) || {
    echo "test.sh: clippy-driver is missing: rustup component add clippy (or SWARM_TEST_NO_LINT=1)" >&2; exit 1; }
  export RUSTC_WORKSPACE_WRAPPER
  # what `cargo clippy -- -D warnings` passes the driver, in its own encoding
  export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
fi
# The test runner: cargo-nextest (.config/nextest.toml says why and how it runs the tests).
# It comes with the machine's Rust toolchain; where it is missing or older than the
# config needs, the pinned release is built from crates.io.
nextest_pin=0.9.143 nextest_least=0.9.91
# (|| true: a missing nextest fails the pipe, which set -e and pipefail would end us on)
have=$(cargo nextest --version 2> /dev/null | sed -n 's/^cargo-nextest \([0-9.]*\).*/\1/p' | head -1 || true)
if [ -z "$have" ] || [ "$(printf '%s\n' "$nextest_least" "$have" | sort -V | head -1)" != "$nextest_least" ]; then
  echo "test.sh: cargo-nextest ${have:-missing}, installing $nextest_pin" >&2
  # a crate of its own, not ours: without the clippy wrapper set above
  env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS cargo install --locked cargo-nextest --version "$nextest_pin"
fi
# One cargo invocation for binaries, libraries, tests and examples: one dependency graph
# scheduled on every core, and the runs below find everything built.
cargo build --release --locked --workspace --all-targets
# nextest does not run doc tests; cargo does, first, so that nextest's summary closes.
cargo test --release --locked --workspace --doc
# One test more than cores: most tests wait in real time while their swarm flies (two at a
# time used about a third of a 2-core machine); what must not share the cores says so in
# .config/nextest.toml.
cargo nextest run --release --locked --workspace --no-fail-fast --test-threads "$(( $(nproc) + 1 ))"
