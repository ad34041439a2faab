"""``prepare_log``: the loop of the README (prepare, then ``Pipeline.step`` per scan) gives
``replay_log``'s run exactly, and works on every log of the shared data."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import fsgslam
from test_replay_odometry import _sim_mcap

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _loop(path: os.PathLike[str] | str, max_scans: int | None = None, **kw: object):
    """The README's loop: the estimates' (index, pose) and the scans' own stamps."""
    log = fsgslam.prepare_log(path, **kw)  # type: ignore[arg-type]
    slam = fsgslam.Pipeline(log.config)
    poses, stamps = {}, []
    for n, s in enumerate(log):
        if max_scans is not None and n >= max_scans:
            break
        stamps.append(s.stamp)
        for e in slam.step(s.ranges, s.angle_min, s.angle_increment, s.fed_stamp, s.odometry).estimates:
            poses[e.index] = e.pose
    last = slam.finish()
    if last is not None:
        poses[last.index] = last.pose
    return log, poses, stamps


def _logs() -> list[Path]:
    if not SHARED.is_dir():
        return []
    return sorted(p for p in SHARED.glob("*/*") if p.name.endswith((".clf", ".clf.bz2", ".mcap")))


def _sim(fsg_cli: str, tmp_path: Path) -> Path:
    log = tmp_path / "corridor.mcap"
    _sim_mcap(fsg_cli, log, scans=600, seed=1)
    return log


def test_the_loop_gives_replay_logs_run(fsg_cli: str, tmp_path: Path) -> None:
    log = _sim(fsg_cli, tmp_path)
    prepared, poses, stamps = _loop(log)
    run = fsgslam.replay_log(log)
    assert prepared.config.mount == tuple(run.pipeline.config.mount)
    assert len(poses) == len(run.indices) > 100
    online = run.online_poses
    assert online is not None
    for k, i in enumerate(run.indices):
        assert np.array_equal(poses[int(i)], online[k]), i
    assert np.array_equal(np.array(stamps)[run.indices], run.stamps)


def test_a_prepared_log_is_read_once(fsg_cli: str, tmp_path: Path) -> None:
    sim = _sim(fsg_cli, tmp_path)
    log = fsgslam.prepare_log(sim, mode="paper", lidar_only=True)
    assert all(s.odometry is None for s in log)
    with pytest.raises(RuntimeError):
        next(iter(log))
    with pytest.raises(ValueError):
        fsgslam.prepare_log(sim, mode="baseline", lidar_only=True)


@pytest.mark.skipif(not _logs(), reason=f"SKIPPED: {SHARED} not found (the shared reference data is absent)")
@pytest.mark.parametrize("path", _logs(), ids=lambda p: p.name)
def test_the_loop_runs_on_every_shared_log(path: Path) -> None:
    # 1,500 scans: past the probes and the first local maps, stamps that go back included.
    log, poses, stamps = _loop(path, max_scans=1500)
    assert len(stamps) == 1500
    assert len(poses) >= 1400, f"{path.name}: {len(poses)} estimates of 1500 scans"
    assert log.config.sensor.range_mode == log.inference.mode


@pytest.mark.skipif(not _logs(), reason=f"SKIPPED: {SHARED} not found (the shared reference data is absent)")
@pytest.mark.parametrize("path", _logs(), ids=lambda p: p.name)
def test_read_scans_feed_the_pipeline_on_every_shared_log(path: Path) -> None:
    # Every scan of the log is read; the first 1,500 are stepped (past the stamps that go back
    # early in Intel), the rest are checked for a time the pipeline takes.
    slam = fsgslam.Pipeline(mode="paper")
    reader = fsgslam.read_scans(path)
    last, n = -np.inf, 0
    for s in reader:
        assert np.isfinite(s.fed_stamp) and s.fed_stamp >= last, (path.name, n)
        assert s.fed_stamp == max(last, s.stamp)
        last = s.fed_stamp
        if n < 1500:
            slam.step(s.ranges, s.angle_min, s.angle_increment, s.fed_stamp, s.odometry)
        n += 1
    report = reader.input_report()
    assert n > 1500 and reader.skipped == report["bad_lines"] + report["bad_values"] + report["read_errors"]
    if path.name == "intel.clf.bz2":
        # The stamps of the Intel log go back 1,612 times: each is fed at the latest stamp.
        assert report["stamps_back"] == 1612, report
