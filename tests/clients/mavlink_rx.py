"""A MAVLink receiver that margbus did not write: pymavlink decodes whatever arrives on
`--listen` for `--seconds` and writes one JSON line per message (CLOCK_MONOTONIC receive
time, type, fields) to `--out`, until SIGTERM."""
import json
import sys
import time

from pymavlink import mavutil

from receiver import Run, parse

a = parse("--listen")
run = Run(a.seconds)
conn = mavutil.mavlink_connection(a.listen, dialect="common", source_system=255)
print("READY", flush=True)
n = 0
with open(a.out, "w") as f:
    while run.going():
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is None:
            continue
        t = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        d = m.to_dict()
        d["_t_ns"] = t
        d["_sysid"] = m.get_srcSystem()
        d["_compid"] = m.get_srcComponent()
        d["_mavlink2"] = m.get_msgbuf()[0] == 0xFD
        f.write(json.dumps(d) + "\n")
        n += 1
print(f"mavlink_rx: {n} messages", file=sys.stderr)
