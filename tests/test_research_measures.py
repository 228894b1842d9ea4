"""Mobility and surrogate-safety measures of sicontrol.metrics, on hand-built trajectories."""

import numpy as np
import pandas as pd
import pytest

from sicontrol.metrics import crossing_times, mobility_measures, surrogate_safety, summarize
from sicontrol.scenario import expand_cases, load_scenario

from conftest import write_scenario


def _cases(tmp_path, v_limit=15.0):
    path = write_scenario(tmp_path, f"""
name: m
dt: 1
duration: 5
vehicle: {{v_limit: {v_limit}}}
signal: {{}}
leader: {{kind: profile, initial_speed: 0, initial_position: 200}}
follower: {{speed: 0, position: -50}}
""")
    return expand_cases(load_scenario(path))


def test_delay_stops_and_stopped_time_by_hand(tmp_path):
    cases = _cases(tmp_path)
    # v: slow at t = 0 and 1 (a run that starts at t = 0: not a stop), moving, slow at t = 3-4 (one
    # stop), moving. Crossing between x = -30 (t = 4) and 10 (t = 5): 4 + 30/40 = 4.75 s.
    traj = pd.DataFrame({"case": 0, "t": [0.0, 1, 2, 3, 4, 5],
                         "fv_v": [0.0, 0.05, 5.0, 0.0, 0.05, 3.0],
                         "fv_x": [-50.0, -50, -40, -30, -30, 10]})
    crossed = crossing_times(traj)
    assert crossed[0] == pytest.approx(4.75)
    m = mobility_measures(traj, cases, crossed).iloc[0]
    assert m["stops"] == 1
    assert m["stopped_s"] == 3.0  # the steps ending at t = 1, 3 and 4
    # at v_limit = 15 m/s the 50 m take 3.3333 s: delay 4.75 - 3.3333 = 1.41667 s
    assert m["delay_s"] == pytest.approx(4.75 - 50 / 15)
    slower = mobility_measures(traj, _cases(tmp_path, v_limit=10.0), crossed).iloc[0]
    assert slower["delay_s"] == pytest.approx(4.75 - 5.0)


def test_delay_is_nan_for_a_case_that_does_not_cross(tmp_path):
    traj = pd.DataFrame({"case": 0, "t": [0.0, 1.0], "fv_v": [1.0, 1.0], "fv_x": [-50.0, -49.0]})
    m = mobility_measures(traj, _cases(tmp_path), crossing_times(traj)).iloc[0]
    assert np.isnan(m["delay_s"]) and m["stops"] == 0 and m["stopped_s"] == 0


SAFETY = pd.DataFrame({
    "case": 0, "t": [0.0, 1, 2, 3, 4, 5],
    "fv_v": [20.0, 10, 10, 12, 9, 0.05],
    "lv_v": [0.0, 6, 10, 4, 1, 0],
    "gap": [1.0, 8, 30, 32, 4, 0.01],
})
# TTC = S / (v - v_LV) when closing: 0.05 (t = 0, not counted), 2, inf, 4, 0.5, 0.2
SAFETY["ttc"] = np.where(SAFETY.fv_v > SAFETY.lv_v, SAFETY.gap / (SAFETY.fv_v - SAFETY.lv_v), np.inf)


def test_tet_tit_drac_and_headway_by_hand():
    m = surrogate_safety(SAFETY).iloc[0]
    # TTC <= 4 at t = 1, 3, 4, 5 (each step 1 s): TET 4 s; TIT (4-2) + (4-4) + (4-0.5) + (4-0.2)
    assert m["tet_s"] == pytest.approx(4.0)
    assert m["tit_s2"] == pytest.approx(2 + 0 + 3.5 + 3.8)
    # DRAC = (v - v_LV)^2 / (2 S): 16/16 = 1, -, 64/64 = 1, 64/8 = 8, 0.0025/0.02 = 0.125
    assert m["drac_max"] == pytest.approx(8.0)
    # S / v where v >= 0.1: 0.8, 3, 2.667, 0.444 (t = 5 creeps at 0.05 m/s: not counted)
    assert m["min_time_headway_s"] == pytest.approx(4 / 9)


def test_the_ttc_threshold_is_a_parameter():
    m = surrogate_safety(SAFETY, ttc_threshold=3.0).iloc[0]
    assert m["tet_s"] == pytest.approx(3.0)  # t = 1, 4, 5
    assert m["tit_s2"] == pytest.approx(1 + 2.5 + 2.8)


def test_never_closing_and_never_moving():
    traj = pd.DataFrame({"case": 0, "t": [0.0, 1.0], "fv_v": [0.0, 0.0], "lv_v": [5.0, 5.0],
                         "gap": [10.0, 15.0], "ttc": [np.inf, np.inf]})
    m = surrogate_safety(traj).iloc[0]
    assert m["tet_s"] == 0 and m["tit_s2"] == 0 and m["drac_max"] == 0
    assert m["min_time_headway_s"] == np.inf


