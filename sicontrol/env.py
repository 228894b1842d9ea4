"""`SignalisedIntersectionEnv`: a gymnasium view of the batched simulator with N = 1.

Observation (float32, each scaled to order 1; `observe` builds it for any batch size):
  v / v_limit, dv / v_limit, gap / sensor_range, d_tl / sensor_range, light one-hot (green, amber,
  red), then optionally SPaT time left / cycle and the last applied acceleration / max|a|.
  With no LV in sensor range the gap reads the range and dv = 0; with no signal, or once the FV
  is past the stop line, d_tl reads the range and the light is all zeros.
Action: u in [-1, 1], mapped piecewise to m/s^2: u < 0 -> u |a_min|, u >= 0 -> u a_max.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sicontrol.rewards import CompositeReward, RewardConfig, resolve_rewards
from sicontrol.scenario import Case, Scenario, expand_cases, load_scenario
from sicontrol.signal import AMBER, GREEN, PHASE_LABELS, RED
from sicontrol.simulator import Simulator, Transition

DEFAULT_SCENARIO = "ou_leader"
OBS_BOUND = 2.0

# A reward maps a batch transition to named arrays: 'reward' (the composite) and any parts.
RewardFn = Callable[[Transition], dict[str, np.ndarray]]


def action_to_accel(u: np.ndarray, a_min: np.ndarray | float, a_max: np.ndarray | float) -> np.ndarray:
    """Normalised action in [-1, 1] to acceleration (m/s^2), piecewise so that u = 0 is a = 0."""
    u = np.minimum(np.maximum(np.asarray(u, dtype=float), -1.0), 1.0)
    return np.where(u < 0, u * np.abs(a_min), u * a_max)


def accel_to_action(a: np.ndarray, a_min: np.ndarray | float, a_max: np.ndarray | float) -> np.ndarray:
    """Inverse of `action_to_accel`."""
    a = np.asarray(a, dtype=float)
    return np.clip(np.where(a < 0, a / np.abs(a_min), a / a_max), -1.0, 1.0)


def decide(u: np.ndarray, a_prev: np.ndarray, a_min, a_max, max_change: float | None) -> np.ndarray:
    """The acceleration a policy's normalised action asks for (m/s^2).

    Without `max_change` the action is the acceleration (`action_to_accel`); with it, the action is
    the change from the last applied acceleration, u * max_change, clipped to the limits.
    """
    if max_change is None:
        return action_to_accel(u, a_min, a_max)
    u = np.minimum(np.maximum(np.asarray(u, dtype=float), -1.0), 1.0)
    return np.minimum(np.maximum(a_prev + u * max_change, a_min), a_max)


def observation_size(scenario: Scenario) -> int:
    o = scenario.observation
    return 7 + int(o.spat) + int(o.previous_acceleration)


def observe(sim: Simulator, spat: bool = False, previous_acceleration: bool = False) -> np.ndarray:
    """The (N, D) observation batch of the simulator's current snapshot."""
    s, c = sim.state, sim.c
    rng = c.sensor_range
    seen = s.gap <= rng
    signal_here = sim.has_signal & (s.fv_x < 0.0)
    obs = np.empty((sim.n, 7 + spat + previous_acceleration))
    obs[:, 0] = s.fv_v / c.v_limit
    obs[:, 1] = np.where(seen, s.dv, 0.0) / c.v_limit
    obs[:, 2] = np.where(seen, s.gap, rng) / rng
    obs[:, 3] = np.where(signal_here, np.minimum(-s.fv_x, rng), rng) / rng
    obs[:, 4] = signal_here & (s.phase == GREEN)
    obs[:, 5] = signal_here & (s.phase == AMBER)
    obs[:, 6] = signal_here & (s.phase == RED)
    j = 7
    if spat:
        obs[:, j] = np.where(signal_here, np.minimum(s.time_left, sim.plan.cycle), 0.0) \
            / sim.plan.cycle
        j += 1
    if previous_acceleration:
        obs[:, j] = s.fv_a / np.maximum(np.abs(c.a_min), c.a_max)
    np.minimum(np.maximum(obs, -OBS_BOUND, out=obs), OBS_BOUND, out=obs)
    return obs.astype(np.float32)


