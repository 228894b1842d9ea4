"""The one decision loop over N slots of the batched simulator.

normalised action -> acceleration (or change of acceleration) -> held over the decision interval ->
per-term reward accumulated -> terminated / truncated -> observation.

Everything that drives the follower uses it: the gymnasium env (one slot), the native VectorEnv
(N slots), the stable-baselines3 VecEnv adapter over that, and batched evaluation (`rollout`: every
case a slot, a classical controller acting every physics step, a trained actor once per decision
for all cases).

Observation (float32, each scaled to order 1): v / v_limit, dv / v_limit, gap / sensor_range,
d_tl / sensor_range, light one-hot (green, amber, red), then optionally SPaT time left / cycle,
the last applied acceleration / max|a| and log(1 + d_tl) / log(1 + sensor_range), and, with a
residual action, the residual / its span, last (unless `observed: false`). With no LV in sensor
range the gap reads the range and dv = 0; with no signal, or once the FV is past the stop line,
d_tl reads the range and the light is all zeros.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Optional, Union

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator

from sicontrol.controllers import FollowingController, make_controller
from sicontrol.inputs import MAX_ACCEL, InputError, StrictModel
from sicontrol.signal import AMBER, GREEN, RED
from sicontrol.simulator import Simulator, Transition

OBS_BOUND = 2.0
STOP_ROOM = 0.5  # m: the least room to the margin the stop-deceleration feature divides by
MAX_STOP_MARGIN = 50.0  # m: farther back than this a stop is not a stop at the line
MAX_SPAT_SCALE = 3600.0  # s: the time left is read up to an hour

# A reward maps a batch transition to named (N,) arrays: 'reward' (the composite) and any parts.
RewardFn = Callable[[Transition], dict[str, np.ndarray]]
# How a change-of-acceleration action spans its range: 'limits', u x max_change clipped to
# [a_min, a_max]; 'effective', linearly over the changes that take effect (`change_span`).
ActionSpan = Literal["limits", "effective"]


# How a residual action moves the residual once per decision: 'change', r' = r + u x max_change
# (u is the residual's rate); 'target', r' moves toward u x span by at most max_change (u is the
# residual it asks for, so u = 0 leads back to the base law).
ResidualAction = Literal["change", "target"]


class Residual(StrictModel):
    """The action as a bounded correction to a car-following law (residual policy learning):
    every physics step a = clip(base(state) + r, a_min, a_max), the residual r (m/s^2) moved by
    the action once per decision (`action`) within [-span, span], and 0 at a reset
    (docs/model.md, "Residual action")."""

    base: str = Field("idm", description="the car-following law the residual corrects, as a "
                      "controller spec of idm, acc or gipps ('idm:T=1.2'), re-evaluated every "
                      "physics step on the effective leader")
    span: PositiveFloat = Field(1.0, le=MAX_ACCEL, description="the residual's bound (m/s^2)")
    action: ResidualAction = Field("change", description=(
        "'change': r' = clip(r + u x max_change, -span, span); 'target': r' = r + clip(u x span - "
        "r, -max_change, max_change), the residual asked for, reached at up to max_change per "
        "decision"))
    observed: bool = Field(True, description=(
        "add r / span to the observation (last); false: the policy sees the road only, not its "
        "own correction"))

    @field_validator("base")
    @classmethod
    def _base(cls, spec: str) -> str:
        base_controller(spec)
        return spec


def base_controller(spec: str) -> FollowingController:
    """The following law of a residual's `base` spec; a ValueError (a field error) otherwise."""
    if "shield" in spec.partition(":")[2]:
        raise ValueError("shield: the shield is the scenario's and acts on the sum, not on the "
                         "base law")
    try:
        controller = make_controller(spec)
    except InputError as exc:
        # make_controller names the CLI flag ('--controller idm: T'); keep the parameter
        where = (exc.field or "").removeprefix("--controller").strip(": ").rpartition(": ")[2]
        raise ValueError(f"{where + ': ' if where else ''}{exc.message}") from None
    if not isinstance(controller, FollowingController):
        raise ValueError("expected a car-following law (idm, acc or gipps) re-evaluated on each "
                         "step's state")
    return controller


