"""Hierarchical SLAM from Python: local maps under a pose graph with loop closing (Estrada, Neira
and Tardós 2005), its configuration, its results and the smoothed trajectory."""

import json
import math
import subprocess

import numpy as np
import pytest

import fsgslam
from room import ANGLE_INC, ANGLE_MIN, ranges_in_box, trajectory


# -- configuration -----------------------------------------------------------------------------


def test_hierarchical_config_is_the_paper_with_local_maps():
    h = fsgslam.PipelineConfig.hierarchical()
    p = fsgslam.PipelineConfig.paper()
    assert h.system == "hierarchical" and p.system == "paper"
    assert fsgslam.PipelineConfig.baseline().system == "baseline"
    assert h.mode == "paper" and h.hierarchy.enabled and not p.hierarchy.enabled
    # the prediction-fault test is off in local maps (PipelineConfig::hierarchical)
    assert h.ekf.fault_sigma_m == 0.0 and h.ekf.fault_sigma_rad == 0.0
    # otherwise the defaults
    assert h.hierarchy == fsgslam.HierarchyConfig(enabled=True)
    # the robust kernel also on sequential edges in the hierarchy (HierarchyConfig's default)
    assert h.hierarchy.graph == fsgslam.PoseGraphConfig(robust_sequential=True)
    assert h.hierarchy.matcher == fsgslam.LoopMatcherConfig()
    d = h.to_dict()
    assert d["hierarchy"]["graph"]["max_nodes"] == h.hierarchy.graph.max_nodes
    assert d["hierarchy"]["matcher"]["resolution_m"] == h.hierarchy.matcher.resolution_m


def _from_dict(cls, d, nested):
    """A configuration from a (TOML) table, its nested tables as objects."""
    kw = {k: (nested[k](**v) if k in nested else v) for k, v in d.items()}
    return cls(**kw)


def test_hierarchy_config_equals_the_cli_toml(fsg_cli):
    # The Rust side serialises the same fields with the same values: the mirror is complete.
    tomllib = pytest.importorskip("tomllib")
    text = subprocess.run(
        [fsg_cli, "config", "--mode", "hierarchical"], check=True, capture_output=True, text=True
    ).stdout
    table = tomllib.loads(text)["hierarchy"]
    mine = fsgslam.PipelineConfig.hierarchical().hierarchy
    assert table == mine.to_dict()
    nested = {"graph": fsgslam.PoseGraphConfig, "matcher": fsgslam.LoopMatcherConfig}
    assert _from_dict(fsgslam.HierarchyConfig, table, nested) == mine
    # and back: the dict of a changed configuration builds the same one
    mine.local_map_travel_m = 3.5
    mine.graph.robust_kernel = 0.0
    assert _from_dict(fsgslam.HierarchyConfig, mine.to_dict(), nested) == mine


def test_hierarchy_configs_refuse_bad_values():
    for bad in (
        lambda: fsgslam.HierarchyConfig(local_map_travel_m=0.0),
        lambda: fsgslam.HierarchyConfig(local_map_travel_m=float("nan")),
        lambda: fsgslam.HierarchyConfig(max_candidates=17),
        lambda: fsgslam.HierarchyConfig(min_separation=0),
        lambda: fsgslam.HierarchyConfig(confirm_window=0),
        lambda: fsgslam.HierarchyConfig(min_score=1.5),
        lambda: fsgslam.HierarchyConfig(loop_gate_probability=1.0),
        lambda: fsgslam.HierarchyConfig(cloud_points=8),
        lambda: fsgslam.PoseGraphConfig(max_nodes=0),
        lambda: fsgslam.PoseGraphConfig(max_nodes=4096),
        lambda: fsgslam.PoseGraphConfig(robust_kernel=-1.0),
        lambda: fsgslam.PoseGraphConfig(tolerance=float("inf")),
        lambda: fsgslam.LoopMatcherConfig(resolution_m=-0.05),
        lambda: fsgslam.LoopMatcherConfig(search_phi_rad=4.0),
    ):
        with pytest.raises(fsgslam.ConfigError):
            bad()
    with pytest.raises(TypeError):
        fsgslam.HierarchyConfig(graph=fsgslam.LoopMatcherConfig())
    with pytest.raises(TypeError):
        fsgslam.PoseGraphConfig(max_nodes="many")
    # a nested field set after construction is checked by validate() and by the pipeline
    c = fsgslam.PipelineConfig.hierarchical()
    c.hierarchy.matcher.sigma_m = 0.0
    with pytest.raises(fsgslam.ConfigError, match="sigma"):
        c.validate()
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.Pipeline(c)
    c.hierarchy.matcher.sigma_m = 0.1
    c.hierarchy.cloud_points = c.hierarchy.matcher.max_query_points + 1
    with pytest.raises(fsgslam.ConfigError, match="cloud_points"):
        c.validate()


