"""Energy models (VT-CPFM-1, VT-CPEM), the energy columns and measures, and the energy reward term.

Hand values use the documented vehicles (docs/model.md "Energy"); the arithmetic is in the comments.
"""

import math
import warnings

import numpy as np
import pandas as pd
import pytest

from sicontrol.energy import (DEFAULT_VEHICLES, EnergyArrays, EnergyConfig, PetrolCar,
                              add_energy_columns, car_wheel_power, ev_battery_power, fuel_rate,
                              step_energy)
from sicontrol.inputs import InputError
from sicontrol.metrics import energy_measures, summarize
from sicontrol.rewards import TERMS
from sicontrol.rewards.registry import probe_transition
from sicontrol.rewards.terms import EnergyParams
from sicontrol.scenario import expand_cases, load_scenario

from conftest import write_scenario

P = DEFAULT_VEHICLES


def energy(v, a, p=P):
    power, fuel, ev = step_energy(np.atleast_1d(float(v)), np.atleast_1d(float(a)), p)
    return float(power[0]), float(fuel[0]), float(ev[0])


def test_petrol_cruise_at_15_m_s_by_hand():
    # V = 54 km/h. aero = 1.2256/25.92 * 0.30 * 2.32 * 54^2 = 0.0329096 * 2916 = 95.9645 N;
    # rolling = 9.8066 * 1453 * 1.75/1000 * (0.0328*54 + 4.575) = 24.93573 * 6.3462 = 158.2472 N;
    # P_wheels = 254.2117 * 54 / 3600 = 3.813175 kW; P_engine = 3.813175/0.92 = 4.144755 kW;
    # FC = 5.9217e-4 + 4.2709e-5 * 4.144755 + 1e-6 * 4.144755^2 = 7.863673e-4 L/s.
    power, fuel, _ = energy(15, 0)
    assert power == pytest.approx(3.813175, rel=1e-6)
    assert fuel == pytest.approx(0.7863673, rel=1e-6)
    # per distance: 0.7863673 mL/s / 15 m/s = 0.0524245 mL/m = 5.24245 L/100 km
    assert fuel / 15 * 100 == pytest.approx(5.24245, rel=1e-5)


def test_petrol_constant_acceleration_by_hand():
    # v = 10 m/s (36 km/h), a = 1: aero 0.0329096 * 1296 = 42.6509 N, rolling 24.93573 * 5.7558
    # = 143.5250 N, inertia 1.04 * 1453 * 1 = 1511.12 N; P_wheels = 1697.2959 * 36/3600 = 16.972959
    # kW; P_engine = 18.448869; FC = 5.9217e-4 + 7.879338e-4 + 3.403608e-4 = 1.7204646e-3 L/s.
    power, fuel, _ = energy(10, 1)
    assert power == pytest.approx(16.972959, rel=1e-6)
    assert fuel == pytest.approx(1.7204646, rel=1e-6)


def test_braking_burns_the_idle_rate_and_the_ev_regenerates():
    # v = 10, a = -1: petrol P_wheels = (42.6509 + 143.5250 - 1511.12) * 0.01 = -13.249441 kW < 0,
    # so FC = alpha_0. EV: aero 0.5*1.2256*2.3316*0.28*100 = 40.00653 N, rolling 1521*9.8066*1.75e-3
    # * (0.0328*10 + 4.575) = 26.102718 * 4.903 = 127.98163 N, inertia -1521 N: P_wheels =
    # -1353.01184 * 10 = -13.530118 kW; eta_rb = exp(-0.0411/1) = 0.9597330; P_battery = -12.985302.
    power, fuel, ev = energy(10, -1)
    assert power == pytest.approx(-13.249441, rel=1e-6)
    assert fuel == pytest.approx(0.59217, rel=1e-12)
    assert ev == pytest.approx(-12.985302, rel=1e-6)
    # Gentler braking regenerates a smaller share: eta_rb(-0.5) = exp(-0.0822) = 0.9211
    _, _, ev_soft = energy(10, -0.5)
    wheels_soft = (40.00653 + 127.98163 - 760.5) * 10 / 1000
    assert ev_soft == pytest.approx(wheels_soft * math.exp(-0.0822), rel=1e-6)


def test_idling():
    _, fuel, ev = energy(0, 0)
    assert fuel == pytest.approx(0.59217, rel=1e-12) and ev == 0.0  # alpha_0 in mL/s; no auxiliary load
    with_aux = EnergyArrays.from_configs([EnergyConfig(ev={"auxiliary_power": 0.7})])
    assert energy(0, 0, with_aux)[2] == pytest.approx(0.7)


