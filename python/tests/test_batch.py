"""replay_many: many logs at once on a local process pool, a Dask or a Ray cluster; each log's
results are those of a single replay_log call, its trajectory.tum byte for byte."""

import csv
import importlib
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fsgslam
from conftest import INTEL
from test_replay_odometry import _sim_mcap, _write_carmen

DATA = INTEL.parent
#: Scans of each simulated log (37.5 Hz): a few seconds each, so a batch takes seconds.
SIM_SCANS = 300
#: Scans of the CARMEN log with relations: 12 s, so that some relations span more than 10 s.
CARMEN_SCANS = 450


@pytest.fixture(scope="module")
def sim_logs(fsg_cli, tmp_path_factory):
    """Three simulated logs and a garbage one: two MCAP logs of one file name in two folders
    (their results folders must differ), a CARMEN log with a relations file beside it."""
    root = tmp_path_factory.mktemp("logs")
    a, b, c = root / "a", root / "b", root / "c"
    for d in (a, b, c):
        d.mkdir()
    _sim_mcap(fsg_cli, a / "corridor.mcap", scans=SIM_SCANS, seed=1)
    _sim_mcap(fsg_cli, b / "corridor.mcap", scans=SIM_SCANS, seed=2)
    src = root / "src.mcap"
    _sim_mcap(fsg_cli, src, scans=CARMEN_SCANS, seed=3)
    scans = list(fsgslam.read_scans(src))
    carmen = c / "sim3.clf"
    _write_carmen(carmen, scans, [s.stamp for s in scans], laser_offset=True)
    rel = c / "sim3.relations"
    spans = _write_relations(rel, list(fsgslam.read_scans(carmen)))
    garbage = root / "garbage.clf"
    garbage.write_bytes(b"this is no log\n\x00\xff\xfe" * 50)
    ok = [a / "corridor.mcap", b / "corridor.mcap", carmen]
    return SimpleNamespace(
        ok=ok,
        garbage=garbage,
        all=ok + [garbage],
        folders=["corridor", "corridor-2", "sim3", "garbage"],
        relations=rel,
        spans=spans,
    )


def _write_relations(path, scans):  # type: ignore[no-untyped-def]
    """Relations between scans' odometry poses, short ones (10 scans, 0.27 s) and long ones (420
    scans, 11.2 s); returns each relation's span (s) in file order."""
    pairs = [(k, k + 10) for k in range(0, 400, 20)] + [(k, k + 420) for k in range(0, 30, 5)]
    lines, spans = ["# t1 t2 x y z roll pitch yaw"], []
    for i, j in pairs:
        (x1, y1, p1), (x2, y2, p2) = scans[i].odometry, scans[j].odometry
        c, s = np.cos(p1), np.sin(p1)
        dx, dy = x2 - x1, y2 - y1
        rx, ry = c * dx + s * dy, -s * dx + c * dy
        t1, t2 = scans[i].stamp, scans[j].stamp
        lines.append(f"{t1:.6f} {t2:.6f} {rx:.6f} {ry:.6f} 0 0 0 {p2 - p1:.6f}")
        spans.append(t2 - t1)
    path.write_text("\n".join(lines) + "\n")
    return np.array(spans)


@pytest.fixture(scope="module")
def singles(sim_logs, tmp_path_factory):
    """trajectory.tum of one replay_log call per simulated log, and the runs."""
    d = tmp_path_factory.mktemp("single")
    out = {}
    for k, log in enumerate(sim_logs.ok):
        run = fsgslam.replay_log(log)
        tum = d / f"{k}.tum"
        fsgslam.write_tum(tum, run.stamps, run.poses)
        out[log] = SimpleNamespace(run=run, tum=tum.read_bytes())
    return out


