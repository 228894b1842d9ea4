"""The safety shield: the filter's properties (hypothesis), its behaviour on whole scenarios, and the
bare baselines. The safety condition is written out by hand here, independently of the closed form
in `physics.shield_limit`."""

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from sicontrol.controllers import make_controller
from sicontrol.inputs import InputError
from sicontrol.metrics import summarize
from sicontrol.physics import shield_accel, shield_limit
from sicontrol.rollout import rollout
from sicontrol.scenario import ShieldConfig, expand_cases, load_scenario

from conftest import write_scenario

TOL = 1e-7  # m: rounding of the closed form against the condition evaluated directly


def step(v, a, dt):
    """Hand kinematics: v' = max(0, v + a dt), displacement (v + v') dt / 2."""
    v_next = max(0.0, v + a * dt)
    return (v + v_next) * dt / 2, v_next


def margin(a, gap, v, vl, dt, tr, a_min, bl):
    """S' - d_safe(v', v_L') one step ahead under a, the leader braking at -bl (m)."""
    fv_move, v1 = step(v, a, dt)
    lv_move, vl1 = step(vl, -bl, dt)
    d_safe = v1 * tr + v1**2 / (2 * abs(a_min)) - vl1**2 / (2 * bl)
    return gap + lv_move - fv_move - d_safe


def holds(a, *args) -> bool:
    return margin(a, *args) >= -TOL


situation = st.fixed_dictionaries({
    "gap": st.floats(-5, 250), "v": st.floats(0, 25), "vl": st.floats(0, 25),
    "dt": st.sampled_from([0.04, 0.1, 0.4]), "tr": st.floats(0, 2.5), "a_min": st.floats(-8, -1),
    "harder": st.floats(1, 3), "a_max": st.floats(0.5, 3), "u": st.floats(0, 1),
})


def unpack(s):
    bl = abs(s["a_min"]) * s["harder"]
    cmd = s["a_min"] + s["u"] * (s["a_max"] - s["a_min"])
    args = (s["gap"], s["v"], s["vl"], s["dt"], s["tr"], s["a_min"], bl)
    limit = float(shield_limit(np.array([s["gap"]]), np.array([s["v"]]), np.array([s["vl"]]),
                               s["dt"], s["tr"], s["a_min"], bl)[0])
    return cmd, args, limit


@settings(max_examples=500, deadline=None)
@given(s=situation)
def test_filter_is_safe_whenever_a_safe_action_exists(s):
    cmd, args, limit = unpack(s)
    a = float(shield_accel(np.array([cmd]), np.array([limit]), s["a_min"])[0])
    assert s["a_min"] <= a <= cmd
    # The safe accelerations are (-inf, limit]: one exists in [a_min, a_max] iff a_min is safe.
    if holds(s["a_min"], *args):
        assert holds(a, *args)
    else:
        assert a == s["a_min"]


@settings(max_examples=500, deadline=None)
@given(s=situation)
def test_filter_leaves_a_safe_command_alone_and_lowers_an_unsafe_one_minimally(s):
    cmd, args, limit = unpack(s)
    a = float(shield_accel(np.array([cmd]), np.array([limit]), s["a_min"])[0])
    if margin(cmd, *args) >= 1e-6:
        assert a == cmd
    elif s["a_min"] < a < cmd - 1e-3:
        # the largest safe one: a little more is unsafe
        assert margin(a, *args) == pytest.approx(0.0, abs=1e-6)
        assert not holds(a + 1e-3, *args)


@settings(max_examples=300, deadline=None)
@given(s=situation)
def test_paper_rule_is_all_or_a_min(s):
    cmd, args, limit = unpack(s)
    a = float(shield_accel(np.array([cmd]), np.array([limit]), s["a_min"], paper_rule=True)[0])
    if margin(cmd, *args) >= 1e-6:
        assert a == cmd
    elif margin(cmd, *args) < -1e-6:
        assert a == s["a_min"]


