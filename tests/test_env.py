from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sicontrol
from sicontrol.env import SignalisedIntersectionEnv
from sicontrol.loop import accel_to_action, action_to_accel
from sicontrol.scenario import load_scenario


def test_action_mapping_is_piecewise():
    u = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    assert action_to_accel(u, -4.0, 2.0).tolist() == [-4.0, -2.0, 0.0, 1.0, 2.0]
    assert accel_to_action(action_to_accel(u, -4.0, 2.0), -4.0, 2.0) == pytest.approx(u)


@pytest.mark.parametrize("scenario", ["ou_leader", "hard_brake", "signal_matrix"])
def test_checkers_pass(scenario):
    check_env(SignalisedIntersectionEnv(scenario))
    sb3_check_env(SignalisedIntersectionEnv(scenario))


def test_make_with_default_and_scenario_object():
    env = gym.make(sicontrol.ENV_ID)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env2 = gym.make(sicontrol.ENV_ID, scenario=load_scenario("hard_brake"))
    obs, _ = env2.reset(seed=0)
    # hard_brake: v = 11 of 15, dv = 0, gap 25 of 200; no signal -> d_tl reads the range, light 0
    assert obs.tolist() == pytest.approx([11 / 15, 0.0, 25 / 200, 1.0, 0, 0, 0])


def test_reset_seed_reproduces_episode_and_picks_cases():
    env = SignalisedIntersectionEnv("ou_leader")
    runs = []
    for _ in range(2):
        obs, info = env.reset(seed=5)
        traj = [obs]
        for _ in range(50):
            traj.append(env.step(np.array([0.3], dtype=np.float32))[0])
        runs.append((info["case"], np.array(traj)))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])
    # Cases are drawn uniformly from the 40: 30 seeded draws pick the same cases as the env's
    # generator would (gymnasium's seeding), and those are many distinct ones.
    from gymnasium.utils import seeding
    picked = [env.reset(seed=s)[1]["case"] for s in range(30)]
    expected = [int(seeding.np_random(s)[0].integers(40)) for s in range(30)]
    assert picked == expected and len(set(picked)) >= 15


def test_info_and_signal_features():
    env = SignalisedIntersectionEnv("signal_matrix", observation={"spat": True})
    obs, _ = env.reset(options={"case": 8})   # offsets vary slowest: offset 5 s, green, 11 s left
    assert obs[4:7].tolist() == [1, 0, 0] and obs[7] == pytest.approx(11 / 45)
    _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
    assert info["accel"] == pytest.approx(2.0) and info["light"] == "green"
    assert not info["shield"] and not info["collision"] and not (term or trunc)


def test_spat_reads_seconds_under_any_plan():
    # long_cycle: green 20 or 35 s, amber 4, red 36 or 51 s. Case 0 (20/4/36, offset 0) starts with
    # 20 s of green left in a 60 s cycle; case 119 (35/4/51, offset 50) 11 s into the red, with
    # 40 s of it left in a 90 s cycle.
    seconds = SignalisedIntersectionEnv("stress/long_cycle",
                                        observation={"spat": True, "spat_scale": 45.0})
    cycle = SignalisedIntersectionEnv("stress/long_cycle", observation={"spat": True})
    for case, left, period in ((0, 20.0, 60.0), (119, 40.0, 90.0)):
        obs_s, _ = seconds.reset(options={"case": case})
        obs_c, _ = cycle.reset(options={"case": case})
        assert obs_s[7] == pytest.approx(left / 45.0) and obs_c[7] == pytest.approx(left / period)
    # Under the shipped 45 s plan, 45 s and the cycle give the same numbers, step for step.
    a = SignalisedIntersectionEnv("signal_matrix", observation={"spat": True, "spat_scale": 45.0})
    b = SignalisedIntersectionEnv("signal_matrix", observation={"spat": True})
    oa, _ = a.reset(options={"case": 21})
    ob, _ = b.reset(options={"case": 21})
    for _ in range(60):
        assert oa.tobytes() == ob.tobytes()
        oa = a.step(np.array([0.3], dtype=np.float32))[0]
        ob = b.step(np.array([0.3], dtype=np.float32))[0]