class SignalisedIntersectionEnv(gym.Env):
    """One FV behind one LV approaching a signalised stop line (paper section 3)."""

    metadata = {"render_modes": [], "render_fps": 25}

    def __init__(self, scenario: str | Scenario | None = None,
                 rewards: str | Path | RewardConfig | RewardFn | None = None,
                 decision_interval: float | None = None, max_change: float | None = None):
        """`rewards`: a rewards file, a RewardConfig, or any callable Transition -> {'reward': ...};
        by default the scenario's own rewards file, else the shipped rewards.yaml.
        `decision_interval` (s): the action is held for that long (physics stays at dt).
        `max_change` (m/s^2): the action is the change of acceleration per decision (see `decide`)."""
        self.max_change = max_change
        self.scenario = scenario if isinstance(scenario, Scenario) else \
            load_scenario(scenario or DEFAULT_SCENARIO)
        self.cases = expand_cases(self.scenario)
        if isinstance(rewards, RewardConfig):
            self.reward_fn = CompositeReward(rewards)
        elif callable(rewards):
            self.reward_fn = rewards
        else:
            self.reward_fn = CompositeReward(resolve_rewards(rewards, self.scenario))
        dt = self.scenario.dt
        self.action_repeat = max(1, int(round((decision_interval or dt) / dt)))
        self.observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND,
                                                shape=(observation_size(self.scenario),),
                                                dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.sim: Simulator | None = None
        self.case: Case | None = None

    def _pick_case(self, options: dict[str, Any] | None) -> Case:
        if options and "case" in options:
            base = self.cases[int(options["case"]) % len(self.cases)]
        else:
            base = self.cases[int(self.np_random.integers(len(self.cases)))]
        case = copy.copy(base)
        if base.scenario.leader.kind == "ou":
            # A fresh leader each episode, reproducible from the reset seed.
            case.seed = int(self.np_random.integers(2**62))
        return case

    def _obs(self) -> np.ndarray:
        o = self.scenario.observation
        return observe(self.sim, o.spat, o.previous_acceleration)[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.case = self._pick_case(options)
        self.sim = Simulator([self.case])
        return self._obs(), {"case": self.case.index}

    def step(self, action):
        sim = self.sim
        accel = decide(np.reshape(action, 1), sim.state.fv_a, sim.c.a_min, sim.c.a_max,
                       self.max_change)
        terms: dict[str, float] = {}
        shield = red = False
        for _ in range(self.action_repeat):
            tr = sim.step(accel)
            shield |= bool(tr.shield[0])
            red |= bool(tr.red_violation[0])
            for name, value in self.reward_fn(tr).items():
                terms[name] = terms.get(name, 0.0) + float(value[0])
            if tr.done[0]:
                break
        s = tr.state
        collision = bool(tr.collision[0])
        ended = bool(tr.done[0])
        # Only a collision ends the task. Reaching the end of the simulated road, like the time limit,
        # only cuts the episode: the road goes on, so a learner must not see the exit as a terminal
        # state, or with per-step penalties it learns to rush there (it did, at 27 m/s).
        terminated = collision
        truncated = ended and not terminated
        info = {"gap": float(s.gap[0]), "ttc": float(s.ttc[0]), "accel": float(s.fv_a[0]),
                "accel_cmd": float(tr.a_cmd[0]), "jerk": float(tr.jerk[0]), "shield": shield,
                "light": PHASE_LABELS[s.phase[0]], "red_violation": red, "collision": collision,
                **terms}
        return self._obs(), terms.get("reward", 0.0), terminated, truncated, info
