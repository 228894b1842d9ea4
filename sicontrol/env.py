"""The gymnasium envs over the decision loop: `SignalisedIntersectionEnv` (one slot) and the native
`SignalisedIntersectionVectorEnv` (N slots, registered as the id's `vector_entry_point`).

The VectorEnv is exactly N single envs, only faster: slot i draws its cases from its own generator
seeded like env i of `gym.make_vec(..., vectorization_mode="sync")` (seed + i), and it autoresets
on the next step like gymnasium's default. Observation and action: see `sicontrol.loop`.
"""

from __future__ import annotations

import copy
from collections import deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from sicontrol.leaders import LeaderTraces, build_leader_traces
from sicontrol.loop import (OBS_BOUND, ActionSpan, Decision, DecisionLoop, ObservationSpec,
                           Residual, RewardFn, check_action_span, observation_size)
from sicontrol.rewards import CompositeReward, RewardConfig, resolve_rewards
from sicontrol.scenario import Case, Scenario, ScenarioCases, load_cases
from sicontrol.signal import PHASE_LABELS
from sicontrol.simulator import Simulator

DEFAULT_SCENARIO = "ou_leader"
PREFETCH = 16  # episodes drawn ahead (over all slots) whose leader traces are built together


class _Setup:
    """What the single env and the VectorEnv are both built from: cases, reward, loop settings."""

    def __init__(self, scenario: str | Path | Scenario | ScenarioCases | None,
                 rewards: str | Path | RewardConfig | RewardFn | None,
                 decision_interval: float | None, max_change: float | None,
                 observation: ObservationSpec | dict | None, action_span: ActionSpan = "limits",
                 residual: Residual | dict | None = None):
        loaded = scenario if isinstance(scenario, ScenarioCases) else \
            load_cases(scenario or DEFAULT_SCENARIO)
        self.scenario, self.cases = loaded.scenario, loaded.cases
        if isinstance(rewards, RewardConfig):
            self.reward_fn = CompositeReward(rewards)
        elif callable(rewards):
            self.reward_fn = rewards
        else:
            self.reward_fn = CompositeReward(resolve_rewards(rewards, self.scenario))
        self.decision_interval = decision_interval
        self.residual = residual if residual is None or isinstance(residual, Residual) else \
            Residual.model_validate(residual)
        check_action_span(action_span, max_change, self.residual)  # here, not at the first reset
        self.max_change = max_change
        self.action_span = action_span
        self.observation = observation if isinstance(observation, ObservationSpec) else \
            ObservationSpec.model_validate(observation or {})
        self.capacity = max(c.scenario.n_steps for c in self.cases)
        self.scenario_dt = self.cases[0].scenario.dt
        size = observation_size(self.observation, self.residual)
        self.observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(size,),
                                                dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def pick_case(self, rng: np.random.Generator, options: dict[str, Any] | None) -> Case:
        """A case for a new episode, drawn with `rng`; `options['case']` picks one by index (an OU
        leader still gets a fresh draw) or gives a `Case` to run exactly as it is."""
        if options and isinstance(options.get("case"), Case):
            return options["case"]
        if options and "case" in options:
            base = self.cases[int(options["case"]) % len(self.cases)]
        else:
            base = self.cases[int(rng.integers(len(self.cases)))]
        case = copy.copy(base)
        if base.scenario.leader.kind == "ou":
            # A fresh leader each episode, reproducible from the reset seed.
            case.seed = int(rng.integers(2**62))
        return case

    def loop(self, cases: list[Case], leaders: LeaderTraces | None) -> DecisionLoop:
        sim = Simulator(cases, leaders, capacity=self.capacity)
        return DecisionLoop(sim, self.reward_fn, self.decision_interval, self.max_change,
                            self.observation, action_span=self.action_span,
                            residual=self.residual)


