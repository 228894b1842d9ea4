"""Controllers: map a batch `Snapshot` to proposed accelerations (N,) in m/s^2.

A controller is named on the CLI by a spec, `NAME` or `NAME:key=value,key=value`
(`idm:T=1.2,s0=3`); parameters are validated by the controller's pydantic model.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Protocol

import numpy as np
from pydantic import Field, ValidationError

from sicontrol.inputs import MAX_ACCEL, InputError, StrictModel
from sicontrol.signal import AMBER, GREEN
from sicontrol.simulator import Simulator, Snapshot


class Controller(Protocol):
    """`reset(sim)` before an episode batch; `act(state)` once per step for all cases.

    `enforce_limits = False` (the human replay) exempts the proposals from the acceleration limits
    and the shield: a recording is reproduced as it happened.
    """

    name: str
    enforce_limits: bool

    def reset(self, sim: Simulator) -> None: ...

    def act(self, state: Snapshot) -> np.ndarray: ...


# IDM's parameters in physical ranges (IDM's own and GLOSA's), so that `idm:s0=1e12` (a typo,
# or a residual base) is refused rather than simulated.
Speed = Annotated[float, Field(gt=0, le=70, allow_inf_nan=False)]  # m/s
Headway = Annotated[float, Field(ge=0, le=5, allow_inf_nan=False)]  # s
Gap = Annotated[float, Field(ge=0, le=50, allow_inf_nan=False)]  # m
Accel = Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)]  # m/s^2, positive
Exponent = Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)]


class IDMParams(StrictModel):
    """Intelligent Driver Model (Treiber et al. 2000)."""

    v0: Speed = Field(15.0, description="desired speed (m/s)")
    T: Headway = Field(1.5, description="safe time headway (s)")
    s0: Gap = Field(2.0, description="standstill gap (m)")
    a_max: Accel = Field(2.0, description="maximum acceleration (m/s^2)")
    b: Accel = Field(2.0, description="comfortable deceleration (m/s^2)")
    delta: Exponent = Field(4.0, description="free-road exponent")


def idm_acceleration(v: np.ndarray, gap: np.ndarray, v_leader: np.ndarray, p: IDMParams
                     ) -> np.ndarray:
    """a = a_max [1 - (v/v0)^delta - (s*/s)^2], s* = s0 + max(0, vT + v (v - v_L) / (2 sqrt(a_max b))).

    An infinite gap is free road; a gap <= 0 asks for the hardest braking (-inf, clipped later).
    """
    s_star = p.s0 + np.maximum(0.0, v * p.T + v * (v - v_leader) / (2.0 * np.sqrt(p.a_max * p.b)))
    with np.errstate(divide="ignore", invalid="ignore"):
        interaction = np.where(gap > 0, (s_star / np.where(gap > 0, gap, 1.0)) ** 2, np.inf)
    return p.a_max * (1.0 - (v / p.v0) ** p.delta - interaction)


class FollowingController:
    """A car-following law a(v, gap, v_leader, params) responding to the effective leader (the LV,
    or the virtual stop-line vehicle), re-evaluated every physics step: idm, acc, gipps."""

    enforce_limits = True

    def __init__(self, law: Callable[..., np.ndarray], params: StrictModel, name: str):
        self.law, self.params, self.name = law, params, name

    def reset(self, sim: Simulator) -> None:
        pass

    def act(self, state: Snapshot) -> np.ndarray:
        return self.law(state.fv_v, state.eff_gap, state.eff_v, self.params)


class ConstantParams(StrictModel):
    accel: float = Field(0.0, ge=-MAX_ACCEL, le=MAX_ACCEL, allow_inf_nan=False,
                         description="the acceleration proposed at every step (m/s^2)")


class ConstantController:
    """A fixed proposal every step: for tests, and as a worst case for the shield."""

    enforce_limits = True

    def __init__(self, params: ConstantParams):
        self.params = params
        self.name = "constant"

    def reset(self, sim: Simulator) -> None:
        pass

    def act(self, state: Snapshot) -> np.ndarray:
        return np.full(len(state.fv_v), self.params.accel)


class HumanParams(StrictModel):
    pass


class HumanController:
    """Replays the recorded human follower of each pair (cases from a dataset leader).

    The FV is put at the recorded position and speed every step (`replay`), so the human is
    measured by the same code as every controller but not re-simulated; limits and shield do not
    apply (it is a recording, not a controller).
    """

    enforce_limits = False

    def __init__(self, params: HumanParams):
        self.name = "human"
        self.target: np.ndarray | None = None
        self.position: np.ndarray | None = None

    def reset(self, sim: Simulator) -> None:
        missing = [c.index for c in sim.cases if c.pair is None]
        if missing:
            raise InputError("the human controller replays recorded followers: the scenario's "
                             "leader must be a pair dataset (leader: {kind: recorded, dataset: ...})",
                             field="--controller human")
        grid = np.arange(sim.n_steps + 1) * sim.dt
        self.target = np.empty((sim.n_steps + 1, sim.n))
        self.position = np.empty((sim.n_steps + 1, sim.n))
        for i, case in enumerate(sim.cases):
            pair = case.pair
            rel = pair.t - pair.t[0]
            self.target[:, i] = np.interp(grid, rel, np.maximum(pair.fv_v, 0))
            self.position[:, i] = np.interp(grid, rel, pair.fv_x)
        self.dt = sim.dt

    def _next(self, state: Snapshot) -> np.ndarray:
        """Flat indices of each case's recorded sample one step after its own clock."""
        k = np.minimum(np.rint(state.t / self.dt).astype(np.intp) + 1, len(self.target) - 1)
        return k * self.target.shape[1] + np.arange(self.target.shape[1])

    def act(self, state: Snapshot) -> np.ndarray:
        return (self.target.ravel().take(self._next(state)) - state.fv_v) / self.dt

    def replay(self, state: Snapshot) -> tuple[np.ndarray, np.ndarray]:
        """The recorded (x, v) one step after `state`."""
        k = self._next(state)
        return self.position.ravel().take(k), self.target.ravel().take(k)


