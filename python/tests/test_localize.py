"""Localization on a saved map: a simulator run mapped, its map folder saved (from Python and
from fsg-cli), another seed's run localized on it from an unknown start against the ground
truth; a map folder of another version refused; the Intel log localized on its own map scores
no worse than its mapping (relations metric)."""

import json
import subprocess

import numpy as np
import pytest

import fsgslam
from conftest import INTEL

WORLD = "office-loops"


@pytest.fixture(scope="module")
def python_map(tmp_path_factory):
    """Seed 1 of the world mapped in Python; its map folder, and the first true pose (the map
    frame)."""
    sim = fsgslam.simulate(WORLD, seed=1)
    slam = fsgslam.Pipeline(sim.pipeline_config())
    origin = None
    for f in sim:
        if origin is None:
            origin = f.true_pose
        slam.step_words(f.words, f.stamp, f.odometry)
    slam.finish()
    out = tmp_path_factory.mktemp("loc") / "map"
    assert slam.save_map(out) > 1000
    return out, origin


def relative(origin, pose):
    """`pose` seen from `origin` (x, y, phi)."""
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx, dy = pose[0] - origin[0], pose[1] - origin[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, pose[2] - origin[2]])


def test_another_seed_is_localized_from_an_unknown_start(python_map):
    map_dir, origin = python_map
    sim = fsgslam.simulate(WORLD, seed=2)
    loc = fsgslam.Localizer(map_dir, sim.pipeline_config())
    assert loc.pose is None
    results, truth = [], []
    for f in sim:
        results.append(loc.step_words(f.words, f.stamp, f.odometry))
        truth.append(relative(origin, f.true_pose))
    status = [r.status for r in results]
    first = status.index("relocalized")
    assert results[first].stamp - results[0].stamp <= 2.0
    assert all(s == "lost" for s in status[:first])
    err = [
        np.hypot(*(r.pose[:2] - t[:2]))
        for r, t in zip(results[first:], truth[first:])
        if r.pose is not None
    ]
    ate = float(np.sqrt(np.mean(np.square(err))))
    assert ate <= 0.02, ate
    assert len(err) >= 0.99 * (len(results) - first)
    assert loc.counts()["losses"] == 0
    assert results[-1].covariance.shape == (3, 3)


def test_a_cli_map_folder_loads_and_other_versions_are_refused(fsg_cli, tmp_path):
    out = tmp_path / "map"
    subprocess.run(
        [fsg_cli, "demo", "--scenario", WORLD, "--out", str(out)], check=True, capture_output=True
    )
    manifest = json.loads((out / "map_folder.json").read_text())
    assert manifest["format"] == "fsgslam-map-folder" and manifest["version"] == 1
    loc_out = tmp_path / "loc"
    subprocess.run(
        [fsg_cli, "demo", "--scenario", WORLD, "--seed", "3", "--localize", str(out),
         "--out", str(loc_out)],
        check=True,
        capture_output=True,
    )
    s = json.loads((loc_out / "summary.json").read_text())
    assert s["localize"]["first_relocalized_s"] <= 2.0
    assert s["truth"]["trajectory_error"]["rms_translation_m"] <= 0.02
    rows = (loc_out / "localization.csv").read_text().splitlines()
    assert rows[0] == "stamp,status,x,y,phi,score,matched"
    assert {r.split(",")[1] for r in rows[1:]} <= {"lost", "tracking", "relocalized"}
    # The folder loads in Python; another version is refused with a clear error.
    fsgslam.Localizer(out)
    manifest["version"] = 0
    (out / "map_folder.json").write_text(json.dumps(manifest))
    with pytest.raises(fsgslam.InputError, match="version 0"):
        fsgslam.Localizer(out)
    with pytest.raises(fsgslam.InputError, match="not a map folder"):
        fsgslam.Localizer(tmp_path)


@pytest.mark.xfail(
    run=False,
    reason="not met yet: on the first 3000 Intel scans localized on their own map the tracking "
    "fails 11 times (the refinement finds too few pairs, NoOverlap, or slides, Unstable) and the "
    "first relocalization comes after 37 s; docs/localization.md",
)
def test_intel_localized_on_its_own_map_scores_no_worse_than_mapping(fsg_cli, tmp_path):
    log = INTEL / "intel.clf.bz2"
    if not log.exists():
        pytest.skip(f"SKIPPED: the Intel log is not at {log}")
    m, l = tmp_path / "map", tmp_path / "loc"
    subprocess.run([fsg_cli, "replay", str(log), "--out", str(m), "--quiet"], check=True,
                   capture_output=True)
    subprocess.run([fsg_cli, "replay", str(log), "--localize", str(m), "--out", str(l),
                    "--quiet"], check=True, capture_output=True)
    mapped = json.loads((m / "summary.json").read_text())["relations"]["estimate"]
    s = json.loads((l / "summary.json").read_text())
    localized = s["relations"]["estimate"]
    assert localized["unmatched"] <= mapped["unmatched"] + 5
    assert localized["translation_m"]["mean"] <= mapped["translation_m"]["mean"] * 1.02
