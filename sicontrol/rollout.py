"""Run any controller over a batch of cases and collect the trajectories as one DataFrame.

Row convention: a row at time t holds the state at t and the acceleration applied over (t - dt, t]
(fv_a, fv_a_cmd, shield, jerk), as in the recorded data; row t = 0 is the initial state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from sicontrol.controllers import Controller
from sicontrol.scenario import Case
from sicontrol.signal import PHASE_LABELS
from sicontrol.simulator import Simulator, Snapshot, Transition

RewardFn = Callable[[Transition], dict[str, np.ndarray]]

TRAJECTORY_COLUMNS = ["case", "t", "lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "fv_a_cmd",
                      "jerk", "gap", "dv", "ttc", "tl", "d_tl", "shield", "red_violation",
                      "collision"]


@dataclass
class Rollout:
    trajectories: pd.DataFrame
    cases: list[Case]
    simulator: Simulator


def _state_columns(s: Snapshot) -> dict[str, np.ndarray]:
    return {"lv_x": s.lv_x, "lv_v": s.lv_v, "lv_a": s.lv_a, "fv_x": s.fv_x, "fv_v": s.fv_v,
            "fv_a": s.fv_a, "gap": s.gap, "dv": s.dv, "ttc": s.ttc, "phase": s.phase, "d_tl": s.d_tl}


def rollout(cases: list[Case], controller: Controller, reward: RewardFn | None = None,
            simulator: Simulator | None = None, progress: Callable[[int, int], None] | None = None
            ) -> Rollout:
    """Step every case to its end in lockstep; one `controller.act` call per step for the batch."""
    sim = simulator or Simulator(cases)
    state = sim.reset()
    controller.reset(sim)
    limits = getattr(controller, "enforce_limits", True)
    n = sim.n
    rows: list[dict[str, np.ndarray]] = []
    first = _state_columns(state)
    first.update(fv_a_cmd=state.fv_a.copy(), jerk=np.zeros(n), shield=np.zeros(n, bool),
                 red_violation=np.zeros(n, bool), collision=np.zeros(n, bool), valid=np.ones(n, bool))
    rows.append(first)
    reward_rows: list[dict[str, np.ndarray]] = []
    while not sim.all_done:
        replay = controller.replay(state) if hasattr(controller, "replay") else None
        tr = sim.step(controller.act(state), enforce_limits=limits, replay=replay)
        state = tr.state
        row = _state_columns(state)
        row.update(fv_a_cmd=tr.a_cmd, jerk=tr.jerk, shield=tr.shield, red_violation=tr.red_violation,
                   collision=tr.collision, valid=tr.active)
        rows.append(row)
        if reward is not None:
            reward_rows.append(reward(tr))
        if progress is not None:
            progress(sim.k, sim.n_steps)

    steps = len(rows)
    valid = np.stack([r["valid"] for r in rows], axis=1)  # (N, steps)
    case_idx, step_idx = np.nonzero(valid)
    cols: dict[str, np.ndarray] = {
        "case": np.array([c.index for c in cases])[case_idx],
        "t": step_idx * sim.dt,
    }
    for name in ("lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "fv_a_cmd", "jerk", "gap", "dv",
                 "ttc"):
        cols[name] = np.stack([r[name] for r in rows], axis=1)[case_idx, step_idx]
    phase = np.stack([r["phase"] for r in rows], axis=1)[case_idx, step_idx]
    cols["tl"] = pd.Categorical.from_codes(phase.astype(int), categories=list(PHASE_LABELS))
    cols["d_tl"] = np.stack([r["d_tl"] for r in rows], axis=1)[case_idx, step_idx]
    for name in ("shield", "red_violation", "collision"):
        cols[name] = np.stack([r[name] for r in rows], axis=1)[case_idx, step_idx]
    if reward_rows:
        for name in reward_rows[0]:
            full = np.zeros((n, steps))
            full[:, 1:] = np.stack([r[name] for r in reward_rows], axis=1)
            cols[name] = full[case_idx, step_idx]
    df = pd.DataFrame(cols)
    return Rollout(trajectories=df, cases=cases, simulator=sim)
