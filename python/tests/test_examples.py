"""The examples run (plots only when matplotlib is installed)."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_slam_simulation_example(tmp_path):
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "slam_simulation.py"), "--scenario", "featureless-corridor",
         "--out", str(tmp_path / "map.png")],
        check=True, capture_output=True, text=True, cwd=tmp_path,
    ).stdout
    assert "position error" in out


def test_replay_intel_example(intel_head, tmp_path):
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "replay_intel.py"), str(intel_head), "--max-scans", "200",
         "--out", str(tmp_path / "intel.png")],
        check=True, capture_output=True, text=True, cwd=tmp_path,
    ).stdout
    assert "200 scans" in out
