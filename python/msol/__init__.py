"""msol from Python: the batched environments, training, and looking inside trained options.

    import msol
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=1)      # 36 Taxi envs, Gymnasium vector semantics
    summary = msol.train("configs/quick.toml", {"seed": 2}, out="runs/q2")
    run = msol.load_run("runs/q2", phase="train")
    d = run.distributions(env.obs_index, task=0)                     # q^H, q^T, q^L, p^L, p^T, V as torch tensors

The compiled part is the ``_msol`` extension built by msol's CMake project into ``build/python/msol``;
``PYTHONPATH=build/python`` makes this package importable from the build tree.
"""

from . import _msol
from ._msol import CheckpointError, ConfigError, Interrupted, RunStopped
from .envs import SETTINGS, VecEnv, families, family_info
from .runs import ActStep, Distributions, GaussianDistributions, Policy, Run, load_run, read_metrics
from .training import config_toml, resolve_config, train

__all__ = [
    "ActStep", "CheckpointError", "ConfigError", "Distributions", "GaussianDistributions", "Interrupted", "Policy", "Run",
    "RunStopped",
    "SETTINGS", "VecEnv", "config_toml", "families", "family_info", "load_run", "read_metrics", "resolve_config",
    "train",
]
