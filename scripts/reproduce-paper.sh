#!/usr/bin/env bash
# Runs the paper's four cases in-process and copies their figures to docs/figures/<case>/,
# the figures docs/paper-reproduction.md shows. Re-run after changing the laws.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
for case in paper-static paper-static-flight paper-adaptive paper-adaptive-flight; do
  out="runs/reproduce-$case"
  scripts/swarm.sh --in-process "graphs/$case.toml" --out "$out" | sed -n '1,2p'
  mkdir -p "docs/figures/$case"
  cp "$out"/figures/*.png "docs/figures/$case/"
  cp "$out/summary.json" "docs/figures/$case/summary.json"
done
