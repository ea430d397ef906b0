#!/usr/bin/env bash
# Everything a fresh machine needs before the first build. The Rust toolchain comes with
# the machine; iceoryx2 needs only libc and a C compiler, which are there too. This script
# checks instead of assuming, and says what is missing.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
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

# Python tools in target/venv, only when asked:
#   --viewer   the Rerun viewer (rerun-sdk ships it) for scripts/swarm.sh --view
#   --readers  the viewer and the readers the tests check recordings with (rerun-sdk,
#              rosbags, mcap, eclipse-zenoh) and the reference the quadrotor model is
#              checked against (rotorpy), pinned in scripts/requirements-readers.txt and
#              scripts/requirements-reference.txt
# and, with --netns, the tools of scripts/netns-hosts.sh and scripts/certs.sh (ip from
# iproute2, unshare, openssl), from Debian's packages when they are missing; with --iox2,
# iceoryx2's own command-line tools (iceoryx2-cli of the iceoryx2 release the swarm is
# built on) in target/tools/bin, for docs/introspection.md (built from crates.io, once).
venv="$here/target/venv"
want="" netns=0 iox2=0
for a in "$@"; do
  case "$a" in
    --viewer) [ "$want" = readers ] || want=viewer ;;
    --readers) want=readers ;;
    --netns) netns=1 ;;
    --iox2) iox2=1 ;;
    *) echo "setup.sh: unknown option $a (use --viewer, --readers, --netns or --iox2)" >&2; exit 2 ;;
  esac
done
if [ "$iox2" = 1 ]; then
  iox_version=$(sed -n 's/^iceoryx2 = "=\([0-9.]*\)".*/\1/p' "$here/Cargo.toml")
  tools="$here/target/tools"
  if [ ! -x "$tools/bin/iox2" ] || [ "$(cat "$tools/iox2.version" 2> /dev/null)" != "$iox_version" ]; then
    echo "setup.sh: building iceoryx2's iox2 tools $iox_version into $tools (once)" >&2
    # a crate of its own, not ours: no clippy lints on it (scripts/test.sh sets the wrapper)
    env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS \
      cargo install --locked --quiet --root "$tools" "iceoryx2-cli@$iox_version" >&2
    echo "$iox_version" > "$tools/iox2.version"
  fi
fi
if [ "$netns" = 1 ]; then
  pkgs=()
  command -v ip > /dev/null 2>&1 || pkgs+=(iproute2)
  command -v unshare > /dev/null 2>&1 || pkgs+=(util-linux)
  command -v openssl > /dev/null 2>&1 || pkgs+=(openssl)
  if [ ${#pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null 2>&1; then
      echo "setup.sh: installing ${pkgs[*]}" >&2
      apt-get update -qq && apt-get install -y -qq "${pkgs[@]}" > /dev/null
    else
      echo "setup.sh: missing ${pkgs[*]}: install them (Debian: apt-get install ${pkgs[*]})" >&2; exit 1
    fi
  fi
fi
if [ -n "$want" ]; then
  if ! python3 -c 'import venv, ensurepip' > /dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null 2>&1; then
      apt-get update -qq && apt-get install -y -qq python3 python3-venv > /dev/null
    else
      echo "setup.sh: python3 with venv is missing: install python3 and python3-venv" >&2; exit 1
    fi
  fi
  req="$here/scripts/requirements-readers.txt"
  ref="$here/scripts/requirements-reference.txt"
  stamp="$venv/.installed-$want-$(cat "$req" "$ref" | sha256sum | cut -c1-16)"
  if [ ! -e "$stamp" ]; then
    [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
    echo "setup.sh: installing the $want into $venv (once; rerun-sdk is a 160 MB download)" >&2
    if [ "$want" = readers ]; then
      "$venv/bin/pip" install -q --disable-pip-version-check -r "$req"
      "$venv/bin/pip" install -q --disable-pip-version-check --no-deps -r "$ref"
    else
      "$venv/bin/pip" install -q --disable-pip-version-check "$(grep -m1 '^rerun-sdk==' "$req")"
    fi
    touch "$stamp"
  fi
  [ "$want" = viewer ] && echo "setup.sh: the Rerun viewer is $venv/bin/rerun (scripts/swarm.sh GRAPH --view finds it there)" >&2
fi
exit 0
