"""Leader traces, built whole before an episode (the LV does not react to the FV).

Every builder returns arrays over (case, step) on the physics grid t_k = k dt, k = 0..T:
x (m, front bumper), v (m/s), a (m/s^2, the acceleration over (t_{k-1}, t_k]; a[:, 0] = 0), and each
case's horizon in steps (a recording may end before the scenario's duration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sicontrol.data.dataset import RecordedPair, RecordedTrace
from sicontrol.inputs import InputError
from sicontrol.physics import integrate
from sicontrol.scenario import Case, OULeader, ProfileLeader, RecordedLeader


@dataclass
class LeaderTraces:
    x: np.ndarray  # (N, T+1)
    v: np.ndarray
    a: np.ndarray
    horizon: np.ndarray  # (N,) number of steps available (<= T)
    length: np.ndarray  # (N,) vehicle length subtracted from the gap (m)

    def rows(self, idx) -> LeaderTraces:
        """The traces of cases `idx` (an index array or slice)."""
        return LeaderTraces(self.x[idx], self.v[idx], self.a[idx], self.horizon[idx],
                            self.length[idx])

    @staticmethod
    def stack(parts: list[LeaderTraces]) -> LeaderTraces:
        return LeaderTraces(*(np.concatenate([getattr(p, f) for p in parts])
                              for f in ("x", "v", "a", "horizon", "length")))


def _integrate_traces(x0: np.ndarray, v0: np.ndarray, accel_at, n_steps: int, dt: float,
                      v_max: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll `accel_at(k, v)` forward with the shared point-mass kinematics."""
    n = len(x0)
    xs, vs, accs = np.empty((n, n_steps + 1)), np.empty((n, n_steps + 1)), np.zeros((n, n_steps + 1))
    xs[:, 0], vs[:, 0] = x0, v0
    x, v = x0.astype(float), v0.astype(float)
    for k in range(n_steps):
        x, v_new, a_eff = integrate(x, v, accel_at(k, v), dt, v_max)
        xs[:, k + 1], vs[:, k + 1], accs[:, k + 1] = x, v_new, a_eff
        v = v_new
    return xs, vs, accs


