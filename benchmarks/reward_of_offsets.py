"""Does a rewards file prefer driving more slowly than IDM? The return of IDM held off by a constant.

A residual policy that holds its correction at -1 m/s^2 drives as "IDM - 1" (docs/training.md,
"Residual on IDM"). If the rewards scored that higher than IDM itself, driving slowly would be
what the agent was asked for; if lower, it is a failure to learn. Each controller drives every
case of the scenario (the training mix by default) under the shield, as `sictl eval` does, with
the rewards file summed per physics step as in training; printed per controller: the mean return
per case, the mean delay (s, over the cases that cross), the share that crosses and the mean
|jerk| (m/s^3), and each term's mean return. `--policy RUN[:MODEL]` adds a trained policy (the
run's model.zip, or MODEL, a file in the run such as candidates/3750.zip): whether what it
learned scores above its base law is the question a residual asks.

Run:  .venv/bin/python benchmarks/reward_of_offsets.py [--scenario training]
                                                       [--rewards rewards_learning.yaml]
                                                       [--policy RUN[:MODEL] ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sicontrol.controllers import make_controller
from sicontrol.experiments.competence import TUNED_IDM
from sicontrol.metrics import summarize
from sicontrol.rewards import CompositeReward
from sicontrol.rewards.registry import load_rewards
from sicontrol.rollout import rollout
from sicontrol.scenario import load_cases
from sicontrol.training.run import load_policy

OFFSETS = (-1.0, -0.5, -0.25, 0.25)  # m/s^2 added to IDM's acceleration every physics step


class Offset:
    """A controller's acceleration plus a constant (m/s^2): a residual held still."""

    enforce_limits = True

    def __init__(self, inner, offset: float):
        self.inner, self.offset = inner, offset
        self.name = f"{inner.name} {offset:+g}"

    def reset(self, sim) -> None:
        self.inner.reset(sim)

    def act(self, state):
        return self.inner.act(state) + self.offset


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="training")
    ap.add_argument("--rewards", default="rewards_learning.yaml")
    ap.add_argument("--policy", action="append", default=[], metavar="RUN[:MODEL]")
    args = ap.parse_args()
    cases = load_cases(args.scenario).cases
    rewards = load_rewards(args.rewards)
    drivers = [make_controller("idm"), make_controller(TUNED_IDM)]
    drivers += [Offset(make_controller("idm"), c) for c in OFFSETS]
    for spec in args.policy:
        name, _, model = spec.partition(":")
        run = Path(name)
        policy = load_policy(run, run / model if model else None)
        policy.name = f"{run.name}:{model}" if model else run.name
        drivers.append(policy)
    print(f"{args.scenario}, {len(cases)} cases, {args.rewards}")
    print("| controller | mean return | mean delay (s) | crossed % | mean \\|jerk\\| (m/s³) | terms |")
    print("|---|---|---|---|---|---|")
    for driver in drivers:
        traj = rollout(cases, driver, reward=CompositeReward(rewards)).trajectories
        sm = summarize(traj, cases, [c for c in traj.columns if c.startswith("r_")] + ["reward"])
        terms = ", ".join(f"{k[len('return_'):]} {sm[k].mean():.1f}" for k in sm.columns
                          if k.startswith("return_") and sm[k].abs().sum() > 0)
        print(f"| {driver.name} | {sm['return'].mean():.1f} | {sm['delay_s'].dropna().mean():.2f} | "
              f"{100 * sm['crossed_at'].notna().mean():.1f} | {sm['mean_abs_jerk'].mean():.3f} | "
              f"{terms} |", flush=True)


if __name__ == "__main__":
    main()
