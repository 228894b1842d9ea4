"""The residual action: a bounded correction, changed once per decision, to a car-following law
re-evaluated every physics step (sicontrol.loop.Residual, docs/model.md "Residual action")."""

import numpy as np
import pytest

from sicontrol.controllers import make_controller
from sicontrol.env import SignalisedIntersectionEnv, SignalisedIntersectionVectorEnv
from sicontrol.leaders import build_leader_traces
from sicontrol.loop import DecisionLoop, ObservationSpec, Residual
from sicontrol.rollout import rollout
from sicontrol.scenario import expand_cases, load_cases, load_scenario
from sicontrol.simulator import Simulator


def _sim(cases):
    cap = max(c.scenario.n_steps for c in cases)
    return Simulator(cases, build_leader_traces(cases, cap, cases[0].scenario.dt), capacity=cap)


@pytest.mark.parametrize("scenario, base", [("hard_brake", "idm"), ("signal_matrix", "idm"),
                                             ("signal_matrix", "gipps"),
                                             ("signal_matrix", "idm:T=1.0,s0=3")])
def test_a_zero_residual_drives_exactly_as_its_base_law(scenario, base):
    # The base law as a classical controller (every physics step, in rollout) is the second
    # method: with u = 0 for ever the residual stays 0 and the FV must follow the same track.
    cases = load_cases(scenario).cases[:12]
    sim = _sim(cases)
    loop = DecisionLoop(sim, None, 0.4, 0.25, ObservationSpec(), residual=Residual(base=base))
    loop.reset()
    ends = []
    while not sim.done.all():
        loop.step(np.zeros(sim.n))
        ends.append(sim.fv_x.copy())
    track = rollout(cases, make_controller(base)).trajectories
    for i, case in enumerate(cases):
        x = track[track["case"] == case.index]["fv_x"].to_numpy()[1:]  # row 0 is t = 0
        mine = np.array([e[i] for e in ends])[: len(x[9::10])]
        assert len(mine) > 10
        np.testing.assert_array_equal(mine, x[9::10][: len(mine)])


def test_the_residual_changes_by_max_change_within_its_span_and_adds_to_idm():
    cases = expand_cases(load_scenario("hard_brake"))  # a_min -4, a_max 2 m/s^2
    sim = _sim(cases * 4)
    loop = DecisionLoop(sim, None, 0.4, 0.25, residual=Residual(span=0.3))
    loop.reset()
    # from r = 0: u x 0.25, clipped to +-0.3
    assert loop.accelerations(np.array([0.5, 1.0, -1.0, -0.2])) == pytest.approx(
        [0.125, 0.25, -0.25, -0.05])
    loop.r = np.array([0.2, -0.2, 0.1, 0.0])
    assert loop.accelerations(np.array([1.0, -1.0, -0.2, 2.0])) == pytest.approx(
        [0.3, -0.3, 0.05, 0.25])
    # The first physics step's command is IDM by hand plus the residual: the FV at 11 m/s, 25 m
    # behind the LV (v0 15, T 1.5 s, s0 2 m, a 2, b 2 m/s^2, delta 4)
    loop.reset()
    s = sim.state
    v, gap, v_l = s.fv_v[0], s.gap[0], s.lv_v[0]
    assert (v, gap) == (11.0, 25.0)
    s_star = 2.0 + max(0.0, v * 1.5 + v * (v - v_l) / (2.0 * np.sqrt(4.0)))
    idm = 2.0 * (1.0 - (v / 15.0) ** 4 - (s_star / gap) ** 2)
    seen = []
    d = loop.step(np.array([1.0, -1.0, 0.0, 0.4]), on_step=lambda t, _: seen.append(t.a_cmd.copy()))
    assert loop.r == pytest.approx([0.25, -0.25, 0.0, 0.1])
    assert loop.repeat == 10 and d.stepped.all() and len(seen) == 10
    np.testing.assert_allclose(seen[0], idm + np.array([0.25, -0.25, 0.0, 0.1]), atol=1e-12)