def test_log_distance_to_the_line_feature():
    obs_all = {"spat": True, "previous_acceleration": True, "line_log_distance": True}
    env = SignalisedIntersectionEnv("signal_matrix", observation=obs_all)
    obs, _ = env.reset(options={"case": 8})   # 350 m out: beyond the 200 m range, reads the range
    assert obs.shape == (10,) and obs[9] == pytest.approx(1.0)
    # The same case without the feature observes the same first nine values
    base, _ = SignalisedIntersectionEnv("signal_matrix", observation=obs_all | {
        "line_log_distance": False}).reset(options={"case": 8})
    assert base.tolist() == obs[:9].tolist()
    # 5 m before the line: log(6)/log(201) = 1.7918/5.3033; past the line it reads the range
    sim = env.loop.sim
    sim.state.fv_x[:] = -5.0
    assert env.loop.observe()[0, 9] == pytest.approx(1.791759 / 5.303305, rel=1e-6)
    sim.state.fv_x[:] = 3.0
    assert env.loop.observe()[0, 9] == pytest.approx(1.0)
    # without a signal (hard_brake) it reads the range too
    obs, _ = SignalisedIntersectionEnv("hard_brake", observation=obs_all).reset(seed=0)
    assert obs[9] == pytest.approx(1.0) and obs[3] == pytest.approx(1.0)


def test_shipped_algorithm_files_observe_the_log_distance():
    from sicontrol.training.config import load_algo_config

    for algo in ("ddpg", "sac", "td3", "ddpg-eco"):
        spec = load_algo_config(algo).observation
        assert spec.line_log_distance and spec.size == 10, algo
    for algo in ("paper-ddpg", "paper-sac"):  # the paper's state, unchanged
        assert load_algo_config(algo).observation.size == 7, algo


def test_collision_terminates_without_shield():
    scenario = load_scenario("hard_brake").model_copy(update={"shield": False})
    env = SignalisedIntersectionEnv(scenario)
    env.reset(seed=0)
    for _ in range(10000):
        _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        if term or trunc:
            break
    assert term and info["collision"] and info["gap"] <= 0


def test_reward_through_the_registry_with_terms_in_info():
    env = SignalisedIntersectionEnv("hard_brake")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    parts = [v for k, v in info.items() if k.startswith("r_")]
    assert len(parts) == 7 and reward == pytest.approx(sum(parts))
    # a = 1 m/s^2 applied: 0.3 * -sqrt(1/2); jerk 25 m/s^3: 2 * -(25/150)^(1/4)
    assert info["r_acceleration"] == pytest.approx(-0.3 * np.sqrt(0.5))
    assert info["r_jerk"] == pytest.approx(-2 * (25 / 150) ** 0.25)
    env0 = SignalisedIntersectionEnv("hard_brake", rewards=lambda tr: {"reward": np.zeros(1)})
    env0.reset(seed=0)
    assert env0.step(np.array([0.5], dtype=np.float32))[1] == 0.0


def test_change_actions():
    from sicontrol.loop import DecisionLoop
    from sicontrol.scenario import expand_cases
    from sicontrol.simulator import Simulator
    cases = expand_cases(load_scenario("hard_brake"))
    sim = Simulator(cases * 3)
    sim.fv_a = np.array([-1.0, 1.5, -3.5])
    # u = 0.5 of 1 m/s^2 per decision from -1: -0.5; clipped at the limits
    change = DecisionLoop(sim, max_change=1.0)
    assert change.accelerations(np.array([0.5, 1.0, -1.0])).tolist() == [-0.5, 2.0, -4.0]
    direct = DecisionLoop(sim)
    assert direct.accelerations(np.array([0.5, 1.0, -1.0])).tolist() == [1.0, 2.0, -4.0]
    env = SignalisedIntersectionEnv("hard_brake", decision_interval=0.4, max_change=1.0)
    env.reset(seed=0)
    for expected in (0.5, 1.0, 1.5):
        _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
        assert info["accel"] == pytest.approx(expected)


