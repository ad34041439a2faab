import numpy as np
import pytest

import fsgslam


def test_simulate_gives_frames_with_truth():
    assert "corridor-people" in fsgslam.scenarios()
    sim = fsgslam.simulate("featureless-corridor", seed=2)
    assert sim.name == "featureless-corridor" and sim.description
    assert sim.scan_rate_hz > 0 and sim.frame_count > 10
    assert sim.walls().shape[1] == 4
    beams = fsgslam.SensorModel.from_config(sim.sensor).beam_count
    frames = []
    for f in sim:
        frames.append(f)
        if len(frames) == 5:
            break
    f = frames[0]
    assert f.index == 0 and f.words.dtype == np.uint16 and f.words.shape == (beams,)
    assert f.true_pose.shape == (3,) and f.odometry.shape == (3,)
    assert f.labels.shape == (beams,) and set(np.unique(f.labels)) <= {0, 1, 2, 3}
    assert [g.index for g in frames] == list(range(5))
    assert all(b.stamp > a.stamp for a, b in zip(frames, frames[1:]))
    # determinism: the same seed gives the same frames
    again = fsgslam.simulate("featureless-corridor", seed=2)
    assert np.array_equal(next(again).words, f.words)
    c = sim.pipeline_config("baseline")
    assert c.mode == "baseline" and c.sensor == sim.sensor
    with pytest.raises(ValueError):
        fsgslam.simulate("moon")
    with pytest.raises(ValueError):
        sim.pipeline_config("fancy")


def test_run_scenario_tracks_the_truth():
    run = fsgslam.run_scenario("corridor-people", seed=1)
    assert run.truth is not None and run.truth.shape == run.poses.shape
    err = np.hypot(*(run.poses[:, :2] - run.truth[:, :2]).T)
    odo = fsgslam.runs._relative(np.array([f.odometry for f in fsgslam.simulate("corridor-people", 1)]))
    odo_err = np.hypot(*(odo[:, :2] - run.truth[:, :2]).T)
    # SLAM ends closer to the truth than the (biased) wheel odometry it started from
    assert err[-1] < 0.75 * odo_err[-1] and err.max() < 1.5
    # every feature scan had its EKF step, except one left pending at the end (finish())
    assert len(run.ekf_steps) <= run.features.sum() <= len(run.ekf_steps) + 1
    assert sum(e.update["matched"] for e in run.ekf_steps) > 0 and not run.skipped
    assert np.all(np.diff(run.indices) == 1)
    ends, covs = run.pipeline.map_segments()
    assert len(ends) > 0 and covs.shape == (len(ends), 2, 2)
    # the degenerate corridor without odometry: lidar-only WLSM cannot see the motion along
    # it, the scenario that shows why (the run goes through; its error is large)
    lo = fsgslam.run_scenario("featureless-corridor", seed=1, lidar_only=True)
    assert len(lo.stamps) == fsgslam.simulate("featureless-corridor", 1).frame_count
    with pytest.raises(ValueError):
        fsgslam.run_scenario("featureless-corridor", mode="baseline", lidar_only=True)


def test_read_log_iterates_scans_and_odometry(intel_head):
    recs = list(fsgslam.read_log(intel_head))
    scans = [r for r in recs if isinstance(r, fsgslam.ScanRecord)]
    odo = [r for r in recs if isinstance(r, fsgslam.OdomRecord)]
    assert len(scans) == 400 and len(odo) > 100
    s = scans[0]
    assert s.ranges.dtype == np.float32 and s.ranges.shape == (180,)
    assert s.angle_increment == pytest.approx(np.pi / 180, rel=1e-3)
    assert s.laser_offset.shape == (3,) and s.odometry is not None
    assert s.range_max > s.range_min >= 0.0
    assert odo[0].pose.shape == (3,)
    assert s.intensities.dtype == np.float32 and s.intensities.shape in ((0,), (180,))
    assert s.logged_pose is None or s.logged_pose.shape == (3,)
    assert all(isinstance(o.tv, float) and isinstance(o.rv, float) for o in odo[:5])
    assert repr(s).startswith("ScanRecord(") and repr(odo[0]).startswith("OdomRecord(")
    r = fsgslam.read_log(intel_head)
    for _ in r:
        pass
    summ = r.summary()
    assert summ["scans"] == 400 and r.skipped == 0