class _Prefetch:
    """Each slot's next episodes, drawn ahead from the slot's own generator (the same draws in the
    same order as one at each reset, so results do not change) with their leader traces built in
    one batch: a trace is a loop over its steps, and one loop over many traces costs about what one
    costs. A reseeded slot's queue is dropped."""

    def __init__(self, setup: _Setup, n_slots: int, depth: int):
        self.setup, self.depth = setup, depth
        self.queues: list[deque[tuple[Case, LeaderTraces]]] = [deque() for _ in range(n_slots)]

    def clear(self, slot: int) -> None:
        self.queues[slot].clear()

    def take(self, slots, rngs: list[np.random.Generator]) -> tuple[list[Case], LeaderTraces]:
        if any(not self.queues[i] for i in slots):
            drawn = [(j, self.setup.pick_case(rngs[j], None))
                     for j, q in enumerate(self.queues) for _ in range(self.depth - len(q))]
            traces = build_leader_traces([c for _, c in drawn], self.setup.capacity,
                                         self.setup.scenario_dt)
            for row, (j, case) in enumerate(drawn):
                self.queues[j].append((case, traces.rows(slice(row, row + 1))))
        items = [self.queues[i].popleft() for i in slots]
        return [c for c, _ in items], LeaderTraces.stack([t for _, t in items])


def step_info(loop: DecisionLoop, d: Decision, i: int) -> dict[str, Any]:
    """Slot i's info after a decision: the state, the events of the hold and the reward terms."""
    s = loop.sim.state
    return {"gap": float(s.gap[i]), "ttc": float(s.ttc[i]), "accel": float(s.fv_a[i]),
            "accel_cmd": float(d.a_cmd[i]), "jerk": float(d.jerk[i]),
            "shield": bool(d.shield[i]), "light": PHASE_LABELS[s.phase[i]],
            "red_violation": bool(d.red_violation[i]), "collision": bool(d.collision[i]),
            **{name: float(v[i]) for name, v in d.terms.items()}}


class SignalisedIntersectionEnv(gym.Env):
    """One FV behind one LV approaching a signalised stop line (paper section 3): the loop, one slot.

    Only a collision terminates. Reaching the end of the simulated road, like the time limit, only
    truncates: the road goes on, so a learner must not see the exit as a terminal state, or with
    per-step penalties it learns to rush there (it did, at 27 m/s).
    """

    metadata = {"render_modes": [], "render_fps": 25}

    def __init__(self, scenario: str | Path | Scenario | ScenarioCases | None = None,
                 rewards: str | Path | RewardConfig | RewardFn | None = None,
                 decision_interval: float | None = None, max_change: float | None = None,
                 observation: ObservationSpec | dict | None = None,
                 action_span: ActionSpan = "limits", residual: Residual | dict | None = None):
        """`rewards`: a rewards file, a RewardConfig, or any callable Transition -> {'reward': ...};
        by default the scenario's own rewards file, else the shipped rewards.yaml.
        `decision_interval` (s): the action is held for that long (physics stays at dt).
        `max_change` (m/s^2): the action is the change of acceleration per decision;
        `action_span='effective'` spans only the changes that take effect (`loop.change_span`);
        `residual` (a `loop.Residual` or its fields) makes the action a bounded correction to a
        car-following law.
        `observation`: an `ObservationSpec` (or its fields as a dict)."""
        self.setup = _Setup(scenario, rewards, decision_interval, max_change, observation,
                            action_span, residual)
        self.scenario, self.cases = self.setup.scenario, self.setup.cases
        self.observation_space = self.setup.observation_space
        self.action_space = self.setup.action_space
        self.loop: DecisionLoop | None = None
        self.case: Case | None = None
        self.prefetch = _Prefetch(self.setup, 1, PREFETCH)

    @property
    def sim(self) -> Simulator | None:
        return self.loop.sim if self.loop is not None else None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.prefetch.clear(0)
        if options and "case" in options:
            self.case, leaders = self.setup.pick_case(self.np_random, options), None
        else:
            (self.case,), leaders = self.prefetch.take([0], [self.np_random])
        if self.loop is None:
            self.loop = self.setup.loop([self.case], leaders)
            obs = self.loop.observe()
        else:
            obs = self.loop.reset([0], [self.case], leaders)
        return obs[0], {"case": self.case.index}

    def step(self, action):
        d = self.loop.step(np.reshape(action, 1))
        return (self.loop.observe()[0], float(d.reward[0]), bool(d.terminated[0]),
                bool(d.truncated[0]), step_info(self.loop, d, 0))


