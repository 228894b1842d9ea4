"""Per-case comfort measures at 10 Hz and the stop distance at red (metrics.py)."""

import numpy as np
import pandas as pd
import pytest

from sicontrol.controllers import make_controller
from sicontrol.metrics import comfort_resampled, stop_distance, summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import expand_cases, load_scenario


def _trace(dt: float, case: int = 0, duration: float = 2.0) -> pd.DataFrame:
    """Accelerate at 1 m/s^2 for 1 s from rest, then cruise: v(t) = min(t, 1)."""
    t = np.round(np.arange(0, duration + 1e-9, dt), 10)
    return pd.DataFrame({"case": case, "t": t, "fv_v": np.minimum(t, 1.0)})


def test_comfort_at_10_hz_by_hand():
    # Samples 0, 0.1, ..., 2.0: a = 1 for the first ten intervals, then 0, so the 19 jerk samples
    # are all 0 but one of -10 m/s^3: RMS = sqrt(100 / 19); the 95th percentile (linear) sits at
    # position 0.95 * 18 = 17.1 of the sorted |j|, between 0 and 10: 1.0.
    out = comfort_resampled(_trace(0.04))
    assert out.loc[0, "rms_jerk_10hz"] == pytest.approx(np.sqrt(100 / 19))
    assert out.loc[0, "p95_abs_jerk_10hz"] == pytest.approx(1.0)


def test_comfort_at_10_hz_does_not_depend_on_the_step():
    # The same motion sampled at 25, 50 and 20 Hz gives the same figures, several cases at once.
    traj = pd.concat([_trace(0.04, 3), _trace(0.02, 5), _trace(0.05, 7, duration=3.0)],
                     ignore_index=True)
    out = comfort_resampled(traj)
    assert list(out.index) == [3, 5, 7]
    # case 7 lasts 3 s: 29 jerk samples, the same single -10
    assert out.loc[3, "rms_jerk_10hz"] == pytest.approx(out.loc[5, "rms_jerk_10hz"])
    assert out.loc[7, "rms_jerk_10hz"] == pytest.approx(np.sqrt(100 / 29))


def test_comfort_of_a_too_short_case_is_empty():
    out = comfort_resampled(pd.DataFrame({"case": [0, 0], "t": [0.0, 0.04], "fv_v": [1.0, 1.1]}))
    assert np.isnan(out.loc[0, "rms_jerk_10hz"])


def test_stop_distance_by_hand():
    traj = pd.DataFrame({
        "case": [0, 0, 0, 0, 1, 1, 2, 2],
        "fv_v": [3.0, 0.05, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0],
        "fv_x": [-20.0, -12.0, -11.5, -11.5, -5.0, -5.0, -300.0, -300.0],
        "tl": ["red", "red", "red", "green", "red", "red", "red", "red"],
        # case 1 stands behind its LV (rear 3 m ahead, short of the line): a queue, not the signal
        "gap": [500.0, 500.0, 500.0, 500.0, 3.0, 3.0, 900.0, 900.0],
    })
    traj["d_tl"] = -traj["fv_x"]
    got = stop_distance(traj, pd.Series(200.0, index=[0, 1, 2]))
    assert got.loc[0] == pytest.approx(11.5)  # standing at red, closest: 11.5 m
    assert np.isnan(got.loc[1]) and np.isnan(got.loc[2])  # queued; beyond the influence distance


def test_idm_stands_at_s0_before_the_line():
    cases = expand_cases(load_scenario("signal_matrix"))
    sm = summarize(rollout(cases, make_controller("idm")).trajectories, cases)
    stood = sm["stop_distance"].dropna()
    assert len(stood) > 20
    # IDM's standstill gap s0 = 2 m to the virtual vehicle at the line
    assert stood.max() == pytest.approx(2.0, abs=0.1) and stood.min() >= 2.0 - 1e-6
    # Entering at cycle time 5 at 14 m/s it reaches the line in the red (test_simulator) and stops
    # (IDM is below 0.1 m/s a few cm before its s0).
    row = sm[(sm["signal.offset"] == 5) & (sm["follower.speed"] == 14)].iloc[0]
    assert row["stop_distance"] == pytest.approx(2.0, abs=0.1)
    assert sm.loc[~sm["stopped"], "stop_distance"].isna().all()
    assert {"rms_jerk_10hz", "p95_abs_jerk_10hz"} <= set(sm.columns)
    assert sm["rms_jerk_10hz"].notna().all()


