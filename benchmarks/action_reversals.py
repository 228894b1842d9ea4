"""Where does a policy's mean |jerk| come from? Its reversals against its steady changes.

Each controller drives every case of a scenario deterministically (hard_brake by default). The
applied acceleration's changes between physics steps, da, sum to the total variation that the
mean |jerk| measures (mean |jerk| = sum |da| / dt / steps). A change is a *reversal* where its
sign is opposite to that of the last nonzero change before it (an up after a down): a smooth
brake-and-release has two or three, a controller that alternates its command decision by decision
has one at every decision. The table gives, per controller, the mean |jerk| (m/s^3), the part of
it from reversals and the number of reversals per minute. docs/training.md ("Smoothness on
hard_brake") quotes it.

Run:  .venv/bin/python benchmarks/action_reversals.py idm runs/grid17/*-seed*
      (a controller spec such as `idm:shield=off`, or a run directory)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sicontrol.controllers import make_controller
from sicontrol.rollout import rollout
from sicontrol.scenario import load_cases


def reversal_split(a: np.ndarray, case: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|da| per step and whether that step reverses the previous nonzero change, within a case.

    a: the applied acceleration per physics step (m/s^2); case: the case of each step. Returns
    two arrays of len(a): |da| (0 at a case's first step) and the reversal flag."""
    same = np.r_[False, case[1:] == case[:-1]]
    da = np.where(same, np.diff(a, prepend=a[:1]), 0.0)
    sign = np.sign(da)
    # the sign of the last nonzero change before each step, within the case
    last = np.zeros_like(sign)
    prev = 0.0
    for i in range(len(da)):
        if not same[i]:
            prev = 0.0
        last[i] = prev
        if sign[i] != 0:
            prev = sign[i]
    return np.abs(da), (sign != 0) & (last != 0) & (sign != last)


def measure(controller, scenario: str) -> dict[str, float]:
    loaded = load_cases(scenario)
    traj = rollout(loaded.cases, controller).trajectories
    a = traj["fv_a"].to_numpy(dtype=float)
    dt = loaded.scenario.dt
    mag, rev = reversal_split(a, traj["case"].to_numpy())
    steps = len(a)
    minutes = steps * dt / 60.0
    return {"mean |jerk|": mag.sum() / dt / steps, "from reversals": mag[rev].sum() / dt / steps,
            "reversals per min": rev.sum() / minutes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+", help="controller specs or run directories")
    ap.add_argument("--scenario", default="hard_brake")
    args = ap.parse_args()
    from sicontrol.training.policy import TrainedPolicy
    from sicontrol.training.run import load_run_config

    print(f"| controller | mean \\|jerk\\| (m/s³) | from reversals (m/s³) | reversals per min |")
    print("|---|---|---|---|")
    for spec in args.controllers:
        path = Path(spec)
        ctrl = (TrainedPolicy(path, load_run_config(path)) if path.is_dir()
                else make_controller(spec))
        m = measure(ctrl, args.scenario)
        print(f"| {path.name if path.is_dir() else spec} | {m['mean |jerk|']:.3f} | "
              f"{m['from reversals']:.3f} | {m['reversals per min']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