def profile_traces(leaders: list[ProfileLeader], n_steps: int, dt: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piecewise-constant accelerations; an `until_stop` window ends when the LV stands still."""
    n = len(leaders)
    s = max((len(ld.segments) for ld in leaders), default=0) or 1
    start, end = np.full((n, s), np.inf), np.full((n, s), np.inf)
    accel, until = np.zeros((n, s)), np.zeros((n, s), dtype=bool)
    for i, ld in enumerate(leaders):
        for j, seg in enumerate(ld.segments):
            start[i, j], accel[i, j], until[i, j] = seg.from_, seg.accel, seg.until_stop
            end[i, j] = np.inf if seg.until_stop else seg.to
    finished = np.zeros((n, s), dtype=bool)
    v_max = np.array([ld.v_max if ld.v_max is not None else np.inf for ld in leaders])
    eps = 1e-9 * dt  # window edges are exact multiples of dt; guard against float round-off

    def accel_at(k: int, v: np.ndarray) -> np.ndarray:
        t = k * dt
        active = (t + eps >= start) & (t + eps < end) & ~finished
        # An until_stop window that has brought the LV to rest is over for good.
        finished[:] |= until & active & (v[:, None] <= 0.0) & (t + eps > start)
        active &= ~finished
        return (accel * active).sum(axis=1)

    x0 = np.array([ld.initial_position for ld in leaders])
    v0 = np.array([ld.initial_speed for ld in leaders])
    return _integrate_traces(x0, v0, accel_at, n_steps, dt, v_max)


def ou_speed_step(v: np.ndarray, mu: np.ndarray, theta: np.ndarray, sigma: np.ndarray,
                  step: float, noise: np.ndarray) -> np.ndarray:
    """Euler-Maruyama step of dv = theta (mu - v) dt + sigma dW, with dW = sqrt(step) * noise."""
    return v + theta * (mu - v) * step + sigma * np.sqrt(step) * noise


def ou_speeds(v0: np.ndarray, mu: np.ndarray, theta: np.ndarray, sigma: np.ndarray,
              noise: np.ndarray, dt: float, accel_bounds: tuple[np.ndarray, np.ndarray],
              speed_bounds: tuple[np.ndarray, np.ndarray], target: np.ndarray | None = None
              ) -> np.ndarray:
    """(N, T+1) OU speeds from (N, T) standard normal `noise`, clipped inside the process.

    Each step's speed change is clipped to accel_bounds * dt and the speed to speed_bounds (use
    -inf/inf for no clip). Where `target` (N, T+1) is finite, the step tracks it instead of the
    OU increment (the coarse-step variant).
    """
    n, t = noise.shape
    out = np.empty((n, t + 1))
    out[:, 0] = v = np.clip(v0, *speed_bounds)
    lo, hi = accel_bounds[0] * dt, accel_bounds[1] * dt
    smooth = None if target is None else np.isfinite(target[:, 1])
    for k in range(t):
        dv = ou_speed_step(v, mu, theta, sigma, dt, noise[:, k]) - v
        if smooth is not None:
            dv = np.where(smooth, target[:, k + 1] - v, dv)
        v = np.minimum(np.maximum(v + np.minimum(np.maximum(dv, lo), hi), speed_bounds[0]),
                       speed_bounds[1])
        out[:, k + 1] = v
    return out


def ou_traces(leaders: list[OULeader], seeds: list[int], n_steps: int, dt: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OU speed leaders; accelerations and speeds clipped to their bounds inside the process.

    With `noise_interval`, the OU runs on that coarser step and the LV tracks its linear
    interpolation within the clips (a smoother variant; see docs/model.md). The LV never
    reverses: without speed_bounds the speed is still floored at 0.
    """
    n = len(leaders)
    mu = np.array([ld.mu for ld in leaders])
    theta = np.array([ld.theta for ld in leaders])
    sigma = np.array([ld.sigma for ld in leaders])
    a_lo = np.array([ld.accel_bounds[0] if ld.accel_bounds else -np.inf for ld in leaders])
    a_hi = np.array([ld.accel_bounds[1] if ld.accel_bounds else np.inf for ld in leaders])
    v_lo = np.array([max(ld.speed_bounds[0], 0.0) if ld.speed_bounds else 0.0 for ld in leaders])
    v_hi = np.array([ld.speed_bounds[1] if ld.speed_bounds else np.inf for ld in leaders])
    v0 = np.array([ld.initial_speed if ld.initial_speed is not None else ld.mu for ld in leaders])
    rngs = [np.random.default_rng(s) for s in seeds]
    noise = np.stack([r.standard_normal(n_steps) for r in rngs]) if n else np.zeros((0, n_steps))
    target = None
    coarse = np.array([ld.noise_interval or 0.0 for ld in leaders])
    if (coarse > 0).any():
        target = np.full((n, n_steps + 1), np.nan)
        for i in np.flatnonzero(coarse > 0):
            m = int(np.ceil(n_steps * dt / coarse[i])) + 1
            # Its own stream, so that a trace does not depend on how long the batch's storage is.
            coarse_rng = np.random.default_rng([seeds[i], 1])
            vc = ou_speeds(v0[i : i + 1], mu[i], theta[i], sigma[i],
                           coarse_rng.standard_normal((1, m)), coarse[i],
                           (np.array(-np.inf), np.array(np.inf)), (v_lo[i], v_hi[i]))[0]
            target[i] = np.interp(np.arange(n_steps + 1) * dt, np.arange(m + 1) * coarse[i], vc)
    v = ou_speeds(v0, mu, theta, sigma, noise, dt, (a_lo, a_hi), (v_lo, v_hi), target)
    x0 = np.array([ld.initial_position for ld in leaders])
    # Same kinematics as physics.integrate: x' = x + (v + v') dt / 2.
    x = x0[:, None] + np.concatenate([np.zeros((n, 1)),
                                      np.cumsum((v[:, 1:] + v[:, :-1]) * (0.5 * dt), axis=1)], axis=1)
    a = np.concatenate([np.zeros((n, 1)), np.diff(v, axis=1) / dt], axis=1)
    return x, v, a