@pytest.fixture(scope="module")
def pool_run(sim_logs, tmp_path_factory):
    """replay_many of the four logs on the local pool of two workers, its stderr kept."""
    out = tmp_path_factory.mktemp("pool") / "out"
    err = tmp_path_factory.mktemp("pool-err") / "stderr.txt"
    old = sys.stderr
    with open(err, "w") as f:
        sys.stderr = f
        try:
            results = fsgslam.replay_many(sim_logs.all, out, workers=2)
        finally:
            sys.stderr = old
    return SimpleNamespace(results=results, out=out, stderr=err.read_text())


def test_pool_maps_every_log_and_reports_the_garbage_one(sim_logs, singles, pool_run):
    results, out = pool_run.results, pool_run.out
    assert [r.status for r in results] == ["ok", "ok", "ok", "failed"]
    assert [Path(r.folder).name for r in results] == sim_logs.folders
    assert [r.log for r in results] == [str(p) for p in sim_logs.all]
    bad = results[3]
    assert not bad.ok and bad.error and bad.scans == 0 and bad.relations is None
    assert json.loads((out / "garbage" / "summary.json").read_text())["error"] == bad.error
    for log, r in zip(sim_logs.ok, results):
        folder = Path(r.folder)
        assert r.error == "" and r.scans == len(singles[log].run.stamps) > 200
        assert r.cpu_s > 0 and r.wall_s > 0 and r.cpu_ms_per_scan is not None
        # The whole point: the batch's result is the single call's, to the byte.
        assert (folder / "trajectory.tum").read_bytes() == singles[log].tum
        assert (folder / "odometry.tum").is_file()
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["log"] == str(log) and summary["status"] == "ok"
        assert summary["scans"] == r.scans and summary["cpu_s"] == r.cpu_s
        assert summary["options"] == {
            "mode": "hierarchical",
            "lidar_only": False,
            "range_mode": None,
            "feature_every": 10,
            "max_scans": None,
        }
    # One progress line per log, in the order they finished.
    lines = pool_run.stderr.splitlines()
    assert sorted(line.split()[0] for line in lines) == ["1/4", "2/4", "3/4", "4/4"]
    assert sum(" ok " in line for line in lines) == 3
    assert any(str(sim_logs.garbage) in line and "failed: " in line for line in lines)


def test_summary_csv_has_a_row_per_log(sim_logs, pool_run):
    with open(pool_run.out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "ok", "ok", "failed"]
    assert rows[3]["error"] == pool_run.results[3].error != ""
    assert rows[3]["scans"] == "0" and rows[3]["cpu_ms_per_scan"] == ""
    for row, r in zip(rows[:3], pool_run.results):
        assert int(row["scans"]) == r.scans
        assert float(row["cpu_ms_per_scan"]) == pytest.approx(1e3 * r.cpu_s / r.scans)
    # Only the CARMEN log has relations beside it.
    assert [row["relations"] != "" for row in rows] == [False, False, True, False]


def test_relations_figures_are_relations_error_over_all_and_within_10s(sim_logs, singles, pool_run):
    r = pool_run.results[2]
    run = singles[sim_logs.ok[2]].run
    every = fsgslam.relations_error(sim_logs.relations, run.stamps, run.poses)
    assert every["unmatched"] == 0 and every["relations"] == len(sim_logs.spans) == 26
    short = sim_logs.spans <= 10.0
    assert 0 < short.sum() < len(short)
    assert r.relations == every["relations"] and r.translation_m == every["translation_m"]["mean"]
    assert r.rotation_deg == every["rotation_deg"]["mean"]
    # Every relation is matched, so the errors come in file order and the short ones are known.
    assert r.relations_10s == short.sum()
    t_short, r_short = every["errors_translation_m"][short], every["errors_rotation_deg"][short]
    assert r.translation_10s_m == pytest.approx(t_short.mean(), rel=1e-12)
    assert r.rotation_10s_deg == pytest.approx(r_short.mean(), rel=1e-12)
    assert r.translation_10s_m != r.translation_m
    rel = json.loads((Path(r.folder) / "summary.json").read_text())["relations"]
    assert rel["file"] == str(sim_logs.relations)
    assert rel["all"]["relations"] == 26 and rel["within_10s"]["relations"] == short.sum()
    assert "errors_translation_m" not in rel["all"]