@settings(max_examples=500, deadline=None)
@given(s=situation, leader_accel=st.floats(0, 1), u_dt=st.floats(0.5, 1.0))
def test_once_safe_always_safe(s, leader_accel, u_dt):
    """If d_safe holds now and the leader brakes no harder than b_L, the filtered step keeps it,
    whatever the leader does within its bounds (recursive feasibility; needs T_r >= dt / 2)."""
    cmd, (gap, v, vl, dt, tr, a_min, bl), limit = unpack(s)
    assume(tr >= dt / 2)
    now = gap - (v * tr + v**2 / (2 * abs(a_min)) - vl**2 / (2 * bl))
    assume(now >= 0)
    a = float(shield_accel(np.array([cmd]), np.array([limit]), a_min)[0])
    a_leader = -bl + leader_accel * (bl + 3.0)  # anything in [-b_L, 3] m/s^2
    fv_move, v1 = step(v, a, dt)
    lv_move, vl1 = step(vl, a_leader, dt)
    gap1 = gap + lv_move - fv_move
    assert gap1 - (v1 * tr + v1**2 / (2 * abs(a_min)) - vl1**2 / (2 * bl)) >= -TOL


# -- whole scenarios -------------------------------------------------------------------------------
def _summary(scenario, spec):
    cases = expand_cases(scenario)
    res = rollout(cases, make_controller(spec))
    return summarize(res.trajectories, cases), res.trajectories


def test_shielded_idm_on_hard_brake_is_as_smooth_as_bare_idm():
    s = load_scenario("hard_brake")
    bare, _ = _summary(s.model_copy(update={"shield": False}), "idm")
    shielded, traj = _summary(s, "idm")
    paper, _ = _summary(s.model_copy(update={"shield": ShieldConfig(rule="paper")}), "idm")
    j_bare, j_shield = bare.loc[0, "mean_abs_jerk"], shielded.loc[0, "mean_abs_jerk"]
    assert not bare.loc[0, "collision"] and not shielded.loc[0, "collision"]
    assert abs(j_shield - j_bare) <= 0.10 * j_bare
    # The paper's rule chatters between the command and a_min on the same scenario.
    assert paper.loc[0, "mean_abs_jerk"] > 5 * j_bare
    # Where the filter acts it lowers the command, never raises it, and stays within the limits.
    assert (traj["fv_a"] <= traj["fv_a_cmd"] + 1e-9).all() and traj["fv_a"].min() >= -4 - 1e-9


def test_bare_baseline_spec_switches_the_shield_off():
    s = load_scenario("hard_brake")
    bare, t_bare = _summary(s.model_copy(update={"shield": False}), "idm")
    spec, t_spec = _summary(s, "idm:shield=off")
    assert spec.loc[0, "mean_abs_jerk"] == bare.loc[0, "mean_abs_jerk"]
    assert np.array_equal(t_spec["fv_x"].to_numpy(), t_bare["fv_x"].to_numpy())
    ctrl = make_controller("constant:accel=2,shield=off")
    assert ctrl.name == "constant:accel=2,shield=off"
    with pytest.raises(InputError, match="shield"):
        make_controller("idm:shield=maybe")


OU_FLEET = """
name: ou_fleet
duration: 60
leader: {kind: ou, initial_speed: 7.5}
follower: {speed: 10, gap: 60}
seed: 5
repeat: 2000
grid:
  follower.speed: {uniform: [0, 15]}
  follower.gap: {uniform: [52, 150]}
  leader.initial_speed: {uniform: [0, 15]}
"""


def test_full_throttle_under_the_shield_never_collides_behind_2000_ou_leaders(tmp_path):
    # Every start is safe: d_safe <= 15 * 1.5 + 15^2 / 8 = 50.6 m < 52 m.
    s = load_scenario(write_scenario(tmp_path, OU_FLEET))
    sm, _ = _summary(s, "constant:accel=2")
    assert len(sm) == 2000
    assert not sm["collision"].any() and (sm["min_gap"] > 0).all()
    assert (sm["shield_steps"] > 0).all()  # the shield did the work
    bare, _ = _summary(s.model_copy(update={"shield": False}), "constant:accel=2")
    assert bare["collision"].mean() > 0.9