def test_ev_cruise_and_acceleration_by_hand():
    # v = 15: aero 0.400065 * 225 = 90.01463 N, rolling 26.102718 * (0.492 + 4.575) = 132.26247 N;
    # P_wheels = 222.2771 * 15 = 3.334157 kW; / (0.92 * 0.91 = 0.8372) = 3.982509 kW.
    _, _, ev = energy(15, 0)
    assert ev == pytest.approx(3.982509, rel=1e-6)
    # v = 10, a = 1: (1521 + 40.00653 + 127.98163) * 10 / 1000 = 16.889882 kW / 0.8372 = 20.174250
    assert energy(10, 1)[2] == pytest.approx(20.174250, rel=1e-6)


def test_grade_adds_m_g_G_v_to_the_petrol_cars_wheel_power():
    uphill = EnergyArrays.from_configs([EnergyConfig(grade=0.02)])
    # resistance is linear in G: 9.8066 * 1453 * 0.02 * 15 / 1000 = 4.274697 kW more
    assert energy(15, 0, uphill)[0] - energy(15, 0)[0] == pytest.approx(4.274697, rel=1e-6)
    # the EV lifts the same weight: m g sin(atan 0.02) v (cos changes rolling by 2e-4 only)
    lift = 1521 * 9.8066 * math.sin(math.atan(0.02)) * 15 / 1000 / 0.8372
    assert energy(15, 0, uphill)[2] - energy(15, 0)[2] == pytest.approx(lift, rel=1e-3)


def test_literature_plausibility_of_level_cruise():
    # Issue 13: 15 m/s on a level road costs 3-9 L/100 km (car) and 7-20 kWh/100 km (EV).
    _, fuel, ev = energy(15, 0)
    assert 3 <= fuel / 15 * 100 <= 9
    assert 7 <= ev / 15 * 1e5 / 3600 <= 20


def test_vectorised_over_cases_and_steps():
    v = np.array([0.0, 10.0, 15.0, 10.0])
    a = np.array([0.0, 1.0, 0.0, -1.0])
    power, fuel, ev = step_energy(v, a, P)
    for i in range(4):
        assert (power[i], fuel[i], ev[i]) == pytest.approx(energy(v[i], a[i]))
    assert np.array_equal(fuel_rate(car_wheel_power(v, a, P), P), fuel)
    assert np.array_equal(ev_battery_power(v, a, P), ev)


def test_regeneration_at_a_vanishing_deceleration_is_zero_without_a_warning():
    # lambda / |a| overflows for a subnormal |a| (IDM's approach to rest): its limit, eta_rb = 0,
    # and a power equal to a = 0's (here traction: the resistances outweigh m a)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ev = ev_battery_power(np.array([5.0]), np.array([-5e-324]), P)
    assert np.isfinite(ev[0])
    assert ev[0] == pytest.approx(ev_battery_power(np.array([5.0]), np.array([0.0]), P)[0])


def _one_case(tmp_path, energy_yaml: str = ""):
    path = write_scenario(tmp_path, f"""
name: e
dt: 0.5
duration: 10
vehicle: {{energy: {{{energy_yaml}}}}}
leader: {{kind: profile, initial_speed: 10, initial_position: 0}}
follower: {{speed: 10, gap: 100}}
""")
    return expand_cases(load_scenario(path))


def test_energy_columns_use_the_steps_mean_speed_and_integrate_by_hand(tmp_path):
    cases = _one_case(tmp_path)
    # 10 m/s held for 1 s in two steps of 0.5 s: FC(10, 0) each step. V = 36 km/h: P_wheels =
    # (42.6509 + 143.5250) * 36/3600 = 1.861759 kW, P_engine 2.023651, FC = 5.9217e-4 +
    # 4.2709e-5 * 2.023651 + 1e-6 * 4.095163 = 6.826934e-4 L/s -> 0.6826934 mL over 1 s and 10 m.
    traj = pd.DataFrame({"case": [0, 0, 0], "t": [0.0, 0.5, 1.0], "fv_v": [10.0, 10.0, 10.0],
                         "fv_a": [0.0, 0.0, 0.0], "fv_x": [-110.0, -105.0, -100.0]})
    out = add_energy_columns(traj, cases)
    assert out["fuel_rate"].tolist() == pytest.approx([0.6826934] * 3, rel=1e-6)
    m = energy_measures(out).iloc[0]
    assert m["fuel_ml"] == pytest.approx(0.6826934, rel=1e-6)
    assert m["distance_m"] == 10.0
    assert m["fuel_l_per_100km"] == pytest.approx(6.826934, rel=1e-6)
    # A step from 8 to 10 m/s at 4 m/s^2 is evaluated at 9 m/s, the first row at its own speed.
    traj = pd.DataFrame({"case": [0, 0], "t": [0.0, 0.5], "fv_v": [8.0, 10.0], "fv_a": [0.5, 4.0],
                         "fv_x": [-110.0, -105.5]})
    out = add_energy_columns(traj, cases)
    assert out["power"].tolist() == pytest.approx([energy(8, 0.5)[0], energy(9, 4)[0]])


