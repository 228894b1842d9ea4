"""Run any controller or trained policy over a batch of cases through the decision loop, and collect
the trajectories as one DataFrame.

Row convention: a row at time t holds the state at t and the acceleration applied over (t - dt, t]
(fv_a, fv_a_cmd, shield, jerk), as in the recorded data; row t = 0 is the initial state. `t_cross`
is the interpolated time the FV reached the stop line, on the row of the step in which it did
(NaN elsewhere): the simulator computes it once, and every measure reads it from there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd

from sicontrol.controllers import Controller
from sicontrol.loop import DecisionLoop, ObservationSpec, RewardFn
from sicontrol.scenario import Case
from sicontrol.signal import PHASE_LABELS
from sicontrol.simulator import Simulator, Snapshot, Transition

TRAJECTORY_COLUMNS = ["case", "t", "lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "fv_a_cmd",
                      "jerk", "gap", "dv", "ttc", "tl", "d_tl", "shield", "red_violation",
                      "collision", "t_cross"]

_STATE = ("lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "gap", "dv", "ttc", "phase", "d_tl")
_STEP = ("fv_a_cmd", "jerk", "shield", "red_violation", "collision", "t_cross")


@runtime_checkable
class Policy(Protocol):
    """A trained agent: normalised actions for an (N, D) observation batch, once per decision.

    An `action_span` attribute ('limits' or 'effective', `loop.ActionSpan`) is optional: without
    one the changes of acceleration span their limits, as they did before the option existed; so
    is a `residual` (`loop.Residual`): without one the action is not a correction to a law."""

    name: str
    observation: ObservationSpec
    decision_interval: float
    max_change: float | None

    def actions(self, obs: np.ndarray) -> np.ndarray: ...


@dataclass
class Rollout:
    trajectories: pd.DataFrame
    cases: list[Case]


class _Recorder:
    """Collects every physics step of every case, then lays the valid rows out as one table."""

    def __init__(self, sim: Simulator, with_reward: bool):
        self.sim = sim
        n = sim.n
        self.rows: list[dict[str, np.ndarray]] = []
        self.rewards: list[dict[str, np.ndarray]] = []
        self.with_reward = with_reward
        first = self._state(sim.state)
        first.update(fv_a_cmd=sim.state.fv_a.copy(), jerk=np.zeros(n), shield=np.zeros(n, bool),
                     red_violation=np.zeros(n, bool), collision=np.zeros(n, bool),
                     t_cross=np.full(n, np.nan), valid=np.ones(n, bool), k=sim.k.copy())
        self.rows.append(first)

    @staticmethod
    def _state(s: Snapshot) -> dict[str, np.ndarray]:
        return {name: getattr(s, name) for name in _STATE}

    def record(self, tr: Transition, parts: dict[str, np.ndarray] | None) -> None:
        row = self._state(tr.state)
        row.update(fv_a_cmd=tr.a_cmd, jerk=tr.jerk, shield=tr.shield,
                   red_violation=tr.red_violation, collision=tr.collision, t_cross=tr.t_cross,
                   valid=tr.active, k=self.sim.k)
        self.rows.append(row)
        if self.with_reward:
            self.rewards.append(parts or {})

    def table(self, cases: list[Case]) -> pd.DataFrame:
        valid = np.stack([r["valid"] for r in self.rows], axis=1)  # (N, rows), case-major

        def column(name: str) -> np.ndarray:
            return np.stack([r[name] for r in self.rows], axis=1)[valid]

        case_of = np.repeat(np.array([c.index for c in cases]), valid.sum(axis=1))
        cols: dict[str, np.ndarray] = {"case": case_of, "t": column("k") * self.sim.dt}
        for name in ("lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "fv_a_cmd", "jerk", "gap",
                     "dv", "ttc"):
            cols[name] = column(name)
        cols["tl"] = pd.Categorical.from_codes(column("phase").astype(int),
                                               categories=list(PHASE_LABELS))
        cols["d_tl"] = column("d_tl")
        for name in ("shield", "red_violation", "collision", "t_cross"):
            cols[name] = column(name)
        if self.rewards:
            n = self.sim.n
            names = list(dict.fromkeys(k for r in self.rewards for k in r))
            for name in names:
                # Row t = 0 has no reward; a reward function may give a scalar for every case.
                parts = [np.zeros(n)] + [np.broadcast_to(r.get(name, 0.0), n) if np.ndim(
                    r.get(name, 0.0)) == 0 else r[name] for r in self.rewards]
                cols[name] = np.stack(parts, axis=1)[valid]
        return pd.DataFrame(cols)


def make_loop(sim: Simulator, driver: Controller | Policy, reward: RewardFn | None) -> DecisionLoop:
    """The decision loop a driver runs in: a policy's decision interval, action mode and
    observation; a classical controller acting on accelerations every physics step."""
    if isinstance(driver, Policy):
        return DecisionLoop(sim, reward, driver.decision_interval, driver.max_change,
                            driver.observation, normalised=True,
                            action_span=getattr(driver, "action_span", "limits"),
                            residual=getattr(driver, "residual", None))
    return DecisionLoop(sim, reward, None, None, normalised=False)


def rollout(cases: list[Case], driver: Controller | Policy, reward: RewardFn | None = None,
            progress: Callable[[int, int], None] | None = None) -> Rollout:
    """Every case a slot, stepped to its end: a controller's `act` once per physics step for the
    whole batch, or a policy's actor once per decision for all cases."""
    sim = Simulator(cases)
    loop = make_loop(sim, driver, reward)
    recorder = _Recorder(sim, reward is not None)
    if isinstance(driver, Policy):
        def act() -> np.ndarray:
            return driver.actions(loop.observe())
        limits, replay = True, None
    else:
        driver.reset(sim)
        limits = getattr(driver, "enforce_limits", True)
        replay_fn = getattr(driver, "replay", None)
        replay = (lambda: replay_fn(sim.state)) if replay_fn is not None else None

        def act() -> np.ndarray:
            return driver.act(sim.state)
    while not sim.all_done:
        loop.step(act(), enforce_limits=limits, replay=replay, on_step=recorder.record)
        if progress is not None:
            progress(int(sim.k.max()), sim.n_steps)
    return Rollout(trajectories=recorder.table(cases), cases=cases)
