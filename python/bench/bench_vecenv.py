#!/usr/bin/env python3
"""Env steps/s of msol.VecEnv.step from Python (the binding's cost per batch step), for comparison with the
C++ engine's (build/msol_bench --benchmark_filter=Taxi, or `msol bench`).

    PYTHONPATH=build/python /usr/bin/python3 python/bench/bench_vecenv.py [--family taxi] [--envs-per-task 3]
    (--family point-bandits, ant-movement or ant-bandits: float actions)
"""

import argparse
import time

import numpy as np

import msol


def steps_per_second(family, envs_per_task, seconds, as_torch):
    env = msol.VecEnv(family, "train", envs_per_task=envs_per_task, seed=1, as_torch=as_torch, views=True)
    env.reset()
    rng = np.random.default_rng(0)
    if env.continuous:  # the MuJoCo families: float rows within the bounds; each step costs microseconds
        actions = [rng.uniform(env.action_low, env.action_high, (env.num_envs, env.action_dim)).astype(np.float32)
                   for _ in range(64)]
    else:
        actions = [rng.integers(0, env.num_actions, env.num_envs) for _ in range(1024)]
    if as_torch:
        import torch

        actions = [torch.from_numpy(a) for a in actions]
    batches = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        for a in actions:
            env.step(a)
        batches += len(actions)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return batches * env.num_envs / wall, wall / batches * 1e6, cpu / batches * 1e6, env.num_envs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="taxi")
    parser.add_argument("--envs-per-task", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    for as_torch in (False, True):
        rate, wall, cpu, n = steps_per_second(args.family, args.envs_per_task, args.seconds, as_torch)
        kind = "torch tensors" if as_torch else "NumPy arrays"
        print(f"{args.family}, {n} envs, {kind}: {rate / 1e6:.2f} M env steps/s; per batch step {wall:.2f} us "
              f"wall, {cpu:.2f} us CPU ({n / cpu:.1f} M env steps per CPU second)")


if __name__ == "__main__":
    main()
