"""Every per-case and pooled measure, in one place: pure functions of a trajectories DataFrame (and
the cases' signal plans) or of the per-case summary it gives."""

from __future__ import annotations

import numpy as np
import pandas as pd

from sicontrol.physics import crossing_fraction
from sicontrol.energy import ENERGY_COLUMNS, add_energy_columns
from sicontrol.scenario import Case
from sicontrol.signal import PHASE_LABELS, PlanArrays
from sicontrol.simulator import NonFiniteError


STOP_SPEED = 0.1  # m/s: below this upstream of the stop line, the FV has stopped for the signal
TTC_THRESHOLD = 4.0  # s: the surrogate-safety threshold (Minderhoud and Bovy 2001)


def crossing_times(traj: pd.DataFrame) -> pd.Series:
    """Per case, the time (s) at which the FV first reached the stop line; NaN if never.

    The simulator computes the interpolated crossing once, in the step (`t_cross`); this reads it.
    Trajectories written before that column existed are read with the same interpolation
    (`physics.crossing_fraction`) from the positions.
    """
    case = traj["case"].to_numpy()
    out = pd.Series(np.nan, index=pd.Index(np.unique(case), name="case"))
    if "t_cross" in traj:
        hit = traj["t_cross"].to_numpy()
        idx = np.flatnonzero(np.isfinite(hit))
        tc = hit[idx]
    else:
        x = traj["fv_x"].to_numpy()
        t = traj["t"].to_numpy()
        same = np.r_[False, case[1:] == case[:-1]]
        prev_x = np.r_[np.nan, x[:-1]]
        idx = np.flatnonzero(same & (prev_x < 0) & (x >= 0))
        tc = t[idx - 1] + crossing_fraction(prev_x[idx], x[idx]) * (t[idx] - t[idx - 1])
    if len(idx):
        first = pd.Series(tc, index=case[idx]).groupby(level=0).first()
        out.loc[first.index] = first.to_numpy()
    return out


def shield_share(shield_steps, steps) -> float:
    """The share of simulated steps (pooled over cases) in which the shield acted, in [0, 1]."""
    total = float(np.sum(steps))
    return float(np.sum(shield_steps)) / total if total > 0 else 0.0


def crossed_share(crossed_at) -> float:
    """The share of cases whose FV crossed the stop line, in [0, 1]."""
    crossed = pd.to_numeric(pd.Series(crossed_at), errors="coerce")
    return float(crossed.notna().mean()) if len(crossed) else 0.0


#: Trajectory columns that are finite at every valid row; anything else is refused, not summarised.
FINITE_COLUMNS = ("lv_x", "lv_v", "lv_a", "fv_x", "fv_v", "fv_a", "gap", "jerk")


def check_finite(traj: pd.DataFrame, reward_columns: list[str] | None = None) -> None:
    """A summary never hides a NaN: a non-finite state or reward is an error here."""
    for col in FINITE_COLUMNS + tuple(reward_columns or ()):
        values = traj[col].to_numpy(dtype=float)
        if not np.isfinite(values).all():
            bad = traj["case"].to_numpy()[~np.isfinite(values)]
            raise NonFiniteError(f"non-finite {col} in case(s) {sorted(set(bad.tolist()))[:5]}",
                                 field=col)


# -- where the FV stands at red ----------------------------------------------------------------
def stop_distance(traj: pd.DataFrame, influence: pd.Series) -> pd.Series:
    """Per case, the distance to the stop line (m) while the FV stands at red with no vehicle
    ahead of it (the LV's rear past the line: gap >= d_tl), the smallest over those steps; NaN for
    a case that never does. Standing: speed below STOP_SPEED upstream of the line within the
    signal's influence distance (`influence`, m per case; farther out the signal does not act, as
    for a FV that enters at rest 350 m out)."""
    near = traj["d_tl"] <= traj["case"].map(influence)
    standing = ((traj["fv_v"] < STOP_SPEED) & (traj["fv_x"] < 0) & near & (traj["tl"] == "red")
                & (traj["gap"] >= traj["d_tl"]))
    out = traj.loc[standing, "d_tl"].groupby(traj.loc[standing, "case"]).min()
    return out.reindex(pd.Index(np.unique(traj["case"]), name="case"))