def test_modes_name_the_systems():
    assert fsgslam.Pipeline(mode="hierarchical").config == fsgslam.PipelineConfig.hierarchical()
    assert fsgslam.Pipeline().config == fsgslam.PipelineConfig.hierarchical()
    assert fsgslam.Pipeline(mode="paper").config == fsgslam.PipelineConfig.paper()
    fsgslam.Pipeline(fsgslam.PipelineConfig.hierarchical(), mode="hierarchical")
    with pytest.raises(ValueError, match="disagrees"):
        fsgslam.Pipeline(fsgslam.PipelineConfig.hierarchical(), mode="paper")
    with pytest.raises(ValueError, match="disagrees"):
        fsgslam.Pipeline(fsgslam.PipelineConfig.paper(), mode="hierarchical")
    with pytest.raises(ValueError, match="hierarchical"):
        fsgslam.Pipeline(mode="hierarchic")
    sim = fsgslam.simulate("office-loops", 1)
    c = sim.pipeline_config("paper")
    assert c.system == "paper" and c.sensor == sim.pipeline_config().sensor
    assert sim.pipeline_config().system == "hierarchical"
    with pytest.raises(ValueError):
        sim.pipeline_config("graph")
    with pytest.raises(ValueError):
        fsgslam.run_scenario("featureless-corridor", mode="graph")
    with pytest.raises(ValueError):
        fsgslam.replay_log("/nonexistent.clf", mode="graph")


# -- the pipeline in local maps ----------------------------------------------------------------


def _room_run(mode):
    """150 scans of the room, 4.5 m of travel: two local maps closed at 2 m each."""
    poses = trajectory(150, speed=0.03)
    rng = np.random.default_rng(3)
    scans = np.stack([ranges_in_box(p, noise=0.005, rng=rng) for p in poses])
    stamps = 0.1 * np.arange(len(poses))
    return poses, scans, stamps


