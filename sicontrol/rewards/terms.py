"""The paper's reward terms (section 3.2), one pure function each over a batch `Transition`.

Each term sees the state after the step (`tr.state`) and the action of the step. docs/model.md states
each equation exactly as computed here.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat

from sicontrol.energy import DEFAULT_VEHICLES, car_wheel_power, ev_battery_power, fuel_rate
from sicontrol.inputs import MAX_GAIN, Accel, Distance, PositiveDistance, PositiveSpeed, \
    PositiveTime, Time
from sicontrol.physics import safe_distance, stopping_sight_distance
from sicontrol.rewards.registry import TermParams, register_term
from sicontrol.signal import AMBER, RED
from sicontrol.simulator import Transition

MAX_EXPONENT = 4.0  # the largest exponent the jerk and speed terms accept
# A log-normal sigma of 10 already makes f ~ 1 over six orders of magnitude of the gap.
MAX_SIGMA = 10.0

LeaderChoice = Literal["real", "effective"]
AccelChoice = Literal["applied", "proposed"]


def _leader(tr: Transition, which: LeaderChoice) -> tuple[np.ndarray, np.ndarray]:
    s = tr.state
    return (s.gap, s.lv_v) if which == "real" else (s.eff_gap, s.eff_v)


def _accel(tr: Transition, which: AccelChoice) -> np.ndarray:
    """a_t: the applied (after the shield, as realised) or the proposed acceleration."""
    return tr.state.fv_a if which == "applied" else tr.a_cmd


def _jerk(tr: Transition, which: AccelChoice) -> np.ndarray:
    """(a_t - a_{t-1}) / dt of the applied or the proposed acceleration."""
    return tr.jerk if which == "applied" else (tr.a_cmd - tr.a_cmd_prev) / tr.dt


def masked(mask: np.ndarray, fn, *arrays: np.ndarray) -> np.ndarray | float:
    """fn(*arrays) where `mask`, 0 elsewhere; 0.0 (a scalar) where `mask` is nowhere true.

    Most terms are zero for most cases at any step (no LV near, no amber, no speeding). A sparse
    mask evaluates fn on the masked elements only; a dense one evaluates it everywhere and keeps
    the masked part, so fn must tolerate any input outside the mask (its warnings are silenced).
    """
    n = mask.size
    count = np.count_nonzero(mask)
    if count == 0:
        return 0.0
    if count == n:
        return fn(*arrays)
    if 2 * count > n:  # gathering most elements costs more than computing them all
        with np.errstate(all="ignore"):
            return np.where(mask, fn(*arrays), 0.0)
    idx = np.flatnonzero(mask)
    out = np.zeros(n)
    out[idx] = fn(*(a[idx] for a in arrays))
    return out


def flag(mask: np.ndarray) -> np.ndarray | float:
    """-1 where `mask`, else 0 (the scalar 0.0 where it is nowhere true)."""
    return np.where(mask, -1.0, 0.0) if mask.any() else 0.0


def headway_efficiency(gap: np.ndarray, v: np.ndarray, s0: float, T: float, sigma: float
                       ) -> np.ndarray:
    """Normalised log-normal pdf of the gap, peaked at S* = s0 + v T: f = pdf(S)/pdf(S*) in [0, 1].

    With mu = ln S* + sigma^2 (mode at S*), pdf(S)/pdf(S*) = (S*/S) exp(-((ln S - mu)^2 - sigma^4)
    / (2 sigma^2)), which simplifies exactly to exp(-(ln(S/S*))^2 / (2 sigma^2)). For S <= 0 the
    ratio is taken as 0, whose log is -inf, so f = 0 exactly (as for a ratio that underflows).
    """
    ratio = gap / (s0 + v * T)
    np.maximum(ratio, 0.0, out=ratio)
    with np.errstate(divide="ignore"):
        u = np.log(ratio, out=ratio)
    return np.exp(np.square(u, out=u) * (-0.5 / sigma**2))


class TTCParams(TermParams):
    threshold: PositiveTime = Field(description="TTC threshold (s); paper 4")
    leader: LeaderChoice = Field(description="which leader's gap: real LV or effective leader")


@register_term("ttc", TTCParams, bounds=(-1.0, 0.0))
def ttc(tr: Transition, p: TTCParams) -> np.ndarray | float:
    """f = (TTC/TTC_thr)^2 - 1 for 0 <= TTC < TTC_thr, else 0; TTC = S/(v_FV - v_L) when closing."""
    gap, v_lead = _leader(tr, p.leader)
    # TTC < thr  <=>  gap < thr (v_FV - v_L) while closing; TTC/thr = max(gap, 0) / (thr closing).
    reach = (tr.state.fv_v - v_lead) * p.threshold
    inside = (reach > 0) & (gap < reach)

    def f(gap, reach):
        ratio = np.maximum(gap, 0.0) / reach
        return ratio * ratio - 1.0
    return masked(inside, f, gap, reach)


class EfficiencyParams(TermParams):
    s0: PositiveDistance = Field(description="standstill gap (m); paper 2")
    T: Time = Field(description="safe time headway (s); paper 1.5")
    sigma: PositiveFloat = Field(le=MAX_SIGMA, description="log-normal sigma; paper 1")
    range: PositiveDistance = Field(description="no LV within this gap (m): f = 0")
    leader: LeaderChoice = Field(description="which leader's gap: real LV or effective leader")


@register_term("efficiency", EfficiencyParams, bounds=(0.0, 1.0))
def efficiency(tr: Transition, p: EfficiencyParams) -> np.ndarray | float:
    """Distance-headway efficiency: pdf(S)/pdf(S*) of a log-normal with mode S* = s0 + v T."""
    gap, _ = _leader(tr, p.leader)
    return masked(gap <= p.range,
                  lambda gap, v: headway_efficiency(gap, v, p.s0, p.T, p.sigma), gap, tr.state.fv_v)


class SignalParams(TermParams):
    s0: PositiveDistance = Field(description="standstill gap to the virtual vehicle (m)")
    T: Time = Field(description="safe time headway (s)")
    sigma: PositiveFloat = Field(le=MAX_SIGMA, description="log-normal sigma")
    reaction_time: Time = Field(description="T_r in SSD (s); paper 1.5")
    a_comf: Accel = Field(lt=0, description="comfortable deceleration in SSD (m/s^2); paper -2")
    influence_distance: PositiveDistance = Field(description="the signal acts within d_tl <= this (m)")
    accel: AccelChoice = Field(description="which acceleration 'decelerating' refers to")


@register_term("signal", SignalParams, bounds=(-1.0, 1.0))
def signal(tr: Transition, p: SignalParams) -> np.ndarray | float:
    """Amber, X <= 0, a < 0, LV past the line: (d_tl/SSD)^2 - 1; amber X > 0 or red: f_Eff(d_tl); else 0."""
    s = tr.state
    # Only amber or red (the two highest signal codes) upstream of the line within the influence
    # distance needs arithmetic; d_tl is NaN without a signal, so those compare False.
    zone = np.flatnonzero((s.phase >= AMBER) & (s.d_tl > 0) & (s.d_tl <= p.influence_distance))
    if zone.size == 0:
        return 0.0
    d_tl, v = s.d_tl[zone], s.fv_v[zone]
    f = headway_efficiency(d_tl, v, p.s0, p.T, p.sigma)  # red, and amber with X > 0
    amber = s.phase[zone] == AMBER
    if amber.any():
        ssd = stopping_sight_distance(v, p.reaction_time, p.a_comf)
        late = amber & (d_tl <= ssd)  # amber with X <= 0
        if late.any():
            go = late & (_accel(tr, p.accel)[zone] < 0) & s.lv_beyond[zone]
            # Where `go` applies, 0 < d_tl <= SSD, so the ratio is in (0, 1].
            ratio = d_tl / np.where(go, ssd, 1.0)
            f = np.where(late, np.where(go, ratio * ratio - 1.0, 0.0), f)
    out = np.zeros(s.d_tl.size)
    out[zone] = f
    return out


class ComfortParams(TermParams):
    a_min: Accel = Field(lt=0, description="maximum deceleration (m/s^2); paper -4")
    a_max: Accel = Field(gt=0, description="maximum acceleration (m/s^2); paper 2")
    accel: AccelChoice = Field(description="penalise the applied or the proposed acceleration")


class JerkParams(ComfortParams):
    # Bounded: x = |j|/j_max <= 1, so a large p would make every jerk nearly free.
    exponent: PositiveFloat = Field(le=MAX_EXPONENT, description="p in -(|j|/j_max)^p; paper 1/4")


@register_term("acceleration", ComfortParams, bounds=(-1.0, 0.0))
def acceleration(tr: Transition, p: ComfortParams) -> np.ndarray:
    """f = -sqrt(a/a_min) for a <= 0, -sqrt(a/a_max) for a > 0 (asymmetric), a clipped to the limits."""
    a = _accel(tr, p.accel)
    # Of a/a_max and a/a_min the one that applies is the non-negative one, so the larger.
    q = np.maximum(a * (1.0 / p.a_max), a * (1.0 / p.a_min))
    return -np.sqrt(np.minimum(q, 1.0, out=q), out=q)


@register_term("jerk", JerkParams, bounds=(-1.0, 0.0))
def jerk(tr: Transition, p: JerkParams) -> np.ndarray | float:
    """f = -min(|j| / ((a_max - a_min)/dt), 1)^p, j = (a_t - a_{t-1})/dt; the paper's p is 1/4."""
    scale = tr.dt / (p.a_max - p.a_min)  # 1 / j_max

    def f(j):
        x = np.abs(j)
        x *= scale
        np.minimum(x, 1.0, out=x)
        if p.exponent == 0.25:  # two square roots are much cheaper than a power
            return -np.sqrt(np.sqrt(x, out=x), out=x)
        return -(x ** p.exponent)
    # Under action repeat the acceleration is held for several steps: j = 0 in most of them.
    j = _jerk(tr, p.accel)
    return masked(j != 0, f, j)