# -- Classical baselines beyond IDM (issue 13; docs/model.md "Classical controllers") ------------
class ACCParams(StrictModel):
    """Constant time-gap ACC (Milanés and Shladover 2014)."""

    t_hw: float = Field(1.5, gt=0, le=5, allow_inf_nan=False, description="time gap (s)")
    k1: float = Field(0.23, gt=0, le=5, allow_inf_nan=False, description="gap gain (1/s^2)")
    k2: float = Field(0.07, ge=0, le=5, allow_inf_nan=False, description="speed-difference gain (1/s)")
    k0: float = Field(0.4, gt=0, le=5, allow_inf_nan=False, description="cruise gain (1/s)")
    v_des: float = Field(15.0, gt=0, le=70, allow_inf_nan=False, description="set speed (m/s)")
    s0: float = Field(2.0, ge=0, le=50, allow_inf_nan=False, description="standstill gap (m)")


def acc_acceleration(v: np.ndarray, gap: np.ndarray, v_leader: np.ndarray, p: ACCParams
                     ) -> np.ndarray:
    """a = min(k0 (v_des - v), k1 (S - s0 - t_hw v) + k2 (v_L - v)); an infinite gap is free road."""
    cruise = p.k0 * (p.v_des - v)
    with np.errstate(invalid="ignore"):
        follow = p.k1 * (gap - p.s0 - p.t_hw * v) + p.k2 * (v_leader - v)
    return np.where(np.isfinite(gap), np.minimum(cruise, follow), cruise)


class GippsParams(StrictModel):
    """Gipps (1981) car-following model."""

    a: float = Field(1.7, gt=0, le=10, allow_inf_nan=False,
                     description="maximum acceleration (m/s^2)")
    b: float = Field(-3.4, lt=0, ge=-10, allow_inf_nan=False,
                     description="most severe braking wished (m/s^2)")
    b_hat: float = Field(-3.2, lt=0, ge=-10, allow_inf_nan=False,
                         description="the leader's b as estimated (m/s^2)")
    tau: float = Field(1.5, gt=0, le=5, allow_inf_nan=False, description="reaction time (s)")
    v_des: float = Field(15.0, gt=0, le=70, allow_inf_nan=False, description="desired speed V (m/s)")
    s0: float = Field(2.0, ge=0, le=50, allow_inf_nan=False, description="margin kept at standstill (m)")