def test_step_many_local_and_to_world_agree_with_the_estimates():
    poses, scans, stamps = _room_run("hierarchical")
    a = fsgslam.Pipeline(mode="hierarchical")
    est, closes = [], []
    for k in range(len(poses)):
        out = a.step(scans[k], ANGLE_MIN, ANGLE_INC, stamps[k], poses[k])
        est.extend(out.estimates)
        if out.closed_map is not None:
            closes.append(out.closed_map)
    last = a.finish()
    if last is not None:
        est.append(last)
    # the reports taken scan by scan, then the last one, taken by finish
    assert closes == a.close_reports()[: len(closes)] and len(closes) >= len(a.close_reports()) - 1
    closes = a.close_reports()
    stats = a.hierarchy_stats()
    assert stats is not None and stats["maps"] >= 3 and stats["sequential_edges"] == stats["maps"] - 1
    assert [c["new_map"] for c in closes] == list(range(1, stats["maps"]))
    maps = np.array([e.local_map for e in est])
    assert maps[0] == 0 and maps[-1] == stats["maps"] - 1 and np.all(np.diff(maps) >= 0)
    smoothed = a.smoothed_poses(est)
    assert smoothed.shape == (len(est), 3)
    assert np.array_equal(smoothed[7], a.smoothed_pose(est[7]))
    # the final trajectory follows the truth (in the frame of the first pose)
    p0 = poses[0]
    c, s = np.cos(p0[2]), np.sin(p0[2])
    d = poses[[e.index for e in est]] - p0
    truth = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    assert np.max(np.hypot(*(smoothed[:, :2] - truth[:, :2]).T)) < 0.05
    # the smoothed pose is the local pose on the map's base, composed here in numpy
    bases = a.local_map_bases()
    assert bases.shape == (stats["maps"], 3) and np.array_equal(bases[0], np.zeros(3))
    b = bases[maps]
    loc = np.array([e.local_pose for e in est])
    cb, sb = np.cos(b[:, 2]), np.sin(b[:, 2])
    mine = np.stack(
        [b[:, 0] + cb * loc[:, 0] - sb * loc[:, 1], b[:, 1] + sb * loc[:, 0] + cb * loc[:, 1]], axis=1
    )
    assert np.allclose(mine, smoothed[:, :2], atol=1e-12)
    # step_many(local=True) gives the same run, with what to_world needs
    m = fsgslam.Pipeline(mode="hierarchical")
    idx, st, p, skipped, lm, lp = m.step_many(scans, stamps, poses, ANGLE_MIN, ANGLE_INC, local=True)
    assert skipped == 0 and idx.tolist() == [e.index for e in est[: len(idx)]]
    assert np.array_equal(lm, maps[: len(idx)]) and np.array_equal(lp, loc[: len(idx)])
    assert np.array_equal(p, np.array([e.pose for e in est[: len(idx)]]))
    assert np.array_equal(m.to_world(lm.astype(np.int64), lp), smoothed[: len(idx)])
    assert len(m.step_many(scans[:2], stamps[:2] + 100.0)) == 4
    with pytest.raises(ValueError, match="does not exist"):
        m.to_world(np.array([stats["maps"] + 5]), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        m.to_world(np.array([0, 1]), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        m.to_world(np.array([0]), np.zeros((1, 2)))
    with pytest.raises(ValueError):
        m.local_map_cloud(stats["maps"] + 5)


def test_the_paper_mode_has_one_map():
    poses, scans, stamps = _room_run("paper")
    pl = fsgslam.Pipeline(mode="paper")
    est = []
    for k in range(60):
        out = pl.step(scans[k], ANGLE_MIN, ANGLE_INC, stamps[k], poses[k])
        est.extend(out.estimates)
        assert (out.ekf is None or not out.ekf.closed_map) and out.closed_map is None
    assert pl.hierarchy_stats() is None
    assert all(e.local_map == 0 and np.array_equal(e.local_pose, e.pose) for e in est)
    assert np.array_equal(pl.smoothed_poses(est), np.array([e.pose for e in est]))
    assert np.array_equal(pl.local_map_bases(), np.zeros((1, 3)))
    assert pl.local_map_cloud(0).shape == (0, 2)
    fr, to, z, act, chi2 = pl.loop_edges()
    assert len(fr) == len(to) == len(act) == len(chi2) == 0 and z.shape == (0, 3)
    lp = np.array([e.local_pose for e in est])
    assert np.array_equal(pl.to_world(np.zeros(len(est), dtype=np.int64), lp), lp)


# -- office-loops: a figure eight with revisits ------------------------------------------------


@pytest.fixture(scope="module")
def office():
    """office-loops (92.5 m, two loops), seed 1, in both systems (about 3 s each)."""
    return {m: fsgslam.run_scenario("office-loops", seed=1, mode=m) for m in ("hierarchical", "paper")}


def _walls_in_first_pose_frame(scenario, seed):
    sim = fsgslam.simulate(scenario, seed)
    x0, y0, p0 = next(iter(sim)).true_pose
    c, s = np.cos(p0), np.sin(p0)
    w = sim.walls()

    def tr(p):
        dx, dy = p[:, 0] - x0, p[:, 1] - y0
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)

    return np.concatenate([tr(w[:, :2]), tr(w[:, 2:])], axis=1)


def _distance_to_walls(points, walls):
    a, ab = walls[:, :2], walls[:, 2:] - walls[:, :2]
    t = np.clip(((points[:, None, :] - a[None]) * ab[None]).sum(-1) / (ab**2).sum(-1)[None], 0, 1)
    return np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=-1).min(1)


