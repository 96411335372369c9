"""The `vqf` package run offline over a recording in the ../shared/data CSV layout: the
reference the live plug-in is checked against. Writes t_s,qw,qx,qy,qz (sensor -> ENU,
VQF's own frame), one row per input row.

    python offline_vqf.py RECORDING.csv OUT.csv
"""

import sys

import numpy as np
from vqf import VQF


def main() -> int:
    src, dst = sys.argv[1], sys.argv[2]
    data = np.genfromtxt(src, delimiter=",", names=True)
    t = data["t_s"]
    gyr = np.column_stack([data["gx"], data["gy"], data["gz"]])
    acc = np.column_stack([data["ax"], data["ay"], data["az"]])
    mag = np.column_stack([data["mx"], data["my"], data["mz"]])
    ts = float(t[1] - t[0])
    out = VQF(ts).updateBatch(np.ascontiguousarray(gyr), np.ascontiguousarray(acc), np.ascontiguousarray(mag))
    q = out["quat9D"]
    with open(dst, "w") as f:
        f.write("t_s,qw,qx,qy,qz\n")
        for k in range(len(t)):
            f.write(f"{float(t[k])!r},{float(q[k, 0])!r},{float(q[k, 1])!r},{float(q[k, 2])!r},{float(q[k, 3])!r}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