class SpeedParams(TermParams):
    v_limit: PositiveSpeed = Field(description="speed limit (m/s); paper 15")
    # Bounded: a large p gives absurd penalties far over the limit and none just over it.
    exponent: PositiveFloat = Field(2.0, le=MAX_EXPONENT,
                                    description="p in -((v - v_limit)/v_limit)^p; paper 2")


@register_term("speed", SpeedParams, bounds=(-np.inf, 0.0))
def speed(tr: Transition, p: SpeedParams) -> np.ndarray | float:
    """f = -((v - v_limit)/v_limit)^p when v > v_limit, else 0; the paper's p is 2."""
    v = tr.state.fv_v
    # p = 2 is flat near the limit (0.01 at 10 % over); p = 1 charges the first m/s as much as later ones
    return masked(v > p.v_limit, lambda v: -(((v - p.v_limit) / p.v_limit) ** p.exponent), v)


class NoParams(TermParams):
    pass


@register_term("collision", NoParams, bounds=(-1.0, 0.0))
def collision(tr: Transition, p: NoParams) -> np.ndarray | float:
    """f = -1 at a collision (gap to the real LV <= 0), else 0; weight 50 gives the paper's -50."""
    return flag(tr.state.gap <= 0.0)


# -- Terms beyond the paper, for learning (rewards_learning.yaml; see docs/model.md) ---------------
class DesiredSpeedParams(TermParams):
    v_des: PositiveSpeed = Field(description="desired speed (m/s); paper's table 15")
    free_gap: PositiveDistance = Field(description="the road counts as free beyond this effective gap (m)")