def _chi2_3_quantile(p):
    """The p-quantile of chi-squared with 3 degrees of freedom, by bisection of its CDF."""
    cdf = lambda x: math.erf(math.sqrt(x / 2)) - math.sqrt(2 * x / math.pi) * math.exp(-x / 2)  # noqa: E731
    lo, hi = 0.0, 100.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < p else (lo, mid)
    return 0.5 * (lo + hi)


def _position_errors(run, poses):
    return np.hypot(*(poses[:, :2] - run.truth[:, :2]).T)


def test_office_loops_closes_loops_and_the_smoothed_trajectory_follows_the_truth(office):
    h, p = office["hierarchical"], office["paper"]
    st = h.hierarchy
    assert st is not None and p.hierarchy is None
    # 92.5 m in 2 m maps; the revisits of both loops close (measured: 43 in use, 4 rejected)
    assert st["maps"] >= 30 and st["loop_edges"] > 0 and not st["full"]
    e_h, e_online, e_p = (_position_errors(h, h.poses), _position_errors(h, h.online_poses),
                          _position_errors(p, p.poses))
    print(f"office-loops seed 1: hierarchical smoothed mean {e_h.mean():.3f} max {e_h.max():.3f} m "
          f"(online {e_online.mean():.3f} / {e_online.max():.3f}); paper mean {e_p.mean():.3f} "
          f"max {e_p.max():.3f} m")
    # measured on seed 1: smoothed mean 0.010 m, max 0.069 m (paper 0.017 / 0.081); on seeds
    # 2-5 the smoothed mean is 0.004-0.015 m except seed 4, 0.084 m (paper 0.006-0.011 m)
    assert e_h.mean() < 0.05 and e_h.max() < 0.2
    assert e_p.mean() < 0.05 and e_p.max() < 0.2
    # the loop closures correct the drift the local maps' chain accumulates (seed 1: 0.010 m
    # against 0.023 m online; smoothed below online on 5 of 5 seeds)
    assert e_h.mean() < e_online.mean()
    ang = np.abs(np.angle(np.exp(1j * (h.poses[:, 2] - h.truth[:, 2]))))
    assert ang.max() < 0.03


