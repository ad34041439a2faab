#!/usr/bin/env python3
"""End-to-end replay throughput: scans per second of `fsg-cli replay --quiet`, including
reading and decoding the log and writing every output (results.mcap, TUM/KITTI, map, picture).

    python3 scripts/bench_replay.py [--fsg-cli target/release/fsg-cli] [--repeat 3]

Inputs: a simulator run written by `fsg-cli sim` (corridor-people, 2000 scans, ROS 2 MCAP), and,
when ../shared/data is there, the Intel CARMEN log and its `fsg-cli convert` MCAP. Prints one
line per input with the median wall time of the repeats, scans/s, and the load average (the
figures are only as good as the machine is idle)."""

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def bench(cli, log, out, repeat, extra):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run([cli, "replay", str(log), "--out", str(out), "--quiet", *extra])
        times.append(time.perf_counter() - t0)
    scans = json.loads((out / "summary.json").read_text())["scans"]
    t = statistics.median(times)
    return scans, t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fsg-cli", default=str(ROOT / "target" / "release" / "fsg-cli"))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    shared = Path(os.environ.get("FSG_SHARED", ROOT.parent / "shared"))
    intel = shared / "data" / "intel" / "intel.clf.bz2"
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        sim = d / "sim.mcap"
        run([a.fsg_cli, "sim", "corridor-people", str(sim), "--scans", "2000"])
        inputs = [("sim corridor-people, ROS 2 MCAP", sim, ["--range-mode", "8m"])]
        if intel.exists():
            conv = d / "intel.mcap"
            run([a.fsg_cli, "convert", str(intel), str(conv)])
            inputs += [("Intel, CARMEN .clf.bz2", intel, []), ("Intel, converted MCAP", conv, [])]
        else:
            print(f"SKIPPED: {intel} not found (the Intel rows)")
        for name, log, extra in inputs:
            scans, t = bench(a.fsg_cli, log, d / "out", a.repeat, extra)
            load = os.getloadavg()[0]
            print(f"{name:34} {scans:6d} scans  {t:7.2f} s  {scans / t:8.0f} scans/s  "
                  f"(median of {a.repeat}, load {load:.1f})")


if __name__ == "__main__":
    main()
