"""What the CAPS smoothness term (`smoothness:` in an algorithm file) costs in training time.

Each algorithm is trained for --decisions decisions (after its `learning_starts`) with its pure
file (algos/ALGO-pure.yaml, no base law), once with `smoothness: {temporal: T}` and once without,
alternating the two --repeats times in this process (torch on one thread, as a grid worker
trains), so that the machine's load falls on both alike. The figure is the ratio of the median wall times (on / off):
it does not depend on how fast the machine is, only on the extra replay batch and actor forward
and backward passes per actor update that the term adds. docs/training.md quotes it.

Run:  .venv/bin/python benchmarks/smoothness_cost.py [--algos ddpg sac td3] [--decisions 1500]
                                                     [--repeats 3] [--temporal 0.5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from sicontrol.training.config import AlgoConfig, Smoothness, load_algo_config
from sicontrol.training.run import build_model, make_env


def timed_learn(config: AlgoConfig, decisions: int, seed: int) -> float:
    """Wall seconds of `decisions` decisions of learning (the random warm-up excluded)."""
    config = config.model_copy(update={"seed": seed})
    env = make_env(config)
    with tempfile.TemporaryDirectory() as tmp:
        model = build_model(config, env, Path(tmp))
        model.tensorboard_log = None
        warm = config.hyperparameters.learning_starts
        model.learn(warm, progress_bar=False)
        t0 = time.perf_counter()
        model.learn(decisions, reset_num_timesteps=False, progress_bar=False)
        wall = time.perf_counter() - t0
    env.close()
    return wall


def alternate(config_for: Callable[[bool], AlgoConfig], decisions: int,
              repeats: int) -> tuple[float, float]:
    """Median learning walls (s) of `config_for(False)` and `config_for(True)`, trained
    alternately `repeats` times each (the order flipped every repeat)."""
    walls: dict[bool, list[float]] = {False: [], True: []}
    for r in range(repeats):
        for on in ((False, True) if r % 2 == 0 else (True, False)):
            walls[on].append(timed_learn(config_for(on), decisions, seed=r))
    return statistics.median(walls[False]), statistics.median(walls[True])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--algos", nargs="*", default=["ddpg", "sac", "td3"])
    ap.add_argument("--decisions", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--temporal", type=float, default=0.5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"{args.decisions} decisions after learning_starts, {args.repeats} repeats, "
          f"temporal {args.temporal}, torch on 1 thread")
    print("| algorithm | median wall off (s) | median wall on (s) | on / off |")
    print("|---|---|---|---|")
    for algo in args.algos:
        off, on = alternate(lambda on: load_algo_config(f"{algo}-pure").model_copy(update={
            "smoothness": Smoothness(temporal=args.temporal) if on else None}),
            args.decisions, args.repeats)
        print(f"| {algo} | {off:.1f} | {on:.1f} | {on / off:.2f} |", flush=True)


if __name__ == "__main__":
    main()