def gipps_acceleration(v: np.ndarray, gap: np.ndarray, v_leader: np.ndarray, p: GippsParams
                       ) -> np.ndarray:
    """a = (v(t + tau) - v) / tau with v(t + tau) = max(0, min(v_a, v_b)):
    v_a = v + 2.5 a tau (1 - v/V) sqrt(0.025 + v/V),
    v_b = b tau + sqrt(b^2 tau^2 - b (2 (S - s0) - v tau - v_L^2 / b_hat)) (b tau when the root's
    argument is negative); an infinite gap is free road (v_b = +inf)."""
    ratio = np.maximum(v, 0.0) / p.v_des
    v_free = v + 2.5 * p.a * p.tau * (1.0 - ratio) * np.sqrt(0.025 + ratio)
    with np.errstate(invalid="ignore"):
        arg = p.b**2 * p.tau**2 - p.b * (2.0 * (gap - p.s0) - v * p.tau - v_leader**2 / p.b_hat)
        v_brake = np.where(np.isfinite(gap), p.b * p.tau + np.sqrt(np.maximum(arg, 0.0)), np.inf)
    return (np.maximum(np.minimum(v_free, v_brake), 0.0) - v) / p.tau


class GLOSAParams(StrictModel):
    """Green-light speed advisory over IDM (docs/model.md "glosa")."""

    v_min: float = Field(3.0, gt=0, le=30, allow_inf_nan=False,
                         description="slowest advisory speed; below it the FV stops instead (m/s)")
    margin: float = Field(1.0, ge=0, le=10, allow_inf_nan=False,
                          description="arrive at least this long before the green ends (s)")
    buffer: float = Field(2.0, ge=0, le=50, allow_inf_nan=False,
                          description="kept beyond the shield's d_safe to the line until green (m)")
    tau: float = Field(2.0, gt=0, le=20, allow_inf_nan=False,
                       description="time constant of the speed tracking (s)")
    b: float = Field(2.0, gt=0, le=10, allow_inf_nan=False,
                     description="deceleration towards a lower advisory speed (m/s^2)")
    range: float | None = Field(None, gt=0, allow_inf_nan=False,
                                description="advise within this distance of the line (m); "
                                            "default: the signal's influence distance")
    cycles: int = Field(3, ge=1, le=10, description="green windows looked for in this many cycles")
    v0: Speed = Field(15.0, description="IDM desired speed (m/s), at most the case's v_limit")
    T: Headway = Field(1.5, description="IDM time headway (s)")
    s0: Gap = Field(2.0, description="IDM standstill gap (m)")
    a_max: Accel = Field(2.0, description="IDM maximum acceleration, also the advisory's (m/s^2)")
    b_idm: Accel = Field(2.0, description="IDM comfortable deceleration (m/s^2)")
    delta: Exponent = Field(4.0, description="IDM free-road exponent")

    @property
    def idm(self) -> IDMParams:
        return IDMParams(v0=self.v0, T=self.T, s0=self.s0, a_max=self.a_max, b=self.b_idm,
                         delta=self.delta)


def arrival_time(d: np.ndarray, v: np.ndarray, v_target: np.ndarray, a_up: float | np.ndarray,
                 a_down: float | np.ndarray) -> np.ndarray:
    """Time (s) to cover d (m) from speed v changing at a_up (or a_down when slowing) to v_target
    and holding it (m/s); +inf if v_target = 0 before the distance is covered."""
    up = v_target >= v
    rate = np.where(up, a_up, a_down)
    t1 = np.abs(v_target - v) / rate
    d1 = 0.5 * (v + v_target) * t1
    with np.errstate(divide="ignore", invalid="ignore"):
        # Covered within the speed change: d = v t +- rate t^2 / 2.
        t_in = np.where(up, (np.sqrt(v * v + 2 * rate * d) - v) / rate,
                        (v - np.sqrt(np.maximum(v * v - 2 * rate * d, 0.0))) / rate)
        t_out = t1 + np.where(v_target > 0, (d - d1) / v_target, np.inf)
    return np.where(d1 >= d, t_in, t_out)


