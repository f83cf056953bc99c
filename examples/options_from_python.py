#!/usr/bin/env python3
"""Which landmark does each option learnt by MSOL on Taxi drive to? (The question of the paper's Fig. 3.)

Trains the option-learning phase of configs/quick.toml into a temporary directory, loads the run, and for each
option follows, from every walkable cell (passenger outside, and on board), the shared prior's most likely
action p^L(a|s,z) until the option ends: the learnt termination prior p^T(b=1|s,z) exceeds 0.5, or the option
picks up / drops off (action 5), or --steps steps pass. It prints where each option ends most often, and which
option each task's master starts with.

    PYTHONPATH=build/python /usr/bin/python3 examples/options_from_python.py [--frames 60000] [--out DIR | --run DIR]
"""

import argparse
import collections
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import msol

ROOT = Path(__file__).resolve().parents[1]
# The small Taxi map (REFERENCE.md section 1): landmarks, and the blocked interior cells.
LANDMARKS = {(1, 1): "R", (6, 1): "G", (1, 6): "Y", (5, 6): "B"}
BLOCKED = {(3, 1), (3, 2), (2, 5), (2, 6), (4, 5), (4, 6)}
PICKUP_DROPOFF = 5


def start_states():
    cells = [(x, y) for y in range(1, 7) for x in range(1, 7) if (x, y) not in BLOCKED]
    return [(x, y, passenger) for passenger in (0, 1) for (x, y) in cells]


def follow_option(run, env, starts, option, max_steps):
    """Where option `option` ends from each start: (x, y) of the taxi when it ends, and whether it ended."""
    env.reset()
    for i, (x, y, passenger) in enumerate(starts):
        env.set_state(i, [x, y, passenger, 0, 0, 0])
    n = len(starts)
    ended = np.zeros(n, bool)
    ends = [None] * n
    for t in range(max_steps):
        d = run.distributions(env.obs_index, task=0)  # the priors are shared: any task gives the same
        action = d.action_prior[:, option].argmax(1).numpy()
        stops = (action == PICKUP_DROPOFF) | ((d.termination_prior[:, option] > 0.5).numpy() & (t > 0))
        for i in np.flatnonzero(stops & ~ended):
            s = env.readable_state(int(i))
            ends[i] = (int(s["x"]), int(s["y"]))
            ended[i] = True
        env.step(np.where(ended, 0, action))
    for i in np.flatnonzero(~ended):
        s = env.readable_state(int(i))
        ends[i] = (int(s["x"]), int(s["y"]))
    return ends, ended


def destination(ends, ended):
    """The most common end of an option (a landmark letter, "elsewhere" or "still driving") and a description."""
    counts = collections.Counter(LANDMARKS.get(cell, "elsewhere") if done else "still driving"
                                 for cell, done in zip(ends, ended))
    (where, k), = counts.most_common(1)
    rest = ", ".join(f"{w} {c}" for w, c in counts.most_common()[1:])
    return where, f"{where} ({k}/{len(ends)} starts{'; ' + rest if rest else ''})"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60000, help="frames per task of option learning")
    parser.add_argument("--steps", type=int, default=20, help="steps to follow an option at most")
    parser.add_argument("--out", help="keep the run in this directory (default: a temporary one)")
    parser.add_argument("--run", help="inspect this trained Taxi MSOL run instead of training one")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.run or args.out or Path(tmp) / "quick")
        if not args.run:
            t0 = time.time()
            summary = msol.train(ROOT / "configs" / "quick.toml",
                                 {"phases": "train", "train.frames_per_task": args.frames}, out=out)
            train = summary["phases"]["train"]
            print(f"trained {args.frames} frames per task in {time.time() - t0:.0f} s: eval return "
                  f"{train['eval_return']:.3f} (optimum of the same starts {train['eval_optimal_return']:.3f})")

        run = msol.load_run(out, phase="train")
        policy = run.policy
        starts = start_states()
        env = run.make_env("train", envs_per_task=len(starts) // policy.num_tasks, seed=0)
        half = len(starts) // 2
        print(f"\nwhere each option ends, following its prior's argmax from the {half} walkable cells:")
        goes_to = {}  # (option, passenger on board) -> landmark
        for z in range(policy.num_options):
            ends, ended = follow_option(run, env, starts, z, args.steps)
            goes_to[z, 0], outside = destination(ends[:half], ended[:half])
            goes_to[z, 1], on_board = destination(ends[half:], ended[half:])
            print(f"  option {z}: passenger outside -> {outside}")
            print(f"            passenger on board -> {on_board}")

        print("\nthe option each task's master chooses first (most common over the start cells), and where it goes:")
        obs = np.array([[p * 36 + (y - 1) * 6 + (x - 1)] for (x, y, p) in starts], np.int64)
        to_pickup = to_dropoff = 0
        tasks = msol.families()["taxi"]["tasks"]
        for t, name in enumerate(tasks):
            pickup, dropoff = name.split("-")
            master = policy.distributions(obs, task=t).master.argmax(1)
            outside = collections.Counter(master[:half].tolist()).most_common(1)[0][0]
            on_board = collections.Counter(master[half:].tolist()).most_common(1)[0][0]
            to_pickup += goes_to[outside, 0] == pickup
            to_dropoff += goes_to[on_board, 1] == dropoff
            print(f"  {name}: passenger outside -> option {outside} (to {goes_to[outside, 0]}), "
                  f"on board -> option {on_board} (to {goes_to[on_board, 1]})")
        print(f"\nthe masters' first option drives to the pickup in {to_pickup}/{len(tasks)} tasks and to the "
              f"dropoff in {to_dropoff}/{len(tasks)}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