def over_limit(traj: pd.DataFrame, v_limit: pd.Series) -> pd.Series:
    """Per case, the FV's largest speed above its speed limit (m/s; `v_limit` per case), counted
    from its first step at or under the limit, or, for a follower that enters faster and never
    gets down to it, from its slowest step (so one that settles at 15.05 m/s under a 15 m/s limit
    is 0.05 over, one that settles at 17 is 2 over). 0 where it never exceeds the limit."""
    case = traj["case"].to_numpy()
    v = traj["fv_v"].to_numpy(dtype=float)
    lim = traj["case"].map(v_limit).to_numpy(dtype=float)
    pos = traj.groupby("case", sort=False).cumcount().to_numpy()
    rows = pd.DataFrame({"case": case, "pos": pos, "v": v, "under": v <= lim})
    first_under = rows[rows["under"]].groupby("case")["pos"].min()
    slowest = rows.loc[rows.groupby("case")["v"].idxmin(), ["case", "pos"]].set_index("case")["pos"]
    start = first_under.reindex(slowest.index).fillna(slowest).to_numpy()
    start_of_row = pd.Series(start, index=slowest.index).reindex(case).to_numpy()
    excess = np.where(pos >= start_of_row, np.maximum(v - lim, 0.0), 0.0)
    return _per_case(traj, excess, "max")


# -- comfort independent of the decision interval -----------------------------------------------
COMFORT_RATE = 10.0  # Hz: the acceleration resampled at this rate for the comfort measures


def comfort_resampled(traj: pd.DataFrame, rate: float = COMFORT_RATE) -> pd.DataFrame:
    """Per case, RMS jerk and the 95th percentile of |jerk| (m/s^3) of the acceleration resampled
    at `rate` Hz: the speed at t = 0, h, 2h, ... (h = 1/rate; exact by linear interpolation, as
    the speed is piecewise linear between steps), a_k = (v_{k+1} - v_k)/h, j_k = (a_{k+1} - a_k)/h.
    Unlike the per-step jerk (mostly zeros while a decision is held), the figures do not depend on
    dt or the decision interval beyond what the motion itself does. NaN for a case shorter than 3h.
    """
    h = 1.0 / rate
    case = traj["case"].to_numpy()
    t = traj["t"].to_numpy(dtype=float)
    v = traj["fv_v"].to_numpy(dtype=float)
    ids, start, count = np.unique(case, return_index=True, return_counts=True)
    order = np.argsort(start)
    ids, start, count = ids[order], start[order], count[order]
    end_t = t[start + count - 1]
    n_grid = np.floor(end_t / h + 1e-9).astype(int) + 1  # samples 0, h, ..., <= the case's end
    # One monotone axis over all cases (each case's times shifted past the previous one's) so that
    # a single np.interp resamples every case at once.
    span = float(np.max(end_t, initial=0.0)) + 1.0
    rank = np.repeat(np.arange(len(ids)), count)
    axis = rank * span + t
    grid_rank = np.repeat(np.arange(len(ids)), n_grid)
    first = np.cumsum(n_grid) - n_grid
    k = np.arange(n_grid.sum()) - np.repeat(first, n_grid)
    v_grid = np.interp(grid_rank * span + k * h, axis, v)
    a = np.diff(v_grid) / h
    jerk = np.diff(a) / h
    # jerk index i uses samples i, i+1, i+2: all three in one case
    same = (grid_rank[:-2] == grid_rank[2:])
    jerk, owner = jerk[same], ids[grid_rank[:-2][same]]
    abs_j = pd.Series(np.abs(jerk)).groupby(owner)
    out = pd.DataFrame(index=pd.Index(np.sort(ids), name="case"))
    out["rms_jerk_10hz"] = np.sqrt(pd.Series(jerk**2).groupby(owner).mean())
    out["p95_abs_jerk_10hz"] = abs_j.quantile(0.95)
    return out


