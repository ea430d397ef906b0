"""An outside Zenoh client of a running swarm, written from the published contract alone
(docs/multi-host.md "The wire contract"): it joins the Zenoh network of a swarm that spans
hosts, subscribes to one neighbour channel (`formation/<swarm>/out/<j>`) and prints each
message as a JSON line. It knows nothing of this repository's code: the bytes are decoded
with `struct` from the documented layout.

    python zenoh_neighbours.py --connect tcp/10.31.0.1:7447 --swarm NAME --parent 1 --count 200
"""

import argparse
import json
import struct
import sys
import threading

import zenoh

# NeighbourMsg, 72 bytes, little-endian: tick u64, sender u32, flags u16, layout u16,
# xbar [f64; 6], gamma f64
NEIGHBOUR = struct.Struct("<QIHH6dd")
LAYOUT = 2


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True, help="a host's Zenoh endpoint")
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--parent", type=int, required=True)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--timeout", type=float, default=60.0)
    a = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    conf.insert_json5("connect/timeout_ms", "-1")
    conf.insert_json5("scouting/multicast/enabled", "false")
    got = []
    done = threading.Event()
    refused = []

    def on_sample(sample):
        b = bytes(sample.payload.to_bytes())
        if len(b) != NEIGHBOUR.size:
            refused.append(f"{len(b)} bytes")
            return
        tick, sender, flags, layout, *rest = NEIGHBOUR.unpack(b)
        if layout != LAYOUT:
            refused.append(f"layout {layout}")
            return
        if len(got) < a.count:
            got.append({"key": str(sample.key_expr), "tick": tick, "sender": sender,
                        "flags": flags, "layout": layout, "xbar": rest[:6], "gamma": rest[6]})
            if len(got) == a.count:
                done.set()

    with zenoh.open(conf) as session:
        key = f"formation/{a.swarm}/out/{a.parent}"
        sub = session.declare_subscriber(key, on_sample)
        print(f"subscribed to {key}", file=sys.stderr, flush=True)
        ok = done.wait(a.timeout)
        sub.undeclare()
    for m in got:
        print(json.dumps(m))
    if refused:
        print(f"refused: {refused[:5]}", file=sys.stderr)
    if not ok:
        print(f"only {len(got)} of {a.count} messages in {a.timeout} s", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
