import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sicontrol.inputs import InputError
from sicontrol.rewards import TERMS, CompositeReward, load_rewards, parse_rewards
from sicontrol.rewards.registry import probe_transition
from sicontrol.rewards.terms import ComfortParams, DesiredSpeedParams, EfficiencyParams, JerkParams
from sicontrol.rewards.terms import NoParams, ShieldMarginParams, SignalParams, SpeedParams, StopShortParams
from sicontrol.rewards.terms import TTCParams
from sicontrol.signal import AMBER, GREEN, RED
from sicontrol.simulator import Transition

TTC = TTCParams(threshold=4.0, leader="real")
EFF = EfficiencyParams(s0=2.0, T=1.5, sigma=1.0, range=200.0, leader="real")
SIG = SignalParams(s0=2.0, T=1.5, sigma=1.0, reaction_time=1.5, a_comf=-2.0,
                   influence_distance=200.0, accel="applied")
COMFORT = ComfortParams(a_min=-4.0, a_max=2.0, accel="applied")
JERK = JerkParams(a_min=-4.0, a_max=2.0, accel="applied", exponent=0.25)


# Each term as an (N,) array per case (a term may return a scalar, its value for every case).
(acceleration, collision, desired_speed, efficiency, jerk, red_violation, shield, shield_margin,
 signal, speed, stop_short, ttc) = (TERMS[name].values for name in (
    "acceleration", "collision", "desired_speed", "efficiency", "jerk", "red_violation", "shield",
    "shield_margin", "signal", "speed", "stop_short", "ttc"))


def lognormal_pdf(x, mu, sigma):
    return math.exp(-(math.log(x) - mu) ** 2 / (2 * sigma**2)) / (x * sigma * math.sqrt(2 * math.pi))


def test_ttc_hand_values_and_threshold_edge():
    # closing at 5 m/s: gap 10 -> TTC 2 -> (2/4)^2 - 1 = -0.75; gap 20 -> TTC 4 exactly -> 0
    tr = probe_transition(gap=[10.0, 20.0, 0.0, 30.0], fv_v=15.0, lv_v=[10.0, 10.0, 10.0, 20.0])
    assert ttc(tr, TTC).tolist() == [pytest.approx(-0.75), 0.0, -1.0, 0.0]


def test_ttc_effective_leader_sees_the_virtual_vehicle():
    tr = probe_transition(gap=100.0, lv_v=15.0, eff_gap=30.0, eff_v=0.0, fv_v=15.0)
    assert ttc(tr, TTC)[0] == 0.0
    eff = TTCParams(threshold=4.0, leader="effective")
    assert ttc(tr, eff)[0] == pytest.approx((2 / 4) ** 2 - 1)


def test_efficiency_is_the_normalised_lognormal_pdf():
    v = 10.0
    s_star = 2 + v * 1.5     # 17 m
    mu = math.log(s_star) + 1.0
    gaps = [s_star, 5.0, 40.0, 250.0]
    f = efficiency(probe_transition(gap=gaps, fv_v=v), EFF)
    assert f[0] == pytest.approx(1.0)                       # S = S*: the peak
    for got, s in zip(f[1:3], gaps[1:3]):
        assert got == pytest.approx(lognormal_pdf(s, mu, 1.0) / lognormal_pdf(s_star, mu, 1.0))
    assert f[3] == 0.0                                      # no LV within range
    assert f[1] < f[2]                                      # steeper below S* than above
    assert efficiency(probe_transition(gap=-1.0), EFF)[0] == 0.0