def green_windows(plan, t: float, cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (s from t, start clipped at 0) of the next green windows of each case, in
    time order, as (N, W) arrays; NaN where a case has fewer (no signal, fewer green phases)."""
    c_now = np.mod(t + plan.offset, plan.cycle)[:, None]
    phase_end = plan.ends
    phase_start = np.concatenate([np.zeros((len(phase_end), 1)), phase_end[:, :-1]], axis=1)
    green = (plan.codes == GREEN) & plan.has_signal[:, None]
    starts, ends = [], []
    for k in range(cycles):
        shift = k * plan.cycle[:, None] - c_now
        starts.append(np.where(green, phase_start + shift, np.nan))
        ends.append(np.where(green, phase_end + shift, np.nan))
    start, end = np.concatenate(starts, axis=1), np.concatenate(ends, axis=1)
    over = ~(end > 0)  # past, or not a green window (NaN)
    return np.where(over, np.nan, np.maximum(start, 0.0)), np.where(over, np.nan, end)


class GLOSAController:
    """Green-light speed advisory: within range of the stop line, the fastest speed (at most
    v_limit) that reaches the line in the next green window it can make, keeping the FV outside
    the shield's reach of the stop line until that green starts; where none exists (or it would
    be below v_min) IDM stops at the line. The advisory speed is tracked, and IDM behind the real
    LV caps it when tighter. Without a signal, past the line or out of range: IDM."""

    enforce_limits = True

    def __init__(self, params: GLOSAParams):
        self.params = params
        self.name = "glosa"

    def reset(self, sim: Simulator) -> None:
        self.plan = sim.plan
        self.c = sim.c
        p = self.params
        self.range = self.c.influence if p.range is None else np.full(sim.n, p.range)
        # IDM's desired speed capped at each case's v_limit (an array: the copy is not validated).
        self.idm = p.idm.model_copy(update={"v0": np.minimum(p.v0, self.c.v_limit)})

    def advisory(self, state: Snapshot) -> np.ndarray:
        """The advisory speed per case (m/s), NaN where the FV should stop (or is not advised)."""
        p, c = self.params, self.c
        d = state.d_tl
        with np.errstate(invalid="ignore"):
            advised = self.plan.has_signal & (d > 0) & (d <= self.range)
        start, end = green_windows(self.plan, state.t, p.cycles)
        A, tr = np.abs(c.a_min)[:, None], c.reaction_time[:, None]
        dd, v = d[:, None], state.fv_v[:, None]
        # The fastest constant speed whose d_safe (+ buffer) to the line is still free when the
        # window's green starts: v^2/(2A) + v (T_r + t_g) + buffer - d = 0.
        h = tr + start
        with np.errstate(invalid="ignore"):
            v_hi = A * (np.sqrt(h * h + 2.0 * np.maximum(dd - p.buffer, 0.0) / A) - h)
        v_hi = np.where(start > 0, v_hi, np.inf)  # green now: no virtual vehicle to keep clear of
        v_c = np.minimum(v_hi, c.v_limit[:, None])
        with np.errstate(invalid="ignore"):
            ok = (v_c >= p.v_min) & (arrival_time(dd, v, v_c, p.a_max, p.b) <= end - p.margin)
        ok &= advised[:, None]
        first = np.argmax(ok, axis=1)
        rows = np.arange(len(d))
        return np.where(ok[rows, first], v_c[rows, first], np.nan)

    def act(self, state: Snapshot) -> np.ndarray:
        p = self.params
        base = idm_acceleration(state.fv_v, state.eff_gap, state.eff_v, self.idm)
        v_adv = self.advisory(state)
        # In amber with no stop order the FV is committed to crossing: the advisory does not apply.
        committed = (state.phase == AMBER) & ~state.virtual
        use = np.isfinite(v_adv) & ~committed
        track = np.clip((np.nan_to_num(v_adv) - state.fv_v) / p.tau, -p.b, p.a_max)
        follow = idm_acceleration(state.fv_v, state.gap, state.lv_v, self.idm)
        return np.where(use, np.minimum(track, follow), base)


CONTROLLERS: dict[str, tuple[type[StrictModel], Callable[[StrictModel], Controller]]] = {
    "idm": (IDMParams, lambda p: FollowingController(idm_acceleration, p, "idm")),
    "constant": (ConstantParams, ConstantController),
    "human": (HumanParams, HumanController),
    "acc": (ACCParams, lambda p: FollowingController(acc_acceleration, p, "acc")),
    "gipps": (GippsParams, lambda p: FollowingController(gipps_acceleration, p, "gipps")),
    "glosa": (GLOSAParams, GLOSAController),
}


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """`idm:T=1.2,s0=3` -> ('idm', {'T': '1.2', 's0': '3'})."""
    name, _, rest = spec.partition(":")
    params: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise InputError(f"controller parameter '{item}' is not key=value", field=spec)
        params[key.strip()] = value.strip()
    return name.strip(), params


class Unshielded:
    """A controller driven without the safety shield (a bare baseline: `idm:shield=off`).

    The shield is the scenario's; this switches it off for the batch the controller drives, so the
    same cases run with and without it.
    """

    def __init__(self, inner: Controller):
        self.inner = inner
        self.name = inner.name
        self.enforce_limits = inner.enforce_limits

    def reset(self, sim: Simulator) -> None:
        sim.switch_off_shield()
        self.inner.reset(sim)

    def act(self, state: Snapshot) -> np.ndarray:
        return self.inner.act(state)

    def __getattr__(self, name: str):
        # anything else (a replay, a policy's config) is the wrapped controller's
        return getattr(self.inner, name)


SHIELD_OPTION = {"off": False, "false": False, "no": False, "on": True, "true": True, "yes": True}


def make_controller(spec: str) -> Controller:
    """Build a controller from its spec, with validated parameters.

    `shield=off` (any controller) drives it without the scenario's shield; `shield=on`, the
    default, keeps the scenario's setting.
    """
    name, raw = parse_spec(spec)
    shield = raw.pop("shield", "on")
    if shield.lower() not in SHIELD_OPTION:
        raise InputError(f"shield={shield}: expected off or on", field=f"--controller {name}: shield")
    if name not in CONTROLLERS:
        raise InputError(f"unknown controller '{name}'; expected one of {', '.join(CONTROLLERS)}",
                         field="--controller")
    model, factory = CONTROLLERS[name]
    try:
        params = model.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(f"{err['msg']} (expected: {', '.join(model.model_fields)})",
                         field=f"--controller {name}: {'.'.join(map(str, err['loc']))}") from None
    controller = factory(params)
    controller.name = spec
    return controller if SHIELD_OPTION[shield.lower()] else Unshielded(controller)


def bare_spec(spec: str) -> str:
    """The same controller without the shield: `idm` -> `idm:shield=off`, `idm:T=1.2` ->
    `idm:T=1.2,shield=off`."""
    return f"{spec}{',' if ':' in spec else ':'}shield=off"


def with_bare_baselines(specs: list[str]) -> list[str]:
    """Each baseline spec, and beside it the same controller without the shield, unless the spec
    says `shield=...` itself or the controller is exempt from the shield (the human replay):
    `idm` -> `idm`, `idm:shield=off`; `idm:T=1.2` -> `idm:T=1.2`, `idm:T=1.2,shield=off`."""
    out: list[str] = []
    for spec in specs:
        out.append(spec)
        name, params = parse_spec(spec)
        if "shield" not in params and make_controller(spec).enforce_limits:
            out.append(bare_spec(spec))
    return out
