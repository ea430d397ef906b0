#!/usr/bin/env bash
# A/B of the lockstep swarm's speed against an earlier commit, in one run, alternating:
#
#   scripts/ab-lockstep.sh REV|. [--runs K] [--graph FILE] [--config KEY=VALUE]
#
# Builds REV (a commit, tag or branch) in a git worktree beside this one (target/ab/),
# with cargo's --config KEY=VALUE if given (HEAD --config 'profile.release.lto="thin"'
# measures a build setting instead of a change),
# then runs `scripts/swarm.sh FILE` from each tree in turn, K times each (default 5,
# FILE default graphs/paper-adaptive.toml), and prints ticks/s per run and the ratio of
# the medians. A benchmark, not a test: these machines are noisy, so only the ratio of
# runs alternated in one session means anything. REV `.` runs this tree against itself
# without building another (an A/A run: how far apart the machine alone puts two equal
# builds, the spread an A/B ratio must beat).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/ab-lockstep.sh REV|. [--runs K] [--graph FILE] [--config KEY=VALUE]" >&2; exit 2; }
[ $# -ge 1 ] || usage
rev=$1; shift
runs=5 graph="$here/graphs/paper-adaptive.toml" config=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) [ $# -ge 2 ] || usage; runs=$2; shift ;;
    --graph) [ $# -ge 2 ] || usage; graph=$(realpath "$2"); shift ;;
    --config) [ $# -ge 2 ] || usage; config=(--config "$2"); shift ;;
    *) usage ;;
  esac
  shift
done
cd "$here"
if [ "$rev" = . ]; then
  # A/A: this tree against itself, no second build: the spread the machine alone gives
  [ ${#config[@]} -eq 0 ] || { echo "ab-lockstep.sh: --config needs a REV to build, not ." >&2; exit 2; }
  sha="this-tree" tree="$here"
else
  sha=$(git rev-parse --short "$rev")
  tree="$here/target/ab/$sha${config[1]:+-$(sha256sum <<< "${config[1]}" | cut -c1-8)}"
  if [ ! -d "$tree" ]; then
    git worktree add --detach "$tree" "$sha" >&2
  fi
  echo "building $sha${config[1]:+ with ${config[1]}} in $tree and this tree (release)" >&2
  (cd "$tree" && cargo build --release --quiet ${config[@]+"${config[@]}"} --bin plant-sim --bin agent --bin leader --bin topology)
fi
build swarm
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
tps() { grep -o '([0-9]* ticks/s)' | tr -dc '0-9'; }
a=() b=()
for i in $(seq 1 "$runs"); do
  x=$(SWARM_NO_BUILD=1 "$tree/scripts/swarm.sh" "$graph" --out "$out/a" --no-plots 2>/dev/null | head -1 | tps)
  y=$(SWARM_NO_BUILD=1 "$here/scripts/swarm.sh" "$graph" --out "$out/b" --no-plots 2>/dev/null | head -1 | tps)
  [ -n "$x" ] && [ -n "$y" ] || { echo "ab-lockstep.sh: run $i printed no ticks/s (try scripts/swarm.sh $graph)" >&2; exit 1; }
  echo "run $i: $sha $x ticks/s, this tree $y ticks/s"
  a+=("$x"); b+=("$y")
done
median() { printf '%s\n' "$@" | sort -n | awk '{v[NR]=$1} END {print (NR % 2) ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2}'; }
ma=$(median "${a[@]}"); mb=$(median "${b[@]}")
echo "median: $sha $ma ticks/s, this tree $mb ticks/s, ratio this/$sha = $(awk -v a="$ma" -v b="$mb" 'BEGIN { printf "%.3f", b / a }')"
