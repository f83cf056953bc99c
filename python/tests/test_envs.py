# msol.VecEnv against the C++ engine as `msol play --json` drives it, Taxi's transition facts (docs/ENVIRONMENTS.md
# section 1), Gymnasium's autoreset semantics, copies by default and the documented lifetime of the zero-copy views
# (views=True), and bad arguments.
import gc
import json

import numpy as np
import pytest

import msol
from conftest import cli

TAXI_LANDMARKS = {"R": (1, 1), "G": (6, 1), "Y": (1, 6), "B": (5, 6)}


def taxi_index(x, y, passenger):
    return int(passenger) * 36 + (y - 1) * 6 + (x - 1)


def play(family, task, seed, actions, phase="train", extra=()):
    r = cli("play", family, "--task", task, "--seed", seed, "--phase", phase, "--json",
            "--actions", ",".join(map(str, actions)), *extra)
    return [json.loads(line) for line in r.stdout.splitlines()]


def test_families_lists_the_registry_with_specs():
    fams = msol.families()
    assert list(fams) == ["taxi", "taxi-directional", "taxi-large", "moving-bandits", "point-bandits",
                          "ant-movement", "ant-bandits", "ant", "ant-directions"]
    point = fams["point-bandits"]
    assert (point["action_space"], point["action_dim"], point["num_actions"], point["obs_dim"]) == ("continuous", 2, 0, 8)
    assert point["action_low"] == [-1.0, -1.0] and point["action_high"] == [1.0, 1.0]
    assert fams["ant-movement"]["tasks"] == ["+x", "-x", "+y", "-y"] and fams["ant-bandits"]["action_dim"] == 8
    assert (fams["ant"]["obs_dim"], fams["ant"]["action_dim"], fams["ant"]["time_limit"]) == (27, 8, 1000)
    assert fams["taxi"]["action_space"] == "discrete" and fams["taxi"]["action_dim"] == 0
    taxi = fams["taxi"]
    assert (taxi["obs_dim"], taxi["obs_active"], taxi["num_actions"], taxi["time_limit"]) == (72, 1, 6, 50)
    assert taxi["tasks"][:3] == ["R-G", "R-Y", "R-B"] and len(taxi["tasks"]) == 12
    assert fams["taxi-directional"]["obs_dim"] == 288
    assert msol.family_info("taxi", split="gen")["test_tasks"] == ["R-B", "G-Y", "B-G", "Y-R"]
    with pytest.raises(ValueError, match="split applies to taxi families only"):
        msol.family_info("moving-bandits", split="gen")


CASES = [  # family, task, phase, seed, settings (VecEnv keywords), the same as `msol play` flags
    ("taxi", "R-G", "train", 3, {}, []),
    ("taxi", "Y-B", "test", 11, {}, []),
    ("taxi", "G-R", "test", 5, {"shift": 1}, ["--shift", "1"]),
    ("taxi", "B-Y", "train", 7, {"plus_action": True, "time_limit": 20}, ["--plus-action", "--time-limit", "20"]),
    ("taxi-directional", "R-B", "train", 2, {"scramble": 0.3}, ["--scramble", "0.3"]),
    ("taxi-large", "G-Y", "test", 4, {}, []),
    ("moving-bandits", "goal1-1", "train", 9, {}, []),
]


