#!/usr/bin/env python3
"""The lift velocity of one cell at every height of the channel, from the lone trajectories the
settled grid's passes subtracted (docs/lift.md, "The lift at every height").

    python3 lift-by-height.py [LIFTS_DIR ...]

Each `lift-*.json` of the lift cache (default: ./lifts of this study and the adaptive study's standard
ones) is a lone cell released at rest in the L_z = 12, Ca = 1 channel and followed as far as a pass
needed it. Its key holds, as f64 bit patterns, L_z, Ca, z0, the wall spacing, the tolerance, the
repulsion range and the largest step, then the mesh level. For each trajectory this prints the mean
lift velocity dz/dt* over windows of 10 units of t* = ∫ γ̇0 dt (γ̇0 = |1 − 2z/L_z|, the trapezoidal
rule over the samples), each at the window's mean height, and beside them seed eq. 12 with the seed's
L_z = 12 law (ξ 0.069, α 1.3) and with the study's (ξ 0.0339, α 0.433, fitted over t* 2–60 from z0 = 2).
"""
import glob
import json
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
LZ = 12.0
WINDOW = 10.0


def f64(bits):
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


def load(path):
    d = json.load(open(path))
    t = [f64(x) for x in d["t"]]
    z = [f64(x) for x in d["z"]]
    key = d["key"]
    z0, level = f64(key[2]), key[7]
    ts = [0.0]
    for k in range(1, len(t)):
        g0, g1 = abs(1 - 2 * z[k - 1] / LZ), abs(1 - 2 * z[k] / LZ)
        ts.append(ts[-1] + 0.5 * (g0 + g1) * (t[k] - t[k - 1]))
    return z0, level, ts, z


def windows(ts, z):
    out, a = [], 0.0
    while True:
        i = next((k for k, x in enumerate(ts) if x >= a), None)
        j = next((k for k, x in enumerate(ts) if x >= a + WINDOW), None)
        if i is None or j is None:
            return out
        out.append((0.5 * (z[i] + z[j]), (z[j] - z[i]) / (ts[j] - ts[i])))
        a += WINDOW


def main():
    dirs = sys.argv[1:] or [
        os.path.join(HERE, "lifts"),
        os.path.join(HERE, "..", "lz12-ca1-adaptive-settled", "lifts"),
    ]
    runs = sorted(
        (load(p) for d in dirs for p in glob.glob(os.path.join(d, "lift-*.json"))),
        key=lambda r: (r[1], r[0]),
    )
    for z0, level, ts, z in runs:
        tier = {2: "draft", 3: "standard"}.get(level, f"level {level}")
        w = windows(ts, z)
        if not w:
            continue
        mean = sum(v for _, v in w) / len(w)
        cells = " ".join(f"{zm:.2f}:{v:.4f}" for zm, v in w[:12])
        print(f"{tier} z0 = {z0}: t* to {ts[-1]:.0f}, z {z[0]:.2f} → {z[-1]:.2f}; "
              f"mean of windows {mean:.4f}; z:dz/dt* {cells}")
    for name, xi, alpha in (("seed", 0.069, 1.3), ("study", 0.0339, 0.433)):
        law = " ".join(f"{h}:{xi * h ** -alpha:.4f}" for h in (2, 2.5, 3, 3.5, 4, 4.5, 5, 5.5))
        print(f"{name}'s law ξ z^-α: {law}")


if __name__ == "__main__":
    main()