class ObservationSpec(StrictModel):
    """What the agent observes besides the paper's state; part of the algorithm config."""

    sensor_range: PositiveFloat = Field(200.0, description="LV farther than this is not seen (m)")
    spat: bool = Field(False, description="add the time left in the current phase (SPaT)")
    spat_scale: Union[Literal["cycle"], float] = Field(
        "cycle", description="with spat: the time left is divided by the plan's cycle ('cycle'), "
        "or by this many seconds (0 < s <= 3600), which reads the same seconds under any plan "
        "(at most 2, as every feature)")
    previous_acceleration: bool = Field(False, description="add the last applied acceleration")
    line_log_distance: bool = Field(
        False, description="add the distance to the stop line on a log scale, which resolves the "
        "last metres before the line")
    line_stop_decel: Optional[NonNegativeFloat] = Field(
        None, le=MAX_STOP_MARGIN, description="add the constant deceleration that stops the FV this many metres "
        "before the line, v^2 / (2 max(d_tl - margin, 0.5)) / |a_min|, at most 2, 0 where no line "
        "is within the sensor range (margin in m; null: off)")

    @field_validator("spat_scale", mode="before")
    @classmethod
    def _spat_scale(cls, v: object) -> object:
        # One message for every bad value (a Union would report only its first branch).
        if v == "cycle":
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= MAX_SPAT_SCALE:
            raise ValueError(f"expected 'cycle' or a time in seconds, 0 < s <= {MAX_SPAT_SCALE:g} "
                             f"(got {v!r})")
        return float(v)

    @property
    def size(self) -> int:
        return (7 + int(self.spat) + int(self.previous_acceleration) + int(self.line_log_distance)
                + int(self.line_stop_decel is not None))


def observation_size(spec: ObservationSpec, residual: Residual | None = None) -> int:
    """Features per observation: the spec's, and the residual's with a residual action."""
    return spec.size + int(residual is not None and residual.observed)


def observe(sim: Simulator, spec: ObservationSpec, extra: int = 0) -> np.ndarray:
    """The (N, D) observation batch of the simulator's current snapshot; `extra` columns after
    the spec's are left 0 for the decision loop's own features."""
    s, c = sim.state, sim.c
    rng = spec.sensor_range
    seen = s.gap <= rng
    signal_here = sim.has_signal & (s.fv_x < 0.0)
    obs = np.empty((sim.n, spec.size + extra))
    obs[:, 0] = s.fv_v / c.v_limit
    obs[:, 1] = np.where(seen, s.dv, 0.0) / c.v_limit
    obs[:, 2] = np.where(seen, s.gap, rng) / rng
    obs[:, 3] = np.where(signal_here, np.minimum(-s.fv_x, rng), rng) / rng
    obs[:, 4] = signal_here & (s.phase == GREEN)
    obs[:, 5] = signal_here & (s.phase == AMBER)
    obs[:, 6] = signal_here & (s.phase == RED)
    j = 7
    if spec.spat:
        scale = sim.plan.cycle if spec.spat_scale == "cycle" else spec.spat_scale
        # The time left in a phase is under the cycle; a longer read in seconds is clipped to
        # OBS_BOUND below. The minimum keeps the +inf of cases without a signal out.
        obs[:, j] = np.where(signal_here, np.minimum(s.time_left, OBS_BOUND * scale), 0.0) / scale
        j += 1
    if spec.previous_acceleration:
        obs[:, j] = s.fv_a / np.maximum(np.abs(c.a_min), c.a_max)
        j += 1
    if spec.line_log_distance:
        # d_tl / range gives the 5 m before the line 0.025 of the span; this gives them 0.34.
        obs[:, j] = np.log1p(obs[:, 3] * rng) / np.log1p(rng)
        j += 1
    if spec.line_stop_decel is not None:
        # The deceleration a stop at the margin needs, which a policy otherwise has to compute
        # from v and d_tl; 0 where no line is in range (d_tl read as the range there).
        room = np.maximum(obs[:, 3] * rng - spec.line_stop_decel, STOP_ROOM)
        need = np.where(obs[:, 3] < 1.0, s.fv_v * s.fv_v / (2.0 * room), 0.0)
        obs[:, j] = need / np.abs(c.a_min)
        j += 1
    assert j == spec.size
    obs[:, j:] = 0.0  # the loop's own features (the residual) follow
    np.minimum(np.maximum(obs, -OBS_BOUND, out=obs), OBS_BOUND, out=obs)
    return obs.astype(np.float32)


def action_to_accel(u: np.ndarray, a_min: np.ndarray | float, a_max: np.ndarray | float) -> np.ndarray:
    """Normalised action in [-1, 1] to acceleration (m/s^2), piecewise so that u = 0 is a = 0."""
    u = np.minimum(np.maximum(np.asarray(u, dtype=float), -1.0), 1.0)
    return np.where(u < 0, u * np.abs(a_min), u * a_max)


