#!/usr/bin/env bash
# Everything a fresh machine needs before the first build. The Rust toolchain comes with
# the machine; iceoryx2 needs only libc and a C compiler, which are there too. This script
# checks instead of assuming, and says what is missing.
set -euo pipefail
missing=()
for tool in cargo cc; do
  command -v "$tool" > /dev/null 2>&1 || missing+=("$tool")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null 2>&1 && [[ " ${missing[*]} " == *" cc "* ]]; then
    apt-get update -qq && apt-get install -y -qq build-essential > /dev/null
  fi
  for tool in "${missing[@]}"; do
    command -v "$tool" > /dev/null 2>&1 || { echo "setup.sh: $tool is missing: install the Rust toolchain (rustup) and a C compiler" >&2; exit 1; }
  done
fi
# iceoryx2 keeps its shared memory in /dev/shm and its bookkeeping in /tmp/iceoryx2.
[ -d /dev/shm ] && [ -w /dev/shm ] || { echo "setup.sh: /dev/shm is not writable: iceoryx2 needs it" >&2; exit 1; }