def test_signal_cases():
    # v = 10: SSD = 15 + 25 = 40 m.
    # Amber, X = 0 exactly (d_tl = 40), braking, LV past the line: (40/40)^2 - 1 = 0
    base = dict(fv_v=10.0, phase=AMBER, lv_beyond=True, fv_a=-1.0)
    at_zero = signal(probe_transition(d_tl=40.0, fv_x=-40.0, **base), SIG)[0]
    assert at_zero == pytest.approx(0.0)
    # Amber, X < 0 (d_tl = 20): (20/40)^2 - 1 = -0.75; not braking: 0; LV not past the line: 0
    assert signal(probe_transition(d_tl=20.0, fv_x=-20.0, **base), SIG)[0] == pytest.approx(-0.75)
    assert signal(probe_transition(d_tl=20.0, fv_x=-20.0, **(base | {"fv_a": 0.0})), SIG)[0] == 0.0
    assert signal(probe_transition(d_tl=20.0, fv_x=-20.0, **(base | {"lv_beyond": False})),
                  SIG)[0] == 0.0
    # Amber X > 0 and red: efficiency against the virtual vehicle at the line
    s_star, mu = 17.0, math.log(17.0) + 1.0
    expected = lognormal_pdf(60.0, mu, 1.0) / lognormal_pdf(s_star, mu, 1.0)
    for phase in (AMBER, RED):
        got = signal(probe_transition(d_tl=60.0, fv_x=-60.0, fv_v=10.0, phase=phase), SIG)[0]
        assert got == pytest.approx(expected)
    # Green, beyond the line, or beyond the influence distance: 0
    assert signal(probe_transition(d_tl=60.0, fv_x=-60.0, phase=GREEN), SIG)[0] == 0.0
    assert signal(probe_transition(d_tl=-5.0, fv_x=5.0, phase=RED), SIG)[0] == 0.0
    assert signal(probe_transition(d_tl=250.0, fv_x=-250.0, phase=RED), SIG)[0] == 0.0


def test_acceleration_is_asymmetric():
    a = [-4.0, -1.0, 0.0, 0.5, 2.0]
    f = acceleration(probe_transition(fv_a=a), COMFORT)
    assert f.tolist() == pytest.approx([-1.0, -0.5, 0.0, -0.5, -1.0])
    proposed = ComfortParams(a_min=-4.0, a_max=2.0, accel="proposed")
    assert acceleration(probe_transition(fv_a=0.0, a_cmd=-4.0), proposed)[0] == -1.0


def test_jerk_hand_values():
    # max |j| = 6 / 0.04 = 150 m/s^3; j = 150/16 -> -(1/16)^(1/4) = -0.5
    j = [0.0, 150.0 / 16, -150.0]
    tr = probe_transition(fv_a=[0.0, 150.0 / 16 * 0.04, -4.0], jerk=j)
    assert jerk(tr, JERK).tolist() == pytest.approx([0.0, -0.5, -1.0])
    proposed = JERK.model_copy(update={"accel": "proposed"})
    tr = probe_transition(a_cmd=2.0, a_cmd_prev=-4.0)
    assert jerk(tr, proposed)[0] == pytest.approx(-1.0)
    linear = JERK.model_copy(update={"exponent": 1.0})
    assert jerk(probe_transition(jerk=[37.5, -75.0]), linear).tolist() == pytest.approx([-0.25, -0.5])


def test_learning_terms():
    p = DesiredSpeedParams(v_des=15.0, free_gap=100.0)
    tr = probe_transition(fv_v=[12.0, 12.0, 30.0], eff_gap=[150.0, 50.0, 150.0])
    assert desired_speed(tr, p).tolist() == pytest.approx([-0.2, 0.0, -1.0])
    tr = probe_transition(red_violation=[True, False], shield=[False, True])
    assert red_violation(tr, NoParams()).tolist() == [-1.0, 0.0]
    assert shield(tr, NoParams()).tolist() == [0.0, -1.0]
    # v = 10 behind a stopped virtual vehicle: d_safe = 15 + 100/8 = 27.5, x1.3 = 35.75
    m = ShieldMarginParams(factor=1.3, reaction_time=1.5, a_min=-4.0)
    tr = probe_transition(fv_v=10.0, eff_v=0.0, eff_gap=[40.0, 35.75 / 2, -1.0])
    assert shield_margin(tr, m).tolist() == pytest.approx([0.0, -0.5, -1.0])