def accel_to_action(a: np.ndarray, a_min: np.ndarray | float, a_max: np.ndarray | float) -> np.ndarray:
    """Inverse of `action_to_accel`."""
    a = np.asarray(a, dtype=float)
    return np.clip(np.where(a < 0, a / np.abs(a_min), a / a_max), -1.0, 1.0)


def change_span(v: np.ndarray, a_prev: np.ndarray, max_change: float,
                a_min: np.ndarray | float, a_max: np.ndarray | float,
                hold: float) -> tuple[np.ndarray, np.ndarray]:
    """The accelerations (m/s^2) a change of at most `max_change` from `a_prev` can reach within
    [a_min, a_max] and that take effect over a hold of `hold` s at speed `v` (m/s): (lo, hi).

    The FV cannot roll back, so any acceleration below -v / hold (the one that stops it at the end
    of the hold) stops it sooner, and at a standstill every braking command is the same 0: with
    `u` spanning [lo, hi] no two actions at a standstill do the same (docs/model.md, "Action").
    """
    lo = np.maximum(a_prev - max_change, a_min)
    hi = np.minimum(a_prev + max_change, a_max)
    return np.minimum(np.maximum(lo, -v / hold), hi), hi


def check_action_span(action_span: str, max_change: float | None,
                      residual: Residual | None = None) -> None:
    """Refuse an unknown span, 'effective' without change-of-acceleration actions, and a residual
    without max_change or with 'effective' (the one place the rules live: the env, the loop and
    the algorithm file all ask here)."""
    if action_span not in ("limits", "effective"):
        raise ValueError(f"action_span: expected 'limits' or 'effective', got {action_span!r}")
    if action_span == "effective" and max_change is None:
        raise ValueError("action_span: 'effective' spans changes of acceleration; it needs "
                         "max_change (m/s^2)")
    if residual is not None and max_change is None:
        raise ValueError("residual: the action changes the residual by up to max_change per "
                         "decision; it needs max_change (m/s^2)")
    if residual is not None and action_span != "limits":
        raise ValueError("residual: spans the residual's own range; it takes action_span "
                         "'limits'")


def decision_steps(decision_interval: float | None, dt: float) -> int:
    """Physics steps per decision: the one place the hold is computed (at least one step)."""
    return max(1, int(round((decision_interval or dt) / dt)))


@dataclass
class Decision:
    """One decision's outcome for every slot, each (N,)."""

    reward: np.ndarray  # the composite summed over the hold (0 where no reward function)
    terms: dict[str, np.ndarray]  # every part the reward returned, summed over the hold
    terminated: np.ndarray  # bool: a collision ended the slot's episode in this decision
    truncated: np.ndarray  # bool: the horizon or the end of the road ended it
    stepped: np.ndarray  # bool: the slot ran in this decision
    shield: np.ndarray  # bool: a shield step within the hold
    red_violation: np.ndarray
    collision: np.ndarray
    jerk: np.ndarray  # of each slot's last physics step in the hold (m/s^3)
    a_cmd: np.ndarray  # the acceleration asked for in that step, after the limits (m/s^2)
    last: Transition | None  # the hold's last physics step (None if no slot ran)


