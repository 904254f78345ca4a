#!/usr/bin/env python3
"""Perturbations of this study's theory input, each solved at D̄ = 0 (docs/collision.md, "What
decides D̄ = 0 on the settled tables").

    python3 perturb.py HEMOFLUX_BINARY [WORKDIR [D_BAR]]

Writes one input per variant into WORKDIR (default ./perturbed), runs `hemoflux profile` on each at
Ht 10, 20 and 30 % (with D̄ = D_BAR, default 0), and prints a Markdown table: per hematocrit the cell-free layer l (a) where the
profile solves, else where the solve failed (z of the first volume fraction over packing, or the
smallest D̄ the continuation reached).
"""
import copy
import json
import os
import re
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
BASE = json.load(open(os.path.join(HERE, "theory-input.json")))
T0 = BASE["tables"]["cc"]
KEYS = ("near_center", "near_wall")


def entries(f):
    """Applies f(key, iz, iy, k, value) -> value to every entry."""
    e = copy.deepcopy(BASE)
    t = e["tables"]["cc"]
    for key in KEYS:
        for iz in range(len(t["z"])):
            for iy in range(len(t["dy"])):
                for k in range(len(t["dz"])):
                    t[key][iz][iy][k] = f(key, iz, iy, k, t[key][iz][iy][k])
    return e


def rows(f):
    """Applies f(key, iz, iy, row) -> row to every δz row."""
    e = copy.deepcopy(BASE)
    t = e["tables"]["cc"]
    for key in KEYS:
        for iz in range(len(t["z"])):
            for iy in range(len(t["dy"])):
                t[key][iz][iy] = f(key, iz, iy, list(t[key][iz][iy]))
    return e


def lift(xi=None, alpha=None, scale=1.0):
    e = copy.deepcopy(BASE)
    if xi is not None:
        e["lift"]["xi"] = xi
    if alpha is not None:
        e["lift"]["alpha"] = alpha
    e["lift"]["xi"] *= scale
    return e


def envelope(row):
    """The smallest non-increasing function of δz above the row."""
    out, m = [], 0.0
    for v in reversed(row):
        m = max(m, v)
        out.append(m)
    return out[::-1]


def lower_envelope(row):
    out, m = [], float("inf")
    for v in row:
        m = min(m, v)
        out.append(m)
    return out


def isotonic(row):
    """Least-squares non-increasing fit (pool adjacent violators)."""
    stack = []
    for v in row:
        stack.append([v, 1])
        while len(stack) > 1 and stack[-2][0] < stack[-1][0]:
            v2, n2 = stack.pop()
            v1, n1 = stack.pop()
            stack.append([(v1 * n1 + v2 * n2) / (n1 + n2), n1 + n2])
    return [v for v, n in stack for _ in range(n)]


def other(key):
    return KEYS[1] if key == KEYS[0] else KEYS[0]


def symmetric(source):
    """Both bodies given `source`'s Δ: "near_center", "near_wall" or "mean"."""

    def f(key, iz, iy, k, v):
        c, w = T0["near_center"][iz][iy][k], T0["near_wall"][iz][iy][k]
        return {"near_center": c, "near_wall": w, "mean": 0.5 * (c + w)}[source]

    return entries(f)


def held(from_z, at_or_above):
    """Rows at z >= at_or_above replaced by the row at from_z."""
    src = T0["z"].index(from_z)

    def f(key, iz, iy, row):
        return list(T0[key][src][iy]) if T0["z"][iz] >= at_or_above else row

    return rows(f)


def z_uniform(pick):
    """Every row the z = 4 row, the bodies' Δ chosen by pick(c, w) -> (c', w')."""
    src = T0["z"].index(4.0)

    def f(key, iz, iy, k, v):
        c, w = T0["near_center"][src][iy][k], T0["near_wall"][src][iy][k]
        return pick(c, w)[KEYS.index(key)]

    return entries(f)