def test_office_loops_reports_and_maps(office):
    h = office["hierarchical"]
    pl, st = h.pipeline, h.hierarchy
    closes = h.closed_maps
    assert len(closes) == st["maps"] - 1 == sum(s.closed_map for s in h.ekf_steps)
    assert [c["scan"] for c in closes] == [s.index for s in h.ekf_steps if s.closed_map]
    assert [c["new_map"] for c in closes] == list(range(1, st["maps"]))
    assert all(set(c) == {"scan", "new_map", "candidates", "loops_added", "loops_rejected", "best_score",
                          "optimization"} for c in closes)
    # (loops_added may exceed candidates: a match waiting for its confirmation enters with it)
    # (near candidates, then at most wide_candidates searched by the graph's uncertainty)
    hc = pl.config.hierarchy
    assert all(c["candidates"] <= hc.max_candidates + hc.wide_candidates for c in closes)
    opt = [c["optimization"] for c in closes if c["loops_added"] > 0]
    assert opt and all(o is not None and o["final_cost"] <= o["initial_cost"] for o in opt)
    fr, to, z, act, chi2 = pl.loop_edges()
    assert len(fr) == sum(c["loops_added"] for c in closes) == st["loop_edges"] + st["loop_edges_rejected"]
    assert int(act.sum()) == st["loop_edges"] and z.shape == (len(fr), 3) and chi2.shape == fr.shape
    sep = pl.config.hierarchy.min_separation
    assert np.all(np.abs(to.astype(np.int64) - fr.astype(np.int64)) >= sep)
    # every loop edge still in use passes the chi2_3 gate at the final optimum (the hierarchy
    # switches off the worst one above it and re-optimises, until none is left)
    gate = _chi2_3_quantile(pl.config.hierarchy.loop_gate_probability)
    assert gate == pytest.approx(16.27, abs=0.01)
    assert np.all(chi2[act] <= gate) and np.all(chi2 >= 0.0)
    # and agrees with the optimised bases it joins: within 0.3 m, except matches along a
    # corridor, whose covariance is metres along it (their χ² is within the gate above)
    bases = pl.local_map_bases()
    off = []
    for i, j, m in zip(fr[act], to[act], z[act]):
        bi, bj = bases[i], bases[j]
        c, s = np.cos(bi[2]), np.sin(bi[2])
        d = bj[:2] - bi[:2]
        rel = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        off.append(np.linalg.norm(rel - m[:2]))
    off = np.array(off)
    assert np.median(off) < 0.05 and np.mean(off < 0.3) >= 0.9, off
    # the map and the clouds, on the final bases, lie on the world's walls
    walls = _walls_in_first_pose_frame("office-loops", 1)
    ends, covs = pl.map_segments()
    assert covs.shape == (len(ends), 2, 2) and len(ends) > 100
    d = _distance_to_walls(np.concatenate([ends[:, :2], ends[:, 2:]]), walls)
    assert np.quantile(d, 0.9) < 0.05  # measured 0.015 m (paper mode: 0.025 m)
    pts = np.concatenate([pl.local_map_cloud(i) for i in range(0, st["maps"], 5)])
    assert pts.shape[1] == 2 and len(pts) > 1000
    assert np.quantile(_distance_to_walls(pts, walls), 0.9) < 0.05  # measured 0.016 m


# -- logs ----------------------------------------------------------------------------------------


def test_replay_log_of_a_generated_log_closes_loops_like_fsg_cli(fsg_cli, tmp_path):
    # 2200 scans of office-loops reach the first revisits (measured: 34 maps, 36 loop edges).
    log = tmp_path / "office.mcap"
    subprocess.run(
        [fsg_cli, "sim", "office-loops", str(log), "--scans", "2200", "--seed", "2"],
        check=True,
        capture_output=True,
    )
    run = fsgslam.replay_log(log)
    assert run.pipeline.config.system == "hierarchical"
    assert len(run.stamps) == 2200 and not run.skipped
    assert run.hierarchy["loop_edges"] > 0
    # against the simulator's truth (the log's frames, in the frame of the first pose)
    sim = fsgslam.simulate("office-loops", 2)
    truth = np.array([f.true_pose for f, _ in zip(sim, range(2200))])
    x0, y0, p0 = truth[0]
    c, s = np.cos(p0), np.sin(p0)
    d = truth[run.indices] - truth[0]
    rel = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    err = np.hypot(*(run.poses[:, :2] - rel).T)
    assert err.mean() < 0.06 and err.max() < 0.2  # measured 0.031 / 0.069 m
    # fsg-cli replays it to the same smoothed trajectory and statistics
    out = tmp_path / "cli"
    subprocess.run([fsg_cli, "replay", str(log), "--out", str(out), "--quiet"], check=True,
                   capture_output=True)
    mine = tmp_path / "py.tum"
    fsgslam.write_tum(mine, run.stamps, run.poses)
    assert mine.read_text() == (out / "trajectory.tum").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["local_maps"] == {
        k: run.hierarchy[k] for k in ("maps", "loop_edges", "loop_edges_rejected")
    }
    # the paper's single map on the same log, for comparison
    one = fsgslam.replay_log(log, mode="paper")
    assert one.hierarchy is None and one.pipeline.config.system == "paper"
    assert np.array_equal(one.poses, one.online_poses)