class DecisionLoop:
    """N slots over one `Simulator`: map actions, hold them, accumulate the reward, end episodes.

    `normalised=True` takes actions in [-1, 1]: accelerations (`action_to_accel`) or, with
    `max_change` (m/s^2), changes of acceleration per decision from the last applied acceleration,
    the one the agent observes (docs/model.md says why not from its last command); with
    `action_span='effective'` those changes span only the ones that take effect (`change_span`).
    With a `residual` (normalised actions only) the action changes a bounded residual on a
    car-following law instead (`Residual`); the loop keeps each slot's residual and observes it
    (unless `observed: false`).
    `normalised=False` takes accelerations in m/s^2 (classical controllers, the human replay).
    """

    def __init__(self, sim: Simulator, reward: RewardFn | None = None,
                 decision_interval: float | None = None, max_change: float | None = None,
                 observation: ObservationSpec | None = None, normalised: bool = True,
                 action_span: ActionSpan = "limits", residual: Residual | None = None):
        check_action_span(action_span, max_change, residual)
        if residual is not None and not normalised:
            raise ValueError("residual: a correction the agent's normalised action sets")
        self.sim = sim
        self.reward = reward
        self.repeat = decision_steps(decision_interval, sim.dt)
        self.max_change = max_change
        self.observation = observation or ObservationSpec()
        self.normalised = normalised
        self.action_span = action_span
        self.residual = residual
        self.base = base_controller(residual.base) if residual is not None else None
        self.r = np.zeros(sim.n)  # each slot's residual (m/s^2)

    @property
    def n(self) -> int:
        return self.sim.n

    def reset(self, indices: np.ndarray | list[int] | None = None, cases=None,
              leaders=None) -> np.ndarray:
        """Slots back to t = 0 (with new cases, and their leader traces, if given); returns the
        observation of every slot."""
        self.sim.reset(indices, cases, leaders)
        if indices is None:
            self.r = np.zeros(self.sim.n)
        else:
            self.r = self.r.copy()
            self.r[np.asarray(indices, dtype=int)] = 0.0
        return self.observe()

    def observe(self) -> np.ndarray:
        if self.residual is None or not self.residual.observed:
            return observe(self.sim, self.observation)
        obs = observe(self.sim, self.observation, extra=1)
        obs[:, -1] = (self.r / self.residual.span).astype(np.float32)
        return obs

    def accelerations(self, action: np.ndarray) -> np.ndarray:
        """The acceleration (m/s^2) each slot's action asks for; with a residual, the residual
        (m/s^2) it sets, which `step` adds to the base law's acceleration every physics step."""
        c = self.sim.c
        if not self.normalised:
            return np.asarray(action, dtype=float).reshape(self.n)
        u = np.asarray(action, dtype=float).reshape(self.n)
        if self.residual is not None:
            u = np.minimum(np.maximum(u, -1.0), 1.0)
            span, m = self.residual.span, self.max_change
            if self.residual.action == "target":
                # The outer clip only removes a rounding ulp (possible with m > span / 2).
                r = self.r + np.minimum(np.maximum(u * span - self.r, -m), m)
                return np.minimum(np.maximum(r, -span), span)
            return np.minimum(np.maximum(self.r + u * m, -span), span)
        if self.max_change is None:
            return action_to_accel(u, c.a_min, c.a_max)
        u = np.minimum(np.maximum(u, -1.0), 1.0)
        if self.action_span == "effective":
            lo, hi = change_span(self.sim.fv_v, self.sim.fv_a, self.max_change, c.a_min, c.a_max,
                                 self.repeat * self.sim.dt)
            return lo + 0.5 * (u + 1.0) * (hi - lo)
        return np.minimum(np.maximum(self.sim.fv_a + u * self.max_change, c.a_min), c.a_max)

    def step(self, action: np.ndarray, *, skip: np.ndarray | None = None,
             enforce_limits: bool = True,
             replay: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
             on_step: Callable[[Transition, dict[str, np.ndarray] | None], None] | None = None
             ) -> Decision:
        """One decision for every running slot; `skip` (bool (N,)) holds slots out of it.

        `replay` (a recorded follower, one physics step per decision) gives the FV's (x, v) after
        each step; `on_step` sees every physics step's transition and reward parts (recording).
        """
        sim, n = self.sim, self.n
        accel = self.accelerations(action)
        running = ~sim.done if skip is None else ~sim.done & ~skip
        if self.residual is not None:
            r = accel
            self.r = np.where(running, r, self.r)
        zeros = np.zeros(n, dtype=bool)
        shield, red, collision = zeros, zeros, zeros
        reward = np.zeros(n)
        jerk, a_cmd = np.zeros(n), np.zeros(n)
        terms: dict[str, np.ndarray] = {}
        tr: Transition | None = None
        if running.any():
            for j in range(self.repeat):
                if j and not (~sim.done & running).any():
                    break
                if self.base is not None:
                    accel = np.minimum(np.maximum(self.base.act(sim.state) + r, sim.c.a_min),
                                       sim.c.a_max)
                tr = sim.step(accel, enforce_limits=enforce_limits,
                              replay=replay() if replay is not None else None, skip=skip)
                parts = self.reward(tr) if self.reward is not None else None
                if parts is not None:
                    for name, value in parts.items():
                        terms[name] = terms[name] + value if name in terms else value
                if on_step is not None:
                    on_step(tr, parts)
                shield = shield | tr.shield
                red = red | tr.red_violation
                collision = collision | tr.collision
                # A slot that ends within the hold reports its own last step, like a single env.
                if tr.active.all():
                    jerk, a_cmd = tr.jerk, tr.a_cmd
                else:
                    jerk = np.where(tr.active, tr.jerk, jerk)
                    a_cmd = np.where(tr.active, tr.a_cmd, a_cmd)
            reward = terms.get("reward", reward)
        ended = running & sim.done
        return Decision(reward=reward, terms=terms, terminated=collision,
                        truncated=ended & ~collision, stepped=running, shield=shield,
                        red_violation=red, collision=collision, jerk=jerk, a_cmd=a_cmd, last=tr)
