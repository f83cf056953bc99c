"""The batched environments from Python: msol's C++ engine with Gymnasium's vector-env step semantics.

Observations, rewards and flags are copies by default: an array (or tensor) you get from ``reset()``,
``step()`` or a property is yours, it does not change with later steps and writing into it changes nothing in
the engine (``buffer.append(obs)`` keeps every step's). ``views=True`` hands out the engine's own buffers
instead (no copies, for speed): read-only NumPy arrays that stay valid memory for as long as you hold them
(they keep their engine alive), whose contents the next ``step()`` or ``reset()`` overwrites in place;
``reset(seed=...)`` builds a new engine, so views taken before it no longer follow the environments (take them
again). With ``views=True, as_torch=True`` the tensors share the engine's memory and torch cannot make them
read-only: writing into one corrupts the engine's state.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _msol

#: The family settings VecEnv accepts as keyword arguments (the config's ``env.*`` keys), with defaults.
SETTINGS = {"shift": 0, "split": "all", "plus_action": False, "scramble": 0.0, "time_limit": 0,
            "bandit_tasks": 10}


def _check_settings(settings: dict) -> None:
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise TypeError(f"unknown family setting(s) {', '.join(unknown)}; settings are: {', '.join(SETTINGS)}")


def families() -> dict:
    """Every registered family by name, with its default settings: description, obs_dim, obs_active (hot
    entries of a one-hot observation, 0 for dense ones), num_actions, action_space ("discrete" or
    "continuous"), action_dim, action_low and action_high (continuous: floats per action and their bounds),
    time_limit, action_names, tasks and test_tasks."""
    return {name: _msol.family_info(name) for name in _msol.family_names()}


def family_info(name: str, **settings) -> dict:
    """One family's entry of families() with settings (e.g. split="gen" changes the task lists)."""
    _check_settings(settings)
    return _msol.family_info(name, **settings)


def _as_array(values):
    """A NumPy array from an array, a torch tensor (shared memory on the CPU) or a sequence."""
    if isinstance(values, np.ndarray):
        return values
    if type(values).__module__.startswith("torch"):
        try:
            return values.numpy()  # a CPU tensor without grad: shares its memory
        except (RuntimeError, TypeError):
            return values.detach().cpu().numpy()
    return np.asarray(values)


