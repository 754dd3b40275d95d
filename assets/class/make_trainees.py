#!/usr/bin/env python3
"""Writes recorded scalpel trajectories for assets/class/class.yaml.

Each trainee follows a smooth path for the planned incision (40 mm along x at y = 0 on the
skin pad, 4 mm deep): plunge, cut, withdraw, sampled at 100 Hz like an optical or haptic
tracker, plus what real recordings carry:
  - tracker noise: 0.03 mm RMS white noise on each axis, 0.05 degrees on the orientation;
  - physiological tremor: a 9 Hz oscillation of 0.05 mm on y and z with a slow drift of phase;
  - and for some trainees a deliberate error (see TRAINEES).
Poses are written in the tracker's frame: world = R * tracker + T, with R a rotation of 90
degrees about z and T = (100, 50, -200) mm, the registration matrix class.yaml gives.
The blade is held upright (edge straight down, plane normal +y in the world): the rest blade of
a quaternion, so its world quaternion is the identity and the tracker's is R^-1.

Usage: python3 make_trainees.py [--out DIR] [--class N]
  without --class: the five built-in trainees (expert, resident, novice_deep, novice_offline,
  novice_slow) into DIR (default: this script's folder);
  with --class N: N trainees like the expert with different seeds (for the class benchmark).
python3 only, no third-party modules; the output is the same on every run (fixed seeds).
"""

import argparse
import json
import math
import os
import random

RATE_HZ = 100.0
DEPTH_MM = 4.0
X0, X1 = -20.5, 20.5          # plunge 0.5 mm before the plan's start, withdraw 0.5 mm after its end
LIFT_Z = 6.0                  # blade tip height above the skin before and after, mm
NOISE_MM = 0.03
NOISE_DEG = 0.05
TREMOR_MM = 0.05
TREMOR_HZ = 9.0
T_TRACKER = (100.0, 50.0, -200.0)

# name: (file format, seed, cut speed mm/s, extra depth mm over the middle third,
#        lateral offset mm, lifts mid-cut, pause s at mid-cut)
TRAINEES = {
    "expert":         ("csv",  1, 10.0, 0.0, 0.0, False, 0.0),
    "resident":       ("json", 2, 10.0, 0.0, 0.0, True,  0.6),
    "novice_deep":    ("csv",  3, 10.0, 1.5, 0.0, False, 0.0),
    "novice_offline": ("csv",  4, 10.0, 0.0, 3.0, False, 0.0),
    "novice_slow":    ("csv",  5,  6.0, 0.0, 0.0, False, 0.5),
}


def smoothstep(u):
    u = min(1.0, max(0.0, u))
    return u * u * (3.0 - 2.0 * u)


def extra_depth(x, extra):
    """The deliberate over-cut: `extra` mm over the middle third of the plan (x in
    [-20/3, 20/3]), ramped in and out over 1 mm."""
    a, b = -20.0 / 3.0, 20.0 / 3.0
    return extra * smoothstep((x - a) / 1.0 + 0.5) * smoothstep((b - x) / 1.0 + 0.5)


def path(speed, extra, offset, lift, pause):
    """The smooth world path as a list of (t, x, y, z): plunge 1 s, cut at `speed`, withdraw
    0.7 s; with `lift`, the blade leaves the tissue at x = 0 and re-enters (a second stroke);
    `pause` s held still at x = 0."""
    keys = [(0.0, X0, offset, LIFT_Z), (1.0, X0, offset, -DEPTH_MM)]
    t = 1.0
    mid = 0.0
    t += (mid - X0) / speed
    keys.append((t, mid, offset, -DEPTH_MM))
    if lift:
        keys += [(t + 0.4, mid, offset, 1.0), (t + 0.4 + pause, mid, offset, 1.0), (t + 0.8 + pause, mid, offset, -DEPTH_MM)]
        t += 0.8 + pause
    elif pause > 0:
        t += pause
        keys.append((t, mid, offset, -DEPTH_MM))
    t += (X1 - mid) / speed
    keys.append((t, X1, offset, -DEPTH_MM))
    keys.append((t + 0.7, X1, offset, LIFT_Z))
    samples = []
    n = int(math.floor(keys[-1][0] * RATE_HZ + 1e-9))
    for i in range(n + 1):
        ti = i / RATE_HZ
        k = 0
        while k + 2 < len(keys) and keys[k + 1][0] <= ti:
            k += 1
        (ta, xa, ya, za), (tb, xb, yb, zb) = keys[k], keys[k + 1]
        s = smoothstep((ti - ta) / (tb - ta))  # eased between keys: no jerk at the corners
        x, y, z = xa + s * (xb - xa), ya + s * (yb - ya), za + s * (zb - za)
        if z < 0:
            z -= extra_depth(x, extra)
        samples.append((ti, x, y, z))
    return samples


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def small_rotation(rng):
    """A random rotation of about NOISE_DEG degrees RMS per axis, as a unit quaternion."""
    h = [0.5 * math.radians(rng.gauss(0.0, NOISE_DEG)) for _ in range(3)]
    w = math.sqrt(max(0.0, 1.0 - sum(c * c for c in h)))
    return (w, h[0], h[1], h[2])


def to_tracker(p):
    """World mm to tracker mm: tracker = R^-1 (world - T), R = 90 degrees about z."""
    x, y, z = p[0] - T_TRACKER[0], p[1] - T_TRACKER[1], p[2] - T_TRACKER[2]
    return (y, -x, z)


def record(name, fmt, seed, speed, extra, offset, lift, pause):
    rng = random.Random(seed)
    phase = rng.uniform(0.0, 2.0 * math.pi)
    r_inv = (math.cos(math.pi / 4), 0.0, 0.0, -math.sin(math.pi / 4))  # R^-1: -90 degrees about z
    rows = []
    for t, x, y, z in path(speed, extra, offset, lift, pause):
        phase += rng.gauss(0.0, 0.02)
        tremor = TREMOR_MM * math.sin(2.0 * math.pi * TREMOR_HZ * t + phase)
        world = (x + rng.gauss(0.0, NOISE_MM), y + tremor + rng.gauss(0.0, NOISE_MM),
                 z + 0.6 * tremor + rng.gauss(0.0, NOISE_MM))
        q = quat_mul(r_inv, small_rotation(rng))
        rows.append((t, to_tracker(world), q))
    return rows


def write(rows, path_out, fmt):
    tmp = path_out + ".tmp"
    with open(tmp, "w") as f:
        if fmt == "csv":
            f.write("t,x,y,z,qw,qx,qy,qz\n")
            for t, p, q in rows:
                f.write("%.3f,%.4f,%.4f,%.4f,%.6f,%.6f,%.6f,%.6f\n" % ((t,) + p + q))
        else:
            samples = [{"t": round(t, 3), "tip": [round(c, 4) for c in p], "quaternion": [round(c, 6) for c in q]}
                       for t, p, q in rows]
            json.dump({"samples": samples}, f)
            f.write("\n")
    os.replace(tmp, path_out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--class", dest="count", type=int, default=0)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    if args.count > 0:
        for i in range(args.count):
            _, _, speed, extra, offset, lift, pause = TRAINEES["expert"]
            rows = record("t", "csv", 100 + i, speed, extra, offset, lift, pause)
            write(rows, os.path.join(args.out, "trainee_%02d.csv" % (i + 1)), "csv")
        return
    for name, spec in TRAINEES.items():
        fmt = spec[0]
        rows = record(name, *spec)
        write(rows, os.path.join(args.out, name + "." + fmt), fmt)


if __name__ == "__main__":
    main()