@pytest.mark.parametrize("family,task,phase,seed,settings,flags", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_one_env_plays_the_same_episode_as_msol_play(binary, family, task, phase, seed, settings, flags):
    env = msol.VecEnv(family, phase, envs_per_task=1, seed=seed, tasks=[task], **settings)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.num_actions, size=120)
    steps = play(family, task, seed, actions, phase, flags)
    env.reset()

    def same_state(expected):
        state = env.readable_state(0)
        assert state == {k: expected[k] for k in state}, (state, expected)

    same_state(steps[0])
    for t, expected in enumerate(steps[1:]):
        obs, rewards, terminated, truncated, info = env.step(actions[t:t + 1])
        assert expected["action"] == actions[t]
        assert round(float(rewards[0]), 6) == expected["reward"]
        assert bool(terminated[0]) == expected["terminated"] and bool(truncated[0]) == expected["truncated"]
        if expected["terminated"] or expected["truncated"]:
            assert info["_final_observation"][0] and t == len(steps) - 2  # play stops at the episode's end
            if env.obs_active:
                assert list(env.final_obs_index[0]) == np.atleast_1d(expected["obs_index"]).tolist()
            dense = np.zeros(env.obs_dim, np.float32)
            if env.obs_active:
                dense[np.atleast_1d(expected["obs_index"])] = 1.0
                assert np.array_equal(info["final_observation"][0], dense)
        else:
            assert not info["_final_observation"][0]
            same_state(expected)
            if env.obs_active:
                assert list(env.obs_index[0]) == np.atleast_1d(expected["obs_index"]).tolist()
            if family == "moving-bandits":  # (x, y, g0x, g0y, g1x, g1y) / 400
                want = [expected[k] / 400 for k in ("x", "y", "g0x", "g0y", "g1x", "g1y")]
                assert np.allclose(obs[0], want, rtol=0, atol=1e-6)


def test_taxi_observation_is_the_one_hot_of_position_and_passenger():
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=4)
    obs, info = env.reset()
    assert info == {} and env.episode_start.all()
    for _ in range(30):
        for i in range(env.num_envs):
            s = env.readable_state(i)
            k = taxi_index(int(s["x"]), int(s["y"]), s["passenger"])
            assert env.obs_index[i, 0] == k
            assert obs[i, k] == 1.0 and obs[i].sum() == 1.0
        obs, *_ = env.step(np.random.default_rng(0).integers(0, 6, env.num_envs))


def test_taxi_moves_bump_and_dropoff_as_the_reference_says():
    env = msol.VecEnv("taxi", "train", envs_per_task=1, seed=1, tasks=["R-G"])
    env.reset()
    env.set_state(0, [1, 1, 0, 0, 0, 0])  # on R, passenger outside
    _, r, term, trunc, _ = env.step([1])  # up, into the border wall: stays
    assert env.readable_state(0) == {"x": 1, "y": 1, "passenger": 0} and r[0] == np.float32(-0.1)
    assert not term[0] and not trunc[0]
    env.step([3])  # right to (2, 1)
    assert (env.readable_state(0)["x"], env.readable_state(0)["y"]) == (2, 1)
    env.step([3])  # right into the blocked cell (3, 1): stays
    assert env.readable_state(0)["x"] == 2
    env.set_state(0, [*TAXI_LANDMARKS["R"], 0, 0, 0, 0])
    env.step([5])  # pickup at R
    assert env.readable_state(0)["passenger"] == 1 and env.obs_index[0, 0] == taxi_index(1, 1, 1)
    env.set_state(0, [*TAXI_LANDMARKS["G"], 1, 0, 0, 0])
    obs, r, term, _, info = env.step([5])  # dropoff at G ends the episode with +2
    assert term[0] and abs(r[0] - 2.0) < 1e-6 and info["_final_observation"][0]
    assert env.final_obs_index[0, 0] == taxi_index(6, 1, 1)  # the terminal state as the dropoff left it
    assert env.episode_start[0] and env.last_returns[0] == pytest.approx(2.0, abs=1e-6)


def test_autoreset_truncates_at_the_time_limit_and_terminates_only_on_dropoff():
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=8, time_limit=12)
    env.reset()
    rng = np.random.default_rng(1)
    length = np.zeros(env.num_envs, int)
    ended = 0
    for _ in range(100):
        _, r, term, trunc, info = env.step(rng.integers(0, 6, env.num_envs))
        length += 1
        assert np.array_equal(term, r > 1.0)  # only a dropoff (+2) terminates
        assert np.array_equal(trunc, (length == 12) & ~term)
        assert np.array_equal(info["_final_observation"], term | trunc)
        assert np.array_equal(env.episode_start, term | trunc)
        ended += int((term | trunc).sum())
        length[term | trunc] = 0
    assert ended >= 36 * 8