def summarize(traj: pd.DataFrame, cases: list[Case], reward_columns: list[str] | None = None,
              ttc_threshold: float = TTC_THRESHOLD) -> pd.DataFrame:
    """A row per case: outcomes, safety and comfort measures, and its grid values.

    max_decel is the magnitude of the strongest deceleration (m/s^2, >= 0); jerk statistics skip
    the initial row; steps counts simulated steps (rows after t = 0); stopped: the FV's speed fell
    below 0.1 m/s upstream of the stop line within the signal's influence distance; has_signal:
    the case has a signal (a stop line to cross); max_speed, v_limit (the case's vehicle.v_limit)
    and over_limit (above it, `over_limit`), all m/s. Then the energy, mobility and
    surrogate-safety measures (`research_measures`, TTC threshold `ttc_threshold` s).
    """
    check_finite(traj, reward_columns)
    g = traj.groupby("case", sort=True)
    moving = traj[traj["t"] > 0].groupby("case")
    out = pd.DataFrame(index=pd.Index([c.index for c in cases], name="case"))
    grid_cols = sorted({k for c in cases for k in c.values})
    for k in grid_cols:
        out[k] = [c.values.get(k) for c in cases]
    out["collision"] = g["collision"].any()
    out["red_violation"] = g["red_violation"].any()
    out["min_gap"] = g["gap"].min()
    out["min_ttc"] = g["ttc"].min()
    out["max_decel"] = np.maximum(0.0, -moving["fv_a"].min())
    out["max_accel"] = moving["fv_a"].max()
    out["mean_abs_jerk"] = moving["jerk"].apply(lambda j: float(np.mean(np.abs(j))))
    plan = PlanArrays.from_configs([c.scenario.signal for c in cases])
    # Without a signal there is no stop line to cross.
    crossed = crossing_times(traj).reindex(out.index).where(plan.has_signal)
    out["has_signal"] = plan.has_signal
    out["crossed_at"] = crossed
    out["crossed_phase"] = ""
    influence = pd.Series([c.scenario.signal.influence_distance if c.scenario.signal else np.nan
                           for c in cases], index=out.index)
    zone = (traj["fv_x"] < 0) & (traj["d_tl"] <= traj["case"].map(influence))
    upstream = traj[zone].groupby("case")["fv_v"].min()
    out["stopped"] = (upstream.reindex(out.index) < STOP_SPEED).fillna(False).astype(bool)
    code, _, _ = plan.phase_at(np.nan_to_num(crossed.to_numpy(), nan=0.0))
    out["crossed_phase"] = np.where(np.isnan(crossed.to_numpy()), "", PHASE_LABELS[code])
    out["stop_distance"] = stop_distance(traj, influence).reindex(out.index)
    out["max_speed"] = g["fv_v"].max()
    out["v_limit"] = [c.scenario.vehicle.v_limit for c in cases]
    out["over_limit"] = over_limit(traj, out["v_limit"]).reindex(out.index)
    out = out.join(comfort_resampled(traj))
    out["shield_steps"] = moving["shield"].sum()
    out["steps"] = moving.size()
    out = out.join(research_measures(traj, cases, crossed, ttc_threshold))
    for col in reward_columns or []:
        name = "return" if col == "reward" else "return_" + col.removeprefix("r_")
        out[name] = moving[col].sum()
    out = out.fillna({"shield_steps": 0, "steps": 0})
    out["shield_steps"] = out["shield_steps"].astype(int)
    out["steps"] = out["steps"].astype(int)
    return out.reset_index()


# -- Energy, mobility and surrogate safety (issue 13; docs/model.md "Energy" and "Research
# measures"). Each a pure function of the trajectories: a row per case. ----------------------------
RESEARCH_COLUMNS = ["fuel_ml", "fuel_l_per_100km", "ev_kwh", "ev_kwh_per_100km", "distance_m",
                    "delay_s", "stopped_s", "stops", "tet_s", "tit_s2", "drac_max",
                    "min_time_headway_s"]


def _step_durations(traj: pd.DataFrame) -> np.ndarray:
    """dt of the step each row closes (s); 0 for a case's first row, which covers no time."""
    t = traj["t"].to_numpy(dtype=float)
    case = traj["case"].to_numpy()
    same = np.r_[False, case[1:] == case[:-1]]
    return np.where(same, t - np.r_[t[:1], t[:-1]], 0.0)


def _per_case(traj: pd.DataFrame, values: np.ndarray, how: str) -> pd.Series:
    return pd.Series(values, index=traj.index).groupby(traj["case"], sort=True).agg(how)