def test_over_limit_by_hand():
    from sicontrol.metrics import over_limit

    traj = pd.DataFrame({
        "case": [0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3],
        # limit 15. Case 0 enters at 20: its 16 before it first gets down to 15 does not count,
        # its 15.6 after does; case 1 never exceeds 15; case 2 never gets down to 15: counted
        # from its slowest step, 15.05, then 15.3; case 3 settles at 17 after 19: 2 over
        "fv_v": [20.0, 16.0, 14.0, 15.6, 10.0, 12.0, 11.0, 18.0, 15.05, 15.3, 19.0, 17.0, 17.0],
    })
    got = over_limit(traj, pd.Series(15.0, index=[0, 1, 2, 3]))
    assert got.loc[0] == pytest.approx(0.6) and got.loc[1] == 0.0
    assert got.loc[2] == pytest.approx(0.3) and got.loc[3] == pytest.approx(2.0)


def test_max_speed_and_the_speed_bar_against_kinematics(tmp_path):
    from sicontrol.experiments.competence import FIGURES, OVER_LIMIT, checks, scenario_metrics

    # Full throttle from 10 m/s on an empty road: v = 10 + 2 t up to the car's top speed, so after
    # 8 s the FV is at 26 m/s, 73 % over a 15 m/s limit (the shield never binds: no leader near).
    text = """
name: speeder
dt: 0.04
duration: 8
leader: {kind: ou, initial_position: 2000, initial_speed: 7.5}
follower: {speed: 10, acceleration: 0, position: 0}
"""
    (tmp_path / "speeder.yaml").write_text(text)
    cases = expand_cases(load_scenario(tmp_path / "speeder.yaml"))
    sm = summarize(rollout(cases, make_controller("constant:accel=2")).trajectories, cases)
    assert sm.loc[0, "max_speed"] == pytest.approx(26.0, abs=1e-6)
    assert sm.loc[0, "over_limit"] == pytest.approx(11.0, abs=1e-6)
    f = {k.split("/", 1)[1]: v for k, v in scenario_metrics("speeder", sm, False).items()}
    assert set(f) == set(FIGURES)  # what `results.load_grid` checks a result.json against
    assert f["over_limit_pct"] == pytest.approx(100 * 11 / 15)
    assert not checks("speeder", f, None)[f"within {OVER_LIMIT:g} % of the speed limit"]
    # IDM entering at 17-21 m/s sheds the excess and then keeps to the limit: passes
    cases = expand_cases(load_scenario("stress/fast_entry"))
    sm = summarize(rollout(cases, make_controller("idm")).trajectories, cases)
    assert sm["max_speed"].max() == pytest.approx(21.0) and sm["over_limit"].max() == 0.0


def test_the_mean_delay_figure_counts_the_cases_that_cross():
    import pandas as pd
    from sicontrol.experiments.competence import FIGURES, SIGNAL_FIGURES, scenario_metrics

    # three cases crossing 4, 10 and 1 s late and one that never crosses (NaN): the mean of the
    # three; none crossing is undefined, not 0
    base = {"collision": False, "red_violation": False, "shield_steps": 0, "steps": 100,
            "min_gap": 9.0, "max_decel": 1.0, "max_accel": 1.0, "mean_abs_jerk": 0.1,
            "rms_jerk_10hz": 0.1, "max_speed": 14.0, "over_limit": 0.0, "v_limit": 15.0,
            "crossed_at": 30.0, "stop_distance": np.nan}
    sm = pd.DataFrame([base | {"delay_s": d} for d in (4.0, 10.0, 1.0, np.nan)])
    f = {k.split("/", 1)[1]: v for k, v in scenario_metrics("x", sm, True).items()}
    assert set(f) == set(FIGURES + SIGNAL_FIGURES) and f["mean_delay_s"] == pytest.approx(5.0)
    none = scenario_metrics("x", sm.assign(delay_s=np.nan, crossed_at=np.nan), True)
    assert np.isnan(none["x/mean_delay_s"])
