#!/usr/bin/env python3
"""Worker processes beside a reader (docs/benchmarks.md, "With the read budget", processes).

usage: tools/bench-reader.py HEMOFLUX HEMOFLUX_WORKER [--jobs 3000] [--workers 8] [--runs 2]
       [--read-rate-mb R]

For each run, twice in turn: a fresh `hemoflux serve` on a new SQLite file (no token, loopback), a
sweep of JOBS probe jobs, WORKERS `hemoflux-worker` processes, and either nothing else or one
reader without the token looping `GET /v1/sweeps/1/results` for as long as the workers run. Prints
a Markdown row per run: the wall time from the workers' start to the sweep's last result, the jobs
a second, the reader's reads and bytes.
"""
import argparse
import json
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path


def status(url):
    with urllib.request.urlopen(f"{url}/v1/sweeps/1") as r:
        return json.load(r)


def run(args, reader):
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [args.hemoflux, "serve", "--db", str(Path(tmp) / "db.sqlite"), "--bind", "127.0.0.1:0",
               "--insecure-no-token", "--read-rate-mb", str(args.read_rate_mb)]
        serve = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            url = serve.stdout.readline().strip().removeprefix("listening on ")
            body = json.dumps({"kind": "probe", "work": [1e-6],
                               "seed": {"from": 0, "to": args.jobs - 1, "step": 1}}).encode()
            req = urllib.request.Request(f"{url}/v1/sweeps", data=body,
                                         headers={"Content-Type": "application/json"})
            urllib.request.urlopen(req).read()
            done = threading.Event()
            counts = [0, 0]

            def read_loop():
                while not done.is_set():
                    with urllib.request.urlopen(f"{url}/v1/sweeps/1/results") as r:
                        counts[1] += len(r.read())
                    counts[0] += 1

            t0 = time.monotonic()
            workers = [subprocess.Popen([args.worker, "--server", url, "--name", f"w{k}"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                        cwd=tmp) for k in range(args.workers)]
            thread = threading.Thread(target=read_loop) if reader else None
            if thread:
                thread.start()
            while not status(url)["complete"]:
                time.sleep(0.05)
            seconds = time.monotonic() - t0
            done.set()
            if thread:
                thread.join()
            for w in workers:
                w.kill()
                w.wait()
        finally:
            serve.kill()
            serve.wait()
    what = f"{counts[0]} reads ({counts[1] / 1e6:.1f} MB)" if reader else "none"
    print(f"| {what} | {seconds:.2f} | {args.jobs / seconds:.0f} |", flush=True)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("hemoflux")
    p.add_argument("worker")
    p.add_argument("--jobs", type=int, default=3000)
    p.add_argument("--workers", type=int, default=8)
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--read-rate-mb", type=float, default=4.0)
    args = p.parse_args()
    print("| reader | seconds | jobs/s |")
    print("|---|---|---|")
    for _ in range(args.runs):
        run(args, False)
        run(args, True)


if __name__ == "__main__":
    main()