def test_inertial_work_of_the_steps_sums_to_the_kinetic_energy(tmp_path):
    # Without resistance and rotating parts, sum(P dt) is exactly m (v_end^2 - v_0^2) / 2.
    cases = _one_case(tmp_path, "car: {rolling_cr: 0, drag_coefficient: 1.0e-12, "
                                "rotational_allowance: 0}")
    v = np.array([0.0, 1.0, 3.0, 6.0, 6.5, 2.0, 0.0])
    traj = pd.DataFrame({"case": 0, "t": 0.5 * np.arange(7), "fv_v": v,
                         "fv_a": np.r_[0.0, np.diff(v) / 0.5], "fv_x": -110.0 + np.arange(7)})
    out = add_energy_columns(traj, cases)
    work = (out["power"].to_numpy()[1:] * 0.5).sum() * 1000  # J
    assert work == pytest.approx(0.0, abs=1e-6)  # from rest to rest
    work_up = (out["power"].to_numpy()[1:5] * 0.5).sum() * 1000
    assert work_up == pytest.approx(1453 * 6.5**2 / 2, rel=1e-9)


def test_energy_measures_from_columns_by_hand():
    traj = pd.DataFrame({"case": [0, 0, 0, 0, 1, 1], "t": [0, 0.5, 1.0, 2.0, 0, 1.0],
                         "fuel_rate": [9.0, 1.0, 2.0, 3.0, 1.0, 1.0],
                         "ev_power": [100.0, 3600.0, -3600.0, 7200.0, 0.0, 0.0],
                         "fv_x": [-100.0, -95.0, -90.0, -80.0, -5.0, -5.0]})
    m = energy_measures(traj)
    # case 0: 0.5*1 + 0.5*2 + 1*3 = 4.5 mL over 20 m = 22.5 L/100 km (the t = 0 row covers no time);
    # (3600*0.5 - 3600*0.5 + 7200*1) / 3600 = 2 kWh over 0.02 km = 10000 kWh/100 km
    assert m.loc[0, "fuel_ml"] == pytest.approx(4.5) and m.loc[0, "distance_m"] == 20
    assert m.loc[0, "fuel_l_per_100km"] == pytest.approx(22.5)
    assert m.loc[0, "ev_kwh"] == pytest.approx(2.0)
    assert m.loc[0, "ev_kwh_per_100km"] == pytest.approx(10000.0)
    # case 1 never moves: it burned 1 mL idling, but has no consumption per distance
    assert m.loc[1, "fuel_ml"] == pytest.approx(1.0) and np.isnan(m.loc[1, "fuel_l_per_100km"])


def test_a_stopped_car_burns_its_idle_rate_in_a_simulation(tmp_path):
    path = write_scenario(tmp_path, """
name: idle
dt: 0.04
duration: 10
leader: {kind: profile, initial_speed: 0, initial_position: 0}
follower: {speed: 0, gap: 5}
""")
    cases = expand_cases(load_scenario(path))
    from sicontrol.controllers import make_controller
    from sicontrol.rollout import rollout

    traj = rollout(cases, make_controller("constant:accel=0")).trajectories
    sm = summarize(traj, cases).iloc[0]
    assert sm["fuel_ml"] == pytest.approx(0.59217 * 10, rel=1e-9)  # alpha_0 for 10 s
    assert sm["ev_kwh"] == 0.0 and sm["distance_m"] == 0.0


def test_idm_cases_that_stop_at_the_signal_use_more_fuel_per_km():
    from sicontrol.controllers import make_controller
    from sicontrol.rollout import rollout

    cases = expand_cases(load_scenario("signal_matrix"))
    traj = add_energy_columns(rollout(cases, make_controller("idm")).trajectories, cases)
    sm = summarize(traj, cases)
    stop = sm[sm["stops"] > 0]
    go = sm[sm["stops"] == 0]
    assert len(stop) > 10 and len(go) > 10
    per_km = lambda s: s["fuel_ml"].sum() / s["distance_m"].sum()  # noqa: E731
    assert per_km(stop) > per_km(go)
    assert stop["fuel_l_per_100km"].median() > go["fuel_l_per_100km"].median()


def test_vehicle_energy_block_defaults_and_overrides(tmp_path):
    default = _one_case(tmp_path)[0].scenario.vehicle.energy
    assert default == EnergyConfig() and default.grade == 0.0
    assert default.car == PetrolCar() and default.ev.mass == 1521.0
    case = _one_case(tmp_path, "grade: 0.01, car: {mass: 1600}")[0]
    assert case.scenario.vehicle.energy.grade == 0.01
    assert case.scenario.vehicle.energy.car.mass == 1600 and case.scenario.vehicle.energy.ev.mass == 1521


