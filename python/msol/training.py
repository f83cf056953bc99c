"""Training from Python: ``msol.train(config, overrides, out)`` runs what ``msol train`` runs, in-process.

A config is a TOML path, a dict (nested ``{"train": {"lr": 1e-3}}`` or dotted ``{"train.lr": 1e-3}``; a
``"base"`` entry names a TOML file to inherit from, relative to the current directory), or None (the defaults,
the paper's Taxi MSOL). Overrides are keyed as ``--set`` keys and applied after it, exactly as the CLI's
``--set key=value``. Config mistakes raise ``msol.ConfigError`` (a ValueError) with the CLI's one-line message
naming the key.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import tomllib
from pathlib import Path

from . import _msol


def _scalar_text(key: str, value, *, for_set: bool) -> str:
    """A Python scalar as TOML value text; strings as TOML strings in a file, as plain text for --set."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value) if for_set else json.dumps(os.fspath(value))
    raise TypeError(f"config key '{key}': {type(value).__name__} is not a config value (bool, int, float or str)")


def _flatten(config: dict) -> dict:
    flat = {}
    for key, value in config.items():
        if not isinstance(key, str):
            raise TypeError(f"config keys are strings, got {key!r}")
        if isinstance(value, dict):
            for name, inner in value.items():
                if isinstance(inner, dict):
                    raise TypeError(f"config key '{key}.{name}': sections hold scalars, not tables")
                flat[f"{key}.{name}"] = inner
        else:
            flat[key] = value
    return flat


def config_toml(config: dict) -> str:
    """A config dict as TOML text: top-level keys first, then one table per section."""
    flat = _flatten(config)
    top = [f"{k} = {_scalar_text(k, v, for_set=False)}" for k, v in flat.items() if "." not in k]
    sections: dict[str, list[str]] = {}
    for k, v in flat.items():
        if "." in k:
            section, name = k.split(".", 1)
            sections.setdefault(section, []).append(f"{name} = {_scalar_text(k, v, for_set=False)}")
    lines = top + [line for s, body in sections.items() for line in ([f"[{s}]"] + body)]
    return "\n".join(lines) + "\n"


def _source(config, overrides) -> "_msol.ConfigSource":
    src = _msol.ConfigSource()
    if isinstance(config, (str, os.PathLike)):
        src.path = os.fspath(config)
    elif isinstance(config, dict):
        src.toml = config_toml(config)
    elif config is not None:
        raise TypeError(f"config must be a TOML path, a dict or None, got {type(config).__name__}")
    sets = []
    for key, value in (overrides or {}).items():
        if not isinstance(key, str):
            raise TypeError(f"override keys are --set keys (str), got {key!r}")
        sets.append(f"{key}={_scalar_text(key, value, for_set=True)}")
    src.sets = sets
    return src


def resolve_config(config=None, overrides=None) -> dict:
    """The fully resolved config (every key) as a dict of sections, as a run would write it to config.toml;
    raises ConfigError for what ``msol train`` refuses."""
    return tomllib.loads(_msol.resolve_config(_source(config, overrides)))


def train(config=None, overrides=None, out=None, *, from_run=None, resume=None, quiet=True, progress=None) -> dict:
    """Runs the config's phases and returns the run's summary.json as a dict.

    out: the run directory (must not exist; default ``runs/<config stem>-seed<seed>`` as the CLI's).
    from_run: a trained run directory or checkpoint to start the transfer from (the CLI's --from).
    resume: a stopped run's directory to continue (then config, overrides, out and from_run must be None).
    quiet: no progress line on stderr. progress: a callable called after every update with a dict (phase,
    update, updates, frames_per_task, total_frames_per_task, recent_return, eval_return, fps); returning False
    stops the run as Ctrl-C does, and an exception it raises stops it the same way and is re-raised.

    Ctrl-C (or SIGTERM) finishes the current update, writes a checkpoint and raises ``msol.Interrupted``, a
    KeyboardInterrupt (``.signal`` is the signal's number); ``train(resume=out)`` continues the run.
    The loop runs with the GIL released. As the CLI does, it sets the process's torch intra-op and OpenBLAS
    threads to the config's ``threads`` (default 1), which the torch module shares.
    """
    if resume is not None:
        if config is not None or overrides or out is not None or from_run is not None:
            raise ValueError("resume continues a run with its own config.toml; drop config, overrides, out and "
                             "from_run")
        src = _msol.ConfigSource()
        run_dir = os.fspath(resume)
        if not (Path(run_dir) / "config.toml").exists():
            raise ValueError(f"resume={run_dir}: not a run directory (no config.toml)")
        _msol.train(src, "", resume=run_dir, quiet=quiet, progress=progress)
    else:
        src = _source(config, overrides)
        if out is None:
            stem = Path(os.fspath(config)).stem if isinstance(config, (str, os.PathLike)) else "default"
            seed = tomllib.loads(_msol.resolve_config(src))["seed"]
            out = f"runs/{stem}-seed{seed}"
        run_dir = os.fspath(out)
        _msol.train(src, run_dir, from_checkpoint="" if from_run is None else os.fspath(from_run), quiet=quiet,
                    progress=progress)
    with open(Path(run_dir) / "summary.json") as f:
        return json.load(f)