VARIANTS = [
    ("the study's input", "as shipped", copy.deepcopy(BASE)),
    ("lift", "the seed's L_z = 12 law (ξ 0.067, α 1.3)", lift(0.067, 1.3)),
    ("lift", "ξ × 0.5", lift(scale=0.5)),
    ("lift", "ξ × 0.25", lift(scale=0.25)),
    ("magnitude", "every Δ × 0.8", entries(lambda *a: 0.8 * a[-1])),
    ("magnitude", "every Δ × 1.3", entries(lambda *a: 1.3 * a[-1])),
    ("magnitude", "every Δ × 2", entries(lambda *a: 2.0 * a[-1])),
    ("near the center", "receding zeros (δz 0.5, z ≥ 4) given the z = 4 values",
     entries(lambda key, iz, iy, k, v: T0[key][T0["z"].index(4.0)][iy][k]
             if (k == 0 and v == 0.0 and T0["z"][iz] >= 4.0) else v)),
    ("near the center", "the largest entry (Δ_w 0.521, δz 1, δy 0) capped at 0.192",
     entries(lambda key, iz, iy, k, v: min(v, 0.192) if (key == "near_wall" and iy == 0 and k == 1) else v)),
    ("near the center", "rows z ≥ 4.5 held at the z = 4 row", held(4.0, 4.5)),
    ("near the center", "rows z ≥ 5 held at the z = 4.5 row", held(4.5, 5.0)),
    ("shape in δz", "each row's upper non-increasing envelope", rows(lambda k, iz, iy, r: envelope(r))),
    ("shape in δz", "each row's lower non-increasing envelope", rows(lambda k, iz, iy, r: lower_envelope(r))),
    ("shape in δz", "each row's least-squares non-increasing fit", rows(lambda k, iz, iy, r: isotonic(r))),
    ("symmetry", "Δ_w := Δ_c", symmetric("near_center")),
    ("symmetry", "Δ_c := Δ_w", symmetric("near_wall")),
    ("symmetry", "both := their mean", symmetric("mean")),
    ("z-uniform (the z = 4 row everywhere)", "as measured", z_uniform(lambda c, w: (c, w))),
    ("z-uniform", "both := their mean", z_uniform(lambda c, w: (0.5 * (c + w),) * 2)),
    ("z-uniform", "Δ_c and Δ_w swapped", z_uniform(lambda c, w: (w, c))),
]


def outcome(text, ht):
    for line in text.splitlines():
        if line.startswith(f"Ht {ht:.3f}:"):
            return re.search(r"cell-free layer (-?[0-9.]+) a", line).group(1)
        if line.startswith(f"error: Ht {ht}:"):
            if m := re.search(r"solve down to D̄ = ([0-9.e-]+)", line):
                return f"to D̄ {float(m.group(1)):.1e}"
            if m := re.search(r"at z = ([0-9.]+) a exceeds", line):
                return f"> 1 at z {m.group(1)}"
            return "fails"
    return "?"


def main():
    binary = sys.argv[1]
    work = sys.argv[2] if len(sys.argv) > 2 else "perturbed"
    d_bar = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    os.makedirs(work, exist_ok=True)
    print("| group | variant | Ht 10 % | Ht 20 % | Ht 30 % |")
    print("|---|---|---|---|---|")
    for n, (group, name, e) in enumerate(VARIANTS):
        path = os.path.join(work, f"variant-{n:02}.json")
        e["d_bar"] = d_bar
        json.dump(e, open(path, "w"))
        r = subprocess.run([binary, "profile", path, "--ht", "0.1,0.2,0.3", "--out",
                            os.path.join(work, f"out-{n:02}")], capture_output=True, text=True)
        text = r.stdout + r.stderr
        print(f"| {group} | {name} | " + " | ".join(outcome(text, h) for h in (0.1, 0.2, 0.3)) + " |")


if __name__ == "__main__":
    main()