def energy_measures(traj: pd.DataFrame) -> pd.DataFrame:
    """Per case: fuel_ml (mL), ev_kwh (kWh, net of regeneration), distance_m (m, the FV's last
    position minus its first), fuel_l_per_100km and ev_kwh_per_100km over that distance (NaN for a
    case that does not move: it has no consumption per distance). Needs the energy columns
    (`sicontrol.energy.add_energy_columns`)."""
    dt = _step_durations(traj)
    g = traj.groupby("case", sort=True)["fv_x"]
    out = pd.DataFrame({
        "fuel_ml": _per_case(traj, traj["fuel_rate"].to_numpy() * dt, "sum"),
        "ev_kwh": _per_case(traj, traj["ev_power"].to_numpy() * dt / 3600.0, "sum"),
        "distance_m": g.last() - g.first(),
    })
    km = out["distance_m"].where(out["distance_m"] > 0) / 1000.0
    out["fuel_l_per_100km"] = out["fuel_ml"] / 1000.0 / km * 100.0
    out["ev_kwh_per_100km"] = out["ev_kwh"] / km * 100.0
    return out


def mobility_measures(traj: pd.DataFrame, cases: list[Case], crossed_at: pd.Series
                      ) -> pd.DataFrame:
    """Per case: delay_s = crossed_at - d_0 / v_limit for cases that cross (d_0 the FV's initial
    distance to the stop line), NaN otherwise; stopped_s: time with v < 0.1 m/s; stops: maximal
    runs of rows with v < 0.1 m/s, not counting a run that starts at t = 0."""
    v_limit = pd.Series([c.scenario.vehicle.v_limit for c in cases],
                        index=pd.Index([c.index for c in cases], name="case"))
    d0 = -traj.groupby("case", sort=True)["fv_x"].first()
    slow = traj["fv_v"].to_numpy() < STOP_SPEED
    case = traj["case"].to_numpy()
    first = np.r_[True, case[1:] != case[:-1]]
    starts = slow & ~first & ~np.r_[False, slow[:-1]]
    return pd.DataFrame({
        "delay_s": crossed_at - d0 / v_limit.reindex(d0.index),
        "stopped_s": _per_case(traj, np.where(slow, _step_durations(traj), 0.0), "sum"),
        "stops": _per_case(traj, starts.astype(int), "sum"),
    })


def surrogate_safety(traj: pd.DataFrame, ttc_threshold: float = TTC_THRESHOLD) -> pd.DataFrame:
    """Per case, against the real LV, over the steps after t = 0 (Minderhoud and Bovy 2001):
    tet_s = sum of dt where 0 <= TTC <= threshold; tit_s2 = sum of (threshold - TTC) dt there;
    drac_max = max of (v_FV - v_LV)^2 / (2 S) while closing with S > 0 (0 if never, m/s^2);
    min_time_headway_s = min of S / v_FV where v_FV >= 0.1 m/s (+inf if the FV never moves)."""
    dt = _step_durations(traj)
    ttc = traj["ttc"].to_numpy(dtype=float)
    gap = traj["gap"].to_numpy(dtype=float)
    v, v_lv = traj["fv_v"].to_numpy(dtype=float), traj["lv_v"].to_numpy(dtype=float)
    moving = dt > 0
    exposed = moving & (ttc >= 0) & (ttc <= ttc_threshold)
    closing = moving & (v > v_lv) & (gap > 0)
    # np.where computes every lane: masked-out ones divide by 0, and a subnormal gap or speed
    # overflows to inf (in a kept DRAC lane too: its limit)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        drac = np.where(closing, (v - v_lv) ** 2 / (2.0 * gap), 0.0)
        headway = np.where(moving & (v >= STOP_SPEED), gap / v, np.inf)
        integrated = np.where(exposed, (ttc_threshold - ttc) * dt, 0.0)
    return pd.DataFrame({
        "tet_s": _per_case(traj, np.where(exposed, dt, 0.0), "sum"),
        "tit_s2": _per_case(traj, integrated, "sum"),
        "drac_max": _per_case(traj, drac, "max"),
        "min_time_headway_s": _per_case(traj, headway, "min"),
    })


def research_measures(traj: pd.DataFrame, cases: list[Case], crossed_at: pd.Series,
                      ttc_threshold: float = TTC_THRESHOLD) -> pd.DataFrame:
    """Energy, mobility and surrogate-safety measures per case; the energy columns are added to a
    copy of `traj` first if it lacks them."""
    if not set(ENERGY_COLUMNS) <= set(traj.columns):
        traj = add_energy_columns(traj, cases)
    out = pd.concat([energy_measures(traj), mobility_measures(traj, cases, crossed_at),
                     surrogate_safety(traj, ttc_threshold)], axis=1)
    return out[RESEARCH_COLUMNS]