def test_summarize_has_the_new_measures_with_the_threshold(tmp_path):
    from sicontrol.controllers import make_controller
    from sicontrol.rollout import rollout

    cases = expand_cases(load_scenario("hard_brake"))
    traj = rollout(cases, make_controller("idm")).trajectories
    sm4, sm2 = summarize(traj, cases), summarize(traj, cases, ttc_threshold=3.0)
    assert sm4["tet_s"].iloc[0] > sm2["tet_s"].iloc[0] > 0
    assert np.isnan(sm4["delay_s"].iloc[0])  # no signal: nothing to cross
    assert not sm4["has_signal"].iloc[0]
    # the measures agree with the functions applied directly
    direct = surrogate_safety(traj).iloc[0]
    for col in ("tet_s", "tit_s2", "drac_max", "min_time_headway_s"):
        assert sm4[col].iloc[0] == direct[col]


def test_pooled_measures_by_hand():
    from sicontrol.report import pooled_measures

    sm = pd.DataFrame({
        "fuel_ml": [40.0, 60.0], "distance_m": [400.0, 600.0], "ev_kwh": [0.05, 0.15],
        "crossed_at": [30.0, np.nan], "delay_s": [5.0, np.nan], "stops": [1, 0],
        "stopped_s": [4.0, 0.0], "red_violation": [False, False], "collision": [False, True],
        "min_gap": [3.0, 1.0], "tet_s": [2.0, 0.0], "tit_s2": [1.0, 0.0], "drac_max": [0.5, 2.0],
        "min_time_headway_s": [1.2, 0.9], "shield_steps": [1, 3], "steps": [100, 300],
        "has_signal": [True, True]})
    m = pooled_measures(sm)
    # 100 mL over 1 km = 10 L/100 km; 0.2 kWh over 1 km = 20 kWh/100 km; the crossing case only
    assert m["fuel (L/100 km)"] == pytest.approx(10.0) and m["EV (kWh/100 km)"] == pytest.approx(20.0)
    assert m["crossed (%)"] == 50.0
    assert m["travel time to line (s)"] == 30.0 and m["delay (s)"] == 5.0
    assert m["stops per case"] == 0.5 and m["time stopped per case (s)"] == 2.0
    assert m["collisions"] == 1 and m["min gap (m)"] == 1.0 and m["max DRAC (m/s²)"] == 2.0
    assert m["TET per case (s)"] == 1.0 and m["min time headway (s)"] == 0.9
    assert m["shield (%)"] == pytest.approx(1.0)
    # a third case without a signal counts in neither share of crossing; with no signal at all
    # there is no share (NaN, not 0 %), nor a travel time
    three = pd.concat([sm, sm.iloc[[1]].assign(has_signal=False)], ignore_index=True)
    assert pooled_measures(three)["crossed (%)"] == 50.0
    none = pooled_measures(sm.assign(has_signal=False, crossed_at=np.nan, delay_s=np.nan))
    assert np.isnan(none["crossed (%)"]) and np.isnan(none["travel time to line (s)"])


def test_report_shows_the_research_measures_and_the_tradeoff(cli, tmp_path):
    sw = tmp_path / "sw"
    assert cli("sweep", "signal_matrix", "-c", "idm", "-c", "glosa", "--out", str(sw)).returncode == 0
    totals = pd.read_csv(sw / "totals.csv").set_index("controller")
    assert totals.loc["glosa", "stops"] < totals.loc["idm", "stops"]
    out = tmp_path / "rep"
    r = cli("report", str(sw), "--baseline", "acc", "--scenario", "signal_matrix", "--out", str(out))
    assert r.returncode == 0, r.stderr
    text = (out / "report.md").read_text()
    assert "ecdf_research.png" in text and "tradeoff.png" in text
    assert (out / "tradeoff.png").stat().st_size > 10000
    table = pd.read_csv(out / "research_measures.csv").set_index("controller")
    # A baseline comes with and without the shield (fair baselines)
    assert list(table.index) == ["idm", "glosa", "acc", "acc:shield=off"]
    # the table is the pooled summary of the sweep's own rows
    from sicontrol.report import pooled_measures
    sm = pd.read_csv(sw / "summary.csv")
    idm = pooled_measures(sm[sm["controller"] == "idm"])
    assert table.loc["idm", "fuel (L/100 km)"] == pytest.approx(idm["fuel (L/100 km)"])
    assert table.loc["glosa", "stops per case"] == 0 and table.loc["idm", "stops per case"] > 0.2
