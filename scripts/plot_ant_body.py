#!/usr/bin/python3
"""Draws one evaluation episode of a trained policy on the standard ant from above: the torso's path, and the
body (torso and the four legs from hip to knee to foot, as `msol watch --json` reports their floor-plane
positions) every 0.5 s, coloured by time, or with --colour option by the option active at that step (a run of
msol on the ant: the master's choices show where the colour changes). No OpenGL: matplotlib lines from the
bodies' positions.

Usage: plot_ant_body.py RUN_DIR OUT.png [--msol build/msol] [--phase test] [--task NAME] [--seed 1] [--every 10]
                        [--colour time|option]
(or: plot_ant_body.py --steps EPISODE.jsonl OUT.png, from a saved `msol watch RUN --json` episode)
"""
import argparse
import json
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import cm  # noqa: E402


def read_steps(args):
    if args.steps:
        with open(args.steps) as f:
            lines = f.read().splitlines()
    else:
        cmd = [args.msol, "watch", args.run, "--json", "--episodes", "1", "--seed", str(args.seed), "--phase",
               args.phase] + (["--task", args.task] if args.task else [])
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"plot_ant_body: {' '.join(cmd)} failed: {out.stderr.strip()}")
        lines = out.stdout.splitlines()
    steps = [json.loads(line) for line in lines if line.strip()]
    if not steps or "foot1_x" not in steps[0]:
        sys.exit("plot_ant_body: the episode has no leg positions (is it a run on the standard ant, env.family = "
                 "\"ant\" or \"ant-directions\"?)")
    return steps


def draw_body(ax, s, colour, width):
    ax.plot([s["x"]], [s["y"]], "o", color=colour, markersize=4 * width)
    for leg in range(1, 5):
        xs = [s["x"], s[f"hip{leg}_x"], s[f"knee{leg}_x"], s[f"foot{leg}_x"]]
        ys = [s["y"], s[f"hip{leg}_y"], s[f"knee{leg}_y"], s[f"foot{leg}_y"]]
        ax.plot(xs, ys, "-", color=colour, linewidth=width, solid_capstyle="round")


OPTION_COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def draw_option_path(ax, states):
    """The torso's path in pieces, each coloured by the option that moved the body along it."""
    start = 0
    for t in range(1, len(states) + 1):
        if t == len(states) or states[t]["option"] != states[start]["option"]:
            piece = states[start:t + 1]
            ax.plot([s["x"] for s in piece], [s["y"] for s in piece], "-", linewidth=1.5,
                    color=OPTION_COLOURS[states[start]["option"] % len(OPTION_COLOURS)])
            start = t


def share_legend(ax, states):
    """One legend entry per option used: its label and its share of the episode's steps."""
    counts = {}
    for s in states:
        counts[(s["option"], s["option_label"])] = counts.get((s["option"], s["option_label"]), 0) + 1
    for (z, label), n in sorted(counts.items()):
        ax.plot([], [], "-", color=OPTION_COLOURS[z % len(OPTION_COLOURS)], linewidth=3,
                label=f"option {label}: {100.0 * n / len(states):.0f}% of steps")
    switches = sum(1 for a, b in zip(states, states[1:]) if a["option"] != b["option"])
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), title=f"{switches} switches")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", nargs="?")
    p.add_argument("out")
    p.add_argument("--steps", help="a saved `msol watch --json` episode instead of RUN_DIR")
    p.add_argument("--msol", default="build/msol")
    p.add_argument("--phase", default="test", help="flat trains in the transfer (test) phase")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--every", type=int, default=10, help="steps between drawings (10 x 0.05 s = 0.5 s)")
    p.add_argument("--zoom-seconds", type=float, default=5.0, help="the enlarged panel's span")
    p.add_argument("--task", help="the phase's task to watch (default its first), e.g. +x+y")
    p.add_argument("--colour", choices=["time", "option"], default="time",
                   help="colour the bodies and the path by time, or by the active option")
    args = p.parse_args()
    if not args.steps and not args.run:
        p.error("give RUN_DIR or --steps EPISODE.jsonl")
    steps = read_steps(args)
    states = steps  # `msol watch --json` puts the state's entries beside the step's
    dt = 0.05
    duration = len(states) * dt
    distance = states[-1]["x"] - states[0]["x"]
    sideways = states[-1]["y"] - states[0]["y"]
    ret = steps[-1]["return"]

    fig, (top, body, zoom) = plt.subplots(3, 1, figsize=(14, 11), gridspec_kw={"height_ratios": [1, 1.6, 1.6]})
    xs = [s["x"] for s in states]
    ys = [s["y"] for s in states]
    by_option = args.colour == "option"
    if by_option and any(s.get("option") is None for s in states):
        sys.exit("plot_ant_body: --colour option needs an episode with options (a run of algo = \"msol\")")
    if by_option:
        draw_option_path(top, states)
    else:
        top.plot(xs, ys, "-", color="black", linewidth=1)
    top.plot(xs[0], ys[0], "o", color="tab:green", label="start")
    top.plot(xs[-1], ys[-1], "s", color="tab:red", label="end" + (" (fell)" if steps[-1].get("terminated") else ""))
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title(f"torso path: {len(states)} steps ({duration:.0f} s), x {distance:+.1f} m, y {sideways:+.1f} m, "
                  f"return {ret:.0f}")
    top.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    top.grid(alpha=0.3)

    colours = cm.viridis
    shown = states[:: args.every]

    def colour_of(i, s):
        return OPTION_COLOURS[s["option"] % len(OPTION_COLOURS)] if by_option else colours(i / max(1, len(shown) - 1))

    for i, s in enumerate(shown):
        draw_body(body, s, colour_of(i, s), 1.2)
    body.plot(xs, ys, "-", color="black", linewidth=0.5, alpha=0.5)
    body.set_aspect("equal", adjustable="datalim")
    body.set_xlabel("x (m)")
    body.set_ylabel("y (m)")
    body.set_title(f"the body from above every {args.every * dt:.1f} s (torso dot, legs hip-knee-foot), "
                   f"colour = {'the active option' if by_option else 'time'}")
    if by_option:
        share_legend(body, states)
    else:
        sm = plt.cm.ScalarMappable(cmap=colours, norm=plt.Normalize(0, duration))
        fig.colorbar(sm, ax=body, label="time (s)", fraction=0.02, pad=0.01)
    body.grid(alpha=0.3)

    # The first seconds at a scale where the legs show: each drawing offset by nothing, the real positions.
    first = [s for s in shown if s["t"] * dt <= args.zoom_seconds]
    for i, s in enumerate(first):
        draw_body(zoom, s, colour_of(i, s), 2.0)
    head = [s for s in states if s["t"] * dt <= args.zoom_seconds]
    zoom.plot([s["x"] for s in head], [s["y"] for s in head], "-", color="black", linewidth=0.7, alpha=0.6)
    zoom.set_aspect("equal", adjustable="datalim")
    zoom.set_xlabel("x (m)")
    zoom.set_ylabel("y (m)")
    zoom.set_title(f"the first {args.zoom_seconds:.0f} s, enlarged ({len(first)} drawings, same colours)")
    zoom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"plot_ant_body: {args.out} ({len(shown)} drawings, x {distance:+.2f} m, y {sideways:+.2f} m in "
          f"{duration:.0f} s)")


if __name__ == "__main__":
    main()