def test_effective_change_actions_span_only_changes_that_take_effect():
    from sicontrol.loop import DecisionLoop
    from sicontrol.scenario import expand_cases
    from sicontrol.simulator import Simulator
    cases = expand_cases(load_scenario("hard_brake"))  # a_min -4, a_max 2 m/s^2; dt 0.04 s
    sim = Simulator(cases * 4)
    # standing; at 0.2 m/s (-0.5 m/s^2 stops it at the end of a 0.4 s hold) from 0 and from -1;
    # at 5 m/s from -3.5 (a_min binds)
    sim.fv_v[:] = [0.0, 0.2, 0.2, 5.0]
    sim.fv_a[:] = [0.0, 0.0, -1.0, -3.5]
    loop = DecisionLoop(sim, decision_interval=0.4, max_change=1.0, action_span="effective")
    spans = {-1.0: [0.0, -0.5, -0.5, -4.0], 0.0: [0.5, 0.25, -0.25, -3.25], 1.0: [1.0, 1.0, 0.0, -2.5]}
    for u, expected in spans.items():
        assert loop.accelerations(np.full(4, u)) == pytest.approx(expected)
    # where the limits and the stop bind nowhere it is u x max_change, as 'limits' is
    sim.fv_v[:], sim.fv_a[:] = 5.0, 0.0
    limits = DecisionLoop(sim, decision_interval=0.4, max_change=1.0)
    u = np.array([-1.0, -0.3, 0.4, 1.0])
    assert loop.accelerations(u) == pytest.approx(limits.accelerations(u))
    with pytest.raises(ValueError, match="max_change"):
        DecisionLoop(sim, action_span="effective")


def test_the_action_span_reaches_training_and_evaluation():
    # Standing, u = -0.5 asks for 0.25 m/s^2 under 'effective' (span [0, 1]) and -0.5 under
    # 'limits' (applied as 0); the training env and a policy's rollout both take the config's span.
    from sicontrol.loop import ObservationSpec
    from sicontrol.rollout import rollout
    from sicontrol.scenario import expand_cases
    from sicontrol.training.config import load_algo_config
    from sicontrol.training.run import make_env
    cfg = load_algo_config("ddpg-pure").model_copy(update={"action_span": "effective", "n_envs": 2})
    venv = make_env(cfg).venv
    venv.reset(seed=0)
    sim = venv.loop.sim
    sim.fv_v[:], sim.fv_a[:] = 0.0, 0.0
    assert venv.loop.accelerations(np.full(2, -0.5)) == pytest.approx([0.25, 0.25])
    s = load_scenario("hard_brake")
    standing = s.model_copy(update={"follower": s.follower.model_copy(update={"speed": 0.0})})
    cases = expand_cases(standing)

    class Stub:
        name, observation, decision_interval, max_change = "stub", ObservationSpec(), 0.4, 1.0

        def __init__(self, span):
            self.action_span = span

        def actions(self, obs):
            return np.full(len(obs), -0.5)

    # row 0 is the initial state; row 1 the first step's command
    first = {span: rollout(cases, Stub(span)).trajectories["fv_a_cmd"].iloc[1]
             for span in ("limits", "effective")}
    assert first["effective"] == pytest.approx(0.25) and first["limits"] <= 0.0
    with pytest.raises(ValueError, match="'limits' or 'effective'"):
        SignalisedIntersectionEnv("hard_brake", max_change=1.0, action_span="effectve")
    with pytest.raises(ValueError, match="max_change"):  # at construction, not the first reset
        SignalisedIntersectionEnv("hard_brake", action_span="effective")


