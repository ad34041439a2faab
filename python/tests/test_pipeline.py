import numpy as np
import pytest

import fsgslam
from room import ANGLE_INC, ANGLE_MIN, ranges_in_box, trajectory


def run(poses, mode="paper", odometry=True, noise=0.005):
    pl = fsgslam.Pipeline(mode=mode)
    rng = np.random.default_rng(7)
    est = []
    ekf = []
    for k, p in enumerate(poses):
        r = ranges_in_box(p, noise=noise, rng=rng)
        out = pl.step(r, ANGLE_MIN, ANGLE_INC, 0.1 * k, odometry=p if odometry else None)
        est.extend(out.estimates)
        if out.ekf is not None:
            ekf.append(out.ekf)
    last = pl.finish()
    if last is not None:
        est.append(last)
    return pl, est, ekf


def test_pipeline_tracks_the_room_and_maps_its_walls():
    poses = trajectory(60)
    pl, est, ekf = run(poses)
    # every scan gets exactly one final estimate, in order
    assert [e.index for e in est] == list(range(60))
    assert pl.scans == 60
    # the first feature scan comes before the grid supports anything (about 16 hits are
    # needed for mu_S >= 0.6); the later ones observe and re-observe the walls
    assert len(ekf) >= 4 and all(e.update["observations"] >= 2 for e in ekf[1:])
    assert ekf[-1].update["matched"] >= 2 and ekf[-1].extraction["segments"] >= 2
    # the estimate is in the frame of the first pose: compare with the true relative motion
    p0 = poses[0]
    c, s = np.cos(-p0[2]), np.sin(-p0[2])
    for e in est:
        d = poses[e.index] - p0
        truth = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
        assert e.pose.shape == (3,) and e.covariance.shape == (3, 3)
        assert np.allclose(e.pose[:2], truth[:2], atol=0.05), (e.index, e.pose, truth)
        assert abs(e.pose[2] - truth[2]) < 0.02
        assert np.all(np.linalg.eigvalsh(e.covariance) > -1e-12)
    ends, covs = pl.map_segments()
    assert ends.ndim == 2 and ends.shape[1] == 4 and ends.shape[0] >= 3
    assert covs.shape == (ends.shape[0], 2, 2)
    # map segments lie on the walls (x = ±4 or y = ±3 in the room frame, shifted by p0)
    xs = np.concatenate([ends[:, 0], ends[:, 2]]) + p0[0]
    ys = np.concatenate([ends[:, 1], ends[:, 3]]) + p0[1]
    on_wall = (np.abs(np.abs(xs) - 4.0) < 0.1) | (np.abs(np.abs(ys) - 3.0) < 0.1)
    assert on_wall.mean() > 0.9


def test_same_input_same_trajectory():
    poses = trajectory(30)
    _, a, _ = run(poses)
    _, b, _ = run(poses)
    assert [e.pose.tobytes() for e in a] == [e.pose.tobytes() for e in b]


def test_baseline_needs_odometry_and_float32_is_accepted():
    pl = fsgslam.Pipeline(mode="baseline")
    assert pl.config.mode == "baseline"
    r = ranges_in_box((0.0, 0.0, 0.0)).astype(np.float32)
    out = pl.step(r, ANGLE_MIN, ANGLE_INC, 0.0, odometry=(0.0, 0.0, 0.0))
    assert len(out.estimates) == 1 and out.estimates[0].index == 0
    with pytest.raises(fsgslam.InputError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 0.1)
    # the chain of increments restarts at the next scan with odometry (it has no increment
    # yet), then the pipeline goes on; refused scans keep their index
    with pytest.raises(fsgslam.InputError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 0.2, odometry=(0.0, 0.0, 0.0))
    out = pl.step(r, ANGLE_MIN, ANGLE_INC, 0.3, odometry=(0.01, 0.0, 0.0))
    assert [e.index for e in out.estimates] == [3]
    assert pl.scans == 4


