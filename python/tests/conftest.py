# Shared settings of the Python API tests: where the msol binary and the sources are (CTest sets them), and the
# tiny fixed-seed run configuration the training and policy tests share.
import os
import subprocess
from pathlib import Path

import pytest

SOURCE_DIR = Path(os.environ.get("MSOL_SOURCE_DIR", Path(__file__).resolve().parents[2]))
BINARY = Path(os.environ.get("MSOL_BINARY", SOURCE_DIR / "build" / "msol"))
QUICK = SOURCE_DIR / "configs" / "quick.toml"

# quick.toml shrunk to a few seconds: 40 updates of option learning and 20 of transfer on small networks, with
# evaluations, metrics rows and periodic checkpoints all happening.
TINY = {
    "train.frames_per_task": 600, "transfer.frames_per_task": 300, "eval.interval_frames": 300,
    "log.interval_frames": 150, "log.checkpoint_interval_frames": 300, "model.hidden": 64, "model.hidden2": 32,
    "model.option_embed": 16, "model.features": 64, "seed": 3,
}


def cli(*args, check=True):
    """Runs the msol binary; returns the completed process (stdout and stderr as text)."""
    r = subprocess.run([str(BINARY), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"msol {' '.join(map(str, args))} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r


def cli_sets(overrides):
    """The same overrides as --set arguments."""
    out = []
    for k, v in overrides.items():
        out += ["--set", f"{k}={str(v).lower() if isinstance(v, bool) else v}"]
    return out


@pytest.fixture(scope="session")
def binary():
    if not BINARY.exists():
        pytest.fail(f"msol binary not found at {BINARY}; build the project (MSOL_BINARY names another)")
    return BINARY
