"""Where does a policy's mean |jerk| come from? Its reversals against its steady changes.

Each controller drives every case of a scenario deterministically (hard_brake by default). The
mean |jerk| is, per case, the mean of |da| / dt over its steps after t = 0 (da: the change of the
applied acceleration from the step before), then the mean over cases, as in the summary. A change
is a *reversal* where its sign is opposite to that of the last nonzero change before it (an up
after a down): a smooth brake-and-release has two or three, a controller that alternates its
command decision by decision has one at every decision. The table gives, per controller, the mean
|jerk| (m/s^3), the part of it from reversals and the number of reversals per minute.
docs/training.md (the *rougher than bare IDM* failure mode) quotes it.

Run:  .venv/bin/python benchmarks/action_reversals.py idm:shield=off runs/grid17/*-seed*
      (a controller spec, or a run directory)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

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
    """Per case over its steps after t = 0, then the mean over cases, as the summary's
    mean_abs_jerk and the competence figure are."""
    loaded = load_cases(scenario)
    traj = rollout(loaded.cases, controller).trajectories
    dt = loaded.scenario.dt
    case = traj["case"].to_numpy()
    mag, rev = reversal_split(traj["fv_a"].to_numpy(dtype=float), case)
    moving = traj["t"].to_numpy() > 0
    per_case = pd.DataFrame({"case": case[moving], "j": mag[moving] / dt,
                             "rev_j": np.where(rev, mag, 0.0)[moving] / dt,
                             "rev": rev[moving]}).groupby("case")
    means = per_case[["j", "rev_j"]].mean().mean()
    minutes = moving.sum() * dt / 60.0
    return {"mean |jerk|": float(means["j"]), "from reversals": float(means["rev_j"]),
            "reversals per min": float(per_case["rev"].sum().sum() / minutes)}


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
