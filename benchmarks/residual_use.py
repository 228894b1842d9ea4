"""How much of its residual a residual policy uses (docs/training.md, "Residual on IDM").

For each run (a training run whose algorithm file sets `residual:`) and scenario, every case is
driven by the run's deterministic policy, as `sictl eval` drives it, and the residual r (m/s^2)
of every running slot is read after each decision. Printed per run and scenario: the mean |r|,
the 95th percentile of |r|, the share of decisions with |r| above half the span, and the mean r
while an LV is within 50 m ("following") and while none is ("free"); with a signal, the mean
delay per case (`delay_s` of summary.csv, s) of the policy and of its base controller alone, and
the mean |jerk| (m/s^3) of both. A policy that kept r near 0 drives as its base law; what it uses
is what it learned, and a residual held below 0 buys smoothness with time.

Run:  .venv/bin/python benchmarks/residual_use.py RUN [RUN ...]
                                                  [--scenarios hard_brake signal_matrix pairs_test]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sicontrol.controllers import make_controller
from sicontrol.metrics import summarize
from sicontrol.rollout import make_loop, rollout
from sicontrol.scenario import load_cases
from sicontrol.simulator import Simulator
from sicontrol.training.run import load_policy

FOLLOWING_GAP = 50.0  # m: an LV closer than this is being followed


def residual_use(run: Path, scenario: str) -> dict[str, float]:
    policy = load_policy(run)
    if getattr(policy, "residual", None) is None:
        raise SystemExit(f"{run}: its algorithm file sets no residual")
    cases = load_cases(scenario).cases
    sim = Simulator(cases)
    loop = make_loop(sim, policy, None)
    rs, following = [], []
    while not sim.all_done:
        running = ~sim.done
        loop.step(policy.actions(loop.observe()))
        rs.append(loop.r[running])
        following.append(sim.state.gap[running] < FOLLOWING_GAP)
    r, f = np.concatenate(rs), np.concatenate(following)
    span = policy.residual.span
    mine = summarize(rollout(cases, policy).trajectories, cases)
    base = summarize(rollout(cases, make_controller(policy.residual.base)).trajectories, cases)
    return {"delay": float(mine["delay_s"].mean()), "base delay": float(base["delay_s"].mean()),
            "jerk": float(mine["mean_abs_jerk"].mean()),
            "base jerk": float(base["mean_abs_jerk"].mean()),
            "mean |r|": float(np.abs(r).mean()), "p95 |r|": float(np.quantile(np.abs(r), 0.95)),
            "share |r| > span/2": float((np.abs(r) > span / 2).mean()),
            "mean r following": float(r[f].mean()) if f.any() else float("nan"),
            "mean r free": float(r[~f].mean()) if (~f).any() else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--scenarios", nargs="*",
                    default=["hard_brake", "signal_matrix", "pairs_test"])
    args = ap.parse_args()
    cols = ["mean |r|", "p95 |r|", "share |r| > span/2", "mean r following", "mean r free",
            "delay", "base delay", "jerk", "base jerk"]
    units = {"share |r| > span/2": "", "delay": " (s)", "base delay": " (s)", "jerk": " (m/s³)",
             "base jerk": " (m/s³)"}
    header = " | ".join(c + units.get(c, " (m/s²)") for c in cols)
    print(f"| run | scenario | {header} |")
    print("|---|---|" + "---|" * len(cols))
    for run in args.runs:
        for scenario in args.scenarios:
            u = residual_use(run, scenario)
            cells = " | ".join(f"{u[c]:.3f}" for c in cols)
            print(f"| {run.name} | {scenario} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