@register_term("desired_speed", DesiredSpeedParams, bounds=(-1.0, 0.0))
def desired_speed(tr: Transition, p: DesiredSpeedParams) -> np.ndarray | float:
    """On a free road (effective gap > free_gap): f = -min(|v - v_des| / v_des, 1); else 0."""
    s = tr.state
    return masked(s.eff_gap > p.free_gap,
                  lambda v: -np.minimum(np.abs(v - p.v_des) / p.v_des, 1.0), s.fv_v)


@register_term("red_violation", NoParams, bounds=(-1.0, 0.0))
def red_violation(tr: Transition, p: NoParams) -> np.ndarray | float:
    """f = -1 in the step the FV crosses the stop line on red (a collision with the virtual vehicle)."""
    return flag(tr.red_violation)


class StopShortParams(TermParams):
    s0: Distance = Field(description="where the FV should stand: this far before the line (m)")
    scale: PositiveDistance = Field(description="standing this much farther back than s0 costs |f| = 1 (m)")
    v_stand: PositiveSpeed = Field(description="below this speed the FV counts as standing (m/s)")
    influence_distance: PositiveDistance = Field(description="the signal acts within d_tl <= this (m)")
    tail: NonNegativeFloat = Field(0.0, le=MAX_GAIN, description=(
        "beyond s0 + scale the cost keeps rising by this much per further `scale` metres (0: it "
        "stays at 1)"))


