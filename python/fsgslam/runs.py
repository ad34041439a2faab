"""Whole runs: a simulator scenario or a log through the pipeline, driven as ``fsg-cli demo`` and
``fsg-cli replay`` drive it, with the results collected as numpy arrays.

Only the driving is here (which configuration, which stamps, which records); every algorithm
runs in the native pipeline.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Optional, Union

import numpy as np
import numpy.typing as npt

from ._native import (
    EkfStep,
    Estimate,
    InputError,
    Pipeline,
    prepare_log,
    simulate,
)


@dataclass
class Run:
    """Everything a run produced, one row per scan that got an estimate, in scan order."""

    #: Name of the input (scenario or file).
    input: str
    #: The pipeline after the run (its map, grid and configuration).
    pipeline: Pipeline
    #: Time stamps (N,) (s): each scan's own.
    stamps: npt.NDArray[np.float64]
    #: The final robot poses (N, 3) ``[x, y, phi]`` in the frame of the first pose (m, m, rad):
    #: with local maps (hierarchical SLAM) each scan's local pose on its map's base as the
    #: global level has it at the end (``Pipeline.smoothed_pose``), the trajectory ``fsg-cli``
    #: writes to trajectory.tum; else the estimates as the pipeline gave them.
    poses: npt.NDArray[np.float64]
    #: Additive pose covariances (N, 3, 3) (m², m·rad, rad²); with local maps relative to the
    #: scan's local map base.
    covariances: npt.NDArray[np.float64]
    #: True for feature scans (N,).
    features: npt.NDArray[np.bool_]
    #: Scan indices (N,) of the input.
    indices: npt.NDArray[np.int64]
    #: The EKF steps.
    ekf_steps: list[EkfStep] = field(default_factory=list)
    #: Scans the pipeline refused: (index, reason).
    skipped: list[tuple[int, str]] = field(default_factory=list)
    #: True poses (N, 3) in the frame of the first true pose (simulator only).
    truth: Optional[npt.NDArray[np.float64]] = None
    #: The poses (N, 3) as the pipeline gave them scan by scan, before the global level's later
    #: corrections (m, m, rad); equal to ``poses`` with one map.
    online_poses: Optional[npt.NDArray[np.float64]] = None
    #: Local map of each scan (N,) (0 with one map).
    local_maps: Optional[npt.NDArray[np.int64]] = None
    #: Each scan's pose in its local map's base frame (N, 3) (m, m, rad).
    local_poses: Optional[npt.NDArray[np.float64]] = None
    #: The global level's report on each closed local map (``Pipeline.close_reports()``);
    #: empty with one map.
    closed_maps: list[dict[str, Any]] = field(default_factory=list)
    #: ``Pipeline.hierarchy_stats()`` at the end (maps, loop_edges, loop_edges_rejected, ...);
    #: None with one map.
    hierarchy: Optional[dict[str, Any]] = None


class _Collector:
    """Collects a pipeline's outputs and each scan's own stamp (``stamps``, appended by the
    driver: the time fed may differ, ``ScanRecord.fed_stamp``)."""

    def __init__(self, pipeline: Pipeline) -> None:
        self.pipeline = pipeline
        self.stamps: list[float] = []
        self.estimates: list[Estimate] = []
        self.ekf: list[EkfStep] = []
        self.skipped: list[tuple[int, str]] = []

    def collect(self, step) -> None:  # type: ignore[no-untyped-def]
        try:
            out = step()
        except InputError as e:
            self.skipped.append((len(self.stamps) - 1, str(e)))
            return
        self.estimates.extend(out.estimates)
        if out.ekf is not None:
            self.ekf.append(out.ekf)

    def finish(self, name: str) -> Run:
        try:
            last = self.pipeline.finish()
        except InputError as e:
            # The global level's last result failed (fsg-cli warns the same way); the results
            # taken before it stand, and the feature scan still pending is closed.
            warnings.warn(f"the global level's last result: {e}", RuntimeWarning, stacklevel=2)
            last = self.pipeline.finish()
        if last is not None:
            self.estimates.append(last)
        n = len(self.estimates)
        idx = np.array([e.index for e in self.estimates], dtype=np.int64)
        stamps = np.array([self.stamps[i] for i in idx], dtype=np.float64)
        online = np.array([e.pose for e in self.estimates]).reshape(n, 3)
        smoothed = self.pipeline.smoothed_poses(self.estimates).reshape(n, 3)
        covs = np.array([e.covariance for e in self.estimates]).reshape(n, 3, 3)
        feats = np.array([e.feature for e in self.estimates], dtype=bool)
        maps = np.array([e.local_map for e in self.estimates], dtype=np.int64)
        local = np.array([e.local_pose for e in self.estimates]).reshape(n, 3)
        return Run(
            name,
            self.pipeline,
            stamps,
            smoothed,
            covs,
            feats,
            idx,
            self.ekf,
            self.skipped,
            online_poses=online,
            local_maps=maps,
            local_poses=local,
            closed_maps=self.pipeline.close_reports(),
            hierarchy=self.pipeline.hierarchy_stats(),
        )


def _relative(poses: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Poses in the frame of the first."""
    if len(poses) == 0:
        return poses
    x0, y0, p0 = poses[0]
    c, s = np.cos(p0), np.sin(p0)
    dx, dy = poses[:, 0] - x0, poses[:, 1] - y0
    return np.stack([c * dx + s * dy, -s * dx + c * dy, poses[:, 2] - p0], axis=1)


