"""Per-scan cost of the pipeline through Python (one ``Pipeline.step`` call per scan, results
read back as numpy) against the same pipeline driven by a Rust loop over the same scans
(``Pipeline.step_many``: one call for the whole batch), in process CPU time (the machine may
be shared; wall time would count the other loads). The difference is the cost of the
bindings: argument checks, numpy views, the GIL release, the result objects.

    python3 python/bench_overhead.py [--scans N] [--repeat R]

Data: the simulator's ``corridor-people`` scans (LMS 200 words, 361 beams) and, when
/work/shared/data/intel exists, the first scans of the Intel log (ranges, 180 beams).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

# This folder holds the sources of fsgslam, not the built module: import the installed wheel.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
import fsgslam  # noqa: E402


def sim_data(n: int):
    sim = fsgslam.simulate("corridor-people", 1)
    cfg = sim.pipeline_config()
    frames = [f for _, f in zip(range(n), sim)]
    words = np.stack([f.words for f in frames])
    stamps = np.array([f.stamp for f in frames])
    odo = np.stack([f.odometry for f in frames])
    return "corridor-people (words)", cfg, words, stamps, odo, None


def intel_data(n: int):
    log = Path("/work/shared/data/intel/intel.clf.bz2")
    if not log.exists():
        return None
    recs = []
    for r in fsgslam.read_log(log):
        if isinstance(r, fsgslam.ScanRecord):
            recs.append(r)
            if len(recs) >= n:
                break
    cfg = fsgslam.PipelineConfig()
    cfg.sensor.range_mode = "80m"
    cfg.grid = cfg.grid.scaled_to_rate(fsgslam.scan_rate_hz(np.array([r.stamp for r in recs[:50]])))
    ranges = np.stack([r.ranges for r in recs]).astype(np.float64)
    stamps = np.maximum.accumulate(np.array([r.stamp for r in recs]))
    odo = np.stack([r.odometry for r in recs])
    return "intel (ranges)", cfg, ranges, stamps, odo, (recs[0].angle_min, recs[0].angle_increment)


def through_python(cfg, scans, stamps, odo, angles):
    pl = fsgslam.Pipeline(cfg)
    poses = []
    t0 = time.process_time()
    if angles is None:
        for w, t, o in zip(scans, stamps, odo):
            for e in pl.step_words(w, t, o).estimates:
                poses.append(e.pose)
    else:
        a0, da = angles
        for r, t, o in zip(scans, stamps, odo):
            for e in pl.step(r, a0, da, t, o).estimates:
                poses.append(e.pose)
    last = pl.finish()
    dt = time.process_time() - t0
    if last is not None:
        poses.append(last.pose)
    return dt, np.array(poses)


def in_rust(cfg, scans, stamps, odo, angles):
    pl = fsgslam.Pipeline(cfg)
    a0, da = angles if angles is not None else (0.0, 0.0)
    t0 = time.process_time()
    _, _, poses, skipped = pl.step_many(scans, stamps, odo, a0, da)
    last = pl.finish()
    dt = time.process_time() - t0
    assert skipped == 0
    if last is not None:
        poses = np.vstack([poses, last.pose])
    return dt, poses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for data in (sim_data(args.scans), intel_data(args.scans)):
        if data is None:
            print("intel: SKIPPED (no /work/shared/data/intel)")
            continue
        name, cfg, scans, stamps, odo, angles = data
        n = len(scans)
        # interleaved repetitions, best of each: both see the same machine load
        py, rs = [], []
        for _ in range(args.repeat):
            d, p_py = through_python(cfg, scans, stamps, odo, angles)
            py.append(d)
            d, p_rs = in_rust(cfg, scans, stamps, odo, angles)
            rs.append(d)
        assert np.array_equal(p_py, p_rs), "the two paths must give the same trajectory"
        t_py, t_rs = min(py) / n * 1e6, min(rs) / n * 1e6
        print(
            f"{name}: {n} scans; per scan through Python {t_py:.1f} µs, Rust loop {t_rs:.1f} µs; "
            f"overhead {t_py - t_rs:+.1f} µs = {100 * (t_py / t_rs - 1):+.1f} %"
        )


if __name__ == "__main__":
    main()