class SignalisedIntersectionVectorEnv(gym.vector.VectorEnv):
    """N single envs in one loop: same seeds, same draws, next-step autoreset, batched physics."""

    metadata = {"render_modes": [], "render_fps": 25,
                "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: str | Path | Scenario | ScenarioCases | None = None,
                 rewards: str | Path | RewardConfig | RewardFn | None = None,
                 decision_interval: float | None = None, max_change: float | None = None,
                 observation: ObservationSpec | dict | None = None, infos: bool = True,
                 action_span: ActionSpan = "limits", residual: Residual | dict | None = None):
        """As `SignalisedIntersectionEnv`, for `num_envs` slots. `infos=False` skips building the
        per-step info arrays (the SB3 adapter builds its own)."""
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.setup = _Setup(scenario, rewards, decision_interval, max_change, observation,
                            action_span, residual)
        self.num_envs = num_envs
        self.single_observation_space = self.setup.observation_space
        self.single_action_space = self.setup.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.with_infos = infos
        self.rngs: list[np.random.Generator | None] = [None] * num_envs
        self.loop: DecisionLoop | None = None
        self.case_index = np.zeros(num_envs, dtype=int)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self.prefetch = _Prefetch(self.setup, num_envs, max(1, PREFETCH // num_envs))

    @property
    def sim(self) -> Simulator | None:
        return self.loop.sim if self.loop is not None else None

    def draw(self, slots: np.ndarray, options: dict[str, Any] | None = None
             ) -> tuple[list[Case], LeaderTraces | None]:
        """The next cases of `slots` (and their leader traces), each from its slot's generator."""
        for i in range(self.num_envs):
            if self.rngs[i] is None:
                self.rngs[i], _ = seeding.np_random()
        if options and "case" in options:
            cases, leaders = [self.setup.pick_case(self.rngs[i], options) for i in slots], None
        else:
            cases, leaders = self.prefetch.take(slots, self.rngs)
        self.case_index[slots] = [c.index for c in cases]
        return cases, leaders

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            if s is not None or self.rngs[i] is None:
                self.rngs[i], _ = seeding.np_random(s)
                self.prefetch.clear(i)
        slots = np.arange(self.num_envs)
        cases, leaders = self.draw(slots, options)
        if self.loop is None:
            self.loop = self.setup.loop(cases, leaders)
            obs = self.loop.observe()
        else:
            obs = self.loop.reset(slots, cases, leaders)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        info = {"case": self.case_index.copy(), "_case": np.ones(self.num_envs, dtype=bool)} \
            if self.with_infos else {}
        return obs, info

    def step(self, actions):
        loop = self.loop
        resetting = self._autoreset
        any_reset = bool(resetting.any())
        if any_reset:
            slots = np.flatnonzero(resetting)
            loop.reset(slots, *self.draw(slots))
        d = loop.step(np.asarray(actions).reshape(self.num_envs), skip=resetting if any_reset else None)
        obs = loop.observe()
        rewards = np.where(d.stepped, d.reward, 0.0) if any_reset else d.reward.astype(float)
        terminated, truncated = d.terminated, d.truncated
        self._autoreset = terminated | truncated
        info = self._infos(d, resetting if any_reset else None) if self.with_infos else {}
        return obs, rewards, terminated, truncated, info

    def _infos(self, d: Decision, reset: np.ndarray | None) -> dict[str, Any]:
        """The infos `SyncVectorEnv` would gather from N single envs, built as whole arrays (each
        key with its `_key` mask of the slots that report it)."""
        s = self.loop.sim.state
        info: dict[str, Any] = {}
        if reset is not None:
            info["case"] = np.where(reset, self.case_index, 0)
            info["_case"] = reset.copy()
        if d.last is None:
            return info
        values = {"gap": s.gap, "ttc": s.ttc, "accel": s.fv_a, "accel_cmd": d.a_cmd, "jerk": d.jerk,
                  "shield": d.shield, "light": PHASE_LABELS[s.phase],
                  "red_violation": d.red_violation, "collision": d.collision, **d.terms}
        stepped = d.stepped
        everyone = bool(stepped.all())
        masks = np.repeat(stepped[None, :], len(values), axis=0)
        for j, (key, arr) in enumerate(values.items()):
            if not everyone:
                blank = None if arr.dtype == object else np.zeros((), dtype=arr.dtype)
                arr = np.where(stepped, arr, blank)
            info[key] = arr
            info["_" + key] = masks[j]
        return info
