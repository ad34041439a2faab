"""Replay of the Intel Research Lab log (CARMEN) scan by scan, and a plot of the map and the
trajectory.

    python3 python/examples/replay_intel.py [LOG] [--mode hierarchical|paper|baseline]
        [--max-scans N] [--lidar-only] [--out intel.png]

LOG defaults to /work/shared/data/intel/intel.clf.bz2. With the Kümmerle relations next to
the log (intel.relations), prints the relations metric of the estimate and of the odometry.
The default system is fsg-cli's for logs, 'hierarchical' (local maps under a pose graph with
loop closing; the trajectory is the smoothed one); 'paper' is the paper's single EKF map.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import fsgslam


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", nargs="?", default="/work/shared/data/intel/intel.clf.bz2")
    ap.add_argument("--mode", default=fsgslam.DEFAULT_SYSTEM, choices=fsgslam.SYSTEMS)
    ap.add_argument("--max-scans", type=int, default=None)
    ap.add_argument("--lidar-only", action="store_true")
    ap.add_argument("--out", default="intel.png")
    args = ap.parse_args()
    log = Path(args.log)

    t0 = time.perf_counter()
    # The log made ready as `fsg-cli replay` makes it (range mode, range noise, scan rate,
    # mount, odometry at each scan, stamps that never go back), then one step per scan.
    prepared = fsgslam.prepare_log(log, mode=args.mode, lidar_only=args.lidar_only)
    slam = fsgslam.Pipeline(prepared.config)
    estimates, stamp_of, refused = [], {}, 0
    for n, s in enumerate(prepared):
        if args.max_scans is not None and n >= args.max_scans:
            break
        stamp_of[n] = s.stamp
        try:
            out = slam.step(s.ranges, s.angle_min, s.angle_increment, s.fed_stamp, s.odometry)
        except fsgslam.InputError:
            refused += 1
            continue
        estimates.extend(out.estimates)
    last = slam.finish()
    if last is not None:
        estimates.append(last)
    dt = time.perf_counter() - t0
    # With local maps, each scan's pose on its map's base as the optimised graph has it.
    poses = slam.smoothed_poses(estimates).reshape(-1, 3)
    stamps = np.array([stamp_of[e.index] for e in estimates])
    ends, _ = slam.map_segments()
    print(
        f"{log.name}: {len(stamps)} scans in {dt:.1f} s ({len(stamps) / dt:.0f} scans/s), "
        f"{refused} refused, map of {len(ends)} segments"
    )
    h = slam.hierarchy_stats()
    if h is not None:
        print(
            f"local maps: {h['maps']}, loop edges {h['loop_edges']} in use, "
            f"{h['loop_edges_rejected']} rejected"
        )

    rel = log.with_name(log.name.split(".clf")[0] + ".relations")
    if rel.exists():
        r = fsgslam.relations_error(rel, stamps, poses)
        t, a = r["translation_m"], r["rotation_deg"]
        print(
            f"relations ({r['relations']} matched, {r['unmatched']} unmatched): translation "
            f"{t['mean']:.3f} ± {t['std']:.3f} m, rotation {a['mean']:.2f} ± {a['std']:.2f} deg"
        )
        odo = _odometry(log, stamps)
        if odo is not None:
            r = fsgslam.relations_error(rel, *odo)
            t, a = r["translation_m"], r["rotation_deg"]
            print(f"odometry: translation {t['mean']:.3f} ± {t['std']:.3f} m, rotation {a['mean']:.2f} deg")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(9, 9))
    for e in ends:
        ax.plot([e[0], e[2]], [e[1], e[3]], color="tab:blue", lw=0.8)
    ax.plot(poses[:, 0], poses[:, 1], color="tab:red", lw=0.6, label="estimate")
    ax.set_aspect("equal")
    ax.set_title(f"fsgslam: {log.name}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend()
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"trajectory in {args.out}")


def _odometry(log: Path, stamps: np.ndarray):  # type: ignore[no-untyped-def]
    """The log's odometry at the scans whose stamps are given (as the estimate's)."""
    want = set(stamps.tolist())
    t, p = [], []
    for r in fsgslam.read_log(log):
        if isinstance(r, fsgslam.ScanRecord) and r.odometry is not None and r.stamp in want:
            t.append(r.stamp)
            p.append(r.odometry)
    return (np.array(t), np.array(p)) if t else None


if __name__ == "__main__":
    main()