def test_full_throttle_under_the_shield_never_touches_a_recorded_pairs_leader():
    # The shipped test pairs' leaders stand with tracks that drift back by centimetres; replayed
    # as recorded, 14 of the 64 were touched by this controller (docs/model.md).
    sm, traj = _summary(load_scenario("pairs_test"), "constant:accel=2")
    assert len(sm) == 64 and not sm["collision"].any() and (sm["min_gap"] > 0).all()
    lv = traj.groupby("case")["lv_x"].diff().dropna()
    assert (lv >= 0).all()


HARD_BRAKE_8 = """
name: brake8
duration: 40
leader:
  kind: profile
  initial_speed: 15
  segments: [{{from: 5, until_stop: true, accel: -8}}, {{from: 20, to: 27, accel: 2}}]
follower: {{speed: 15, gap: 40}}
vehicle: {{reaction_time: {tr}}}
shield: {shield}
grid:
  follower.gap: [{gaps}]
  follower.speed: [5, 10, 15]
  leader.segments.0.from: [0.0, 0.5, 3, 7.3]
"""


@pytest.mark.parametrize("tr, gaps", [(1.5, "52, 60, 80, 120"), (0.5, "28, 35, 50, 80")])
def test_full_throttle_under_the_shield_behind_a_leader_braking_at_8(tmp_path, tr, gaps):
    # Safe starts: with b_L = 8, d_safe(15, 15) = 15 T_r + 225/8 - 225/16, below the smallest gap
    # (36.6 m at T_r = 1.5, 21.6 m at 0.5); the FV gains speed at +2 m/s^2 before the brake.
    text = HARD_BRAKE_8.format(tr=tr, gaps=gaps, shield="{leader_max_decel: 8}")
    s = load_scenario(write_scenario(tmp_path, text))
    sm, _ = _summary(s, "constant:accel=2")
    assert len(sm) == 48 and not sm["collision"].any() and (sm["min_gap"] > 0).all()
    bare, _ = _summary(s.model_copy(update={"shield": False}), "constant:accel=2")
    assert bare["collision"].all()


def test_assuming_too_soft_a_leader_brake_fails_with_a_short_reaction_time(tmp_path):
    # The paper's assumption (the leader brakes at most |a_min| = 4) behind an 8 m/s^2 brake: with
    # T_r = 1.5 s the reaction distance absorbs the surprise, with 0.5 s it does not.
    text = HARD_BRAKE_8.format(tr=0.5, gaps="28, 35, 50, 80", shield="true")
    sm, _ = _summary(load_scenario(write_scenario(tmp_path, text)), "constant:accel=2")
    assert sm["collision"].any()


def test_shield_settings_are_validated(tmp_path, cli):
    def text(shield):
        return HARD_BRAKE_8.format(tr=1.5, gaps="60", shield=shield)

    bad = write_scenario(tmp_path, text("{leader_max_decel: 2}"))
    r = cli("scenarios", "validate", str(bad))
    assert r.returncode == 2 and "leader_max_decel" in r.stderr and "Traceback" not in r.stderr
    bad = write_scenario(tmp_path, text("{rule: strict}"), "b.yaml")
    r = cli("scenarios", "validate", str(bad))
    assert r.returncode == 2 and "shield" in r.stderr and "Traceback" not in r.stderr
    ok = write_scenario(tmp_path, text("{rule: paper, leader_max_decel: 8}"), "c.yaml")
    assert load_scenario(ok).shield == ShieldConfig(rule="paper", leader_max_decel=8)


def test_baselines_come_with_and_without_the_shield():
    from sicontrol.controllers import with_bare_baselines

    assert with_bare_baselines(["idm", "idm:T=1.2", "idm:shield=on", "human"]) == [
        "idm", "idm:shield=off", "idm:T=1.2", "idm:T=1.2,shield=off", "idm:shield=on", "human"]