def test_same_seed_same_trajectories_other_seed_others():
    def run(seed):
        env = msol.VecEnv("taxi-directional", "train", envs_per_task=2, seed=seed)
        env.reset()
        rng = np.random.default_rng(0)
        trace = []
        for _ in range(60):
            obs, r, *_ = env.step(rng.integers(0, env.num_actions, env.num_envs))
            trace.append((env.obs_index.copy(), r.copy()))
        return trace

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b))
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c))


def test_arrays_are_copies_by_default_each_step_its_own():
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=2)
    env.reset()
    buffer, kept = [], []
    for a in (0, 2, 2, 1):  # north, down, down, south
        obs, r, term, trunc, info = env.step(np.full(36, a))
        buffer.append(obs)
        kept.append(obs.copy())
    assert all(np.array_equal(b, k) for b, k in zip(buffer, kept))  # not one buffer stored four times
    assert not np.array_equal(buffer[0], buffer[-1])
    before = env.obs
    obs[:] = 0  # a copy: the engine is untouched
    assert np.array_equal(env.obs, before)


def test_views_when_asked_are_the_engines_buffers_overwritten_by_the_next_step():
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=2, views=True)
    env.reset()
    obs, r, term, trunc, info = env.step(np.zeros(36, np.int64))
    kept = obs.copy()
    obs2, r2, *_ = env.step(np.full(36, 2))  # down
    assert obs2 is obs and r2 is r  # the same buffers every step: no copies
    assert not np.array_equal(obs, kept)  # overwritten in place, as documented
    for a in (obs, r, term, trunc, env.obs_index, info["final_observation"]):
        assert not a.flags.writeable and not a.flags.owndata
        with pytest.raises(ValueError):
            a[0] = 0


def test_views_keep_the_engine_alive():
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=2, views=True)
    obs, _ = env.reset()
    index, expected = env.obs_index, env.obs_index.copy()
    del env
    gc.collect()
    for _ in range(3):  # allocate over freed memory if the buffer had gone
        [np.ones(10_000) for _ in range(20)]
    assert np.array_equal(index, expected) and obs.sum() == 36.0


def test_torch_tensors_are_copies_unless_views_are_asked_for():
    torch = pytest.importorskip("torch")
    env = msol.VecEnv("taxi", "train", envs_per_task=3, seed=2, as_torch=True)
    obs, _ = env.reset()
    assert isinstance(obs, torch.Tensor) and obs.dtype == torch.float32 and obs.shape == (36, 72)
    index = env.obs_index
    obs2, r, term, trunc, info = env.step(torch.full((36,), 3))
    assert obs2.data_ptr() != obs.data_ptr() and term.dtype == torch.bool and r.dtype == torch.float32
    assert torch.equal(index[:, 0], obs.argmax(1))  # index and obs of the same (first) step
    obs2.fill_(5.0)  # writing into a copy leaves the engine alone
    assert env.obs.max().item() == 1.0
    shared = msol.VecEnv("taxi", "train", envs_per_task=3, seed=2, as_torch=True, views=True)
    a, _ = shared.reset()
    b, *_ = shared.step(torch.full((36,), 3))
    assert a.data_ptr() == b.data_ptr()


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown environment family 'taxy'; known families: taxi, taxi-dir"):
        msol.VecEnv("taxy")
    with pytest.raises(TypeError, match="unknown family setting.*shfit.*shift"):
        msol.VecEnv("taxi", shfit=1)
    with pytest.raises(ValueError, match="phase 'tset'"):
        msol.VecEnv("taxi", "tset")
    with pytest.raises(ValueError, match="unknown task 'R-R'.*R-G"):
        msol.VecEnv("taxi", tasks=["R-R"])
    with pytest.raises(ValueError, match="shift"):
        msol.VecEnv("taxi", shift=3)
    with pytest.raises(ValueError, match="envs_per_task"):
        msol.VecEnv("taxi", envs_per_task=0)
    env = msol.VecEnv("taxi", envs_per_task=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(36, np.int64))
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(36,\).*got \(35,\)"):
        env.step(np.zeros(35, np.int64))
    with pytest.raises(ValueError, match=r"shape \(36,\).*got \(36, 1\)"):
        env.step(np.zeros((36, 1), np.int64))
    with pytest.raises(TypeError, match="integers, got dtype float32"):
        env.step(np.zeros(36, np.float32))
    with pytest.raises(TypeError, match="integers"):
        env.step([0.5] * 36)
    bad = np.zeros(36, np.int64)
    bad[7] = 6
    with pytest.raises(ValueError, match="action 6 of env 7 is out of range.*0..5"):
        env.step(bad)
    bad[7] = -1
    with pytest.raises(ValueError, match="action -1 of env 7"):
        env.step(bad)
    with pytest.raises(IndexError, match="env 36 is out of range"):
        env.readable_state(36)
    env.step([1] * 36)  # lists and other integer dtypes are fine
    env.step(np.ones(36, np.int8))


