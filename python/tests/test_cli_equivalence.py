"""The same input gives the same trajectory, byte for byte, from Python and from fsg-cli."""

import json
import subprocess

import numpy as np
import pytest

import fsgslam


@pytest.mark.parametrize("mode", ["paper", "hierarchical", None])
def test_demo_trajectory_equals_fsg_cli(fsg_cli, tmp_path, mode):
    # None: neither is told the system; both run the default one.
    out = tmp_path / "demo"
    subprocess.run(
        [fsg_cli, "demo", "--scenario", "featureless-corridor", "--seed", "3",
         *(["--mode", mode] if mode else []), "--out", str(out)],
        check=True,
        capture_output=True,
    )
    run = fsgslam.run_scenario("featureless-corridor", seed=3, mode=mode)
    assert run.pipeline.config.system == (mode or fsgslam.DEFAULT_SYSTEM)
    mode = run.pipeline.config.system
    assert len(run.stamps) == fsgslam.simulate("featureless-corridor", 3).frame_count
    mine = tmp_path / "py.tum"
    fsgslam.write_tum(mine, run.stamps, run.poses)
    assert mine.read_text() == (out / "trajectory.tum").read_text()
    # and the estimate is a real one: close to the truth
    assert np.max(np.hypot(*(run.poses[:, :2] - run.truth[:, :2]).T)) < 0.5
    summary = json.loads((out / "summary.json").read_text())
    if mode == "hierarchical":
        assert run.hierarchy is not None and run.hierarchy["maps"] > 1
        assert summary["local_maps"] == {
            k: run.hierarchy[k] for k in ("maps", "loop_edges", "loop_edges_rejected")
        }
    else:
        assert run.hierarchy is None and "local_maps" not in summary


def test_replay_trajectory_equals_fsg_cli(fsg_cli, intel_head, tmp_path):
    # Both default to the hierarchical system for logs.
    out = tmp_path / "replay"
    subprocess.run(
        [fsg_cli, "replay", str(intel_head), "--out", str(out), "--quiet"],
        check=True,
        capture_output=True,
    )
    run = fsgslam.replay_log(intel_head)
    assert run.pipeline.config.system == "hierarchical"
    assert len(run.stamps) == 400
    mine = tmp_path / "py.tum"
    fsgslam.write_tum(mine, run.stamps, run.poses)
    assert mine.read_text() == (out / "trajectory.tum").read_text()
    t, p = fsgslam.read_tum(mine)
    assert np.array_equal(t, run.stamps) and np.allclose(p, run.poses, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["local_maps"]["maps"] == run.hierarchy["maps"] > 1
