# msol.train: the same run directory as `msol train` for the same config and seed, the CLI's config errors as
# Python exceptions, the progress callback, and stops (callback, Ctrl-C) that write a checkpoint and resume.
import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

import msol
from conftest import QUICK, TINY, cli, cli_sets

TIMING_COLUMNS = {"fps", "elapsed_s"}  # wall-clock columns of metrics.csv; every other column is deterministic
TIMING_SUMMARY = {"fps", "seconds"}


def metrics_without_timing(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, c in enumerate(rows[0]) if c not in TIMING_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


def summary_without_timing(run_dir):
    def strip(j):
        if isinstance(j, dict):
            return {k: strip(v) for k, v in j.items() if k not in TIMING_SUMMARY}
        return j

    return strip(json.loads((run_dir / "summary.json").read_text()))


@pytest.fixture(scope="module")
def cli_run(binary, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    cli("train", QUICK, *cli_sets(TINY), "--out", out, "--quiet")
    return out


def test_train_writes_the_same_run_directory_as_the_cli(cli_run, tmp_path):
    out = tmp_path / "run"
    summary = msol.train(str(QUICK), overrides=TINY, out=out, quiet=True)
    assert summary == json.loads((out / "summary.json").read_text())
    assert (out / "config.toml").read_text() == (cli_run / "config.toml").read_text()
    header = metrics_without_timing(out)[0]
    assert "eval_return" in header and "fps" not in header
    assert metrics_without_timing(out) == metrics_without_timing(cli_run)  # bitwise, as text
    assert summary_without_timing(out) == summary_without_timing(cli_run)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == \
        sorted(p.name for p in (cli_run / "checkpoints").iterdir())
    assert summary["train_return"] is not None and summary["transfer_return"] is not None
    # The same trained networks: every output on every Taxi state, bitwise.
    states = [[k] for k in range(72)]
    for phase in ("train", "transfer"):
        ours, theirs = (msol.load_run(d, phase=phase).distributions(states, task=0) for d in (out, cli_run))
        for field in ("master", "termination", "action", "action_prior", "termination_prior", "value"):
            assert getattr(ours, field).equal(getattr(theirs, field)), (phase, field)


def test_a_dict_config_equals_the_toml_file_it_spells(tmp_path):
    as_dict = {"base": str(QUICK), "seed": 3, "train": {"frames_per_task": 600}, "model.hidden": 64}
    from_file = msol.resolve_config(str(QUICK), {"seed": 3, "train.frames_per_task": 600, "model.hidden": 64})
    assert msol.resolve_config(as_dict) == from_file
    assert from_file["train"]["frames_per_task"] == 600 and from_file["env"]["family"] == "taxi"
    assert msol.resolve_config(None, {"train.lr": 1e-3})["train"]["lr"] == 1e-3
    assert msol.resolve_config(None, {"train.lr": 3})["train"]["lr"] == 3.0  # an integer for a float key


@pytest.mark.parametrize("config,overrides,message", [
    (None, {"train.lrr": 1e-3}, "train.lrr"),
    (None, {"seed": "two"}, "seed"),
    (None, {"seed": -1}, "seed"),
    (None, {"env.family": "taxy"}, "env.family"),
    (None, {"train.frames_per_task": 7}, "frames_per_task"),
    ({"modell": {"options": 2}}, None, "modell"),
    ({"model": {"options": 0}}, None, "model.options"),
    ("missing.toml", None, "missing.toml"),
    (None, {"algo": "distral"}, "model.options"),  # a cross-key check
], ids=["unknown-key", "wrong-type", "out-of-range", "bad-choice", "budget", "unknown-section", "dict-range",
        "missing-file", "cross-key"])
def test_config_errors_are_config_errors_naming_the_key(tmp_path, config, overrides, message):
    with pytest.raises(msol.ConfigError, match=message) as e:
        msol.train(config, overrides, out=tmp_path / "run")
    assert isinstance(e.value, ValueError)
    assert not (tmp_path / "run").exists()  # nothing is written for a refused config


def test_the_cli_refuses_the_same_config_with_the_same_message(binary, tmp_path):
    r = cli("train", "--set", "train.lrr=1e-3", "--out", tmp_path / "cli", check=False)
    with pytest.raises(msol.ConfigError) as e:
        msol.train(None, {"train.lrr": 1e-3}, out=tmp_path / "py")
    assert r.returncode == 2 and r.stderr.strip() == f"msol: config error: {e.value}"


def test_values_that_are_not_config_values_are_type_errors(tmp_path):
    with pytest.raises(TypeError, match="train.lr.*list"):
        msol.train(None, {"train.lr": [1e-3]}, out=tmp_path / "run")
    with pytest.raises(TypeError, match="config must be"):
        msol.train(3, out=tmp_path / "run")


def test_progress_reports_every_update_and_false_stops_with_a_checkpoint(cli_run, tmp_path):
    out = tmp_path / "run"
    seen = []

    def progress(p):
        seen.append(p)
        return not (p["phase"] == "train" and p["update"] == 25)

    with pytest.raises(msol.Interrupted) as e:
        msol.train(str(QUICK), TINY, out=out, progress=progress)
    assert isinstance(e.value, KeyboardInterrupt) and e.value.signal == signal.SIGTERM
    assert [p["update"] for p in seen] == list(range(1, 26))
    assert seen[-1]["frames_per_task"] == 25 * 15 and seen[-1]["total_frames_per_task"] == 600
    assert all(p["updates"] == 40 and p["fps"] > 0 for p in seen)
    assert (out / "checkpoints" / "train-0000000025.ckpt").exists()
    # Resumed, it ends exactly as the uninterrupted run of the same seed.
    summary = msol.train(resume=out)
    assert metrics_without_timing(out) == metrics_without_timing(cli_run)
    assert summary_without_timing(out) == summary_without_timing(cli_run)
    assert summary["transfer_return"] is not None


def test_an_exception_in_progress_stops_the_run_and_is_raised(tmp_path):
    out = tmp_path / "run"

    def progress(p):
        if p["update"] == 3:
            raise ZeroDivisionError("from the callback")

    with pytest.raises(ZeroDivisionError, match="from the callback") as e:
        msol.train(str(QUICK), TINY, out=out, progress=progress)
    assert any("checkpoint written" in n for n in getattr(e.value, "__notes__", []))
    assert (out / "checkpoints" / "train-0000000003.ckpt").exists()


CTRL_C_SCRIPT = """
import sys, msol
def progress(p):
    if p["update"] == 5:
        print("running", flush=True)
try:
    msol.train(sys.argv[1], {"train.frames_per_task": 3_000_000, "model.hidden": 64, "model.hidden2": 32,
                             "model.features": 64, "model.option_embed": 16}, out=sys.argv[2], progress=progress)
except msol.Interrupted as e:
    print("interrupted", e.signal, isinstance(e, KeyboardInterrupt), flush=True)
    raise
"""


def test_ctrl_c_stops_training_with_a_checkpoint_and_raises_keyboard_interrupt(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-c", CTRL_C_SCRIPT, str(QUICK), str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    assert p.stdout.readline().strip() == "running"
    time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert stdout.strip() == f"interrupted {int(signal.SIGINT)} True"
    assert p.returncode == 1, stderr  # the uncaught exception
    assert "msol.Interrupted: train phase stopped by signal 2 after update" in stderr
    assert f"continue with msol.train(resume='{out}')" in stderr
    assert list((out / "checkpoints").glob("train-*.ckpt"))
    assert not (out / "summary.json").exists()
