"""What the foreign receivers share: their command line (their own required flags, then
`--seconds` and `--out`) and the end of their run (SIGTERM, or `--seconds` elapsed)."""
import argparse
import signal
import time


def parse(*flags):
    """The command line: each of `flags` required, `--seconds` (default 60) and `--out`."""
    ap = argparse.ArgumentParser()
    for flag in flags:
        ap.add_argument(flag, required=True)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--out", required=True)
    return ap.parse_args()


class Run:
    """Catches SIGTERM; `going()` is true until it arrives or until `seconds` have passed
    since the first call (the receiver's READY)."""

    def __init__(self, seconds):
        self.seconds, self.end, self.stopped = seconds, None, False
        signal.signal(signal.SIGTERM, self._stop)

    def _stop(self, *_):
        self.stopped = True

    def going(self):
        if self.end is None:
            self.end = time.monotonic() + self.seconds
        return not self.stopped and time.monotonic() < self.end
