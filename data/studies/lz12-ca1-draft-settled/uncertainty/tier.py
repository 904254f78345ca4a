#!/usr/bin/env python3
"""Do the draft tables' 90 % intervals of l contain the standard tier's answer?

Usage: tier.py HEMOFLUX OUT [DRAWS]

The settled draft grid (data/results/lz12-ca1-draft-settled.jsonl) has no start at z0 = 4.5; the
δz series at z0 = 4.5, δy = 0 ran on both tiers (data/collisions/lz12-ca1-{draft,standard}-
continued-numerics3/dz{1.5,2,2.5,3}). Table A is the grid with the draft series added, table B the
grid with the standard series added: they differ only where both tiers ran. A carries the study's
stated uncertainties (the lift's (ln xi, alpha) covariance from the study's assembled input, each
entry's late change as its deviation); B is solved plainly. For each hematocrit and D-bar the script
prints l of B, the median and 90 % interval of l from A, and whether B lies inside.

The tables are regridded here as `hemoflux_core::scene::table::regrid` does (per (dy, dz) column,
(distance of each body's final height from its wall, |Delta|) points interpolated linearly onto
z = 0.5 ... 5.5, held at the ends); the script first checks that this reproduces the study's own
table and deviations from the grid alone, to round-off.
"""
import json, math, os, subprocess, sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "../../../.."))
LZ = 12.0


def grid_entries():
    out = []
    for line in open(os.path.join(ROOT, "data/results/lz12-ca1-draft-settled.jsonl")):
        r = json.loads(line)
        s, o = r["spec"], r["output"]
        if s.get("kind") != "collision":
            continue
        out.append(entry(s["z0"], s["dy"], s["dz"], o))
    return out


def entry(z0, dy, dz, o):
    late = o.get("delta_change_late") or [0.0, 0.0]
    return dict(z0=z0, dy=dy, dz=dz, d=[o["delta_near_center"], o["delta_near_wall"]],
                zf=[o["z_final_near_center"], o["z_final_near_wall"]], late=late)


def series(tier):
    out = []
    for dz in ["1.5", "2", "2.5", "3"]:
        p = os.path.join(ROOT, f"data/collisions/lz12-ca1-{tier}-continued-numerics3/dz{dz}/summary.json")
        o = json.load(open(p))
        out.append(entry(4.5, 0.0, float(dz), o))
    return out


def interpolate(points, x):
    p = sorted(points)
    if not p:
        return 0.0
    if x <= p[0][0]:
        return p[0][1]
    if x >= p[-1][0]:
        return p[-1][1]
    k = next(i for i, q in enumerate(p) if q[0] >= x)
    a, b = p[k - 1], p[k]
    return a[1] + (x - a[0]) / (b[0] - a[0]) * (b[1] - a[1]) if b[0] > a[0] else b[1]


def regrid(entries, value):
    dys = sorted({e["dy"] for e in entries})
    dzs = sorted({e["dz"] for e in entries})
    top = max(e["z0"] for e in entries)
    z = [0.5 * k for k in range(1, int(top / 0.5 + 1e-9) + 1)]
    wall = lambda h: min(h, LZ - h)
    t = [[[[0.0] * len(dzs) for _ in dys] for _ in z] for _ in range(2)]
    for iy, y in enumerate(dys):
        for jz, d in enumerate(dzs):
            col = [e for e in entries if e["dy"] == y and e["dz"] == d]
            for body in range(2):
                pts = [(wall(e["zf"][body]), abs(value(e)[body])) for e in col]
                for k, zk in enumerate(z):
                    t[body][k][iy][jz] = interpolate(pts, zk)
    return dict(z=z, dy=dys, dz=dzs, near_center=t[0], near_wall=t[1])


def sigma(e):
    return [math.hypot(0.0, x) for x in e["late"]]


def largest_difference(a, b):
    return max(abs(x - y) for pa, pb in zip(a, b) for ra, rb in zip(pa, pb) for x, y in zip(ra, rb))


