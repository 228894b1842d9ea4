"""Competence: a controller's figures on the test, stress and validation scenarios and the bars of
docs/results.md, with IDM measured beside it with and without the shield.

The bars (a policy is competent when every check of every test scenario passes, deterministically
evaluated):
- every scenario: no collision, no red violation, shield share under 2 % of steps (5 % on the
  stress scenarios), never more than 10 % above the speed limit (`over_limit`: a follower
  entering faster is judged from when it is down to the limit, or its slowest); with a signal: where the FV
  stands at red with no vehicle ahead it stands at most 5 m before the stop line (`stop_distance`);
- hard_brake: min gap >= 1.5 m, accelerations within [a_min, a_max] = [-4, 2] m/s^2, and a lower
  mean |jerk| than IDM *without* the shield (the comfort bar: "smoother than IDM");
- signal_matrix and every signal scenario of scenarios/stress: every case crosses the stop line.

One more bar is judged beside these, and reported as its own verdict ("competent at IDM's pace"),
not folded into "competent": the issue that set the bars has none on efficiency, and a policy
smoother than IDM only because it drives more slowly passes them (docs/results.md):
- where every case must cross: a mean delay at most `PACE` % above bare IDM's on that scenario.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from sicontrol.metrics import crossed_share, shield_share, summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import SCENARIO_DIR, load_cases

TEST_SCENARIOS = ("hard_brake", "signal_matrix", "ou_leader", "pairs_test")
COMFORT_SCENARIO = "hard_brake"
MIN_GAP = 1.5  # m, on hard_brake
SHIELD_SHARE = 2.0  # % of steps, test scenarios
SHIELD_SHARE_STRESS = 5.0  # % of steps, stress scenarios
STOP_SHORT = 5.0  # m: the farthest a FV may stand before the line at red with nothing ahead
ACCEL_LIMITS = (-4.0, 2.0)  # m/s^2
OVER_LIMIT = 10.0  # % of vehicle.v_limit: the most a FV may drive above it (an enforcement tolerance)
IDM_BASELINES = ("idm", "idm:shield=off")  # with the shield (the scenarios') and without
# IDM tuned as an agent is selected: on the validation scenarios, by model selection's score with
# the pace check, over a grid of T, a_max and b (benchmarks/tune_idm.py; docs/results.md). A
# trained agent is compared with it too: textbook IDM alone is a baseline nobody tuned.
TUNED_IDM = "idm:T=2,a_max=1.5,b=3"
CROSSES = "every case crosses"  # the check's name (model selection's U reads it)
PACE = 10.0  # %: the most a policy's mean delay may exceed bare IDM's where every case must cross
PACE_CHECK = f"at IDM's pace (delay <= IDM's + {PACE:g} %)"
# Scenarios held to the bars of a test scenario they vary (model selection's validation set; a
# user's own validation scenarios say theirs in `selection.bars`).
BARS_OF = {"validation/hard_brake_validation": "hard_brake",
           "validation/signal_matrix_validation": "signal_matrix",
           "validation/pairs_validation": "pairs_test",
           "validation/ou_validation": "ou_leader"}


def held_to(name: str, bars_of: Mapping[str, str] | None = None) -> str:
    """The scenario whose bars `name` is held to: `bars_of[name]` (a run's `selection.bars`), a
    shipped validation scenario's test scenario (BARS_OF), else `name` itself."""
    if bars_of and name in bars_of:
        return bars_of[name]
    return BARS_OF.get(name, name)


def stress_scenarios() -> tuple[str, ...]:
    """The shipped stress scenarios, by name relative to scenarios/ (`stress/cut_in`)."""
    return tuple(f"stress/{p.stem}" for p in sorted((SCENARIO_DIR / "stress").glob("*.yaml")))


def summaries(controller, names: Iterable[str]) -> dict[str, pd.DataFrame]:
    """Deterministic per-case summaries of `controller` (a trained policy observes as in its
    training) on each scenario, one rollout per scenario as `sictl eval` does it."""
    out = {}
    for name in names:
        cases = load_cases(name).cases
        sm = summarize(rollout(cases, controller).trajectories, cases)
        sm.attrs["has_signal"] = any(c.scenario.signal is not None for c in cases)
        out[name] = sm
    return out


# The figures of every scenario, and of a scenario with a signal (`scenario_metrics`): a grid run's
# result.json without one of them was measured by older code (`results.load_grid` measures it anew).
FIGURES = ("cases", "collisions", "red_violations", "shield_pct", "min_gap", "max_decel",
           "max_accel", "mean_abs_jerk", "rms_jerk_10hz", "max_speed", "over_limit_pct")
# mean_delay_s (s, over the cases that cross) is shown beside IDM's and is no bar: without it a
# policy smoother than IDM only because it is slower looks as good as one that is not.
SIGNAL_FIGURES = ("crossed_pct", "max_stop_distance", "mean_delay_s")


def scenario_metrics(name: str, sm: pd.DataFrame, has_signal: bool) -> dict[str, float]:
    """The figures a grid, the bars and the results page use, from one scenario's summary, as
    `<scenario>/<figure>` (FIGURES, and SIGNAL_FIGURES with a signal)."""
    m = {"cases": len(sm), "collisions": int(sm["collision"].sum()),
         "red_violations": int(sm["red_violation"].sum()),
         "shield_pct": 100.0 * shield_share(sm["shield_steps"], sm["steps"]),
         "min_gap": float(sm["min_gap"].min()),
         "max_decel": float(sm["max_decel"].max()), "max_accel": float(sm["max_accel"].max()),
         "mean_abs_jerk": float(sm["mean_abs_jerk"].mean()),
         "rms_jerk_10hz": float(sm["rms_jerk_10hz"].mean()),
         "max_speed": float(sm["max_speed"].max()),
         "over_limit_pct": float((100.0 * sm["over_limit"] / sm["v_limit"]).max())}
    if has_signal:
        m["crossed_pct"] = 100.0 * crossed_share(sm["crossed_at"])
        stood = sm["stop_distance"].dropna()
        m["max_stop_distance"] = float(stood.max()) if len(stood) else 0.0
        crossed = sm["delay_s"].dropna()
        m["mean_delay_s"] = float(crossed.mean()) if len(crossed) else float("nan")
    return {f"{name}/{k}": v for k, v in m.items()}


def figures_of(name: str, metrics: dict[str, float]) -> dict[str, float]:
    """One scenario's figures out of a `scenario_metrics` mapping (or a grid's result.json)."""
    prefix = f"{name}/"
    return {k[len(prefix):]: v for k, v in metrics.items()
            if k.startswith(prefix) and "/" not in k[len(prefix):]}


def must_cross(name: str, has_signal: bool, stress: bool) -> bool:
    """Whether every case of the scenario must cross the line (signal_matrix and its validation
    variant, and every stress scenario with a signal)."""
    return has_signal and (held_to(name) == "signal_matrix" or stress)


def checks(name: str, f: dict[str, float], comfort_bar: float | None, stress: bool = False,
           pace_bar: float | None = None) -> dict[str, bool]:
    """Each bar of the scenario (docs/results.md), True where it passes, from its figures `f`
    (`figures_of`; a scenario with a signal has `crossed_pct`). With `pace_bar` (bare IDM's mean
    delay there, s) a scenario whose every case must cross has the pace check too."""
    has_signal = "crossed_pct" in f
    name = held_to(name)
    limit = SHIELD_SHARE_STRESS if stress else SHIELD_SHARE
    out = {"no collision": f["collisions"] == 0, "no red violation": f["red_violations"] == 0,
           f"shield < {limit:g} %": f["shield_pct"] < limit,
           f"within {OVER_LIMIT:g} % of the speed limit": f["over_limit_pct"] <= OVER_LIMIT}
    if has_signal:
        out[f"stands <= {STOP_SHORT:g} m short"] = f["max_stop_distance"] <= STOP_SHORT
    if name == COMFORT_SCENARIO:
        lo, hi = ACCEL_LIMITS
        out[f"min gap >= {MIN_GAP:g} m"] = f["min_gap"] >= MIN_GAP
        out["accelerations within limits"] = f["max_decel"] <= -lo + 1e-9 and f["max_accel"] <= hi + 1e-9
        if comfort_bar is not None:
            out["smoother than bare IDM"] = f["mean_abs_jerk"] < comfort_bar
    if must_cross(name, has_signal, stress):
        out[CROSSES] = f["crossed_pct"] == 100.0
        if pace_bar is not None:  # NaN (no case crossed) fails
            out[PACE_CHECK] = bool(f.get("mean_delay_s", np.nan) <= pace_bar * (1 + PACE / 100))
    return {k: bool(v) for k, v in out.items()}


def comfort_bar() -> float:
    """Bare IDM's mean |jerk| on hard_brake (m/s^3): the jerk a competent policy must beat."""
    sm = summaries(_idm(bare=True), [COMFORT_SCENARIO])[COMFORT_SCENARIO]
    return float(sm["mean_abs_jerk"].mean())


def pace_bars(names: Iterable[str], stress: Iterable[str] = (),
              bare_idm: dict[str, float] | None = None,
              bars_of: Mapping[str, str] | None = None) -> dict[str, float]:
    """Bare IDM's mean delay (s) on each of `names` whose every case must cross (each held to the
    bars of `held_to(name, bars_of)`): the pace bars, from `bare_idm` (its `measure` figures)
    where given, else measured now."""
    names, stress, metrics = list(names), set(stress), bare_idm
    if metrics is None:
        metrics = measure(_idm(bare=True), [n for n in names if n in stress
                                            or held_to(n, bars_of) == "signal_matrix"])
    out = {}
    for name in names:
        f = figures_of(name, metrics)
        bar = f.get("mean_delay_s", np.nan)
        # a bar IDM never crossed for (NaN), or a delay of 0 or less, is no relative bar
        if np.isfinite(bar) and bar > 0 and must_cross(held_to(name, bars_of), "crossed_pct" in f,
                                                       name in stress):
            out[name] = bar
    return out


def _idm(bare: bool):
    from sicontrol.controllers import make_controller

    return make_controller(IDM_BASELINES[1] if bare else IDM_BASELINES[0])


def judge(metrics: dict[str, float], names: Iterable[str], bar: float | None,
          stress: Iterable[str] = (), pace: dict[str, float] | None = None) -> pd.DataFrame:
    """A row per scenario: its figures, the checks that failed, and whether all passed, from
    `scenario_metrics` figures (of several scenarios, or a grid run's result.json); with `pace`
    (`pace_bars`) the pace checks too, and then `passed` means every bar *and* the pace (as
    benchmarks/tune_idm.py judges a contender); the results page keeps the pace apart."""
    stress = set(stress)
    pace = pace or {}
    rows = []
    for name in names:
        f = figures_of(name, metrics)
        if not f:
            continue
        c = checks(name, f, bar, stress=name in stress, pace_bar=pace.get(name))
        failed = [k for k, ok in c.items() if not ok]
        rows.append({"scenario": name, **f, "checks": len(c), "failed": ", ".join(failed),
                     "passed": not failed})
    return pd.DataFrame(rows)


def measure(controller, names: Iterable[str]) -> dict[str, float]:
    """`scenario_metrics` of a controller on each scenario, in one mapping."""
    out: dict[str, float] = {}
    for name, sm in summaries(controller, names).items():
        out.update(scenario_metrics(name, sm, sm.attrs["has_signal"]))
    return out


def competent(verdict: pd.DataFrame, names: Iterable[str] = TEST_SCENARIOS) -> bool:
    """All bars pass on the given scenarios (by default the test scenarios)."""
    names = set(names)
    return bool(verdict.loc[verdict["scenario"].isin(names), "passed"].all())