def test_odometry_tum_is_fsg_cli_s(fsg_cli, sim_logs, pool_run, tmp_path):
    cli = tmp_path / "cli"
    subprocess.run(
        [fsg_cli, "replay", str(sim_logs.ok[0]), "--out", str(cli), "--quiet"],
        check=True,
        capture_output=True,
    )
    t_cli, p_cli = fsgslam.read_tum(cli / "odometry.tum")
    t, p = fsgslam.read_tum(Path(pool_run.results[0].folder) / "odometry.tum")
    assert (t == t_cli).all() and len(t) == SIM_SCANS
    np.testing.assert_allclose(p, p_cli, rtol=0, atol=1e-9)
    # And the trajectory is fsg-cli's too (replay_log is).
    traj = Path(pool_run.results[0].folder) / "trajectory.tum"
    assert traj.read_bytes() == (cli / "trajectory.tum").read_bytes()


def test_bad_arguments_raise_before_any_log_runs(sim_logs, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="workers"):
        fsgslam.replay_many(sim_logs.ok, out, workers=0)
    with pytest.raises(ValueError, match="empty"):
        fsgslam.replay_many([], out)
    with pytest.raises(ValueError, match="list of logs"):
        fsgslam.replay_many(str(sim_logs.ok[0]), out)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown replay_log option.*: speed"):
        fsgslam.replay_many(sim_logs.ok, out, speed=2)
    with pytest.raises(ValueError, match="unknown system"):
        fsgslam.replay_many(sim_logs.ok, out, mode="fast")
    with pytest.raises(ValueError, match="baseline needs wheel odometry"):
        fsgslam.replay_many(sim_logs.ok, out, mode="baseline", lidar_only=True)
    with pytest.raises(ValueError, match="cluster must be"):
        fsgslam.replay_many(sim_logs.ok, out, cluster="spark")
    assert not out.exists()


def test_folder_names_drop_every_extension_and_stay_unique():
    from fsgslam.batch import unique_names

    logs = ["/d/intel.clf.bz2", "/e/intel.clf", "/f/aces.clf.bz2", "/g/intel.mcap", "/h/.log"]
    assert unique_names(logs) == ["intel", "intel-2", "aces", "intel-3", ".log"]


def _same_as_pool(results, pool_run):  # type: ignore[no-untyped-def]
    """The per-log results of another engine equal the pool's (times aside)."""
    assert [r.status for r in results] == [r.status for r in pool_run.results]
    assert [r.error for r in results] == [r.error for r in pool_run.results]
    for r, p in zip(results, pool_run.results):
        assert Path(r.folder).name == Path(p.folder).name
        assert (r.scans, r.relations, r.translation_m, r.relations_10s, r.translation_10s_m) == (
            p.scans,
            p.relations,
            p.translation_m,
            p.relations_10s,
            p.translation_10s_m,
        )
        if r.ok:
            for name in ("trajectory.tum", "odometry.tum"):
                assert (Path(r.folder) / name).read_bytes() == (Path(p.folder) / name).read_bytes()


def test_a_local_dask_cluster_gives_the_pool_s_results(sim_logs, pool_run, tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed: pip install 'dask[distributed]'"
    )
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=":0",
    ) as cluster, distributed.Client(cluster) as client:
        results = fsgslam.replay_many(
            sim_logs.all, tmp_path / "out", cluster=client, progress=False
        )
    _same_as_pool(results, pool_run)


