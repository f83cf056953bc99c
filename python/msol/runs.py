"""Looking inside a run directory: its resolved config, metrics and summary, and its trained policy.

The policy of an MSOL, Distral or flat run answers, for a task and a batch of observations, what the paper's
networks say (as torch tensors of probabilities): the master q^H(z|s), each option's termination q^T(b=1|s,z)
and its learned prior p^T(b=1|s,z), each option's actions q^L(a|s,z) and prior p^L(a|s,z), and the value
V(s, z_prev). ``act`` takes one step of the hierarchical policy exactly as msol's evaluation does.
"""

from __future__ import annotations

import csv
import json
import numbers
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _msol
from .envs import SETTINGS, VecEnv, _as_array

_INT_COLUMNS = {"step", "update", "frames_per_task"}


def _cell(column: str, text: str):
    if column in _INT_COLUMNS:
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_metrics(path) -> list[dict]:
    """metrics.csv as a list of dicts (numbers as int or float, NaN where a value is missing)."""
    with open(path, newline="") as f:
        return [{k: _cell(k, v) for k, v in row.items()} for row in csv.DictReader(f)]


def _torch():
    import torch

    return torch


@dataclass
class Distributions:
    """What the policy says for B observations of one task; m options, A actions, P primitive actions (hard
    options + primitives only; else 0). Probabilities, float32 torch tensors. Distral and flat policies have one
    option, chosen anew at every step: their master and termination are 1."""

    master: "torch.Tensor"             # [B, m+P] q^H(z|s)
    termination: "torch.Tensor"        # [B, m]  q^T(b=1|s, z_prev=z): option z ends at s
    termination_prior: "torch.Tensor"  # [B, m]  the learned prior p^T(b=1|s, z)
    action: "torch.Tensor"             # [B, m, A] q^L(a|s,z)
    action_prior: "torch.Tensor"       # [B, m, A] p^L(a|s,z)
    value: "torch.Tensor"              # [B, m+1] V(s, z_prev); column m: at an episode start (no option yet)


@dataclass
class GaussianDistributions:
    """What a policy with continuous actions (the MuJoCo families) says for B observations; m options, A action
    dimensions. Each option's actions are tanh(u) mapped onto the family's bounds, u ~ N(mean, exp(log_std)^2)
    per dimension: these are the Gaussians of u. float32 torch tensors. Distral has one option (master and
    termination 1); flat has one and no prior (the prior fields are None)."""

    master: "torch.Tensor"             # [B, m] q^H(z|s)
    termination: "torch.Tensor"        # [B, m] q^T(b=1|s, z_prev=z)
    mean: "torch.Tensor"               # [B, m, A] q^L(u|s,z)
    log_std: "torch.Tensor"            # [B, m, A]
    value: "torch.Tensor"              # [B, m+1] V(s, z_prev); column m: at an episode start
    termination_prior: "torch.Tensor | None" = None  # [B, m] p^T(b=1|s, z)
    prior_mean: "torch.Tensor | None" = None         # [B, m, A] p^L(u|s,z)
    prior_log_std: "torch.Tensor | None" = None      # [B, m, A]


@dataclass
class ActStep:
    """One step of the hierarchical policy for B rows (torch tensors)."""

    action: "torch.Tensor"          # int64 [B]; continuous actions: float32 [B, A] within the bounds
    option: "torch.Tensor"          # int64 [B]: z_t, pass it as prev_option next step
    new_option: "torch.Tensor"      # bool [B]: the master chose (the previous option ended, or episode start)
    could_continue: "torch.Tensor"  # bool [B]: there was a previous option to keep (not an episode start)


class Policy:
    """A trained policy from a checkpoint (``msol.load_run(dir).policy``).

    Rows and tasks: ``task`` is a task index (of the checkpoint's phase: training tasks for a train checkpoint,
    the test tasks for a transfer one) for every row, or one index per row, or None when the rows are laid out
    task-major for all tasks with the same number each, as a ``VecEnv`` of the same phase lays them out (then the
    computation is the trainer's own, row for row). Observations are dense float rows ``[B, obs_dim]`` or, for
    one-hot families, hot indices ``[B, obs_active]`` (int64, ``VecEnv.obs_index``); NumPy or torch.

    ``act`` keeps no state: pass the options it returned as ``prev_option`` and the env's ``episode_start``
    flags at the next step (prev_option None means every row starts an episode). deterministic=True takes the
    argmax of b, z and a, as msol's evaluation; False samples from a generator seeded by ``seed``.

    With continuous actions (``continuous`` True, the MuJoCo families), ``distributions`` returns
    ``GaussianDistributions`` and ``act`` float action rows within the family's bounds; the run's config.toml
    (next to ``checkpoints/``) says how the networks are built.
    """

    def __init__(self, checkpoint, seed: int = 0):
        self.checkpoint = Path(checkpoint)
        self.continuous = bool(_msol.checkpoint_is_continuous(str(checkpoint)))
        if self.continuous:
            self._p = _msol.GaussianPolicy(str(checkpoint), str(self.checkpoint.parent.parent / "config.toml"), seed)
        else:
            self._p = _msol.Policy(str(checkpoint), seed)

    method = property(lambda self: self._p.method, doc='"msol", "distral" or "flat".')
    phase = property(lambda self: self._p.phase, doc='The checkpoint\'s phase, "train" or "transfer".')
    update = property(lambda self: self._p.update)
    hierarchical = property(lambda self: self._p.hierarchical)
    num_tasks = property(lambda self: self._p.num_tasks)
    num_options = property(lambda self: self._p.num_options)
    num_primitives = property(lambda self: 0 if self.continuous else self._p.num_primitives)
    num_actions = property(lambda self: 0 if self.continuous else self._p.num_actions,
                           doc="Discrete actions (0 with continuous ones).")
    action_dim = property(lambda self: self._p.action_dim if self.continuous else 0,
                          doc="Floats per continuous action (0 with discrete ones).")
    obs_dim = property(lambda self: self._p.obs_dim)
    obs_active = property(lambda self: 0 if self.continuous else self._p.obs_active)

    @staticmethod
    def _rows_arg(values):
        if values is None:
            return None
        return int(values) if isinstance(values, numbers.Integral) else _as_array(values)

    def distributions(self, obs, task=None) -> "Distributions | GaussianDistributions":
        torch = _torch()
        d = self._p.distributions(_as_array(obs), self._rows_arg(task))
        kind = GaussianDistributions if self.continuous else Distributions
        return kind(**{k: torch.from_numpy(v) for k, v in d.items()})

    def act(self, obs, task=None, prev_option=None, episode_start=None, deterministic=True) -> ActStep:
        torch = _torch()
        d = self._p.act(_as_array(obs), self._rows_arg(task), self._rows_arg(prev_option),
                        self._rows_arg(episode_start), deterministic)
        return ActStep(**{k: torch.from_numpy(v) for k, v in d.items()})

    def __repr__(self) -> str:
        actions = f"action_dim={self.action_dim}" if self.continuous else f"actions={self.num_actions}"
        return (f"Policy({self.method}, phase={self.phase!r}, update={self.update}, tasks={self.num_tasks}, "
                f"options={self.num_options}, {actions})")


