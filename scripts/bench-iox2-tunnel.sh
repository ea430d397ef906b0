#!/usr/bin/env bash
# iceoryx2's own tunnel between hosts, measured against the swarm's bridge (as root):
# `iox2 link tunnel zenoh` (iceoryx2-integrations-zenoh-link-tunnel-cli, the version of
# the iceoryx2 the swarm is built on) in each of two network namespaces joined by a veth
# pair, carrying a 72-byte iceoryx2 ping-pong (zenoh-hop iox-ping / iox-pong), in its best
# case: woken by Zenoh (--reactive) and by the ping-pong's own event (--listener), with
# a 100 ms poll for discovery only. In the same run and over the same veth, the swarm's own hop (zenoh-hop ping,
# the bridge's Zenoh settings) and plain UDP as baselines. Prints one JSON object and,
# with --markdown, writes its block of BENCHMARKS.md.
#
#   scripts/bench-iox2-tunnel.sh [--count N] [--out FILE.json] [--markdown FILE.md]
#
# The tunnel is built once into target/tools (cargo install --locked: its own lock file,
# its own Zenoh with every transport; several minutes). Not part of the test suite.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
count=20000 out="" md=""
while [ $# -gt 0 ]; do
  case "$1" in
    --count) count=$2; shift ;;
    --out) out=$2; shift ;;
    --markdown) md=$2; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "bench-iox2-tunnel.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
[ "$(id -u)" = 0 ] || { echo "bench-iox2-tunnel.sh: needs root (network namespaces)" >&2; exit 2; }
"$here/scripts/setup.sh" --netns >&2
build hop
# the tunnel of the very iceoryx2 release the swarm is pinned to
iox_version=$(sed -n 's/^iceoryx2 = "=\([0-9.]*\)".*/\1/p' "$here/Cargo.toml")
tools="$here/target/tools"
tunnel="$tools/bin/iox2-link-tunnel-zenoh"
if [ ! -x "$tunnel" ] || [ "$(cat "$tools/tunnel.version" 2>/dev/null)" != "$iox_version" ]; then
  echo "bench-iox2-tunnel.sh: building iceoryx2's Zenoh tunnel $iox_version into $tools (once)" >&2
  cargo install --locked --root "$tools" "iceoryx2-integrations-zenoh-link-tunnel-cli@$iox_version" >&2
  echo "$iox_version" > "$tools/tunnel.version"
fi

work=$(mktemp -d)
tag="ft$$"
pids=()
cleanup() {
  # every process in the two namespaces is this script's (the tunnels and the busy-polling
  # pong run below wrappers whose pids alone would leave them running)
  for ns in "$tag-a" "$tag-b"; do
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -TERM "$p" 2>/dev/null || true; done
  done
  for p in ${pids[@]+"${pids[@]}"}; do kill -TERM "$p" 2>/dev/null || true; done
  for p in ${pids[@]+"${pids[@]}"}; do wait "$p" 2>/dev/null || true; done
  for ns in "$tag-a" "$tag-b"; do
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
    ip netns del "$ns" 2>/dev/null || true
  done
  rm -rf "$work"
}
trap cleanup EXIT

ip netns add "$tag-a"; ip netns add "$tag-b"
ip link add "t$$a" type veth peer name "t$$b"
ip link set "t$$a" netns "$tag-a"; ip link set "t$$b" netns "$tag-b"
ip -n "$tag-a" addr add 10.33.0.1/24 dev "t$$a"; ip -n "$tag-b" addr add 10.33.0.2/24 dev "t$$b"
for n in a b; do ip -n "$tag-$n" link set lo up; ip -n "$tag-$n" link set "t$$$n" up; done

# Each namespace is a host: its own /dev/shm and iceoryx2 records, so that the tunnel is
# the only path between the ping and the pong.
mkdir -p /tmp/iceoryx2
host() {
  local ns=$1; shift
  ip netns exec "$ns" unshare --mount --propagation private \
    sh -c 'mount -t tmpfs -o mode=1777 tmpfs /dev/shm && mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2 && exec "$@"' sh "$@"
}
# the tunnel's Zenoh: peer to peer over the veth, no scouting (as the bridge)
for n in a b; do
  if [ "$n" = a ]; then l=10.33.0.1 c=10.33.0.2; else l=10.33.0.2 c=10.33.0.1; fi
  cat > "$work/zenoh-$n.json5" <<EOF
{ mode: "peer",
  listen: { endpoints: ["tcp/$l:7450"] },
  connect: { endpoints: ["tcp/$c:7450"], timeout_ms: -1, exit_on_failure: false },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }
