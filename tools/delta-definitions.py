#!/usr/bin/env python3
"""Which definition of a collision's Δ settles: three candidates measured on stored passes
(docs/collision.md, "Definitions of Δ measured against each other").

usage: tools/delta-definitions.py RESULTS.jsonl LIFTS_DIR [--rows]

RESULTS.jsonl holds finished cc collisions as `hemoflux export` writes them (each output carries its
trajectory, one sample per time unit); LIFTS_DIR the lift cache its workers shared (the lone
trajectories the collisions subtracted, `lift-*.json`), e.g. data/results/lz12-ca1-draft-default.jsonl
and data/studies/lz12-ca1-draft-default/lifts. For every pass that separated (outcome
settled or unsettled) and each of its two bodies, each definition gives Δ at the end of the run and
its late change, the change over the second half of the separation (s from s_end/2 to s_end, as the
scene reports it); an entry is settled when |late change| ≤ max(0.01 a, 10 % of |Δ|), the scene's
rule. Printed: the count of unsettled entries per definition, and with --rows every entry.

The definitions:
- `equal-time`: the scene's, z − z_lone at equal times from the same start (seed §II.D);
- `lift-clock`: the time shift J(t) at which the lone trajectory (its 5-time-unit running mean,
  made monotone) reaches the pair's current height, mapped back to the height change the same shift
  gives at the pass, Z(t_c + J) − Z(t_c): Δ as a property of where on the lone lift the body sits;
- `tail-fit`: d(s) = Δ∞ + C/s fitted by least squares to the equal-time Δ over s ≥ 3 (the far
  field of a force-free body's disturbance, 1/r², integrated along the pass); its late change is
  Δ∞ fitted over s ≥ 3 against Δ∞ fitted over 3 ≤ s ≤ (3 + s_end)/2.
"""
import json
import os
import struct
import sys

ABSOLUTE, RELATIVE = 0.01, 0.10


def f64(bits):
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


def interp(x, xs, ys):
    """Linear interpolation of increasing xs, None outside."""
    if not xs or x < xs[0] or x > xs[-1]:
        return None
    lo, hi = 0, len(xs) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xs[hi] == xs[lo]:
        return ys[lo]
    w = (x - xs[lo]) / (xs[hi] - xs[lo])
    return ys[lo] + w * (ys[hi] - ys[lo])


def lone_trajectories(cache):
    lones = {}
    for name in os.listdir(cache):
        if not (name.startswith("lift-") and name.endswith(".json")):
            continue
        with open(os.path.join(cache, name)) as f:
            d = json.load(f)
        key = [f64(k) for k in d["key"]]
        # The key of a cell's lift: L_z, Ca, z0, then the tier (lift_cache.rs); platelets' keys
        # start with a tag word and are skipped.
        if len(key) < 3 or not 0 < key[0] < 1e3:
            continue
        lones[(round(key[0], 6), round(key[1], 6), round(key[2], 6))] = (
            [f64(k) for k in d["t"]],
            [f64(k) for k in d["z"]],
        )
    return lones


def running_envelope(t, z, width=5.0):
    """The running mean over `width` time units, made non-decreasing (for inversion)."""
    out, lo, hi, acc = [], 0, 0, 0.0
    for i in range(len(t)):
        while hi < len(t) and t[hi] <= t[i] + width / 2:
            acc += z[hi]
            hi += 1
        while t[lo] < t[i] - width / 2:
            acc -= z[lo]
            lo += 1
        out.append(acc / (hi - lo))
    for i in range(1, len(out)):
        out[i] = max(out[i], out[i - 1])
    return out


def fit_tail(ss, ds):
    """Least squares d = A + C/s; returns A."""
    n = len(ss)
    if n < 2:
        return None
    u = [1.0 / s for s in ss]
    su, suu = sum(u), sum(x * x for x in u)
    sd, sud = sum(ds), sum(x * y for x, y in zip(u, ds))
    det = n * suu - su * su
    if det == 0:
        return None
    return (suu * sd - su * sud) / det