def resample(trace: RecordedTrace | RecordedPair, n_steps: int, dt: float,
             start_time: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Linear resampling of a recorded leader onto t_k = start + k dt; pads past its end."""
    if isinstance(trace, RecordedPair):
        t, xs, vs, accs = trace.t, trace.lv_x, trace.lv_v, trace.lv_a
    else:
        t, xs, vs, accs = trace.t, trace.x, trace.v, trace.a
    t0 = t[0] if start_time is None else start_time
    horizon = int(np.floor((t[-1] - t0) / dt + 1e-9))
    if horizon < 1 or t0 < t[0] - 1e-9:
        raise InputError(f"start_time {t0} leaves no samples (recording covers {t[0]}..{t[-1]} s)")
    horizon = min(horizon, n_steps)
    grid = t0 + np.arange(n_steps + 1) * dt
    x = np.interp(grid, t, xs)
    v = np.maximum(np.interp(grid, t, vs), 0.0)
    if accs is not None:
        a = np.interp(grid, t, accs)
    else:
        a = np.concatenate([[0.0], np.diff(v) / dt])
    if isinstance(trace, RecordedPair):
        # A pair's leader is one vehicle on a one-way approach, yet its smoothed track drifts back
        # by up to 0.36 m while it stands (65 of the shipped set's 160 pairs), with a speed of up
        # to 0.28 m/s forward: a FV the shield lets creep up was then touched from ahead. Its
        # backward steps are dropped, standing (v = a = 0 at both ends of each): every forward step
        # is kept, so it departs when its recording does, and runs ahead of the recording by the
        # drift dropped so far (up to 1.48 m on the shipped set; docs/model.md). A user's trace
        # is replayed as recorded: there a jump back is a cut-in.
        step = np.diff(x)
        back = step < 0
        x = x[0] + np.concatenate([[0.0], np.cumsum(np.where(back, 0.0, step))])
        stand = np.concatenate([back, [False]]) | np.concatenate([[False], back])
        v[stand], a[stand] = 0.0, 0.0
    a[0] = 0.0
    return x, v, a, horizon


def build_leader_traces(cases: list[Case], n_steps: int, dt: float) -> LeaderTraces:
    """Traces for every case, batching each leader kind across cases."""
    n = len(cases)
    x, v, a = np.empty((n, n_steps + 1)), np.empty((n, n_steps + 1)), np.zeros((n, n_steps + 1))
    horizon = np.full(n, n_steps)
    length = np.array([c.scenario.leader.length for c in cases], dtype=float)
    by_kind: dict[type, list[int]] = {}
    for i, c in enumerate(cases):
        by_kind.setdefault(type(c.scenario.leader), []).append(i)
    for kind, idx in by_kind.items():
        leaders = [cases[i].scenario.leader for i in idx]
        if kind is ProfileLeader:
            x[idx], v[idx], a[idx] = profile_traces(leaders, n_steps, dt)
        elif kind is OULeader:
            x[idx], v[idx], a[idx] = ou_traces(leaders, [cases[i].seed for i in idx], n_steps, dt)
        elif kind is RecordedLeader:
            # The recordings were read and checked with the scenario (scenario.load_cases).
            for i, ld in zip(idx, leaders):
                c = cases[i]
                if c.pair is not None:
                    x[i], v[i], a[i], horizon[i] = resample(c.pair, n_steps, dt)
                elif c.trace is not None:
                    x[i], v[i], a[i], horizon[i] = resample(c.trace, n_steps, dt, ld.start_time)
                else:
                    raise InputError("a recorded leader's case carries no recording; build the "
                                     "cases with scenario.load_cases", field="leader")
        else:  # pragma: no cover - the discriminated union admits no other kind
            raise TypeError(kind)
    return LeaderTraces(x, v, a, horizon, length)
