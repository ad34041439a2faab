import bz2
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, os.path.dirname(__file__))

ROOT = Path(__file__).resolve().parents[2]
INTEL = ROOT.parent / "shared" / "data" / "intel"
for cand in (Path("/work/shared/data/intel"), INTEL):
    if cand.is_dir():
        INTEL = cand
        break


@pytest.fixture(scope="session")
def fsg_cli():
    """The fsg-cli binary: $FSG_CLI (scripts/test-all gives the one `cargo test` built), else
    target/release/fsg-cli, built with cargo if missing (skipped without cargo)."""
    env = os.environ.get("FSG_CLI")
    if env:
        return env
    exe = ROOT / "target" / "release" / "fsg-cli"
    if not exe.exists():
        cargo = shutil.which("cargo")
        if cargo is None or not (ROOT / "Cargo.toml").exists():
            pytest.skip("fsg-cli is not built and cargo is not available")
        subprocess.run(
            [cargo, "build", "--release", "--locked", "-p", "fsg-cli"], cwd=ROOT, check=True
        )
    return str(exe)


@pytest.fixture(scope="session")
def intel_head(tmp_path_factory):
    """The first 400 laser scans of the Intel log as a CARMEN file (skipped without the data)."""
    log = INTEL / "intel.clf.bz2"
    if not log.exists():
        pytest.skip(f"SKIPPED: {log} not present")
    out = tmp_path_factory.mktemp("intel") / "intel-head.clf"
    n = 0
    with bz2.open(log, "rt") as f, open(out, "w") as g:
        for line in f:
            g.write(line)
            if line.startswith("FLASER"):
                n += 1
                if n >= 400:
                    break
    return out