@pytest.mark.parametrize("block, field", [
    ("car: {mass: -5}", "vehicle.energy.car.mass"),
    ("car: {mass: .inf}", "vehicle.energy.car.mass"),
    ("grade: .nan", "vehicle.energy.grade"),
    ("ev: {motor_efficiency: 1.5}", "vehicle.energy.ev.motor_efficiency"),
    ("grade: 0.9", "vehicle.energy.grade"),
    ("car: {colour: red}", "vehicle.energy.car.colour"),
])
def test_bad_vehicle_energy_is_refused_with_its_field(tmp_path, block, field):
    with pytest.raises(InputError) as err:
        _one_case(tmp_path, block)
    assert err.value.field == field


def test_energy_reward_term_by_hand():
    term = TERMS["energy"]
    rate = EnergyParams(vehicle="petrol", reference=6.0, credit=0.0)
    eco = EnergyParams(vehicle="petrol", reference=6.0, credit=0.0524)
    ev = EnergyParams(vehicle="electric", reference=60.0, credit=0.0)
    tr = probe_transition(fv_v=[15.0, 0.0], fv_a=[0.0, 0.0])
    # no credit: cruising at 15 m/s -0.7863673/6, idling -0.59217/6
    assert term.values(tr, rate).tolist() == pytest.approx([-0.7863673 / 6, -0.59217 / 6], rel=1e-6)
    # 0.0524 mL per metre credited: cruising at 15 m/s is (almost) free, idling costs the same
    assert term.values(tr, eco).tolist() == pytest.approx([-(0.7863673 - 0.0524 * 15) / 6,
                                                           -0.59217 / 6], abs=1e-8)
    # at 10 m/s, a = 1 (mean speed 10 - 0.02 = 9.98 m/s over the 0.04 s step)
    tr = probe_transition(fv_v=10.02, fv_a=1.0)
    assert term.values(tr, eco)[0] == pytest.approx(-(1.7204646 - 0.524) / 6, rel=1e-6)
    # accelerating at 2 m/s^2 near 15 m/s burns about 5.7 mL/s: clipped at -1 for a 1 mL/s reference
    tr = probe_transition(fv_v=15.0, fv_a=2.0)
    assert term.values(tr, EnergyParams(vehicle="petrol", reference=1.0, credit=0.0)).tolist() == [-1.0]
    # the step's mean speed: 9.98 m/s after braking at -1 over 0.04 s is 10.0 on average; the EV
    # regenerates 12.985302 kW -> f = +12.985302/60
    tr = probe_transition(fv_v=[15.0, 9.98], fv_a=[0.0, -1.0])
    assert term.values(tr, ev).tolist() == pytest.approx([-3.982509 / 60, 12.985302 / 60], rel=1e-6)
    assert term.bounds == (-1.0, 1.0)


def test_energy_columns_for_every_controller_and_the_human(tmp_path):
    from sicontrol.controllers import make_controller
    from sicontrol.evaluation import evaluate

    s = load_scenario("pairs_test")
    result = evaluate(s, make_controller("human"), tmp_path / "h")
    traj = pd.read_parquet(tmp_path / "h" / "trajectories.parquet")
    assert {"power", "fuel_rate", "ev_power"} <= set(traj.columns)
    assert np.isfinite(traj[["power", "fuel_rate", "ev_power"]].to_numpy()).all()
    sm = pd.read_csv(tmp_path / "h" / "summary.csv")
    for col in ("fuel_ml", "fuel_l_per_100km", "ev_kwh", "ev_kwh_per_100km", "delay_s", "stopped_s",
                "stops", "tet_s", "tit_s2", "drac_max", "min_time_headway_s"):
        assert col in sm.columns
    assert (sm["fuel_ml"] > 0).all() and len(result.summary) == len(sm)


@pytest.mark.parametrize("vehicle", ["petrol", "electric"])
def test_energy_term_stays_in_its_range_and_is_batch_independent(vehicle):
    rng = np.random.default_rng(0)
    v = rng.uniform(0, 40, 500)
    a = rng.uniform(-4, 2, 500)
    p = EnergyParams(vehicle=vehicle, reference=3.0, credit=0.05)
    f = TERMS["energy"].values(probe_transition(fv_v=v, fv_a=a), p)
    assert np.isfinite(f).all() and (f >= -1).all() and (f <= 1).all()
    alone = [TERMS["energy"].values(probe_transition(fv_v=v[i], fv_a=a[i]), p)[0]
             for i in range(0, 500, 50)]
    assert f[::50].tolist() == alone