@pytest.mark.parametrize("span, distinct", [("limits", 1), ("effective", 3)])
def test_at_a_standstill_braking_actions_differ_only_with_the_effective_span(span, distinct):
    # Standing, every u <= 0 applies 0 m/s^2 under 'limits' (the FV cannot roll back), so three
    # braking actions end the decision in one state; under 'effective' u = -1 stands and the
    # others move off, each differently.
    ends = []
    for u in (-1.0, -0.6, -0.2):
        env = SignalisedIntersectionEnv("hard_brake", decision_interval=0.4, max_change=1.0,
                                        action_span=span)
        env.reset(options={"case": 0})
        sim = env.loop.sim
        sim.fv_v[:], sim.fv_a[:] = 0.0, 0.0
        env.step(np.array([u], dtype=np.float32))
        ends.append((round(float(sim.fv_x[0]), 9), round(float(sim.fv_v[0]), 9)))
    assert len(set(ends)) == distinct
    assert ends[0][1] == 0.0  # u = -1 keeps it standing under either span


def test_stop_deceleration_feature():
    """v^2 / (2 max(d_tl - margin, 0.5)) / |a_min|, at most 2; 0 with no line in range."""
    obs_all = {"spat": True, "previous_acceleration": True, "line_log_distance": True,
               "line_stop_decel": 2.0}
    env = SignalisedIntersectionEnv("signal_matrix", observation=obs_all)
    obs, _ = env.reset(options={"case": 8})  # 350 m out: no line in range
    assert obs.shape == (11,) and obs[10] == 0.0
    sim = env.loop.sim
    # 12 m/s, 20 m before the line: 144 / (2 * 18) = 4 m/s^2 = |a_min| -> 1
    sim.state.fv_x[:], sim.state.fv_v[:] = -20.0, 12.0
    assert env.loop.observe()[0, 10] == pytest.approx(1.0)
    # 3 m/s, 6 m before: 9 / 8 / 4
    sim.state.fv_x[:], sim.state.fv_v[:] = -6.0, 3.0
    assert env.loop.observe()[0, 10] == pytest.approx(9 / 8 / 4)
    # inside the margin the room is 0.5 m: 1 m/s, 1 m before: 1 / 1 / 4; fast there: capped at 2
    sim.state.fv_x[:], sim.state.fv_v[:] = -1.0, 1.0
    assert env.loop.observe()[0, 10] == pytest.approx(0.25)
    sim.state.fv_v[:] = 10.0
    assert env.loop.observe()[0, 10] == pytest.approx(2.0)
    sim.state.fv_x[:] = 3.0  # past the line
    assert env.loop.observe()[0, 10] == 0.0
    obs, _ = SignalisedIntersectionEnv("hard_brake", observation=obs_all).reset(seed=0)
    assert obs[10] == 0.0  # no signal


def test_stop_deceleration_feature_alone_follows_the_paper_state():
    env = SignalisedIntersectionEnv("signal_matrix", observation={"line_stop_decel": 0.0})
    env.reset(options={"case": 8})
    sim = env.loop.sim
    sim.state.fv_x[:], sim.state.fv_v[:] = -10.0, 4.0  # margin 0: 16 / 20 / 4
    obs = env.loop.observe()
    assert obs.shape == (1, 8) and obs[0, 7] == pytest.approx(0.2)
    assert obs[0, 3] == pytest.approx(10 / 200)  # the paper's d_tl / R, unchanged


@pytest.mark.parametrize("field, values, expected", [
    ("line_stop_decel", ("-1", "1000", ".inf"), ""),
    ("spat_scale", ("0", "-45", ".inf", ".nan", "week", "true", "4000"), "0 < s <= 3600")])
def test_observation_option_out_of_range_is_refused(tmp_path, field, values, expected):
    from sicontrol.inputs import InputError
    from sicontrol.training.config import load_algo_config

    text = Path("algos/ddpg.yaml").read_text()
    for bad in values:
        cfg = tmp_path / "bad.yaml"
        cfg.write_text(text.replace("line_log_distance: true}",
                                    f"line_log_distance: true, {field}: {bad}}}"))
        with pytest.raises(InputError) as err:
            load_algo_config(str(cfg))
        assert f"observation.{field}" in str(err.value) and "bad.yaml: line" in str(err.value)
        assert expected in str(err.value)