def run_scenario(
    scenario: str, seed: int = 1, mode: Optional[str] = None, lidar_only: bool = False
) -> Run:
    """Full SLAM on a simulator scenario, as ``fsg-cli demo --scenario S --seed N --mode M``.

    ``mode``: None or 'hierarchical' (the default system, as in ``fsg-cli``: local maps under a
    pose graph with loop closing), 'paper' (the paper's single EKF map, the system of its
    experiments) or 'baseline'."""
    sim = simulate(scenario, seed)
    config = sim.pipeline_config(mode)
    if lidar_only and config.system == "baseline":
        raise ValueError(
            "the baseline needs wheel odometry: lidar_only goes with mode='hierarchical' "
            "or 'paper'"
        )
    c = _Collector(Pipeline(config))
    truth = []
    for f in sim:
        truth.append(f.true_pose)
        # The simulator's stamps never go back: they are fed as they are.
        c.stamps.append(f.stamp)
        odo = None if lidar_only else f.odometry
        c.collect(lambda: c.pipeline.step_words(f.words, f.stamp, odo))
    run = c.finish(scenario)
    t = _relative(np.array(truth).reshape(-1, 3))
    run.truth = t[run.indices] if len(t) else t
    return run


def replay_log(
    path: Union[str, os.PathLike[str]],
    mode: Optional[str] = None,
    lidar_only: bool = False,
    range_mode: Optional[str] = None,
    feature_every: int = 10,
    max_scans: Optional[int] = None,
) -> Run:
    """SLAM offline on a log, as ``fsg-cli replay LOG --mode M``: by default (None) the default
    system, 'hierarchical' (local maps under a pose graph with loop closing; ``Run.poses`` is
    then the smoothed trajectory fsg-cli writes to trajectory.tum), else 'paper' (one EKF map)
    or 'baseline'. The log is prepared by ``prepare_log`` (``fsg_io::prepare``, the code of
    ``fsg-cli replay``): the
    grid's evidence scaled to the log's scan rate (from its first 50 scans), the first scan's
    laser offset as the mount, and (when ``range_mode`` is None) the range mode inferred from
    the ranges of the first scans (``infer_range_mode``: LMS error codes, a writer's no-return
    value such as ACES's 50 m, else the scans' valid-range limit). The no-return value is never
    a range, whichever mode is used. σ_r is scaled to the range noise measured on the first
    scans' matches (``measure_range_noise``).

    Scans use the odometry they carry (CARMEN), else the log's odometry records (ROS MCAP:
    nav_msgs/Odometry or /tf) interpolated at their stamps, by the same code as ``fsg-cli
    replay`` (``fsg_io::replay::OdomSync``). A CARMEN scan's odometry that is a
    held copy of the last ODOM line, in a log whose stamps are acquisition times, is replaced by
    the ODOM lines interpolated at its stamp (``fsg_io::retime``)."""
    log = prepare_log(path, mode, lidar_only, range_mode, feature_every)
    c = _Collector(Pipeline(log.config))
    for n, s in enumerate(log):
        if max_scans is not None and n >= max_scans:
            break
        c.stamps.append(s.stamp)
        c.collect(
            lambda: c.pipeline.step(
                s.ranges, s.angle_min, s.angle_increment, s.fed_stamp, s.odometry
            )
        )
    return c.finish(log.path)