def test_step_rejects_bad_input():
    pl = fsgslam.Pipeline()
    r = ranges_in_box((0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        pl.step(r.reshape(19, 19), ANGLE_MIN, ANGLE_INC, 0.0)
    with pytest.raises(ValueError):
        pl.step(r.astype(np.int64), ANGLE_MIN, ANGLE_INC, 0.0)
    with pytest.raises(ValueError):
        pl.step(list(r), ANGLE_MIN, ANGLE_INC, 0.0)
    with pytest.raises(ValueError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 0.0, odometry=(1.0, 2.0))
    with pytest.raises(fsgslam.InputError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, float("nan"))
    with pytest.raises(fsgslam.InputError):
        pl.step(np.ones(5000), ANGLE_MIN, ANGLE_INC, 0.0)
    pl.step(r, ANGLE_MIN, ANGLE_INC, 1.0)
    with pytest.raises(fsgslam.InputError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 0.5)  # time goes back
    with pytest.raises(fsgslam.InputError):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 2.0, odometry=(np.inf, 0.0, 0.0))
    with pytest.raises(ValueError):
        pl.step_words(np.ones(361, dtype=np.int32), 3.0)
    # strided ranges are copied, not refused
    big = np.repeat(r, 2)[::2]
    assert not big.flags.c_contiguous
    pl.step(big, ANGLE_MIN, ANGLE_INC, 3.0)


def test_pipeline_modes_and_configs():
    with pytest.raises(ValueError):
        fsgslam.Pipeline(mode="fancy")
    c = fsgslam.PipelineConfig.baseline()
    with pytest.raises(ValueError):
        fsgslam.Pipeline(c, mode="paper")
    c.extractor.use_support = True  # nested configs are shared, not copied
    assert c.extractor.use_support
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.Pipeline(c)
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.PipelineConfig(max_beams=0)
    c = fsgslam.PipelineConfig(schedule=("every", 5))
    assert fsgslam.Pipeline(c).config.schedule == ("every", 5)


def test_step_many_equals_step_by_step():
    poses = trajectory(40)
    scans = np.stack([ranges_in_box(p) for p in poses])
    stamps = 0.1 * np.arange(40)
    a = fsgslam.Pipeline()
    one = [e for k in range(40) for e in a.step(scans[k], ANGLE_MIN, ANGLE_INC, stamps[k], poses[k]).estimates]
    b = fsgslam.Pipeline()
    idx, st, p, skipped = b.step_many(scans, stamps, poses, ANGLE_MIN, ANGLE_INC)
    assert skipped == 0 and idx.tolist() == [e.index for e in one]
    assert np.array_equal(p, np.array([e.pose for e in one])) and np.array_equal(st, stamps[idx])
    # float32 rows, strided rows, words and refused scans
    c = fsgslam.Pipeline()
    _, _, p32, _ = c.step_many(scans.astype(np.float32)[:, ::1], stamps, None, ANGLE_MIN, ANGLE_INC)
    assert p32.shape[1] == 3
    d = fsgslam.Pipeline()
    bad = stamps.copy()
    bad[5] = np.nan
    idx, _, _, skipped = d.step_many(np.asfortranarray(scans), bad, poses, ANGLE_MIN, ANGLE_INC)
    assert skipped == 1 and 5 not in idx.tolist()
    with pytest.raises(ValueError):
        d.step_many(scans[:, :, None], stamps)
    with pytest.raises(ValueError):
        d.step_many(scans[:10], stamps)
    with pytest.raises(ValueError):
        d.step_many(scans, stamps, poses[:, :2])
    with pytest.raises(ValueError):
        d.step_many(scans.astype(np.int64), stamps)
    w = fsgslam.Pipeline()
    _, _, _, skipped = w.step_many(np.full((3, 361), 1000, dtype=np.uint16), np.arange(3.0))
    assert skipped == 0


def test_long_calls_release_the_gil():
    import threading
    import time

    poses = trajectory(200)
    scans = np.stack([ranges_in_box(p) for p in poses])
    stamps = 0.1 * np.arange(200)
    pl = fsgslam.Pipeline()
    started = threading.Event()
    span = {}

    def work():
        started.set()
        t0 = time.perf_counter()
        pl.step_many(scans, stamps, poses, ANGLE_MIN, ANGLE_INC)
        span["call"] = (t0, time.perf_counter())

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    ticks = []
    while t.is_alive():
        ticks.append(time.perf_counter())  # only while the native loop does not hold the GIL
    t.join()
    assert pl.scans == 200
    c0, c1 = span["call"]
    inside = [x for x in ticks if c0 <= x <= c1]
    # the main thread ran during most of the call (a call holding the GIL leaves no tick in it)
    assert inside and inside[-1] - inside[0] > 0.5 * (c1 - c0)


def test_diagnostics_and_accessors():
    poses = trajectory(40)
    pl = fsgslam.Pipeline()
    rng = np.random.default_rng(1)
    outs = [
        pl.step(ranges_in_box(p, noise=0.003, rng=rng), ANGLE_MIN, ANGLE_INC, 0.1 * k, p)
        for k, p in enumerate(poses)
    ]
    assert [len(o) for o in outs[:3]] == [1, 1, 1] and repr(outs[0]).startswith("StepResult(")
    # None for the feature scans: they are never matched (the independence rule)
    assert {o.increment_source for o in outs[1:]} <= {"wlsm", "fused", "wheel", "prior", None}
    assert "wlsm" in {o.increment_source for o in outs}
    steps = [o.ekf for o in outs if o.ekf is not None]
    s = steps[-1]
    assert s.index % 10 == 9 and s.stamp == pytest.approx(0.1 * s.index)
    assert s.estimation_time_s >= 0.0 and s.wlsm_increments + s.fallback_increments >= 9
    assert set(s.extraction) == {"valid", "kept", "groups", "segments", "lost"}
    assert s.update["map_size"] == len(pl.map_segments()[0]) and "nis" in s.update
    # the feature scan's estimate arrives one scan later, flagged
    feat = [e for o in outs for e in o.estimates if e.feature]
    assert [e.index for e in feat] == [x.index for x in steps]
    assert all(e.stamp == pytest.approx(0.1 * e.index) for e in feat)
    assert repr(feat[0]).startswith("Estimate(index=")
    ends, covs = pl.last_segments()
    assert len(ends) == s.extraction["segments"] and covs.shape == (len(ends), 2, 2)
    assert pl.robot.shape == (3,) and np.allclose(pl.robot, feat[-1].pose)
