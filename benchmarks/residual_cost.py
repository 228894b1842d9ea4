"""What the residual action (`residual:` in an algorithm file) costs in training time.

Each algorithm is trained for --decisions decisions (after its `learning_starts`) with its pure
file and with its `-residual` file (algos/sac-pure.yaml and algos/sac-residual.yaml), alternating the
two --repeats times in this process (torch on one thread, as a grid worker trains), so that the
machine's load falls on both alike. The figure is the ratio of the median wall times (residual /
pure): the base law evaluated every physics step and one more input feature.
docs/performance.md quotes it.

Run:  .venv/bin/python benchmarks/residual_cost.py [--algos sac td3 ddpg] [--decisions 1500]
                                                   [--repeats 3]
"""

from __future__ import annotations

import argparse

import torch

from smoothness_cost import alternate  # a sibling script: python puts benchmarks/ on sys.path
from sicontrol.training.config import load_algo_config


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--algos", nargs="*", default=["sac", "td3", "ddpg"])
    ap.add_argument("--decisions", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"{args.decisions} decisions after learning_starts, {args.repeats} repeats, "
          "torch on 1 thread")
    print("| algorithm | median wall, pure (s) | median wall, residual (s) "
          "| residual / pure |")
    print("|---|---|---|---|")
    for algo in args.algos:
        plain, res = alternate(
            lambda on: load_algo_config(f"{algo}-residual" if on else f"{algo}-pure"),
            args.decisions, args.repeats)
        print(f"| {algo} | {plain:.1f} | {res:.1f} | {res / plain:.2f} |", flush=True)


if __name__ == "__main__":
    main()
