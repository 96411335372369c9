"""A Zenoh subscriber that margbus did not write: the `eclipse-zenoh` package connects to
`--connect`, subscribes to `--key`, decodes each sample as the margbus ABI's Attitude
(docs/ABI.md) and writes one JSON line per sample (CLOCK_MONOTONIC receive time, the
attachment's attributes, the decoded fields) to `--out`, until SIGTERM or `--seconds`."""
import json
import struct
import sys
import time

import zenoh

from receiver import Run, parse

# margbus::Attitude::v1: 6 u64, q[4] f64, rate[3] f64, flags u32, compute_ns u32,
# estimator [16] bytes; little-endian, no padding, 128 bytes
ATTITUDE = struct.Struct("<6Q4d3dII16s")

a = parse("--connect", "--key")
run = Run(a.seconds)
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
# retried every <= 1 s, like margbus-bridge, so a peer that restarts is found again soon
conf.insert_json5("connect/endpoints",
                  json.dumps([a.connect + "#retry_period_init_ms=250;retry_period_max_ms=1000"]))
conf.insert_json5("scouting/multicast/enabled", "false")
n = 0
with zenoh.open(conf) as session, open(a.out, "w") as f:
    sub = session.declare_subscriber(a.key)
    print("READY", flush=True)
    while run.going():
        s = sub.try_recv()
        if s is None:
            time.sleep(0.001)
            continue
        t = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        raw = s.payload.to_bytes()
        att = s.attachment.to_bytes().decode() if s.attachment is not None else ""
        attrs = dict(line.split("=", 1) for line in att.splitlines() if "=" in line)
        d = {"_t_ns": t, "_key": str(s.key_expr), "_encoding": str(s.encoding),
             "_attrs": attrs, "_len": len(raw), "_hex": raw.hex()}
        if len(raw) == ATTITUDE.size:
            v = ATTITUDE.unpack(raw)
            d.update(seq=v[0], source_seq=v[1], t_sample_ns=v[2], t_sample_publish_ns=v[3],
                     t_receive_ns=v[4], t_publish_ns=v[5], q=list(v[6:10]),
                     rate=list(v[10:13]), flags=v[13], compute_ns=v[14],
                     estimator=v[15].rstrip(b"\0").decode())
        f.write(json.dumps(d) + "\n")
        n += 1
print(f"zenoh_rx: {n} samples", file=sys.stderr)
