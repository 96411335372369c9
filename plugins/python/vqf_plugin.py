"""margbus estimator plug-in in Python: VQF (the `vqf` package) over iceoryx2.

Subscribes to margbus/marg, runs VQF (9D, default parameters) on every sample and publishes
the Attitude payload on margbus/attitude/<name> (default vqf-py), notifying event id 1, as
every margbus estimator does. A new ingest stream (STREAM_START) restarts the filter.

    python vqf_plugin.py [--domain margbus] [--name vqf-py] [--seconds S] [--out DIR]

Prints READY once its ports are open; on SIGINT/SIGTERM (or after --seconds) writes
estimator_<name>.json into --out and exits 0.
"""

import argparse
import json
import os
import sys

import numpy as np
import iceoryx2 as iox2
from vqf import VQF

import margbus


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default="margbus")
    ap.add_argument("--name", default="vqf-py")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    if not (0 < len(a.name) <= 16):
        print(f"vqf_plugin: --name `{a.name}`: 1-16 characters", file=sys.stderr)
        return 2

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    try:
        node = margbus.node(a.domain, f"margbus-estimator-{a.name}")
        marg, marg_event = margbus.open_marg(node)
        att, att_event = margbus.open_attitude(node, a.name)
    except Exception as e:  # iceoryx2 raises its own exception types
        print(f"vqf_plugin: cannot open the margbus services: {e!r} (is the ingest running, "
              f"from margbus built with iceoryx2 {iox2.__name__} 0.10.0?)", file=sys.stderr)
        return 2
    sub = marg.subscriber_builder().create()
    listener = marg_event.listener_builder().create()
    pub = att.publisher_builder().create()
    notifier = att_event.notifier_builder().create()
    event_id = iox2.EventId.new(margbus.EVENT_SAMPLE)
    name_field = (a.name.encode() + b"\0" * 16)[:16]
    print("READY", flush=True)

    filt = None
    seq = received = published = gaps = restarts = 0
    last_src = None
    start = margbus.now_ns()
    end = None if a.seconds is None else start + int(a.seconds * 1e9)
    wait = iox2.Duration.from_millis(20)
    gyr = np.zeros(3)
    acc = np.zeros(3)
    mag = np.zeros(3)
    try:
        while end is None or margbus.now_ns() < end:
            node.wait(iox2.Duration.from_millis(0))  # raises on SIGINT/SIGTERM
            listener.timed_wait(wait)
            while True:
                sample = sub.receive()
                if sample is None:
                    break
                s = sample.payload().contents
                t_recv = margbus.now_ns()
                received += 1
                start_flag = bool(s.validity & margbus.STREAM_START)
                if last_src is not None and not start_flag and s.seq <= last_src and s.seq != 0:
                    continue  # sequence going backwards: refused, as margbus receivers do
                if last_src is not None and s.seq > last_src + 1:
                    gaps += s.seq - last_src - 1
                flags = 0
                if filt is None or start_flag or (last_src is not None and s.seq < last_src):
                    if filt is not None:
                        restarts += 1
                        flags |= margbus.STREAM_RESTART
                    filt = VQF(s.period_ns * 1e-9)
                last_src = s.seq
                gyr[:] = s.gyro_rad_s
                acc[:] = s.specific_force_m_s2
                mag[:] = s.mag_ut
                t0 = margbus.now_ns()
                filt.update(gyr, acc, mag)
                q = margbus.enu_to_ned(filt.getQuat9D())
                compute = margbus.now_ns() - t0
                out = margbus.Attitude(
                    seq=seq,
                    source_seq=s.seq,
                    t_sample_ns=s.t_sample_ns,
                    t_sample_publish_ns=s.t_publish_ns,
                    t_receive_ns=t_recv,
                    t_publish_ns=0,
                    flags=flags | margbus.ATTITUDE_VALID | margbus.HEADING_VALID,
                    compute_ns=min(compute, 2**32 - 1),
                )
                out.q_body_to_ned[:] = q
                out.rate_rad_s[:] = [v if np.isfinite(v) else 0.0 for v in s.gyro_rad_s]
                out.estimator[:] = name_field
                del sample
                loan = pub.loan_uninit()
                out.t_publish_ns = margbus.now_ns()
                loan.write_payload(out).send()
                notifier.notify_with_custom_event_id(event_id)
                seq += 1
                published += 1
    except (iox2.NodeWaitFailure, iox2.ListenerWaitError):
        pass  # SIGINT/SIGTERM (iceoryx2 turns them into these)
    summary = {
        "process": "estimator",
        "name": a.name,
        "filter": "vqf (python package)",
        "samples_received": received,
        "attitudes_published": published,
        "sequence_gaps": gaps,
        "stream_restarts": restarts,
    }
    print(f"vqf_plugin[{a.name}]: {received} samples received, {published} attitudes published, "
          f"{gaps} gaps", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, f"estimator_{a.name}.json"), "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
