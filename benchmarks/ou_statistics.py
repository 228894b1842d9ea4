"""Statistics of the paper's OU leader as clipped at dt = 0.04 s, and of the smoother variant.

Run: .venv/bin/python benchmarks/ou_statistics.py
200 leaders x 300 s each, first 60 s dropped; the figures go into docs/model.md.
"""

from __future__ import annotations

import numpy as np

from sicontrol.leaders import ou_speeds, ou_traces
from sicontrol.scenario import OULeader


def describe(label: str, v: np.ndarray, a: np.ndarray, dt: float) -> None:
    v, a = v[:, int(60 / dt):], a[:, int(60 / dt):]
    at_clip = np.mean(np.isclose(np.abs(a), 2.0))
    jerk = np.abs(np.diff(a, axis=1)).mean() / dt
    print(f"{label:<44} mean v {v.mean():5.2f} m/s, sd v {v.std():5.2f} m/s, |a| mean {np.abs(a).mean():4.2f}"
          f" m/s^2, at +-2 clip {at_clip:6.1%}, at v=0 {np.mean(v <= 0):5.1%}, at v=15 "
          f"{np.mean(v >= 15 - 1e-9):5.1%}, mean |jerk| {jerk:7.1f} m/s^3")


def main() -> None:
    n, dt, steps = 200, 0.04, int(300 / 0.04)
    ld = OULeader(kind="ou")
    print(f"paper parameters: mu {ld.mu}, theta {ld.theta:.4f} 1/s, sigma {ld.sigma:.3f}; "
          f"per-step noise as an acceleration sigma/sqrt(dt) = {ld.sigma / np.sqrt(dt):.1f} m/s^2; "
          f"stationary sd sigma/sqrt(2 theta) = {ld.sigma / np.sqrt(2 * ld.theta):.2f} m/s")
    noise = np.random.default_rng(0).standard_normal((n, steps))
    inf = (np.array(-np.inf), np.array(np.inf))
    v = ou_speeds(np.full(n, ld.mu), ld.mu, ld.theta, ld.sigma, noise, dt, inf, inf)
    describe("unclipped OU (Euler-Maruyama)", v, np.diff(v, axis=1, prepend=v[:, :1]) / dt, dt)
    _, v, a = ou_traces([ld] * n, list(range(n)), steps, dt)
    describe("clipped as the paper (default)", v, a, dt)
    for interval in (1.0, 2.0, 4.0):
        smooth = OULeader(kind="ou", noise_interval=interval)
        _, v, a = ou_traces([smooth] * n, list(range(n)), steps, dt)
        describe(f"smooth variant, noise_interval {interval:g} s", v, a, dt)


if __name__ == "__main__":
    main()