EOF
done
# Both hosts run their tunnel and their end of the ping-pong in one mount namespace.
cat > "$work/pong.sh" <<EOF
"$tunnel" --zenoh-config "$work/zenoh-b.json5" --reactive --listener bench/wake --poll 100 --allow 'bench/p*' 2> "$work/tunnel-b.err" &
exec "$bin/zenoh-hop" iox-pong 2> "$work/pong.err"
EOF
cat > "$work/ping.sh" <<EOF
"$tunnel" --zenoh-config "$work/zenoh-a.json5" --reactive --listener bench/wake --poll 100 --allow 'bench/p*' 2> "$work/tunnel-a.err" &
t=\$!
"$bin/zenoh-hop" iox-ping --count "$count" > "$work/tunnel.json" 2> "$work/ping.err"
rc=\$?
kill -TERM "\$t"; wait "\$t"
exit \$rc
EOF
host "$tag-b" bash "$work/pong.sh" &
pids+=("$!")
echo "bench-iox2-tunnel.sh: iox2 link tunnel zenoh over a veth pair, $count round trips" >&2
if ! host "$tag-a" bash "$work/ping.sh"; then
  echo "bench-iox2-tunnel.sh: the ping over the tunnel failed:" >&2
  tail -5 "$work"/*.err >&2
  exit 1
fi
# the baselines, same run, same veth: the bridge's Zenoh hop and UDP
ip netns exec "$tag-b" "$bin/zenoh-hop" pong --listen tcp/10.33.0.2:7447 --udp 10.33.0.2:7448 2> "$work/zpong.err" &
pids+=("$!")
echo "bench-iox2-tunnel.sh: the bridge's hop and UDP over the same veth, $count round trips each" >&2
ip netns exec "$tag-a" "$bin/zenoh-hop" ping --connect tcp/10.33.0.2:7447 --udp 10.33.0.2:7448 --count "$count" > "$work/hop.json"

python3 - "$work/tunnel.json" "$work/hop.json" "$iox_version" "$count" "${out:-}" "${md:-}" <<'PY'
import json, sys
tunnel, hop = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
version, count, out, md = sys.argv[3], int(sys.argv[4]), sys.argv[5], sys.argv[6]
res = {"iox2_tunnel_veth": tunnel["iceoryx2"], "zenoh_veth": hop["zenoh"], "udp_veth": hop["udp"],
       "tunnel_version": version, "round_trips": count}
print(json.dumps(res, indent=2))
if out:
    try:
        cur = json.load(open(out))
    except FileNotFoundError:
        cur = {}
    cur.setdefault("one_hop", {})["iox2_tunnel_veth"] = res["iox2_tunnel_veth"]
    cur["one_hop_tunnel_baselines"] = {"zenoh_veth": res["zenoh_veth"], "udp_veth": res["udp_veth"]}
    json.dump(cur, open(out, "w"), indent=2)
if md:
    us = lambda ns: f"{ns / 1000:.1f}"
    rows = [("iox2_tunnel_veth", f"iceoryx2 {version}'s `iox2 link tunnel zenoh` between two iceoryx2 services", tunnel["iceoryx2"]),
            ("zenoh_veth", "the swarm's bridge hop (zenoh-hop, the bridge's Zenoh settings)", hop["zenoh"]),
            ("udp_veth", "plain UDP, the floor", hop["udp"])]
    lines = ["<!-- bench-iox2-tunnel:begin -->",
             "### iceoryx2's own tunnel against the bridge's hop", "",
             f"Half the round trip of a 72-byte ping-pong between two network namespaces over a veth pair, {count} round trips each, one run (`sudo scripts/bench-iox2-tunnel.sh --count {count} --markdown BENCHMARKS.md`). The tunnel runs with `--reactive --listener bench/wake --poll 100` (woken by Zenoh and by the ping-pong's own event after every send; the 100 ms poll only discovers services), both ends busy-poll their subscriber:",
             "", "| hop | what carries it | p50 µs | p90 µs | p99 µs | max µs |", "|---|---|---|---|---|---|"]
    for k, what, s in rows:
        lines.append(f"| `{k}` | {what} | {us(s['p50_ns'])} | {us(s['p90_ns'])} | {us(s['p99_ns'])} | {us(s['max_ns'])} |")
    lines.append("<!-- bench-iox2-tunnel:end -->")
    block = "\n".join(lines)
    text = open(md).read()
    b, e = "<!-- bench-iox2-tunnel:begin -->", "<!-- bench-iox2-tunnel:end -->"
    if b in text and e in text:
        text = text[:text.index(b)] + block + text[text.index(e) + len(e):]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    open(md, "w").write(text)
PY
