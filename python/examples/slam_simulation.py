"""SLAM on a simulator scenario and a plot of the map.

    python3 python/examples/slam_simulation.py [--scenario corridor-people] [--seed 1]
        [--mode hierarchical|paper|baseline] [--lidar-only] [--out map.png]

Prints the trajectory error against the simulator's ground truth; with matplotlib installed,
draws the map segments, the true walls, the estimated and true trajectories and the fuzzy
support grid around the last pose. With ``--mode hierarchical`` (the default: local maps under
a pose graph with loop closing) the trajectory is the smoothed one, and the plot shows the local
maps' bases and the loop edges instead of the grid (whose frame is the chain of local maps,
before the loop corrections).
"""

from __future__ import annotations

import argparse

import numpy as np

import fsgslam


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="corridor-people", choices=fsgslam.scenarios())
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mode", default=fsgslam.DEFAULT_SYSTEM, choices=fsgslam.SYSTEMS)
    ap.add_argument("--lidar-only", action="store_true")
    ap.add_argument("--out", default="map.png")
    args = ap.parse_args()

    run = fsgslam.run_scenario(args.scenario, args.seed, args.mode, args.lidar_only)
    assert run.truth is not None
    err = np.hypot(*(run.poses[:, :2] - run.truth[:, :2]).T)
    ends, covs = run.pipeline.map_segments()
    print(
        f"{args.scenario} (seed {args.seed}, {args.mode}): {len(run.stamps)} scans, "
        f"{len(run.ekf_steps)} EKF steps, map of {len(ends)} segments; position error "
        f"mean {err.mean():.3f} m, max {err.max():.3f} m, final {err[-1]:.3f} m"
    )
    if run.hierarchy is not None:
        h = run.hierarchy
        print(
            f"local maps: {h['maps']}, loop edges {h['loop_edges']} in use, "
            f"{h['loop_edges_rejected']} rejected"
        )

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return

    # The walls are in the world frame; the estimate in the frame of the first true pose.
    sim = fsgslam.simulate(args.scenario, args.seed)
    x0, y0, p0 = next(iter(sim)).true_pose
    walls = sim.walls()
    c, s = np.cos(p0), np.sin(p0)

    def rel(x, y):  # type: ignore[no-untyped-def]
        return c * (x - x0) + s * (y - y0), -s * (x - x0) + c * (y - y0)

    fig, ax = plt.subplots(figsize=(10, 7))
    grid = run.pipeline.grid()
    if run.hierarchy is not None:
        bases = run.pipeline.local_map_bases()
        ax.plot(bases[:, 0], bases[:, 1], "o", color="tab:purple", ms=3, label="local map bases")
        fr, to, _, active, _ = run.pipeline.loop_edges()
        for i, j, a in zip(fr, to, active):
            ax.plot(
                [bases[i, 0], bases[j, 0]],
                [bases[i, 1], bases[j, 1]],
                color="tab:green" if a else "tab:orange",
                lw=0.8,
                zorder=4,
            )
    elif grid.origin is not None:
        # The supported cells (mu_S > 0.3) of the grid's window around the last pose.
        support = grid.sets()["support"]
        rows, cols = np.nonzero(support > 0.3)
        ox, oy = grid.origin
        ax.scatter(
            ox + (cols + 0.5) * grid.cell_size,
            oy + (rows + 0.5) * grid.cell_size,
            c=support[rows, cols],
            cmap="Greens",
            vmin=0.0,
            vmax=1.0,
            s=4,
            marker="s",
            label="grid support (last window)",
            zorder=3,
        )
    for w in walls:
        xa, ya = rel(w[0], w[1])
        xb, yb = rel(w[2], w[3])
        ax.plot([xa, xb], [ya, yb], color="0.7", lw=3, solid_capstyle="round")
    for e in ends:
        ax.plot([e[0], e[2]], [e[1], e[3]], color="tab:blue", lw=1.5)
    ax.plot(run.truth[:, 0], run.truth[:, 1], "k--", lw=1, label="truth")
    ax.plot(run.poses[:, 0], run.poses[:, 1], color="tab:red", lw=1, label="estimate")
    ax.set_aspect("equal")
    ax.set_title(f"fsgslam: {args.scenario} (seed {args.seed}, {args.mode})")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend()
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"map in {args.out}")


if __name__ == "__main__":
    main()