def test_continuous_family_takes_float_rows_and_plays_the_same_episode_as_msol_play(binary):
    env = msol.VecEnv("point-bandits", envs_per_task=1, seed=9, tasks=["goal1-1"])
    assert env.continuous and env.action_dim == 2 and env.num_actions == 0
    assert env.action_low.tolist() == [-1.0, -1.0] and env.action_high.tolist() == [1.0, 1.0]
    obs, _ = env.reset()
    actions = [[1.0, -0.5], [0.25, 1.0], [-1.0, 0.0]]
    r = cli("play", "point-bandits", "--task", "goal1-1", "--seed", 9, "--json",
            "--actions", "; ".join(",".join(map(str, a)) for a in actions))
    lines = [json.loads(line) for line in r.stdout.splitlines()]
    assert [obs[0, 0], obs[0, 4]] == pytest.approx([lines[0]["x"], lines[0]["g0x"]], abs=1e-7)
    for t, a in enumerate(actions, start=1):
        obs, rewards, terminated, truncated, _ = env.step(np.array([a], np.float64))
        assert lines[t]["action"] == a
        assert obs[0, :4].tolist() == pytest.approx([lines[t][k] for k in ("x", "y", "vx", "vy")], abs=1e-6)
        assert rewards[0] == lines[t]["reward"] and not terminated[0] and not truncated[0]


def test_bad_continuous_actions_raise_and_leave_the_simulation_alone():
    env = msol.VecEnv("ant-movement", envs_per_task=1, seed=3)
    env.reset()
    before = [env.get_state(i) for i in range(env.num_envs)]
    with pytest.raises(ValueError, match=r"shape \(4, 8\).*got \(4,\)"):
        env.step(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match=r"shape \(4, 8\).*got \(4, 7\)"):
        env.step(np.zeros((4, 7), np.float32))
    bad = np.zeros((4, 8), np.float32)
    bad[2, 5] = np.nan
    with pytest.raises(ValueError, match="action of env 2: component 5 = nan is not finite"):
        env.step(bad)
    bad[2, 5] = 1.5
    with pytest.raises(ValueError, match=r"action of env 2: component 5 = 1.5 is outside \[-1, 1\]"):
        env.step(bad)
    with np.errstate(over="ignore"), pytest.raises(ValueError, match="not finite"):
        env.step(np.full((4, 8), 1e300))  # float64 beyond float32: inf, refused
    with pytest.raises(TypeError, match="real numbers"):
        env.step(np.zeros((4, 8), np.complex64))
    assert [env.get_state(i) for i in range(env.num_envs)] == before
    torch = pytest.importorskip("torch")
    obs, rewards, *_ = env.step(torch.zeros(4, 8))  # tensors and lists are fine
    assert obs.shape == (4, 27) and np.isfinite(rewards).all()
    env.step([[0.5] * 8] * 4)