def test_read_log_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        fsgslam.read_log(tmp_path / "none.clf")
    bad = tmp_path / "bad.clf"
    bad.write_text("FLASER 3 1.0 zz 1.0 0 0 0 0 0 0 1.0 host 1.0\nFLASER 2 1.0 1.0 0 0 0 0 0 0 2.0 host 2.0\n")
    r = fsgslam.read_log(bad)
    good = list(r)
    assert len(good) == 1 and r.skipped == 1
    with pytest.raises(fsgslam.InputError):
        list(fsgslam.read_log(bad, skip_errors=False))


def test_relations_error_is_zero_on_the_truth(tmp_path):
    # a trajectory and relations taken from it: zero error
    t = np.arange(10, dtype=np.float64)
    p = np.stack([0.3 * t, 0.1 * t**1.5, 0.05 * t], axis=1)
    lines = []
    for i, j in [(0, 3), (2, 7), (5, 9)]:
        c, s = np.cos(p[i, 2]), np.sin(p[i, 2])
        d = p[j] - p[i]
        lines.append(f"{t[i]} {t[j]} {float(c*d[0]+s*d[1])!r} {float(-s*d[0]+c*d[1])!r} 0 0 0 {float(d[2])!r}")
    lines.append("100 101 0 0 0 0 0 0")  # no pose at these stamps
    rel = tmp_path / "x.relations"
    rel.write_text("\n".join(lines) + "\n")
    r = fsgslam.relations_error(rel, t, p)
    assert r["relations"] == 3 and r["unmatched"] == 1
    assert r["translation_m"]["mean"] < 1e-9 and r["rotation_deg"]["max"] < 1e-9
    q = p.copy()
    q[7:, 0] += 0.5
    r = fsgslam.relations_error(rel, t, q)
    assert r["translation_m"]["max"] == pytest.approx(0.5, abs=1e-9)
    assert r["errors_translation_m"].shape == (3,)
    with pytest.raises(ValueError):
        fsgslam.relations_error(rel, t, p[:, :2])
    with pytest.raises(ValueError):
        fsgslam.relations_error(rel, t[:-1], p)
    with pytest.raises(FileNotFoundError):
        fsgslam.relations_error(tmp_path / "none", t, p)
    (tmp_path / "bad.relations").write_text("1 2 x\n")
    with pytest.raises(fsgslam.InputError):
        fsgslam.relations_error(tmp_path / "bad.relations", t, p)
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.relations_error(rel, t, p, tolerance_s=-1.0)


def test_tum_round_trip_and_refusals(tmp_path):
    t = np.array([0.0, 0.5, 1.0])
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [2.0, 1.0, -0.4]])
    f = tmp_path / "t.tum"
    fsgslam.write_tum(f, t, p)
    t2, p2 = fsgslam.read_tum(f)
    assert np.array_equal(t2, t) and np.allclose(p2, p, atol=1e-12)
    with pytest.raises(fsgslam.InputError):
        fsgslam.write_tum(f, t, np.full((3, 3), np.nan))
    (tmp_path / "bad.tum").write_text("1 2 3\n")
    with pytest.raises(fsgslam.InputError):
        fsgslam.read_tum(tmp_path / "bad.tum")


def test_mcap_round_trip_and_replay(intel_head, tmp_path):
    scans = [r for r in fsgslam.read_log(intel_head) if isinstance(r, fsgslam.ScanRecord)][:150]
    f = tmp_path / "scans.mcap"
    fsgslam.write_mcap_scans(f, scans)
    back = [r for r in fsgslam.read_log(f) if isinstance(r, fsgslam.ScanRecord)]
    assert len(back) == len(scans)
    # MCAP messages are read in log-time order; the Intel stamps go back now and then
    by_time = sorted(scans, key=lambda r: r.stamp)
    for a, b in zip(by_time, back):
        assert b.stamp == pytest.approx(a.stamp, abs=1e-6)
        assert np.array_equal(a.ranges, b.ranges)
        assert b.angle_increment == pytest.approx(a.angle_increment, rel=1e-6)
    run = fsgslam.replay_log(f)
    assert len(run.stamps) == 150 and not run.skipped
    assert run.pipeline.config.mount == (0.0, 0.0, 0.0)
    with pytest.raises(fsgslam.InputError):
        fsgslam.write_mcap_scans(tmp_path / "no" / "dir.mcap", scans)
