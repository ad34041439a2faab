"""Python's replay_log feeds ROS MCAP logs with their wheel odometry, by the same code as
``fsg-cli replay`` (fsg_io::replay::OdomSync): the trajectories agree byte for byte."""

import json
import subprocess

import numpy as np
import pytest

import fsgslam


def test_replay_log_of_a_ros2_mcap_uses_its_odometry_like_fsg_cli(fsg_cli, tmp_path):
    log = tmp_path / "sim.mcap"
    _sim_mcap(fsg_cli, log, scans=300, seed=4)
    out = tmp_path / "cli"
    subprocess.run(
        [fsg_cli, "replay", str(log), "--out", str(out), "--range-mode", "8m", "--quiet"],
        check=True,
        capture_output=True,
    )
    scans = list(fsgslam.read_scans(log))
    assert len(scans) == 300
    assert all(s.odometry is not None for s in scans)
    run = fsgslam.replay_log(log, range_mode="8m")
    mine = tmp_path / "py.tum"
    fsgslam.write_tum(mine, run.stamps, run.poses)
    assert mine.read_text() == (out / "trajectory.tum").read_text()
    # The range mode, when not given, is the one the LaserScan's range_max says, as in fsg-cli.
    assert fsgslam.range_mode_covering(scans[0].range_max) == "8m"
    assert fsgslam.range_mode_covering(81.83) == "80m"
    inferred = fsgslam.replay_log(log)
    assert (inferred.poses == run.poses).all()
    # Without the odometry the run is another one.
    lidar = fsgslam.replay_log(log, range_mode="8m", lidar_only=True)
    assert (lidar.poses != run.poses).any()


def test_scan_rate_is_the_median_of_the_stamp_steps():
    assert fsgslam.scan_rate_hz(np.array([0.0, 0.2, 0.4, 0.4, 1.4])) == 5.0
    assert np.isnan(fsgslam.scan_rate_hz(np.array([1.0])))


def test_replay_log_infers_an_8m_carmen_log_like_fsg_cli(fsg_cli, tmp_path):
    # A CARMEN log of an LMS 200 in its 8 m mode: no-returns are the error code 8.191 m, which
    # a mode read off CARMEN's 81.83 m limit would take as walls.
    sim = tmp_path / "sim.mcap"
    _sim_mcap(fsg_cli, sim, scans=600, seed=4)
    scans = list(fsgslam.read_scans(sim))
    log = tmp_path / "sim.clf"
    _write_carmen(log, scans, [s.stamp for s in scans], laser_offset=True)
    head = list(fsgslam.read_scans(log))[: fsgslam.RANGE_PROBE_SCANS]
    inferred = fsgslam.infer_range_mode(head)
    assert inferred.mode == "8m" and inferred.basis == "error_code", inferred.reason
    assert inferred.no_return_m is not None and 8.18 <= inferred.no_return_m <= 8.191
    # In the 8 m mode the codes are the sensor model's to reject; a mode that would take them
    # as ranges gets them as no-returns.
    codes = (head[0].ranges >= 8.18).sum()
    assert codes > 0
    assert (inferred.apply(head[0].ranges) == head[0].ranges).all()
    assert np.isinf(inferred.apply(head[0].ranges, "80m")).sum() == codes
    out = tmp_path / "cli"
    subprocess.run(
        [fsg_cli, "replay", str(log), "--out", str(out), "--quiet"],
        check=True,
        capture_output=True,
    )
    run = fsgslam.replay_log(log)
    mine = tmp_path / "py.tum"
    fsgslam.write_tum(mine, run.stamps, run.poses)
    assert mine.read_text() == (out / "trajectory.tum").read_text()


def test_read_scans_gives_the_time_to_feed_when_stamps_go_back(fsg_cli, tmp_path):
    # A CARMEN log whose stamps step back now and then, as Intel's ipc times do.
    sim = tmp_path / "sim.mcap"
    _sim_mcap(fsg_cli, sim, scans=200, seed=2)
    scans = list(fsgslam.read_scans(sim))
    log = tmp_path / "back.clf"
    _write_carmen(log, scans, [s.stamp - (0.3 if k % 25 == 24 else 0.0) for k, s in enumerate(scans)])
    back = list(fsgslam.read_scans(log))
    fed = np.array([s.fed_stamp for s in back])
    logged = np.array([s.stamp for s in back])
    assert (np.diff(fed) >= 0).all() and (np.diff(logged) < 0).sum() == 8
    assert (fed == np.maximum.accumulate(logged)).all()
    # The logged stamps are refused where they go back; the fed ones run the whole log.
    with pytest.raises(fsgslam.InputError, match="goes back"):
        pl = fsgslam.Pipeline(mode="paper")
        for s in back:
            pl.step(s.ranges, s.angle_min, s.angle_increment, s.stamp, s.odometry)
    pl = fsgslam.Pipeline(mode="paper")
    steps = sum(1 for s in back for _ in [pl.step(s.ranges, s.angle_min, s.angle_increment, s.fed_stamp, s.odometry)])
    assert steps == len(back) == 200
    # fsg-cli replay reports the same stamps as repaired.
    out = tmp_path / "cli"
    subprocess.run(
        [fsg_cli, "replay", str(log), "--out", str(out), "--quiet"], check=True, capture_output=True
    )
    report = json.loads((out / "summary.json").read_text())["input_report"]
    assert report["stamps_back"] == int((fed != logged).sum())


def _sim_mcap(fsg_cli, path, scans, seed):  # type: ignore[no-untyped-def]
    """`fsg-cli sim corridor-people PATH`: a ROS 2 MCAP log of `scans` scans."""
    subprocess.run(
        [fsg_cli, "sim", "corridor-people", str(path), "--scans", str(scans), "--seed", str(seed)],
        check=True,
        capture_output=True,
    )


def _write_carmen(path, scans, stamps, laser_offset=False):  # type: ignore[no-untyped-def]
    """The scans as a CARMEN log of FLASER lines at `stamps` (s), no-returns as the 8 m mode's
    error code 8.191 m; with `laser_offset`, the PARAM line of the first scan's mount."""
    lines = []
    if laser_offset:
        lines.append(f"PARAM robot_frontlaser_offset {scans[0].laser_offset[0]} nohost 0")
    for s, t in zip(scans, stamps):
        r = np.where(np.isfinite(s.ranges), s.ranges, 8.191)
        x, y, th = s.odometry
        values = " ".join(f"{v:.3f}" for v in r)
        pose = f"{x:.6f} {y:.6f} {th:.6f}"
        lines.append(f"FLASER {len(r)} {values} {pose} {pose} {t:.6f} nohost {t:.6f}")
    path.write_text("\n".join(lines) + "\n")