class VecEnv:
    """``num_tasks * envs_per_task`` environments of one family, contiguous by task (env i plays task
    ``i // envs_per_task``), each with its own RNG stream derived from (seed, stream, i) exactly as the
    trainer's engine: ``VecEnv(f, "train", 3, seed)`` is the engine of a training run with that seed, and
    ``stream=100`` (``"test"``: 101) with ``envs_per_task=eval.episodes_per_task`` its evaluation.

    ``step(actions)`` takes one integer action per env (discrete families) or a float array
    ``[num_envs, action_dim]`` (the MuJoCo families, ``continuous`` True: every value finite and within
    ``action_low``/``action_high``, else ValueError and no env moves; nothing is clipped) and returns
    ``(obs, rewards, terminated, truncated, info)``; an env whose episode ended is reset at once (Gymnasium's same-step autoreset): ``obs`` is then the
    first observation of its new episode, and the last one of the ended episode is in
    ``info["final_observation"]``, valid in the rows where ``info["_final_observation"]`` is True.

    ``obs`` is dense float32 ``[num_envs, obs_dim]``; one-hot families (Taxi) also give the hot indices as
    ``obs_index`` ``[num_envs, obs_active]`` (int64, what msol's policies read). With ``as_torch=True`` every
    array is returned as a torch tensor. Every array is a copy unless ``views=True`` (see the module's
    docstring: the engine's buffers, overwritten by each step).

    Arguments: family (see ``msol.families()``), phase "train" or "test", envs_per_task, seed, and keyword
    only: tasks (a list of task names to play instead of all of the phase's), stream, as_torch, views, and the
    family's settings (shift, split, plus_action, scramble, time_limit, bandit_tasks).
    """

    def __init__(self, family: str, phase: str = "train", envs_per_task: int = 3, seed: int = 1, *,
                 tasks=None, stream: int = 0, as_torch: bool = False, views: bool = False, **settings):
        _check_settings(settings)
        if not isinstance(family, str):
            raise TypeError(f"family must be a family name (str), got {type(family).__name__}")
        if tasks is not None and (isinstance(tasks, str) or not all(isinstance(t, str) for t in tasks)):
            raise TypeError("tasks must be a list of task names, e.g. ['R-G', 'G-R']")
        self._args = dict(family=family, phase=phase, envs_per_task=envs_per_task, stream=stream,
                          tasks=None if tasks is None else list(tasks), **settings)
        self.as_torch = bool(as_torch)
        self.views = bool(views)
        self._build(seed)

    def _build(self, seed: int) -> None:
        self.seed = seed
        self._engine = _msol.VecEnv(seed=seed, **self._args)
        e = self._engine
        views = {"obs": e.obs_view, "final_obs": e.final_obs_view, "obs_index": e.obs_index_view,
                 "final_obs_index": e.final_obs_index_view, "rewards": e.rewards_view,
                 "terminated": e.terminated_view, "truncated": e.truncated_view,
                 "episode_start": e.episode_start_view}
        if self.as_torch:
            import torch

            with warnings.catch_warnings():  # the views are read-only on purpose; torch warns about that
                warnings.simplefilter("ignore", UserWarning)
                views = {k: None if v is None else torch.from_numpy(v) for k, v in views.items()}
        self._views = views

    # What the environments are.
    family = property(lambda self: self._engine.family, doc="The family's name.")
    phase = property(lambda self: self._engine.phase, doc='"train" or "test".')
    num_envs = property(lambda self: self._engine.num_envs)
    num_tasks = property(lambda self: self._engine.num_tasks)
    envs_per_task = property(lambda self: self._engine.envs_per_task)
    obs_dim = property(lambda self: self._engine.obs_dim, doc="Length of a dense observation.")
    obs_active = property(lambda self: self._engine.obs_active,
                          doc="Hot entries of a one-hot observation (0: dense observations).")
    num_actions = property(lambda self: self._engine.num_actions, doc="Discrete actions (0 for continuous ones).")
    continuous = property(lambda self: self._engine.continuous, doc="Whether actions are float vectors.")
    action_dim = property(lambda self: self._engine.action_dim, doc="Floats per continuous action (0: discrete).")
    action_low = property(lambda self: np.array(self._engine.action_low, np.float32),
                          doc="Lower bound of each action component (continuous families).")
    action_high = property(lambda self: np.array(self._engine.action_high, np.float32),
                           doc="Upper bound of each action component (continuous families).")
    time_limit = property(lambda self: self._engine.time_limit)
    action_names = property(lambda self: self._engine.action_names)
    task_names = property(lambda self: self._engine.task_names, doc="The tasks played, in env-group order.")
    task_ids = property(lambda self: self._engine.task_ids,
                        doc="Each played task's index in the family's task list of the phase.")
    task_of = property(lambda self: np.repeat(np.arange(self.num_tasks), self.envs_per_task),
                       doc="The task (index into task_names) of each env.")

    def _get(self, name: str):
        """The engine's buffer `name`: a copy, or (views=True) the buffer itself."""
        v = self._views[name]
        if v is None or self.views:
            return v
        return v.clone() if self.as_torch else v.copy()

    # The engine's buffers (copies unless views=True; see the module's docstring).
    obs = property(lambda self: self._get("obs"))
    obs_index = property(lambda self: self._get("obs_index"), doc="Hot indices (one-hot families), else None.")
    final_obs = property(lambda self: self._get("final_obs"))
    final_obs_index = property(lambda self: self._get("final_obs_index"))
    rewards = property(lambda self: self._get("rewards"))
    terminated = property(lambda self: self._get("terminated"))
    truncated = property(lambda self: self._get("truncated"))
    episode_start = property(lambda self: self._get("episode_start"),
                             doc="True where obs begins an episode (after reset(), and where one just ended).")

    @property
    def last_returns(self) -> np.ndarray:
        """The return of each env's most recent finished episode (NaN before its first)."""
        return np.asarray(self._engine.last_returns)

    @property
    def optimal_start_return(self) -> float:
        """The mean optimal return from the envs' current states (the evaluation's optimum; NaN without oracle)."""
        return self._engine.optimal_start_return

    def reset(self, *, seed: int | None = None):
        """Starts every env afresh; with a seed, on new RNG streams of that seed. Returns (obs, info)."""
        if seed is not None:
            self._build(seed)
        self._engine.reset()
        return self._get("obs"), {}

    def step(self, actions):
        """One integer action per env (array, list or tensor of shape [num_envs]), or for a continuous family
        one row of action_dim floats per env ([num_envs, action_dim]); returns
        (obs, rewards, terminated, truncated, info)."""
        self._engine.step(_as_array(actions))
        info = {"final_observation": self._get("final_obs"), "_final_observation": self._get("episode_start")}
        return self._get("obs"), self._get("rewards"), self._get("terminated"), self._get("truncated"), info

    def readable_state(self, env: int) -> dict:
        """Env ``env``'s state as named numbers (Taxi: x, y, passenger; ...), as ``msol play --json`` prints it."""
        return self._engine.readable_state(env)

    def render(self, env: int) -> str:
        return self._engine.render(env)

    def get_state(self, env: int) -> list:
        """Env ``env``'s full dynamic state (Taxi: x, y, passenger, rot, last action, elapsed steps)."""
        return self._engine.get_state(env)

    def set_state(self, env: int, state) -> None:
        """Puts env ``env`` into ``state`` (as get_state returns it; after reset()); its observation follows, and
        a new episode begins there (episode_start, and its return counted from 0)."""
        self._engine.set_state(env, [float(x) for x in state])

    def __repr__(self) -> str:
        return (f"VecEnv({self.family!r}, phase={self.phase!r}, num_envs={self.num_envs}, "
                f"num_tasks={self.num_tasks}, obs_dim={self.obs_dim}, num_actions={self.num_actions})")