def test_stop_short_costs_standing_far_back_at_red_with_nothing_ahead():
    p = StopShortParams(s0=2.0, scale=20.0, v_stand=0.5, influence_distance=200.0)
    # standing at red, the LV long gone (gap >> d_tl): -(d_tl - 2)/20, capped at -1
    d = np.array([2.0, 12.0, 22.0, 62.0, 1.0])
    tr = probe_transition(phase=RED, fv_v=0.0, d_tl=d, fv_x=-d, gap=1000.0)
    assert stop_short(tr, p).tolist() == pytest.approx([0.0, -0.5, -1.0, -1.0, 0.0])
    # no cost: moving (0.5 m/s is not standing), green or amber, a queue ahead of the line
    # (gap < d_tl), beyond the influence distance, past the line, no signal (d_tl NaN)
    free = dict(phase=RED, fv_v=0.0, d_tl=30.0, fv_x=-30.0, gap=1000.0)
    for change in ({"fv_v": 0.5}, {"phase": GREEN}, {"phase": AMBER}, {"gap": 20.0},
                   {"d_tl": 250.0, "fv_x": -250.0}, {"d_tl": -3.0, "fv_x": 3.0},
                   {"d_tl": np.nan}):
        assert stop_short(probe_transition(**(free | change)), p)[0] == 0.0, change
    # the shipped parameters (rewards_learning.yaml): standing below 1 m/s, full cost 5 m beyond
    # s0 = 2 m; 0.9 m/s 4.5 m back: -(4.5 - 2)/5; 12 m back: capped at -1
    shipped = next(params for spec, _, params in load_rewards("rewards_learning.yaml").terms
                   if spec.name == "stop_short")
    tr = probe_transition(phase=RED, fv_v=[0.9, 1.0, 0.9], d_tl=[4.5, 4.5, 12.0],
                          fv_x=[-4.5, -4.5, -12.0], gap=1000.0)
    assert stop_short(tr, shipped).tolist() == pytest.approx([-0.5, 0.0, -1.0])
    # the LV's rear exactly at the line (gap = d_tl) counts as nothing ahead
    assert stop_short(probe_transition(**(free | {"gap": 30.0})), p)[0] == -1.0  # (30 - 2)/20 > 1: capped


def test_stop_short_tail_keeps_a_slope_beyond_the_full_cost():
    # s0 2 m, scale 5 m, tail 0.25: -(d - 2)/5 up to 7 m, then -1 - 0.25 (d - 7)/5
    p = StopShortParams(s0=2.0, scale=5.0, v_stand=1.0, influence_distance=200.0, tail=0.25)
    d = np.array([4.5, 7.0, 8.0, 27.0, 200.0, 201.0])
    tr = probe_transition(phase=RED, fv_v=0.0, d_tl=d, fv_x=-d, gap=1000.0)
    assert stop_short(tr, p).tolist() == pytest.approx([-0.5, -1.0, -1.05, -2.0, -10.65, 0.0])
    # tail 0 (the default) is the capped term
    flat = p.model_copy(update={"tail": 0.0})
    assert stop_short(tr, flat).tolist() == pytest.approx([-0.5, -1.0, -1.0, -1.0, -1.0, 0.0])
    # the documented range follows: the farthest stand that costs is at the influence distance
    assert TERMS["stop_short"].range_of(p) == pytest.approx((-10.65, 0.0))
    assert TERMS["stop_short"].range_of(flat) == pytest.approx((-1.0, 0.0))
    # an influence distance inside the knee: the farthest stand costs (5 - 2)/5 = 0.6
    assert TERMS["stop_short"].range_of(p.model_copy(update={"influence_distance": 5.0})) == \
        pytest.approx((-0.6, 0.0))


