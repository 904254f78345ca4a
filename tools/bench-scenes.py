#!/usr/bin/env python3
"""The scenes' speed, two builds side by side (docs/benchmarks.md, "The scenes, old beside new").

usage: tools/bench-scenes.py OLD_HEMOFLUX NEW_HEMOFLUX [--out DIR] [--only NAME ...]

Runs each case with both binaries, alternating, on this machine and prints a Markdown table: steps,
seconds, milliseconds per step (the report's own seconds over its steps; the lone references a
collision subtracts are timed apart), the ratio old/new, the whole case's seconds (the run's and
its references') and their ratio old/new, and the peak resident memory of each run
(from /usr/bin/time). The JSON reports are kept under --out for the accuracy comparison.
"""
import json
import subprocess
import sys
import time
from pathlib import Path

CASES = [
    ("lift draft, t* = 60", ["run", "lift", "--lz", "12", "--ca", "1", "--z0", "2", "--fidelity", "draft", "--t-star-max", "60"]),
    ("lift standard, 40 steps", ["run", "lift", "--lz", "12", "--ca", "1", "--z0", "2", "--fidelity", "standard", "--t-star-max", "0.66"]),
    ("cc draft, quick pair (near-wall cell at z = 1.5)", ["run", "collision", "--pair", "cc", "--lz", "12", "--ca", "1", "--z0", "4", "--dy", "0", "--dz", "2.5", "--dx", "4", "--dx-end", "4", "--fidelity", "draft"]),
    ("cc standard, quick pair (near-wall cell at z = 1.5)", ["run", "collision", "--pair", "cc", "--lz", "12", "--ca", "1", "--z0", "4", "--dy", "0", "--dz", "2.5", "--dx", "4", "--dx-end", "4", "--fidelity", "standard"]),
    ("cc draft, away from the wall (z0 = 5, δz = 1.5)", ["run", "collision", "--pair", "cc", "--lz", "12", "--ca", "1", "--z0", "5", "--dy", "0", "--dz", "1.5", "--dx", "4", "--dx-end", "4", "--fidelity", "draft"]),
    ("cc draft, δz series pass z0 = 4.5, δz = 2", ["run", "collision", "--pair", "cc", "--lz", "12", "--ca", "1", "--z0", "4.5", "--dy", "0", "--dz", "2", "--fidelity", "draft"]),
    ("cp draft, z0 = 4.5, δz = 2", ["run", "collision", "--pair", "cp", "--lz", "12", "--ca", "1", "--z0", "4.5", "--dy", "0", "--dz", "2", "--dx", "4", "--dx-end", "4", "--fidelity", "draft"]),
    ("pp draft, z0 = 4.5, δz = 2", ["run", "collision", "--pair", "pp", "--lz", "12", "--ca", "1", "--z0", "4.5", "--dy", "0", "--dz", "2", "--dx", "4", "--dx-end", "4", "--fidelity", "draft"]),
]


def slug(name):
    return "".join(c if c.isalnum() else "-" for c in name).strip("-")[:60]


def run(binary, args, out):
    t0 = time.monotonic()
    p = subprocess.run(
        ["/usr/bin/time", "-f", "%M", binary, *args, "--json"],
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - t0
    if p.returncode != 0:
        raise SystemExit(f"{binary} {' '.join(args)} failed:\n{p.stderr[-2000:]}")
    out.write_text(p.stdout)
    rss_kb = int(p.stderr.strip().splitlines()[-1])
    report = json.loads(p.stdout)
    return report, wall, rss_kb


def main():
    argv = sys.argv[1:]
    if len(argv) < 2:
        raise SystemExit(__doc__)
    old, new = argv[0], argv[1]
    out = Path("bench-scenes")
    only = []
    rest = argv[2:]
    while rest:
        flag = rest.pop(0)
        if flag == "--out":
            out = Path(rest.pop(0))
        elif flag == "--only":
            only.append(rest.pop(0))
        else:
            raise SystemExit(f"unknown argument {flag}")
    out.mkdir(parents=True, exist_ok=True)
    print("| case | steps old / new | ms per step old | ms per step new | old / new | references s old / new | whole s old / new | whole old / new | peak RSS MiB old / new |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, args in CASES:
        if only and not any(o in name for o in only):
            continue
        rows = {}
        for tag, binary in (("old", old), ("new", new)):
            rows[tag] = run(binary, args, out / f"{slug(name)}.{tag}.json")
        (ro, _, mo), (rn, _, mn) = rows["old"], rows["new"]
        ms = [1e3 * r["seconds"] / r["steps"] for r in (ro, rn)]
        refs = " / ".join(f"{r.get('lift_seconds', 0.0):.1f}" for r in (ro, rn)) if "lift_seconds" in ro else "—"
        whole = [r["seconds"] + r.get("lift_seconds", 0.0) for r in (ro, rn)]
        print(
            f"| {name} | {ro['steps']} / {rn['steps']} | {ms[0]:.1f} | {ms[1]:.1f} | {ms[0] / ms[1]:.2f} | {refs} "
            f"| {whole[0]:.1f} / {whole[1]:.1f} | {whole[0] / whole[1]:.2f} | {mo / 1024:.0f} / {mn / 1024:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
