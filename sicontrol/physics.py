"""Pure array functions: the one definition of each physical quantity used by the simulator, the
shield, the rewards and the metrics.  Units: m, s, m/s, m/s^2.
"""

from __future__ import annotations

import numpy as np


def integrate(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float,
              v_max: np.ndarray | float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point-mass step with no reversing: returns (x', v', a_eff).

    v' = clip(v + a dt, 0, v_max); a_eff = (v' - v)/dt is the acceleration actually realised (it
    differs from `a` only when a speed bound binds within the step); x' = x + v dt + a_eff dt^2 / 2.
    """
    v_new = np.maximum(v + a * dt, 0.0)
    if v_max is not None:
        v_new = np.minimum(v_new, v_max)
    a_eff = (v_new - v) / dt
    x_new = x + (v + v_new) * (0.5 * dt)
    return x_new, v_new, a_eff


def time_to_collision(gap: np.ndarray, v_follower: np.ndarray, v_leader: np.ndarray) -> np.ndarray:
    """TTC = gap / (v_FV - v_LV) when closing (v_FV > v_LV), +inf otherwise (s)."""
    closing = v_follower - v_leader
    is_closing = closing > 0
    # A subnormal closing speed (below ~1e-308 m/s) overflows the quotient to +inf, its limit.
    with np.errstate(over="ignore"):
        return np.where(is_closing, np.maximum(gap, 0.0) / np.where(is_closing, closing, 1.0),
                        np.inf)


def stopping_sight_distance(v: np.ndarray, reaction_time: np.ndarray | float,
                            a_comf: np.ndarray | float) -> np.ndarray:
    """SSD = v T_r + v^2 / (2 |a_comf|) (m)."""
    return v * reaction_time + v * v / (2.0 * np.abs(a_comf))


def safe_distance(v_follower: np.ndarray, v_leader: np.ndarray, reaction_time: np.ndarray | float,
                  a_min: np.ndarray | float, leader_decel: np.ndarray | float | None = None
                  ) -> np.ndarray:
    """Shield distance d_safe = v T_r + v^2 / (2 |a_min|) - v_L^2 / (2 b_L) (m).

    b_L (m/s^2, positive) is the leader's worst braking assumed, by default |a_min| (the paper:
    d_safe = v T_r + (v^2 - v_L^2) / (2 |a_min|)). The paper prints a_min in the denominator; with
    a_min < 0 that would make the braking term negative, so |a_min| is meant.
    """
    b_f = np.abs(a_min)
    b_l = b_f if leader_decel is None else leader_decel
    return v_follower * reaction_time + v_follower**2 / (2.0 * b_f) - v_leader**2 / (2.0 * b_l)


def shield_limit(gap: np.ndarray, v: np.ndarray, v_leader: np.ndarray, dt: float,
                 reaction_time: np.ndarray | float, a_min: np.ndarray | float,
                 leader_decel: np.ndarray | float | None = None) -> np.ndarray:
    """The largest acceleration a (m/s^2) after which the safety condition holds one step ahead.

    The condition is S' >= d_safe(v', v_L') (`safe_distance`), with the follower stepped by
    `integrate` under a and the leader braking at its worst b_L over the step (b_L = leader_decel,
    default |a_min|). With v' = v + a dt >= 0 and B = T_r + dt/2 it reads
    v'^2 / (2 |a_min|) + B v' <= C, C = S + m_L + v_L'^2 / (2 b_L) - v dt / 2 (m_L the leader's
    displacement), whose largest root is v'_max = 2 C / (B + sqrt(B^2 + 2 C / |a_min|)); the limit
    is (v'_max - v) / dt. Where C < 0 not even stopping within the step satisfies it: -inf.
    Every a below the limit satisfies the condition too (v' grows with a), so the safe set is
    (-inf, limit]. docs/model.md derives it and shows why the filter built on it cannot chatter.
    """
    b_f = np.abs(a_min)
    b_l = b_f if leader_decel is None else leader_decel
    leader_move, v_leader_next, _ = integrate(0.0, v_leader, -b_l, dt)
    c = gap + leader_move + v_leader_next**2 / (2.0 * b_l) - v * (0.5 * dt)
    b = reaction_time + 0.5 * dt
    feasible = c >= 0.0
    c_ok = np.where(feasible, c, 0.0)
    # The stable form of the quadratic's root: no cancellation when C is small.
    v_next_max = 2.0 * c_ok / (b + np.sqrt(b * b + 2.0 * c_ok / b_f))
    return np.where(feasible, (v_next_max - v) / dt, -np.inf)


def reach_distance(v: np.ndarray, horizon: np.ndarray, a_max: np.ndarray | float,
                   v_limit: np.ndarray | float) -> np.ndarray:
    """Distance covered in `horizon` s accelerating at a_max up to v_limit from speed v (m).

    A vehicle already above v_limit, or with a_max = 0, holds its speed.
    """
    horizon = np.maximum(horizon, 0.0)
    t_up = np.where(a_max > 0, np.maximum((v_limit - v) / np.maximum(a_max, 1e-12), 0.0), 0.0)
    t_acc = np.minimum(horizon, t_up)
    v_top = v + a_max * t_acc
    return (v + v_top) * 0.5 * t_acc + v_top * (horizon - t_acc)


def braking_distance(v: np.ndarray, decel: np.ndarray | float) -> np.ndarray:
    """Distance to stand still from v at constant deceleration |decel| (m)."""
    return v * v / (2.0 * np.abs(decel))


def crossing_fraction(x_old: np.ndarray, x_new: np.ndarray) -> np.ndarray:
    """Where within a step from x_old < 0 to x_new >= 0 the front bumper reaches the stop line x = 0,
    as a fraction of the step (linear interpolation): the one definition of the crossing time."""
    return -x_old / (x_new - x_old)


def shield_accel(a_cmd: np.ndarray, limit: np.ndarray, a_min: np.ndarray | float,
                 paper_rule: np.ndarray | bool = False) -> np.ndarray:
    """What the shield applies for proposals `a_cmd` in [a_min, a_max], given `shield_limit` (m/s^2).

    The filter (minimal intervention): min(a_cmd, limit), and a_min where that is below a_min (no
    safe acceleration exists). The paper's rule: a_cmd where it is safe (a_cmd <= limit), else a_min.
    """
    filtered = np.maximum(np.minimum(a_cmd, limit), a_min)
    return np.where(paper_rule, np.where(a_cmd <= limit, a_cmd, a_min), filtered)