def test_speed_and_collision():
    f = speed(probe_transition(fv_v=[14.0, 15.0, 18.0]), SpeedParams(v_limit=15.0))
    assert f.tolist() == pytest.approx([0.0, 0.0, -0.04])    # ((18-15)/15)^2 = 0.04
    # exponent 1: linear, (16.5-15)/15 = 0.1 at 10 % over, where the paper's square gives 0.01
    f = speed(probe_transition(fv_v=[15.0, 16.5, 18.0]), SpeedParams(v_limit=15.0, exponent=1.0))
    assert f.tolist() == pytest.approx([0.0, -0.1, -0.2])
    assert collision(probe_transition(gap=[1.0, 0.0, -0.5]), NoParams()).tolist() == [0, -1, -1]


def test_composite_weights_and_collision_rule():
    config = load_rewards()
    reward = CompositeReward(config)
    tr = probe_transition(gap=[10.0, -0.2], eff_gap=[10.0, -0.2], fv_v=12.0, lv_v=10.0, fv_a=1.0)
    out = reward(tr)
    parts = sum(out[k] for k in out if k.startswith("r_"))
    assert np.allclose(parts, out["reward"])
    # Collision: only w7 * f_col = 50 * -1
    assert out["reward"][1] == pytest.approx(-50.0)
    # No collision: the weighted sum of the hand-checked terms
    expected = (1.5 * ttc(tr, TTCParams(threshold=4.0, leader="effective"))[0]
                + 1.5 * efficiency(tr, EFF)[0] + 0.3 * -math.sqrt(0.5))
    assert out["reward"][0] == pytest.approx(expected)


def test_shipped_rewards_is_the_papers_table():
    config = load_rewards()
    weights = {spec.name: w for spec, w, _ in config.terms}
    assert weights == {"signal": 1, "ttc": 1.5, "efficiency": 1.5, "acceleration": 0.3, "jerk": 2,
                       "speed": 2, "collision": 50}
    params = {spec.name: p for spec, _, p in config.terms}
    assert params["jerk"].exponent == 0.25
    assert params["ttc"].threshold == 4 and params["efficiency"].s0 == 2 and params["efficiency"].T == 1.5
    assert params["signal"].reaction_time == 1.5 and params["signal"].a_comf == -2
    assert params["jerk"].a_min == -4 and params["jerk"].a_max == 2 and params["speed"].v_limit == 15
    # the paper's TTC and headway are to the LV, not the virtual stop-line vehicle (issue 11)
    assert params["ttc"].leader == params["efficiency"].leader == "real"


finite = st.floats(-1e4, 1e4, allow_nan=False)
nonneg = st.floats(0, 100, allow_nan=False)


state = st.fixed_dictionaries({
    "gap": finite, "eff_gap": finite, "fv_v": nonneg, "lv_v": nonneg, "fv_a": st.floats(-4, 2),
    "a_prev": st.floats(-4, 2), "d_tl": finite, "phase": st.sampled_from([0, 1, 2, 3]),
    "lv_beyond": st.booleans()})


def _probe(states: list[dict]) -> Transition:
    """A batch transition of these states: the effective leader is the LV, a_cmd the applied a."""
    col = {k: np.array([s[k] for s in states]) for k in states[0]}
    a_prev = col.pop("a_prev")
    return probe_transition(**col, eff_v=col["lv_v"], a_cmd=col["fv_a"], a_cmd_prev=a_prev,
                            jerk=(col["fv_a"] - a_prev) / 0.04, fv_x=-col["d_tl"])


@settings(max_examples=300, deadline=None)
@given(s=state)
def test_every_term_stays_in_its_documented_range(s):
    tr = _probe([s])
    tailed = StopShortParams(s0=2.0, scale=5.0, v_stand=1.0, influence_distance=200.0, tail=0.25)
    for spec, _, params in load_rewards().terms + load_rewards("rewards_learning.yaml").terms + [
            (TERMS["stop_short"], 3.0, tailed)]:
        f = spec.fn(tr, params)
        lo, hi = spec.range_of(params)
        assert np.all(np.isfinite(f)), spec.name
        assert np.all((f >= lo - 1e-12) & (f <= hi + 1e-12)), (spec.name, f)


