#!/usr/bin/env bash
# Runs the paper's four cases in-process and copies their figures and summaries to
# docs/figures/<case>/, the figures docs/paper-reproduction.md shows. Re-run after
# changing the laws.
#
#   scripts/reproduce-paper.sh [--out DIR]
#
# --out DIR keeps the runs in DIR/runs and copies to DIR/figures/<case>/ instead, leaving
# docs/ as it is (the suite checks that the summaries equal docs/'s, and the page's
# numbers what they say).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
runs=runs figures=docs/figures
out_dir_option "usage: scripts/reproduce-paper.sh [--out DIR]" "$@"
[ -z "$out_dir" ] || { runs="$out_dir/runs" figures="$out_dir/figures"; }
cd "$here"
for case in paper-static paper-static-flight paper-adaptive paper-adaptive-flight; do
  run="$runs/reproduce-$case"
  scripts/swarm.sh --in-process "graphs/$case.toml" --out "$run" | sed -n '1,2p'
  mkdir -p "$figures/$case"
  cp "$run"/figures/*.png "$figures/$case/"
  cp "$run/summary.json" "$figures/$case/summary.json"
done
