"""Synthetic MARG recordings in ../shared/data's CSV layout, for checking a filter on motions
it was never tuned on.

Ten trials, each a rest of 26-40 s, 90 s of motion and a 20 s rest, at BROAD's 285.7 Hz:
smooth random rotation (sums of sines), with or without translational acceleration, rests
in the motion, taps, a magnet carried with the sensor, a disturbance fixed in the room, and
two other places on earth (field 30 uT at 40 deg dip, 55 uT at 75 deg). Each has its own
constant gyro bias (0.1-0.5 deg/s per axis) and white noise on every sensor. The truth is
exact (sensor -> ENU, as the real recordings' optical truth), so the figures are the
filters' own error.

    plugins/python/.venv/bin/python bench/synthetic/make_recordings.py target/synthetic
    target/release/margbus-bench accuracy --data target/synthetic --filters afcf-plus,vqf \
        [--start-after-motion S]

The seeds are fixed: the same files every time.
"""
import sys
import numpy as np

FS = 285.7142857142857
DT = 1 / FS


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def sines(rng, t, fmin, fmax, rms, k=6):
    """Three axes, each a sum of k sines of random frequency and phase, of the given RMS."""
    out = np.zeros((len(t), 3))
    for ax in range(3):
        for _ in range(k):
            f, ph = rng.uniform(fmin, fmax), rng.uniform(0, 2 * np.pi)
            out[:, ax] += rms * np.sqrt(2 / k) * np.sin(2 * np.pi * f * t + ph)
    return out


def trial(path, seed, w_rms, w_band, a_rms, breaks=False, taps=False, carried=0.0, room=0.0,
          dip=64.0, field=49.0):
    rng = np.random.default_rng(seed)
    t0, moving_s, rest_s = rng.uniform(26, 40), 90.0, 20.0
    t = np.arange(int((t0 + moving_s + rest_s) * FS)) * DT
    tm = t - t0  # time into the motion
    env = np.clip(tm, 0, 1) * np.clip(moving_s - tm, 0, 1)  # 1 s ramps in and out
    if breaks:  # 10 s of motion, 5 s still, with 0.5 s ramps
        ph = tm % 15.0
        env *= np.clip(ph / 0.5, 0, 1) * np.clip((10.0 - ph) / 0.5, 0, 1)
    w = sines(rng, t, *w_band, w_rms) * env[:, None]
    a_enu = sines(rng, t, 0.3, 2.0, a_rms) * env[:, None]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    tilt, yaw = np.radians(rng.uniform(0, 20)), rng.uniform(-np.pi, np.pi)
    q = qmul(np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]),
             np.array([np.cos(tilt / 2), *(np.sin(tilt / 2) * axis)]))
    bias = rng.uniform(0.1, 0.5, 3) * rng.choice([-1, 1], 3) * np.pi / 180
    h_enu = field * np.array([0, np.cos(np.radians(dip)), -np.sin(np.radians(dip))])
    g_up = np.array([0, 0, 9.81])
    carried_v = rng.normal(size=3)
    carried_v *= carried / np.linalg.norm(carried_v)
    room_v = rng.normal(size=3)
    room_v *= room / np.linalg.norm(room_v)
    with open(path, 'w') as out:
        out.write('t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement\n')
        for k in range(len(t)):
            r = rot(q)
            f = r.T @ (a_enu[k] + g_up)
            moving = 0 <= tm[k] < moving_s
            if taps and moving and (tm[k] - 0.7) % 2.0 < 0.02:  # a 20 ms knock every 2 s
                f = f + rng.normal(size=3) * 25
            h = h_enu + (room_v if room and moving and tm[k] % 30 > 18 else 0)
            h = r.T @ h + (carried_v if carried and moving and tm[k] % 40 < 25 else 0)
            row = [t[k], *(w[k] + bias + rng.normal(size=3) * 0.004),
                   *(f + rng.normal(size=3) * 0.03), *(h + rng.normal(size=3) * 0.25), *q]
            mask = 1 if 0 <= tm[k] < moving_s + 5 else 0
            out.write(','.join(f'{v:.9g}' for v in row) + f',{mask}\n')
            th = w[k] * DT  # the true rate, body frame, over one sample
            n = np.linalg.norm(th)
            if n > 0:
                q = qmul(q, np.array([np.cos(n / 2), *(th / n * np.sin(n / 2))]))
                q /= np.linalg.norm(q)


TRIALS = [
    # name, seed, rotation RMS rad/s, its band Hz, translational RMS m/s², options
    ('s01_slow_rotation', 1, 0.8, (0.05, 0.5), 0.0, {}),
    ('s02_fast_rotation', 2, 2.5, (0.1, 1.0), 0.0, {}),
    ('s03_slow_rotation_with_breaks', 3, 0.8, (0.05, 0.5), 0.0, {'breaks': True}),
    ('s04_slow_translation', 4, 0.6, (0.05, 0.5), 1.5, {}),
    ('s05_fast_translation', 5, 1.0, (0.1, 0.8), 4.0, {}),
    ('s06_tapping', 6, 0.8, (0.05, 0.5), 0.5, {'taps': True}),
    ('s07_attached_magnet', 7, 1.5, (0.1, 0.8), 0.0, {'carried': 15.0}),
    ('s08_stationary_magnet', 8, 1.0, (0.05, 0.5), 0.0, {'room': 20.0}),
    ('s09_fast_rotation_low_dip', 9, 2.0, (0.1, 1.0), 1.0, {'dip': 40.0, 'field': 30.0}),
    ('s10_slow_rotation_high_dip', 10, 0.8, (0.05, 0.5), 0.5, {'dip': 75.0, 'field': 55.0}),
]

if __name__ == '__main__':
    if len(sys.argv) != 2:
        sys.exit('usage: make_recordings.py OUT_DIR')
    import os
    os.makedirs(sys.argv[1], exist_ok=True)
    for name, seed, w_rms, band, a_rms, opts in TRIALS:
        trial(os.path.join(sys.argv[1], name + '.csv'), seed, w_rms, band, a_rms, **opts)
        print(name)