def main():
    hemoflux, out = sys.argv[1], sys.argv[2]
    draws = sys.argv[3] if len(sys.argv) > 3 else "200"
    os.makedirs(out, exist_ok=True)
    study = json.load(open(os.path.join(HERE, "input.json")))
    grid = grid_entries()
    own = regrid(grid, lambda e: e["d"])
    own_sigma = regrid(grid, sigma)
    for body in ["near_center", "near_wall"]:
        dt = largest_difference(own[body], study["tables"]["cc"][body])
        ds = largest_difference(own_sigma[body], study["uncertainty"]["tables"]["cc"][body])
        assert dt < 1e-12 and ds < 1e-12, (body, dt, ds)
    a_entries, b_entries = grid + series("draft"), grid + series("standard")
    cases = [(0.1, 0.006), (0.2, 0.014), (0.3, 0.02), (0.1, 0.014), (0.3, 0.014)]
    rows = []
    for ht, d_bar in cases:
        a = json.loads(json.dumps(study))
        a["tables"]["cc"] = regrid(a_entries, lambda e: e["d"])
        s = regrid(a_entries, sigma)
        a["uncertainty"]["tables"]["cc"] = dict(near_center=s["near_center"], near_wall=s["near_wall"])
        a["d_bar"], a["ht"] = d_bar, ht
        b = json.loads(json.dumps(a))
        b["tables"]["cc"] = regrid(b_entries, lambda e: e["d"])
        del b["uncertainty"]
        tag = f"ht{ht}-dbar{d_bar}"
        for name, inp in [("A", a), ("B", b)]:
            json.dump(inp, open(os.path.join(out, f"{name}-{tag}.json"), "w"))
        run = lambda name, extra: json.loads(subprocess.run(
            [hemoflux, "profile", os.path.join(out, f"{name}-{tag}.json"), "--out",
             os.path.join(out, f"{name}-{tag}"), "--json"] + extra,
            check=True, capture_output=True, text=True).stdout)
        sa = run("A", ["--uncertainty", draws, "--seed", "1"])
        sb = run("B", [])
        q = sa["uncertainty"]["quantities"]["cfl_thickness_a"]
        inside = q["low"] <= sb["cfl_thickness_a"] <= q["high"]
        rows.append((ht, d_bar, sa["cfl_thickness_a"], sb["cfl_thickness_a"], q, inside,
                     sa["uncertainty"]["solved"], sa["uncertainty"]["draws"]))
        print(f"Ht {ht} D̄ {d_bar}: l draft {sa['cfl_thickness_a']:.4f} a, standard-substituted "
              f"{sb['cfl_thickness_a']:.4f} a; draft median {q['median']:.4f}, 90 % [{q['low']:.4f}, "
              f"{q['high']:.4f}] ({sa['uncertainty']['solved']} of {draws} solved): "
              f"{'inside' if inside else 'OUTSIDE'}", flush=True)
    # Which stated uncertainty makes the interval: at Ht 20 %, D̄ = 0.014, each one alone.
    base = json.load(open(os.path.join(out, "A-ht0.2-dbar0.014.json")))
    for name, keep in [("lift only", "lift_covariance"), ("tables only", "tables")]:
        one = json.loads(json.dumps(base))
        one["uncertainty"] = {keep: base["uncertainty"][keep]}
        path = os.path.join(out, f"A-{keep}.json")
        json.dump(one, open(path, "w"))
        s = json.loads(subprocess.run(
            [hemoflux, "profile", path, "--out", os.path.join(out, f"A-{keep}"), "--json",
             "--uncertainty", draws, "--seed", "1"],
            check=True, capture_output=True, text=True).stdout)
        q = s["uncertainty"]["quantities"]["cfl_thickness_a"]
        print(f"Ht 0.2 D̄ 0.014, {name}: median {q['median']:.4f}, 90 % [{q['low']:.4f}, "
              f"{q['high']:.4f}] ({s['uncertainty']['solved']} of {draws} solved)", flush=True)
    covered = sum(r[5] for r in rows)
    print(f"covered: {covered} of {len(rows)}")
    json.dump([dict(ht=r[0], d_bar=r[1], l_draft=r[2], l_standard=r[3], interval=r[4], inside=r[5],
                    solved=r[6], draws=r[7]) for r in rows],
              open(os.path.join(out, "coverage.json"), "w"), indent=1)


main()