def test_a_local_ray_cluster_gives_the_pool_s_results(sim_logs, pool_run, tmp_path, monkeypatch):
    # A Ray of this machine alone, before ray is imported (its constants are read then): no
    # usage report to its makers, and every process on the loopback address, not on the
    # machine's outward one, which Ray otherwise takes even when given 127.0.0.1.
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    ray = pytest.importorskip("ray", reason="ray is not installed: pip install ray")
    constants = importlib.import_module("ray._private.ray_constants")
    monkeypatch.setattr(constants, "ENABLE_RAY_CLUSTER", False, raising=False)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
    )
    try:
        results = fsgslam.replay_many(
            sim_logs.all, tmp_path / "out", workers=2, cluster=ray, progress=False
        )
        # The name works too, on the Ray already initialised.
        again = fsgslam.replay_many(
            sim_logs.ok[:1], tmp_path / "again", cluster="ray", progress=False
        )
    finally:
        ray.shutdown()
    _same_as_pool(results, pool_run)
    assert again[0].ok and Path(again[0].folder, "trajectory.tum").read_bytes() == Path(
        pool_run.results[0].folder, "trajectory.tum"
    ).read_bytes()


def test_intel_and_aces_together(tmp_path):
    # Two full real logs (about 10 s each on one core).
    logs = [DATA / "intel" / "intel.clf.bz2", DATA / "aces" / "aces.clf.bz2"]
    for log in logs:
        if not log.exists():
            pytest.skip(f"SKIPPED: {log} not present")
    results = fsgslam.replay_many(logs, tmp_path / "out", workers=2, progress=False)
    assert [r.status for r in results] == ["ok", "ok"], [r.error for r in results]
    assert [Path(r.folder).name for r in results] == ["intel", "aces"]
    for r in results:
        assert r.relations is not None and r.relations > 1000
        assert r.relations_10s is not None and 0 < r.relations_10s < r.relations
        assert r.translation_m is not None and 0 < r.translation_m < 1.0
        assert r.translation_10s_m is not None and 0 < r.translation_10s_m < 1.0
        summary = json.loads((Path(r.folder) / "summary.json").read_text())
        assert summary["relations"]["file"].endswith(Path(r.folder).name + ".relations")
        assert (Path(r.folder) / "odometry.tum").is_file()


def _cli(*args):  # type: ignore[no-untyped-def]
    return subprocess.run(
        [sys.executable, "-m", "fsgslam.batch", *map(str, args)], capture_output=True, text=True
    )


def test_the_command_line_maps_logs_and_says_when_one_failed(sim_logs, tmp_path):
    out = tmp_path / "out"
    two = sim_logs.ok[:2]
    p = _cli(*two, "--out", out, "--workers", "2", "--lidar-only", "--mode", "paper")
    assert p.returncode == 0, p.stderr
    assert p.stderr.splitlines()[-1].startswith("2 logs: 2 ok, 0 failed")
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "ok"]
    for log, name in zip(two, ["corridor", "corridor-2"]):
        folder = out / name
        run = fsgslam.replay_log(log, mode="paper", lidar_only=True)
        mine = tmp_path / f"{name}.tum"
        fsgslam.write_tum(mine, run.stamps, run.poses)
        assert (folder / "trajectory.tum").read_bytes() == mine.read_bytes()
        # A lidar-only run was fed no odometry: there is none to write.
        assert not (folder / "odometry.tum").exists()
        options = json.loads((folder / "summary.json").read_text())["options"]
        assert options["mode"] == "paper" and options["lidar_only"] is True
    bad = _cli(sim_logs.ok[0], sim_logs.garbage, tmp_path / "missing.clf", "--out", out, "--quiet")
    assert bad.returncode == 1
    assert bad.stderr.splitlines() == [f"3 logs: 1 ok, 2 failed ({out / 'summary.csv'})"]
    assert _cli(sim_logs.ok[0], "--out", out, "--workers", "0").returncode == 2


def test_the_console_script_is_the_batch_command():
    scripts = importlib.metadata.entry_points(group="console_scripts")
    (ep,) = [e for e in scripts if e.name == "fsgslam-replay-many"]
    assert ep.value == "fsgslam.batch:main"