def test_a_target_residual_moves_toward_u_times_span_by_at_most_max_change():
    # 'target': the action is the residual asked for (u x span), reached at up to max_change per
    # decision; by hand with span 1, max_change 0.25.
    cases = expand_cases(load_scenario("hard_brake"))
    sim = _sim(cases * 4)
    loop = DecisionLoop(sim, None, 0.4, 0.25, residual=Residual(span=1.0, action="target"))
    loop.reset()
    assert loop.accelerations(np.array([1.0, 0.1, -0.6, 3.0])) == pytest.approx(
        [0.25, 0.1, -0.25, 0.25])
    loop.r = np.array([0.9, -0.9, 0.3, 0.3])
    # u = 0 asks for the base law again: back toward 0, never past it
    assert loop.accelerations(np.array([1.0, 0.0, 0.0, 0.2])) == pytest.approx(
        [1.0, -0.65, 0.05, 0.2])
    # held at a target, the residual stays there: decisions of u = -0.5 from 0 reach -0.5, stay
    loop.reset()
    seen = []
    for _ in range(4):
        loop.step(np.full(sim.n, -0.5))
        seen.append(loop.r[0])
    assert seen == pytest.approx([-0.25, -0.5, -0.5, -0.5])
    # span 0.5, max_change 0.25: u = 0.8 asks for 0.4 (not 0.8); with max_change above span / 2
    # (0.3, 0.5 here) the residual still never leaves [-span, span], by any rounding
    sim = _sim(cases * 4)
    half = DecisionLoop(sim, None, 0.4, 0.25, residual=Residual(span=0.5, action="target"))
    half.reset()
    half.r = np.array([0.3, 0.3, -0.1, 0.0])
    assert half.accelerations(np.array([0.8, 1.0, -1.0, -0.3])) == pytest.approx(
        [0.4, 0.5, -0.35, -0.15])
    rng = np.random.default_rng(0)
    wide = DecisionLoop(_sim(cases * 64), None, 0.4, 0.5, residual=Residual(span=0.3,
                                                                          action="target"))
    wide.reset()
    for _ in range(50):
        wide.r = wide.accelerations(rng.uniform(-1.2, 1.2, 64))
        assert np.abs(wide.r).max() <= 0.3


def test_the_residual_is_added_to_the_base_law_on_every_physics_step_of_the_hold():
    # IDM re-evaluated on each step's own state (captured before the step), plus the residual
    # held over the decision; two decisions, the second changing r again
    from sicontrol.controllers import IDMParams, idm_acceleration
    cases = expand_cases(load_scenario("hard_brake"))
    sim = _sim(cases * 3)
    loop = DecisionLoop(sim, None, 0.4, 0.25, residual=Residual(span=1.0))
    loop.reset()
    p = IDMParams()
    expected, got = [], []

    def base_now():
        s = sim.state
        return idm_acceleration(s.fv_v, s.eff_gap, s.eff_v, p)

    for u in (np.array([1.0, -1.0, 0.5]), np.array([1.0, 0.5, -1.0])):
        r = np.clip(loop.r + u * 0.25, -1.0, 1.0)
        pending = [base_now()]

        def record(tr, _):
            expected.append(np.clip(pending[-1] + r, -4.0, 2.0))
            got.append(tr.a_cmd.copy())
            pending.append(base_now())
        loop.step(u, on_step=record)
    assert len(got) == 20
    np.testing.assert_allclose(np.array(got), np.array(expected), atol=1e-12)
    assert loop.r == pytest.approx([0.5, -0.125, -0.125])
    with pytest.raises(ValueError, match="normalised"):
        DecisionLoop(sim, None, 0.4, 0.25, normalised=False, residual=Residual())


