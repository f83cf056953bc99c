# msol.load_run: the resolved config, metrics and summary as written, and the trained policy: its greedy steps
# (run.act) replay msol's own deterministic evaluation to the same returns, and its distributions are
# consistent with those steps, normalised, and the same whichever way the rows are laid out.
import csv

import numpy as np
import pytest
import torch

import msol
from conftest import QUICK, TINY


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    base = tmp_path_factory.mktemp("runs")
    out["msol"] = base / "msol"
    msol.train(str(QUICK), TINY, out=out["msol"])
    out["frozen-primitives"] = base / "prim"
    msol.train(str(QUICK), {**TINY, "phases": "transfer", "transfer.mode": "frozen-primitives"},
               out=out["frozen-primitives"], from_run=out["msol"])
    out["distral"] = base / "distral"
    msol.train(str(QUICK), {**TINY, "algo": "distral", "model.options": 1, "phases": "train"}, out=out["distral"])
    return out


def greedy_evaluation(run, phase):
    """msol's evaluation (train/evaluate.cpp) replayed from Python: one episode per env of a fresh engine on the
    evaluation's stream, greedy steps of the policy, per-task means in the same order of additions."""
    per_task = run.config["eval"]["episodes_per_task"]
    env = run.make_env("train" if phase == "train" else "test", envs_per_task=per_task,
                       stream=100 if phase == "train" else 101)
    env.reset()
    returns = [0.0] * env.num_envs
    finished = [False] * env.num_envs
    prev = None
    while not all(finished):
        step = run.act(env.obs_index, task=None, prev_option=prev, episode_start=env.episode_start)
        _, rewards, term, trunc, _ = env.step(step.action)
        prev = step.option
        for i in range(env.num_envs):
            if not finished[i]:
                returns[i] += float(rewards[i])
                finished[i] = bool(term[i] or trunc[i])
    task_returns = [0.0] * env.num_tasks
    for i in range(env.num_envs):
        task_returns[i // per_task] += returns[i] / per_task
    mean = 0.0
    for t in task_returns:
        mean += t / len(task_returns)
    return mean, task_returns


@pytest.mark.parametrize("name,phase", [("msol", "train"), ("msol", "transfer"), ("frozen-primitives", "transfer"),
                                        ("distral", "train")])
def test_greedy_steps_replay_the_cpp_evaluation_exactly(runs, name, phase):
    run = msol.load_run(runs[name], phase=phase)
    assert run.policy.phase == phase
    mean, task_returns = greedy_evaluation(run, phase)
    expected = run.summary["phases"][phase]
    assert task_returns == expected["eval_task_returns"]
    assert mean == expected["eval_return"]


def test_load_run_reads_config_metrics_and_summary(runs):
    run = msol.load_run(runs["msol"], use_pandas=False)
    assert run.config["seed"] == 3 and run.config["model"]["hidden"] == 64 and run.config["env"]["family"] == "taxi"
    with open(runs["msol"] / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(run.metrics) == len(rows) and run.metrics is run.metric_rows
    # The evaluation before the first update (eval.at_start): update 0, frames 0, no training numbers.
    start = run.metrics[0]
    assert start["phase"] == "train" and start["update"] == 0 and start["frames_per_task"] == 0
    assert np.isnan(start["train_return"]) and not np.isnan(start["eval_return"])
    first = run.metrics[1]
    assert first["phase"] == "train" and first["step"] == 10 and isinstance(first["frames_per_task"], int)
    assert np.isnan(first["eval_return"])  # no evaluation at the first row of an update
    evals = [r["eval_return"] for r in run.metrics if r["phase"] == "train" and not np.isnan(r["eval_return"])]
    assert evals[-1] == run.summary["train_return"]
    assert run.checkpoint.name == "transfer-final.ckpt" and run.policy.phase == "transfer"
    assert msol.load_run(runs["msol"], phase="train").checkpoint.name == "train-final.ckpt"


def taxi_states(passenger):
    return np.array([[passenger * 36 + k] for k in range(36)], np.int64)


def test_distributions_are_normalised_and_shaped_per_option(runs):
    p = msol.load_run(runs["msol"], phase="train").policy
    assert (p.num_tasks, p.num_options, p.num_actions, p.hierarchical) == (12, 4, 6, True)
    d = p.distributions(taxi_states(1), task=2)
    assert d.master.shape == (36, 4) and d.action.shape == (36, 4, 6) and d.action_prior.shape == (36, 4, 6)
    assert d.termination.shape == (36, 4) and d.termination_prior.shape == (36, 4) and d.value.shape == (36, 5)
    for probs in (d.master, d.action, d.action_prior):
        assert torch.allclose(probs.sum(-1), torch.ones(()), atol=1e-5)
    for probs in (d.termination, d.termination_prior):
        assert ((probs > 0) & (probs < 1)).all()


def test_task_layouts_agree(runs):
    p = msol.load_run(runs["msol"], phase="train").policy
    obs = np.concatenate([taxi_states(0)[:3]] * 12)  # task-major: 3 rows of each of the 12 tasks
    all_tasks = p.distributions(obs)
    per_row = p.distributions(obs, task=np.repeat(np.arange(12), 3))
    one = [p.distributions(obs[3 * t:3 * t + 3], task=t) for t in range(12)]
    for field in ("master", "termination", "action", "value", "action_prior", "termination_prior"):
        a, b = getattr(all_tasks, field), getattr(per_row, field)
        assert torch.allclose(a, b, atol=1e-6), field
        assert torch.allclose(a, torch.cat([getattr(o, field) for o in one]), atol=1e-6), field
    # The priors are shared by every task; the posteriors are each task's own.
    assert torch.allclose(all_tasks.action_prior[:3], all_tasks.action_prior[33:], atol=1e-6)
    assert not torch.allclose(all_tasks.master[:3], all_tasks.master[33:], atol=1e-6)


def test_dense_and_index_observations_give_the_same_answer(runs):
    p = msol.load_run(runs["msol"], phase="train").policy
    index = taxi_states(0)
    dense = np.zeros((36, 72), np.float32)
    dense[np.arange(36), index[:, 0]] = 1.0
    a, b = p.distributions(index, task=4), p.distributions(torch.from_numpy(dense), task=4)
    assert torch.equal(a.action, b.action) and torch.equal(a.value, b.value)


def test_act_follows_the_argmax_of_the_distributions(runs):
    p = msol.load_run(runs["msol"], phase="train").policy
    obs = taxi_states(1)
    d = p.distributions(obs, task=5)
    start = p.act(obs, task=5)  # no previous option: every row starts an episode
    assert start.new_option.all() and not start.could_continue.any()
    assert torch.equal(start.option, d.master.argmax(1))
    assert torch.equal(start.action, d.action[torch.arange(36), start.option].argmax(1))
    prev = torch.full((36,), 2)
    cont = p.act(obs, task=5, prev_option=prev)
    assert cont.could_continue.all()
    assert torch.equal(cont.new_option, d.termination[:, 2] > 0.5)
    want = torch.where(cont.new_option, d.master.argmax(1), prev)
    assert torch.equal(cont.option, want)
    sampled = p.act(obs, task=5, prev_option=prev, deterministic=False)
    assert ((sampled.action >= 0) & (sampled.action < 6)).all()


def test_distral_has_one_option_chosen_at_every_step(runs):
    p = msol.load_run(runs["distral"]).policy
    assert (p.method, p.num_options, p.hierarchical) == ("distral", 1, False)
    d = p.distributions(taxi_states(0), task=0)
    assert torch.equal(d.master, torch.ones(36, 1)) and torch.equal(d.termination, torch.ones(36, 1))


def test_primitives_extend_the_masters_choices(runs):
    p = msol.load_run(runs["frozen-primitives"]).policy
    assert (p.num_options, p.num_primitives) == (4, 6)
    d = p.distributions(taxi_states(0), task=0)
    assert d.master.shape == (36, 10)
    # Hard options: the posteriors are the priors.
    assert torch.equal(d.action, d.action_prior)


def test_bad_policy_arguments_raise_clear_errors(runs, tmp_path):
    p = msol.load_run(runs["msol"], phase="train").policy
    with pytest.raises(ValueError, match="multiple of 12"):
        p.distributions(taxi_states(0)[:5])
    with pytest.raises(ValueError, match=r"task index 0..11"):
        p.distributions(taxi_states(0), task=12)
    with pytest.raises(ValueError, match=r"shape \(rows, 72\)"):
        p.distributions(np.zeros((4, 71), np.float32), task=0)
    with pytest.raises(ValueError, match="not a one-hot"):
        p.distributions(np.full((4, 72), 0.5, np.float32), task=0)
    with pytest.raises(ValueError, match="hot indices must lie in 0..71"):
        p.distributions(np.array([[72]]), task=0)
    with pytest.raises(ValueError, match=r"prev_option must have shape \(36,\)"):
        p.act(taxi_states(0), task=0, prev_option=np.zeros(3, np.int64))
    with pytest.raises(ValueError, match="prev_option values"):
        p.act(taxi_states(0), task=0, prev_option=np.full(36, 4))
    # One int stands for every row, as an array of that int does.
    np.testing.assert_array_equal(p.act(taxi_states(0), task=0, prev_option=1, episode_start=0).action,
                                  p.act(taxi_states(0), task=0, prev_option=np.ones(36, np.int64),
                                        episode_start=np.zeros(36, np.int64)).action)
    with pytest.raises(TypeError, match="prev_option must be integers, got dtype float"):
        p.act(taxi_states(0), task=0, prev_option=np.zeros(36, np.float32))
    with pytest.raises(TypeError, match="obs must be numbers"):
        p.distributions(np.array([["a"]]), task=0)
    with pytest.raises(ValueError, match="not a run directory"):
        msol.load_run(tmp_path)
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(msol.CheckpointError, match="bad.ckpt"):
        msol.Policy(bad)


def test_a_policy_with_continuous_actions_gives_gaussians_and_force_rows(tmp_path):
    """point-bandits: MSOL's Gaussian options and the flat Gaussian policy, read back from their checkpoints."""
    small = {"env.bandit_tasks": 2, "env.envs_per_task": 2, "model.hidden": 8, "model.hidden2": 8,
             "model.features": 8, "log.interval_frames": 100, "eval.interval_frames": 200,
             "eval.episodes_per_task": 1}
    out = tmp_path / "point"
    msol.train(str(QUICK.parent / "point-bandits-msol.toml"),
               {**small, "train.frames_per_task": 200, "transfer.frames_per_task": 100}, out=out)
    run = msol.load_run(out, phase="train")
    p = run.policy
    assert p.continuous and p.method == "msol" and p.hierarchical
    assert (p.action_dim, p.num_options, p.num_tasks, p.num_actions, p.obs_dim) == (2, 2, 2, 0, 8)
    env = run.make_env("train", envs_per_task=3)
    d = p.distributions(env.obs)  # task-major rows of both tasks
    assert isinstance(d, msol.GaussianDistributions)
    assert d.master.shape == (6, 2) and d.mean.shape == (6, 2, 2) and d.prior_log_std.shape == (6, 2, 2)
    assert d.value.shape == (6, 3) and d.termination.shape == (6, 2)
    assert torch.allclose(d.master.sum(1), torch.ones(6))
    # A fresh training run's posteriors are its priors' copies up to what 200 frames changed; both finite.
    assert torch.isfinite(d.mean).all() and torch.isfinite(d.prior_mean).all()
    step = p.act(env.obs)
    assert step.action.dtype == torch.float32 and step.action.shape == (6, 2)
    assert bool(step.new_option.all()) and not bool(step.could_continue.any())  # every row starts an episode
    # Greedy: the master's argmax, then tanh of that option's mean (the bounds are [-1, 1]).
    assert torch.equal(step.option, d.master.argmax(1))
    chosen = d.mean[torch.arange(6), step.option]
    assert torch.allclose(step.action, torch.tanh(chosen), atol=1e-6)
    # One task for every row: the same rows as the task-major call's.
    one = p.distributions(env.obs[3:6], task=1)
    assert torch.allclose(one.mean, d.mean[3:6])
    nxt = p.act(env.obs, prev_option=step.option, episode_start=np.zeros(6, dtype=bool))
    assert bool(nxt.could_continue.all())
    assert torch.equal(nxt.option[~nxt.new_option], step.option[~nxt.new_option])
    with pytest.raises(ValueError, match="obs must have shape"):
        p.act(np.zeros((3, 5), np.float32), task=0)
    with pytest.raises(ValueError, match="prev_option values must be options 0..1"):
        p.act(env.obs, prev_option=np.full(6, 2))
    # The transfer checkpoint has the test tasks' heads; flat has one option and no prior.
    assert msol.load_run(out).policy.phase == "transfer"
    flat_out = tmp_path / "flat"
    msol.train(str(QUICK.parent / "point-bandits-flat.toml"), {**small, "transfer.frames_per_task": 100}, out=flat_out)
    f = msol.load_run(flat_out).policy
    assert f.continuous and f.method == "flat" and f.num_options == 1
    fd = f.distributions(env.obs[:4], task=0)
    assert fd.prior_mean is None and fd.mean.shape == (4, 1, 2)
    assert torch.allclose(f.act(env.obs[:4], task=0).action, torch.tanh(fd.mean[:, 0]), atol=1e-6)


def test_two_threads_on_one_policy_get_the_answers_one_thread_gets(runs):
    """The passes run with the GIL released over the policy's shared caches: threads take turns on them."""
    import threading

    run = msol.load_run(runs["msol"], phase="train")
    env = run.make_env("train", envs_per_task=4)
    env.reset()
    batches = []
    rng = np.random.default_rng(1)
    for _ in range(6):
        batches.append(env.obs_index)
        env.step(rng.integers(0, env.num_actions, env.num_envs))
    want = [run.policy.distributions(b).master for b in batches]
    errors, mismatches = [], []

    def work():
        try:
            for _ in range(30):
                for b, w in zip(batches, want):
                    if not torch.equal(run.policy.distributions(b).master, w):
                        mismatches.append(1)
                    run.policy.act(b, deterministic=False)
        except Exception as e:  # noqa: BLE001 - a race shows as any error
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and not mismatches, (errors[:1], len(mismatches))


def test_torch_errors_reach_python_as_their_message_without_a_cpp_backtrace():
    with pytest.raises(RuntimeError) as info:
        msol._msol._raise_torch_error("the shapes do not fit")
    text = str(info.value)
    assert text == "the shapes do not fit", text  # not "... Exception raised from ... frame #0: ..."