def test_the_eco_reward_is_the_learning_reward_plus_energy():
    # docs/eco.md compares the two rewards' agents: any other difference would confound the energy term
    def by_name(path):
        return {spec.name: (weight, params) for spec, weight, params in load_rewards(path).terms}

    learning, eco = by_name("rewards_learning.yaml"), by_name("rewards_eco.yaml")
    assert set(eco) - set(learning) == {"energy"}
    eco.pop("energy")
    assert eco == learning


GOOD = """terms:
  ttc: {weight: 1.5, params: {threshold: 4.0, leader: real}}
  collision: {weight: 50, params: {}}
"""
STOP = """terms:
  stop_short: {{weight: 3, params: {{s0: 2.0, scale: {scale}, v_stand: {v}, influence_distance: 200.0}}}}
  collision: {{weight: 50, params: {{}}}}
"""


@pytest.mark.parametrize("text, field, words", [
    (GOOD.replace("ttc:", "ttx:"), "terms.ttx", "unknown term"),
    (GOOD.replace("threshold: 4.0, ", ""), "terms.ttc.params.threshold", "missing"),
    (GOOD.replace("leader: real", "leader: real, colour: 1"), "terms.ttc.params.colour", "unknown"),
    (GOOD.replace("weight: 1.5", "weight: heavy"), "terms.ttc.weight", "number"),
    (GOOD.replace("leader: real", "leader: nearest"), "terms.ttc.params.leader", "real"),
    (STOP.format(scale="-1.0", v=1.0), "terms.stop_short.params.scale", "greater than 0"),
    (STOP.format(scale=".nan", v=1.0), "terms.stop_short.params.scale", "finite"),
    (STOP.format(scale="20.0", v=0.0), "terms.stop_short.params.v_stand", "greater than 0"),
    # physical quantities have the scenarios' bounds: 100 km, 100 m/s, 20 m/s^2, 10^6 s
    (STOP.format(scale="1.0e9", v=1.0), "terms.stop_short.params.scale",
     "less than or equal to 100000"),
    (STOP.format(scale="20.0", v=1000.0), "terms.stop_short.params.v_stand",
     "less than or equal to 100"),
    (GOOD.replace("threshold: 4.0", "threshold: 1.0e7"), "terms.ttc.params.threshold",
     "less than or equal to 1000000"),
    (STOP.format(scale="5.0, tail: -1", v=1.0), "terms.stop_short.params.tail",
     "greater than or equal to 0"),
    (GOOD.replace("ttc: {weight: 1.5, params: {threshold: 4.0, leader: real}}",
                  "efficiency: {weight: 1, params: {s0: 2, T: 1.5, sigma: 11, range: 200, "
                  "leader: real}}"), "terms.efficiency.params.sigma", "less than or equal to 10"),
    (GOOD.replace("ttc: {weight: 1.5, params: {threshold: 4.0, leader: real}}",
                  "acceleration: {weight: 1, params: {a_min: -400, a_max: 2, accel: applied}}"),
     "terms.acceleration.params.a_min", "greater than or equal to -20"),
    (GOOD.replace("ttc: {weight: 1.5, params: {threshold: 4.0, leader: real}}",
                  "speed: {weight: 20, params: {v_limit: 15.0, exponent: 40}}"),
     "terms.speed.params.exponent", "less than or equal to 4"),
    (GOOD.replace("ttc: {weight: 1.5, params: {threshold: 4.0, leader: real}}",
                  "jerk: {weight: 1, params: {a_min: -4, a_max: 2, accel: applied, exponent: 0}}"),
     "terms.jerk.params.exponent", "greater than 0"),
])
def test_bad_rewards_files(tmp_path, cli, text, field, words):
    p = tmp_path / "r.yaml"
    p.write_text(text)
    with pytest.raises(InputError) as err:
        load_rewards(p)
    assert err.value.field == field and words in err.value.message and err.value.line == 2
    r = cli("rewards", "show", "--rewards", str(p))
    assert r.returncode == 2 and field in r.stderr and str(p) in r.stderr
    assert "Traceback" not in r.stderr


