"""A Foxglove WebSocket client that margbus did not write: Python `websockets` with the
`foxglove.sdk.v1` subprotocol. It subscribes to every advertised `margbus/…` channel and
writes one JSON line per message (topic, schema, log time, CLOCK_MONOTONIC receive time,
the decoded JSON) to `--out`, and one line per advertised channel, until SIGTERM or
`--seconds`."""
import asyncio
import json
import signal
import struct
import sys
import time

import websockets

from receiver import parse

a = parse("--url")


async def main():
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
    n = 0
    # the server may still be starting: retry the connection for a few seconds
    for _ in range(100):
        try:
            ws = await websockets.connect(a.url, subprotocols=["foxglove.sdk.v1"],
                                          max_size=None)
            break
        except OSError:
            await asyncio.sleep(0.05)
    else:
        sys.exit(f"foxglove_rx: cannot connect to {a.url}")
    print("READY", flush=True)
    subs = {}
    end = time.monotonic() + a.seconds
    with open(a.out, "w") as f:
        f.write(json.dumps({"_subprotocol": ws.subprotocol}) + "\n")
        while not stop.is_set() and time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), timeout=0.1)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(m, str):
                msg = json.loads(m)
                if msg.get("op") == "advertise":
                    req = []
                    for ch in msg["channels"]:
                        f.write(json.dumps({"_advertised": ch}) + "\n")
                        if ch["topic"].startswith("margbus/"):
                            sid = len(subs) + 1
                            subs[sid] = ch
                            req.append({"id": sid, "channelId": ch["id"]})
                    if req:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": req}))
                continue
            if m[0] != 0x01:  # only MessageData
                continue
            sid, log_time = struct.unpack_from("<IQ", m, 1)
            ch = subs[sid]
            f.write(json.dumps({
                "topic": ch["topic"], "schemaName": ch["schemaName"],
                "encoding": ch["encoding"], "log_time": log_time,
                "_t_ns": time.clock_gettime_ns(time.CLOCK_MONOTONIC),
                "data": json.loads(m[13:]),
            }) + "\n")
            n += 1
    await ws.close()
    print(f"foxglove_rx: {n} messages", file=sys.stderr)


asyncio.run(main())