class Run:
    """A run directory: ``config`` (the resolved config.toml as a dict of sections), ``summary``
    (summary.json, None while the run has not finished), ``metrics`` (metrics.csv as a pandas DataFrame when
    pandas is importable, else a list of dicts; ``metric_rows`` is always the list) and ``policy`` (the
    checkpoint's policy: by default the last phase's final checkpoint; see ``msol.Policy``)."""

    def __init__(self, path, *, phase=None, checkpoint=None, use_pandas=None):
        self.path = Path(path)
        if not (self.path / "config.toml").exists():
            raise ValueError(f"'{self.path}' is not a run directory (no config.toml)")
        with open(self.path / "config.toml", "rb") as f:
            self.config = tomllib.load(f)
        summary = self.path / "summary.json"
        self.summary = json.loads(summary.read_text()) if summary.exists() else None
        metrics = self.path / "metrics.csv"
        self.metric_rows = read_metrics(metrics) if metrics.exists() else []
        self.metrics = self.metric_rows
        if use_pandas is not False:
            try:
                import pandas
            except ImportError:
                if use_pandas:
                    raise
            else:
                self.metrics = pandas.DataFrame(self.metric_rows)
        self._checkpoint = Path(checkpoint) if checkpoint is not None else self._final_checkpoint(phase)
        self._policy = None

    def _final_checkpoint(self, phase):
        ck = self.path / "checkpoints"
        phases = [phase] if phase is not None else ["transfer", "train"]
        for p in phases:
            if p not in ("train", "transfer"):
                raise ValueError(f"phase must be \"train\" or \"transfer\", got {p!r}")
            final = ck / f"{p}-final.ckpt"
            if final.exists():
                return final
            periodic = sorted(ck.glob(f"{p}-*.ckpt"))
            if periodic:
                return periodic[-1]
        return None

    @property
    def checkpoint(self) -> Path | None:
        """The checkpoint the policy comes from."""
        return self._checkpoint

    @property
    def policy(self) -> Policy:
        if self._policy is None:
            if self._checkpoint is None:
                raise ValueError(f"run '{self.path}' has no checkpoint yet")
            self._policy = Policy(self._checkpoint)
        return self._policy

    @property
    def family(self) -> str:
        return self.config["env"]["family"]

    @property
    def env_settings(self) -> dict:
        """The run's family settings (the env.* keys VecEnv takes)."""
        return {k: self.config["env"][k] for k in SETTINGS}

    def make_env(self, phase="train", envs_per_task=None, seed=None, stream=0, **kwargs) -> VecEnv:
        """A VecEnv of the run's family and settings: by default the run's training engine (its
        env.envs_per_task and seed); msol's evaluation of a phase is envs_per_task=eval.episodes_per_task with
        stream=100 (train) or 101 (test)."""
        return VecEnv(self.family, phase, self.config["env"]["envs_per_task"] if envs_per_task is None else envs_per_task,
                      self.config["seed"] if seed is None else seed, stream=stream, **self.env_settings, **kwargs)

    def distributions(self, obs, task=None) -> Distributions:
        return self.policy.distributions(obs, task)

    def act(self, obs, task=None, prev_option=None, episode_start=None, deterministic=True) -> ActStep:
        return self.policy.act(obs, task, prev_option, episode_start, deterministic)

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, algo={self.config.get('algo')!r}, family={self.family!r})"


def load_run(path, *, phase=None, checkpoint=None, use_pandas=None) -> Run:
    """Opens a run directory. phase: "train" or "transfer" picks that phase's final (else newest) checkpoint
    for ``run.policy`` (default: the last phase run); checkpoint: a checkpoint file instead. use_pandas: None
    uses pandas for ``run.metrics`` when importable, False never, True requires it."""
    return Run(path, phase=phase, checkpoint=checkpoint, use_pandas=use_pandas)