def test_user_term_from_imports(tmp_path):
    (tmp_path / "my_terms.py").write_text('''
import numpy as np
from pydantic import Field
from sicontrol.rewards import TermParams, register_term

class P(TermParams):
    v_des: float

@register_term("desired_speed_test", P, bounds=(-1.0, 0.0))
def desired_speed_test(tr, p):
    """-|v - v_des| / v_des, clipped."""
    return -np.minimum(np.abs(tr.state.fv_v - p.v_des) / p.v_des, 1.0)
''')
    (tmp_path / "r.yaml").write_text("imports: [my_terms.py]\n" + GOOD +
                                     "  desired_speed_test: {weight: 2, params: {v_des: 15}}\n")
    config = load_rewards(tmp_path / "r.yaml")
    out = CompositeReward(config)(probe_transition(fv_v=12.0, gap=300.0))
    assert out["r_desired_speed_test"][0] == pytest.approx(-2 * 3 / 15)
    assert "desired_speed_test" in TERMS


def test_zero_weight_switches_a_term_off():
    data = {"terms": {"ttc": {"weight": 0, "params": {"threshold": 4, "leader": "real"}},
                      "collision": {"weight": 50, "params": {}}}}
    assert [s.name for s, _, _ in parse_rewards(data).terms] == ["collision"]


@settings(max_examples=150, deadline=None)
@given(states=st.lists(state, min_size=1, max_size=40))
def test_a_batch_gives_each_case_what_it_gets_alone(states):
    # Terms take shortcuts by how many cases a condition holds for (none, few, most, all); each
    # case's value must not depend on the others in its batch.
    batch = _probe(states)
    for spec, _, params in load_rewards().terms + load_rewards("rewards_learning.yaml").terms:
        together = spec.values(batch, params)
        alone = [spec.values(_probe([s]), params)[0] for s in states]
        assert together.shape == (len(states),)
        np.testing.assert_allclose(together, alone, rtol=1e-12, atol=0, err_msg=spec.name)


def test_a_term_that_applies_nowhere_is_a_scalar_zero_and_the_composite_expands_it():
    tr = probe_transition(fv_v=[10.0, 12.0], gap=300.0, eff_gap=300.0)   # no LV in range, no signal
    assert TERMS["speed"].fn(tr, SpeedParams(v_limit=15.0)) == 0.0
    out = CompositeReward(load_rewards())(tr)
    assert all(out[k].shape == (2,) for k in out)
    assert out["r_speed"].tolist() == [0.0, 0.0] and out["r_efficiency"].tolist() == [0.0, 0.0]
    # Only the acceleration term is nonzero: a = 0 -> 0 too, so the whole reward is 0.
    assert out["reward"].tolist() == [0.0, 0.0]


def test_composite_zeroes_cases_that_no_longer_run():
    tr = probe_transition(active=[True, False, True], gap=[10.0, 10.0, -1.0], fv_v=12.0, lv_v=10.0,
                          fv_a=1.0)
    out = CompositeReward(load_rewards())(tr)
    f_acc = -math.sqrt(1.0 / 2.0)
    assert out["r_acceleration"].tolist() == pytest.approx([0.3 * f_acc, 0.0, 0.0])
    assert out["r_collision"].tolist() == [0.0, 0.0, -50.0]
    assert out["reward"][1] == 0.0 and out["reward"][2] == -50.0