def test_the_residual_is_observed_and_a_reset_slot_starts_from_zero():
    venv = SignalisedIntersectionVectorEnv(2, "hard_brake", decision_interval=0.4, max_change=0.25,
                                           residual={"span": 0.6})
    plain = SignalisedIntersectionVectorEnv(2, "hard_brake", decision_interval=0.4, max_change=0.25)
    assert venv.single_observation_space.shape[0] == plain.single_observation_space.shape[0] + 1
    obs, _ = venv.reset(seed=0)
    assert obs[:, -1].tolist() == [0.0, 0.0]
    for k in range(1, 5):  # +0.25 per decision up to the span of 0.6
        obs, *_ = venv.step(np.ones((2, 1), dtype=np.float32))
        assert obs[:, -1] == pytest.approx([min(0.25 * k, 0.6) / 0.6] * 2)
    # a checkpoint pickles the env: the residual, its bound and its base law go with it
    import cloudpickle
    copy = cloudpickle.loads(cloudpickle.dumps(venv))
    assert copy.loop.r.tolist() == [0.6, 0.6]
    u = np.array([[-1.0], [0.3]], dtype=np.float32)
    np.testing.assert_array_equal(copy.step(u)[0], venv.step(u)[0])
    assert copy.loop.r.tolist() == venv.loop.r.tolist() == pytest.approx([0.35, 0.6])
    venv.loop.reset([0])
    assert venv.loop.r.tolist() == [0.0, 0.6]
    assert venv.loop.observe()[:, -1] == pytest.approx([0.0, 1.0])
    # the single env too, across an episode's reset
    env = SignalisedIntersectionEnv("hard_brake", decision_interval=0.4, max_change=0.25,
                                    residual=Residual())
    env.reset(seed=1)
    env.step(np.array([1.0], dtype=np.float32))
    assert env.reset(seed=1)[0][-1] == 0.0


def test_an_unobserved_residual_leaves_the_observation_as_without_one():
    # `observed: false`: the same features as the plain env, value for value, while the residual
    # still acts (here +0.25 m/s^2 after one decision of u = 1 in 'change').
    venv = SignalisedIntersectionVectorEnv(2, "hard_brake", decision_interval=0.4, max_change=0.25,
                                           residual={"observed": False})
    plain = SignalisedIntersectionVectorEnv(2, "hard_brake", decision_interval=0.4, max_change=0.25)
    assert venv.single_observation_space.shape == plain.single_observation_space.shape
    np.testing.assert_array_equal(venv.reset(seed=0)[0], plain.reset(seed=0)[0])
    venv.step(np.ones((2, 1), dtype=np.float32))
    assert venv.loop.r.tolist() == [0.25, 0.25]
    assert venv.loop.observe().shape == plain.loop.observe().shape


@pytest.mark.parametrize("kwargs, match", [
    ({"residual": Residual()}, "needs max_change"),
    ({"residual": Residual(), "max_change": 0.25, "action_span": "effective"}, "'limits'"),
])
def test_residual_without_change_actions_or_over_the_effective_span_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SignalisedIntersectionEnv("hard_brake", decision_interval=0.4, **kwargs)


@pytest.mark.parametrize("base, match", [
    ("glosa", "car-following law"), ("constant", "car-following law"),
    ("human", "car-following law"), ("idm:shield=off", "shield: the shield is the scenario's"),
    ("idm:T=1.2,s0=-1", "s0: Input should be greater than or equal to 0"),
    ("idm:s0=1e12", "s0: Input should be less than or equal to 50"),
    ("idm:v0=80", "v0: Input should be less than or equal to 70"),
    ("nope", "unknown controller"),
])
def test_a_base_that_is_not_a_stateless_following_law_is_refused(base, match):
    with pytest.raises(ValueError, match=match):
        Residual(base=base)


def test_the_shipped_residual_files_reach_training_and_evaluation():
    from sicontrol.training.config import load_algo_config
    from sicontrol.training.run import make_env
    for name in ("ddpg-residual", "sac-residual", "td3-residual"):
        cfg = load_algo_config(name)
        assert cfg.residual == Residual(base="idm", span=1.0) and cfg.max_change == 0.25
        assert cfg.action_span == "limits"
    venv = make_env(cfg).venv  # building the training mix takes a while: the last file only
    venv.reset(seed=0)
    assert venv.loop.residual == cfg.residual
    assert venv.single_observation_space.shape[0] == cfg.observation.size + 1

    class Stub:  # a policy that always asks for +1: its residual climbs to the span
        name, observation, decision_interval, max_change = "stub", ObservationSpec(), 0.4, 0.25
        residual = Residual(span=0.5)

        def actions(self, obs):
            assert obs.shape[1] == ObservationSpec().size + 1
            return np.ones(len(obs))

    cases = expand_cases(load_scenario("hard_brake"))
    with_r = rollout(cases, Stub()).trajectories
    idm = rollout(cases, make_controller("idm")).trajectories
    # the first decision sets r = 0.25: the first step's command is IDM's from the same state + 0.25
    assert with_r["fv_a_cmd"].iloc[1] == pytest.approx(idm["fv_a_cmd"].iloc[1] + 0.25)