def settled(value, late):
    return value is not None and late is not None and abs(late) <= max(ABSOLUTE, RELATIVE * abs(value))


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    rows = "--rows" in sys.argv
    if len(args) != 2:
        sys.exit(__doc__)
    results, cache = args
    lones = lone_trajectories(cache)
    with open(results) as f:
        lines = [json.loads(line) for line in f if line.strip()]
    counts = {"equal-time": 0, "lift-clock": 0, "tail-fit": 0}
    entries = falls = rises = 0
    for line_ in sorted(lines, key=lambda r: (r["spec"].get("z0", 0), r["spec"].get("dy", 0), r["spec"].get("dz", 0))):
        spec, out = line_["spec"], line_["output"]
        if spec.get("kind") != "collision" or spec.get("pair") != "cc":
            continue
        if out["outcome"]["kind"] not in ("settled", "unsettled"):
            continue
        tr = out["trajectory"]
        t = [p["t"] for p in tr]
        s = [p["separation"] for p in tr]
        end = max(s)
        after = [i for i in range(len(s)) if s[i] > -1.0]
        first = next(i for i in range(1, len(s)) if s[i] >= 0)
        t_pass = t[first - 1] + (0 - s[first - 1]) * (t[first] - t[first - 1]) / (s[first] - s[first - 1])
        line = []
        for which, z_key, d_key, start, sign in (
            ("c", "z_near_center", "delta_near_center", spec["z0"], 1.0),
            ("w", "z_near_wall", "delta_near_wall", spec["z0"] - spec["dz"], -1.0),
        ):
            entries += 1
            d = [p[d_key] for p in tr]
            sa = [s[i] for i in after]
            da = [d[i] for i in after]
            # equal-time: the scene's own.
            eq, eq_mid = interp(end, sa, da), interp(end / 2, sa, da)
            eq_late = eq - eq_mid
            falls += which == "c" and eq_late < 0
            rises += which == "w" and eq_late > 0
            # lift-clock.
            lone = lones.get((round(spec["lz"], 6), round(spec["ca"], 6), round(start, 6)))
            clock, clock_late = None, None
            if lone:
                lt, lz = lone
                env = running_envelope(lt, lz)
                z_pass = interp(t_pass, lt, env)

                def mapped(i):
                    tl = interp(tr[i][z_key], env, lt)
                    if tl is None or z_pass is None:
                        return None
                    z = interp(t_pass + tl - t[i], lt, env)
                    return None if z is None else sign * (z - z_pass)

                cs = [(s[i], mapped(i)) for i in after]
                if all(c is not None for _, c in cs):
                    xs, ys = [c[0] for c in cs], [c[1] for c in cs]
                    clock = interp(end, xs, ys)
                    clock_late = clock - interp(end / 2, xs, ys)
            # tail-fit.
            far = [(x, y) for x, y in zip(sa, da) if x >= 3.0]
            mid = (3.0 + end) / 2
            whole = fit_tail([x for x, _ in far], [y for _, y in far])
            half = fit_tail([x for x, _ in far if x <= mid], [y for x, y in far if x <= mid])
            tail_late = None if whole is None or half is None else whole - half
            for name, value, late in (
                ("equal-time", eq, eq_late),
                ("lift-clock", clock, clock_late),
                ("tail-fit", whole, tail_late),
            ):
                counts[name] += not settled(value, late)
            line.append((which, eq, eq_late, clock, clock_late, whole, tail_late))
        if rows:
            head = f"z0 {spec['z0']:.1f} dy {spec['dy']:.1f} dz {spec['dz']:.1f}"
            cells = []
            for which, *v in line:
                cells.append(
                    which + " " + " ".join("   -   " if x is None else f"{x:+.4f}" for x in v)
                )
            print(head, " | ".join(cells))
    print(f"{entries} entries (two bodies per pass); unsettled by the scene's rule:")
    for name, n in counts.items():
        print(f"  {name:11s} {n}")
    print(
        f"equal-time late change: near-center Δ falls in {falls} of {entries // 2} passes, "
        f"near-wall Δ rises in {rises}"
    )
    print("lone lifts: rate (a γ̇c, over ±5 time units) where each first reaches a height above its")
    print("start, and when; and the range of its rate over consecutive five-unit windows")
    for (lz, ca, z0), (t, z) in sorted(lones.items()):
        cells = []
        for h in (3.0, 3.5, 4.0, 4.5, 4.8, 5.0):
            i = next((k for k in range(len(z)) if z[k] >= h), None)
            if i is None or z[0] >= h:
                cells.append("        -       ")
                continue
            lo = max(0, next(k for k in range(len(t)) if t[k] >= t[i] - 5.0))
            hi = max(k for k in range(len(t)) if t[k] <= t[i] + 5.0)
            cells.append(f"{(z[hi] - z[lo]) / (t[hi] - t[lo]):.4f} @ t {t[i]:5.1f}")
        window = [(z[k + 20] - z[k]) / (t[k + 20] - t[k]) for k in range(0, len(t) - 20, 20)]
        print(
            f"  L_z {lz:g} Ca {ca:g} z0 {z0:g}: z = 3, 3.5, 4, 4.5, 4.8, 5: " + ", ".join(cells)
            + f"; five-unit rates from {min(window):+.4f} to {max(window):+.4f}"
        )


if __name__ == "__main__":
    main()
