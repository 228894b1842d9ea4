"""Does the learning reward prefer the stop a trained policy makes at an amber, or a stop at the line?

For each case where the run's policy stands more than `--short` m before the line at red with
nothing ahead, the case is driven three ways, identical up to the amber onset (the policy's own
accelerations replayed step by step), then:
- `policy`: the policy's own accelerations replayed until it stands, standing until the green;
- `line`: a constant deceleration v^2 / (2 (d_tl - 2 m)) to stand 2 m before the line;
- `idm`: IDM (its s0 = 2 m to the virtual stop-line vehicle);
and after the green all three drive on with IDM, so only the stop differs. Each is scored with the
learning reward (rewards_learning.yaml, or `--rewards`) per physics step under the scenario's
shield, discounted per decision (gamma 0.99 per 0.4 s) from the amber onset to the case's end, per
term and in all (physical, before reward_scale). docs/training.md ("Standing short after an amber
stop") quotes its output.

Run:  .venv/bin/python benchmarks/amber_counterfactual.py runs/grid14/td3-default-seed5 pairs_test
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from sicontrol.controllers import make_controller
from sicontrol.metrics import summarize
from sicontrol.rewards.registry import CompositeReward, load_rewards
from sicontrol.rollout import rollout
from sicontrol.scenario import load_cases
from sicontrol.signal import GREEN
from sicontrol.training.policy import TrainedPolicy
from sicontrol.training.run import load_run_config

GAMMA, DECISION = 0.99, 0.4  # the shipped configs' discount per decision of 0.4 s
STAND_AT = 2.0  # m before the line: IDM's s0


class Counterfactual:
    """The policy's recorded accelerations up to the amber onset, then one way to stop, then IDM
    from the green on (a controller, acting every physics step)."""

    name, enforce_limits = "counterfactual", True

    def __init__(self, accel: np.ndarray, k_amber: int, how: str, dt: float):
        self.accel, self.k_amber, self.how, self.dt = accel, k_amber, how, dt
        self.idm = make_controller("idm")

    def reset(self, sim) -> None:
        self.k, self.stood, self.decel = 0, False, None
        self.idm.reset(sim)

    def act(self, s) -> np.ndarray:
        k, self.k = self.k, self.k + 1
        if k < self.k_amber:
            return self.accel[k + 1: k + 2]
        if self.how == "idm" or (self.stood and s.phase[0] == GREEN):
            return self.idm.act(s)
        self.stood = self.stood or s.fv_v[0] <= 1e-9
        if self.stood:
            return np.zeros(1)
        if self.how == "policy":
            return self.accel[min(k + 1, len(self.accel) - 1):][:1]
        if self.decel is None:
            self.decel = s.fv_v[0] ** 2 / (2.0 * max(s.d_tl[0] - STAND_AT, 1e-3))
        return np.array([-min(self.decel, s.fv_v[0] / self.dt)])


def score(traj: pd.DataFrame, k0: int, dt: float) -> dict[str, float]:
    seg = traj.iloc[k0:]
    w = (GAMMA ** (dt / DECISION)) ** np.arange(len(seg))
    out = {c.removeprefix("r_"): float((seg[c].fillna(0.0) * w).sum())
           for c in seg.columns if c.startswith("r_")}
    out["all terms"] = float((seg["reward"].fillna(0.0) * w).sum())
    stood = seg[(seg["fv_v"] < 0.1) & (seg["tl"] == "red")]
    out["stands at (m before the line)"] = float(stood["d_tl"].min()) if len(stood) else np.nan
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("scenario")
    ap.add_argument("--short", type=float, default=15.0, help="stands farther back than this (m)")
    ap.add_argument("--cases", type=int, default=3, help="cases shown")
    ap.add_argument("--rewards", default="rewards_learning.yaml")
    args = ap.parse_args()
    reward = CompositeReward(load_rewards(args.rewards))
    policy = TrainedPolicy(args.run, load_run_config(args.run))
    cases = load_cases(args.scenario).cases
    sm = summarize(rollout(cases, policy).trajectories, cases)
    short = sm.loc[sm["stop_distance"] > args.short, "case"].tolist()
    print(f"{args.run} on {args.scenario}: {len(short)} case(s) standing more than "
          f"{args.short:g} m short")
    for index in short[: args.cases]:
        case = [c for c in cases if c.index == index]
        traj = rollout(case, policy, reward=reward).trajectories
        dt = float(case[0].scenario.dt)
        amber = np.flatnonzero((traj["tl"] == "amber").to_numpy())
        if not len(amber):
            continue
        k0 = int(amber[0])
        accel = traj["fv_a"].to_numpy()
        table = {how: score(rollout(case, Counterfactual(accel, k0, how, dt), reward=reward)
                            .trajectories, k0, dt) for how in ("policy", "line", "idm")}
        row = traj.iloc[k0]
        print(f"\ncase {index}: amber at t = {row['t']:.2f} s, {row['d_tl']:.1f} m before the line "
              f"at {row['fv_v']:.1f} m/s")
        print(pd.DataFrame(table).round(2).to_string())


if __name__ == "__main__":
    main()
