"""How much of its residual a residual policy uses (docs/training.md, "Residual on IDM").

For each run (a training run whose algorithm file sets `residual:`) and scenario, every case is
driven by the run's deterministic policy, as `sictl eval` drives it, and the residual r (m/s^2)
of every running slot is read after each decision. Printed per run and scenario: the mean |r|,
the 95th percentile of |r|, the share of decisions with |r| above half the span, and the mean r
while an LV is within 50 m ("following") and while none is ("free"); with a signal, the mean
delay per case (`delay_s` of summary.csv, s) of the policy and of its base controller alone, and
the mean |jerk| (m/s^3) of both. A policy that kept r near 0 drives as its base law; what it uses
is what it learned, and a residual held below 0 buys smoothness with time.

With `action: target`, the share of decisions whose request is clipped (|u x span - r| above
max_change): there every larger request has the same effect, so the critic gives the actor no
gradient (docs/model.md, "Residual action"). The residual's reversals per minute (a change of r
against the sign of the last one) show a policy that alternates r decision by decision: 150 per
minute at 0.4 s decisions. The share of decisions with the actor's output |u| above 0.95, at the
bound of tanh, shows a saturated actor (docs/training.md, "Saturated actors").

Run:  .venv/bin/python benchmarks/residual_use.py RUN [RUN ...]
                                                  [--scenarios hard_brake signal_matrix pairs_test]
                                                  [--model checkpoints/model.zip]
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
SATURATED = 0.95  # |u| above this: tanh' < 0.1, the actor at its bound
AT_BOUND = f"share |u| > {SATURATED}"


def reversals_per_minute(r: np.ndarray, decision_interval: float) -> float:
    """Reversals of the residual per minute of driving, over slots: a decision whose change of r
    has the opposite sign to the last nonzero change before it (r, (decisions, N), NaN once a
    slot ended). A residual that alternates decision by decision (a period-2 cycle) reverses at
    every decision: 60 / decision_interval per minute."""
    count, minutes = 0, 0.0
    for col in r.T:
        d = np.diff(col[np.isfinite(col)])
        d = d[np.abs(d) > 1e-9]
        count += int((np.sign(d[1:]) != np.sign(d[:-1])).sum())
        minutes += np.isfinite(col).sum() * decision_interval / 60.0
    return count / minutes if minutes else float("nan")


def residual_use(run: Path, scenario: str, model: Path | None = None) -> dict[str, float]:
    policy = load_policy(run, model)
    if getattr(policy, "residual", None) is None:
        raise SystemExit(f"{run}: its algorithm file sets no residual")
    cases = load_cases(scenario).cases
    sim = Simulator(cases)
    loop = make_loop(sim, policy, None)
    rs, following, clipped, at_bound = [], [], [], []
    while not sim.all_done:
        running = ~sim.done
        u, before = policy.actions(loop.observe()).reshape(-1), loop.r.copy()
        loop.step(u)
        rs.append(np.where(running, loop.r, np.nan))
        clipped.append(np.abs(u * policy.residual.span - before)[running] > loop.max_change)
        at_bound.append(np.abs(u[running]) > SATURATED)
        following.append(np.where(running, sim.state.gap < FOLLOWING_GAP, False))
    trace = np.array(rs)
    alive = np.isfinite(trace)
    r, f = trace[alive], np.array(following)[alive]
    span = policy.residual.span
    mine = summarize(rollout(cases, policy).trajectories, cases)
    base = summarize(rollout(cases, make_controller(policy.residual.base)).trajectories, cases)
    return {"delay": float(mine["delay_s"].mean()), "base delay": float(base["delay_s"].mean()),
            "jerk": float(mine["mean_abs_jerk"].mean()),
            "base jerk": float(base["mean_abs_jerk"].mean()),
            "mean |r|": float(np.abs(r).mean()), "p95 |r|": float(np.quantile(np.abs(r), 0.95)),
            "share |r| > span/2": float((np.abs(r) > span / 2).mean()),
            "mean r following": float(r[f].mean()) if f.any() else float("nan"),
            "mean r free": float(r[~f].mean()) if (~f).any() else float("nan"),
            "reversals of r per min": reversals_per_minute(trace, policy.decision_interval),
            "share clipped": float(np.concatenate(clipped).mean())
            if policy.residual.action == "target" else float("nan"),
            AT_BOUND: float(np.concatenate(at_bound).mean())}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--scenarios", nargs="*",
                    default=["hard_brake", "signal_matrix", "pairs_test"])
    ap.add_argument("--model", default=None, help=(
        "a model file inside each run to drive instead of its model.zip, e.g. "
        "checkpoints/model.zip (the last policy)"))
    args = ap.parse_args()
    cols = ["mean |r|", "p95 |r|", "share |r| > span/2", "mean r following", "mean r free",
            "reversals of r per min", "share clipped", AT_BOUND, "delay", "base delay", "jerk", "base jerk"]
    units = {"share |r| > span/2": "", "delay": " (s)", "base delay": " (s)", "jerk": " (m/s³)",
             "base jerk": " (m/s³)", "reversals of r per min": "", "share clipped": "",
             AT_BOUND: ""}
    header = " | ".join(c + units.get(c, " (m/s²)") for c in cols)
    print(f"| run | scenario | {header} |")
    print("|---|---|" + "---|" * len(cols))
    for run in args.runs:
        for scenario in args.scenarios:
            u = residual_use(run, scenario, run / args.model if args.model else None)
            cells = " | ".join(f"{u[c]:.3f}" for c in cols)
            print(f"| {run.name} | {scenario} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