def _stop_short_cost(x, tail: float):
    """|f| of a stand x = (d_tl - s0)/scale back (x >= 0; an array or a float)."""
    return np.minimum(x, 1.0) + tail * np.maximum(x - 1.0, 0.0)


def _stop_short_range(p: StopShortParams) -> tuple[float, float]:
    x = max(p.influence_distance - p.s0, 0.0) / p.scale  # the farthest stand that costs
    return (0.0 - float(_stop_short_cost(x, p.tail)), 0.0)  # 0.0 - x: never -0


@register_term("stop_short", StopShortParams, bounds=_stop_short_range)
def stop_short(tr: Transition, p: StopShortParams) -> np.ndarray | float:
    """At red, standing (v < v_stand) upstream within the influence distance with no vehicle
    between the FV and the line (gap >= d_tl): f = -(min(x, 1) + tail max(x - 1, 0)) with
    x = (d_tl - s0) / scale; else 0. In [-1, 0] with tail 0."""
    s = tr.state
    # The signal term's log-normal has a flat tail: standing 60 m short earns ~0.003 less than 50 m
    # short, so nothing pulls a policy that stopped far back up to the line. This term is linear.
    # d_tl is NaN without a signal, so those compare False.
    standing = ((s.phase == RED) & (s.fv_v < p.v_stand) & (s.d_tl > p.s0)
                & (s.d_tl <= p.influence_distance) & (s.gap >= s.d_tl))
    return masked(standing, lambda d: -_stop_short_cost((d - p.s0) / p.scale, p.tail), s.d_tl)


@register_term("shield", NoParams, bounds=(-1.0, 0.0))
def shield(tr: Transition, p: NoParams) -> np.ndarray | float:
    """f = -1 in a shield step (the shield lowered the proposal by > 0.1 m/s^2): the policy should
    be safe itself."""
    return flag(tr.shield)


class ShieldMarginParams(TermParams):
    factor: float = Field(gt=1, le=MAX_GAIN, description="keep the effective gap above factor x d_safe")
    reaction_time: Time = Field(description="T_r of d_safe (s)")
    a_min: Accel = Field(lt=0, description="a_min of d_safe (m/s^2)")


@register_term("shield_margin", ShieldMarginParams, bounds=(-1.0, 0.0))
def shield_margin(tr: Transition, p: ShieldMarginParams) -> np.ndarray | float:
    """f = -clip(1 - S_eff / (factor d_safe), 0, 1): approaching the shield's zone costs gradually."""
    s = tr.state
    d_safe = safe_distance(s.fv_v, s.eff_v, p.reaction_time, p.a_min) * p.factor
    inside = (d_safe > 0) & (s.eff_gap < d_safe)
    return masked(inside, lambda gap, d: -np.minimum(1.0 - np.maximum(gap, 0.0) / d, 1.0),
                  s.eff_gap, d_safe)


# -- Eco-driving (issue 13; rewards_eco.yaml, docs/model.md "Energy") -----------------------------
class EnergyParams(TermParams):
    vehicle: Literal["petrol", "electric"] = Field(
        description="petrol: the VT-CPFM-1 fuel rate; electric: the VT-CPEM battery power")
    reference: PositiveFloat = Field(
        le=MAX_GAIN, description="the excess rate at which |f| reaches 1: mL/s (petrol) or kW (electric)")
    credit: NonNegativeFloat = Field(
        le=MAX_GAIN, description="energy credited per metre driven: mL/m (petrol) or kJ/m (electric)")


@register_term("energy", EnergyParams, bounds=(-1.0, 1.0))
def energy(tr: Transition, p: EnergyParams) -> np.ndarray:
    """f = -clip((rate - credit v_mean) / reference, -1, 1): the energy used beyond `credit` per
    metre; rate = the VT-CPFM-1 fuel rate (petrol) or the VT-CPEM battery power (electric)."""
    s = tr.state
    # The step's mean speed, as the trajectory measures use: v_{t-dt} = v_t - a_t dt.
    v_mean = np.maximum(s.fv_v - 0.5 * s.fv_a * tr.dt, 0.0)
    if p.vehicle == "petrol":
        rate = fuel_rate(car_wheel_power(v_mean, s.fv_a, DEFAULT_VEHICLES), DEFAULT_VEHICLES)
    else:
        rate = ev_battery_power(v_mean, s.fv_a, DEFAULT_VEHICLES)
    return -np.clip((rate - p.credit * v_mean) / p.reference, -1.0, 1.0)
