import json
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from sicontrol.env import SignalisedIntersectionEnv
from sicontrol.experiments.competence import TUNED_IDM
from sicontrol.metrics import summarize
from sicontrol.rewards import CompositeReward, resolve_rewards
from sicontrol.rollout import rollout
from sicontrol.scenario import expand_cases, load_scenario
from sicontrol.training.algorithms import algorithm_class
from sicontrol.training.config import load_algo_config
from sicontrol.training.policy import TrainedPolicy
from sicontrol.training.run import load_run_config

from conftest import cli_env


SMALL = """algo: {algo}
scenario: signal_matrix
rewards: rewards_learning.yaml
decision_interval: 0.4
total_timesteps: {steps}
seed: 3
checkpoint_every: 100
reward_scale: 0.1
observation: {{spat: true, previous_acceleration: true}}
hyperparameters:
  actor_learning_rate: 1.0e-3
  critic_learning_rate: 1.5e-3
  gamma: 0.99
  batch_size: 32
  tau: 0.005
  buffer_size: 5000
  net_arch: [16, 16]
  learning_starts: 50
{extra}
"""
EXTRA = {"ddpg": "noise: {initial_variance: 3.0, decay: 0.0005}",
         "td3": "noise: {initial_variance: 3.0, decay: 0.0005}",
         "sac": "entropy: {initial_log_alpha: -2.0, target_entropy: -2.0, learning_rate: 1.0e-3}"}


def small_config(tmp_path, algo="ddpg", steps=300, extra=None):
    p = tmp_path / f"{algo}.yaml"
    p.write_text(SMALL.format(algo=algo, steps=steps, extra=EXTRA[algo] if extra is None else extra))
    return p


def train(cli, tmp_path, config, name, *more):
    return cli("train", "--config", str(config), "--name", name, *more, cwd=tmp_path)


@pytest.mark.parametrize("algo, n_envs", [("ddpg", 1), ("sac", 1), ("td3", 1),
                                          ("ddpg", 4), ("sac", 4), ("td3", 4)])
def test_smoke_training_writes_a_loadable_run(cli, tmp_path, algo, n_envs):
    r = train(cli, tmp_path, small_config(tmp_path, algo, steps=300 * n_envs), "run",
              "--n-envs", str(n_envs))
    assert r.returncode == 0, r.stderr
    run = tmp_path / "runs" / "run"
    for f in ("config.yaml", "model.zip", "progress.csv", "training_curve.png",
              "checkpoints/model.zip", "checkpoints/replay_buffer.pkl"):
        assert (run / f).exists(), f
    assert any((run / "tb").iterdir())
    progress = pd.read_csv(run / "progress.csv")
    assert len(progress) >= 1 and {"return", "length", "sum_efficiency", "collision",
                                   "red_violation", "shield_steps"} <= set(progress.columns)
    config = load_run_config(run)
    assert config.algo == algo and config.seed == 3 and config.n_envs == n_envs
    model = algorithm_class(algo).load(run / "model.zip", device="cpu")
    assert model.num_timesteps >= 300 and model.replay_buffer is None or model.n_envs == n_envs
    # The lean actor (numpy layers from the weights) is SB3's deterministic policy
    policy = TrainedPolicy(run, config)
    obs = np.random.default_rng(0).uniform(-1.5, 1.5, (200, 9)).astype(np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    assert np.allclose(policy.actions(obs), expected.reshape(-1), atol=2e-6)


def test_shipped_config_trains_with_several_envs(cli, tmp_path):
    """The command a user tries first: a shipped config with --n-envs (it used to crash)."""
    r = cli("train", "--algo", "ddpg", "--n-envs", "2", "--timesteps", "2400", "--name", "run",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    state = json.loads((tmp_path / "runs" / "run" / "checkpoints" / "state.json").read_text())
    assert state["num_timesteps"] == 2400


@pytest.mark.parametrize("interval, change", [(0.04, None), (0.4, 1.0)])
def test_policy_rollout_equals_the_single_env(cli, tmp_path, interval, change):
    """Batched evaluation through the loop and the gymnasium env give the same episode, every
    column at every decision (every physics step when a decision is one step)."""
    text = small_config(tmp_path).read_text().replace("decision_interval: 0.4",
                                                      f"decision_interval: {interval}")
    if change:
        text += f"max_change: {change}\n"
    (tmp_path / "c.yaml").write_text(text)
    r = train(cli, tmp_path, tmp_path / "c.yaml", "run")
    assert r.returncode == 0, r.stderr
    run = tmp_path / "runs" / "run"
    config = load_run_config(run)
    policy = TrainedPolicy(run, config)
    scenario = load_scenario("signal_matrix")
    rewards = resolve_rewards("rewards_learning.yaml", scenario)
    cases = expand_cases(scenario)[::25]
    traj = rollout(cases, policy, reward=CompositeReward(rewards)).trajectories
    repeat = round(interval / scenario.dt)
    for case in cases:
        rows = traj[traj["case"] == case.index].reset_index(drop=True)
        env = SignalisedIntersectionEnv(scenario, rewards=rewards, observation=config.observation,
                                        decision_interval=interval, max_change=change)
        obs, _ = env.reset(options={"case": case})
        k, done = 0, False
        while not done:
            obs, reward, term, trunc, info = env.step(policy.actions(obs[None]))
            k = int(env.sim.k[0])
            row = rows.iloc[k]
            s = env.sim.state
            for col in ("fv_x", "fv_v", "fv_a", "lv_x", "lv_v", "lv_a", "gap", "dv", "ttc", "d_tl"):
                assert getattr(s, col)[0] == row[col] or np.isnan(row[col]), (case.index, k, col)
            held = rows.iloc[k - repeat + 1 if not (term or trunc) else k - (k - 1) % repeat: k + 1]
            assert reward == pytest.approx(held["reward"].sum(), rel=1e-12, abs=1e-12)
            assert info["jerk"] == row["jerk"] and info["accel_cmd"] == row["fv_a_cmd"]
            assert info["shield"] == held["shield"].any()
            done = term or trunc
        assert k == len(rows) - 1  # the env ended on the batch's last row


def test_resume_continues_the_step_counter(cli, tmp_path):
    config = small_config(tmp_path, steps=400)
    assert train(cli, tmp_path, config, "run").returncode == 0
    run = tmp_path / "runs" / "run"
    state = json.loads((run / "checkpoints" / "state.json").read_text())
    assert state["num_timesteps"] == 400
    # Raise the target and resume: the counter goes on from 400, the buffer is kept
    import yaml
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["algorithm"]["total_timesteps"] = 800
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    r = cli("train", "--resume", str(run), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    state = json.loads((run / "checkpoints" / "state.json").read_text())
    assert state["num_timesteps"] == 800
    progress = pd.read_csv(run / "progress.csv")
    episodes = progress["episode"].tolist()
    assert episodes == list(range(1, len(episodes) + 1)) and progress["timesteps"].max() > 400


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])  # Ctrl-C; a scheduler's stop
def test_a_stop_signal_leaves_a_loadable_checkpoint(tmp_path, sig):
    config = small_config(tmp_path, steps=200000)
    env = cli_env()
    proc = subprocess.Popen([sys.executable, "-m", "sicontrol.cli", "train", "--config", str(config),
                             "--name", "run"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    run = tmp_path / "runs" / "run"
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "checkpoints" / "state.json").exists():
        time.sleep(0.5)
    time.sleep(2)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in out
    state = json.loads((run / "checkpoints" / "state.json").read_text())
    assert 0 < state["num_timesteps"] < 200000
    config = load_run_config(run)
    TrainedPolicy(run, config)          # the checkpoint loads
    assert not (run / "model.zip").exists()


def test_same_seed_same_results(cli, tmp_path):
    config = small_config(tmp_path, steps=300)
    for name in ("a", "b"):
        assert train(cli, tmp_path, config, name).returncode == 0
    a = (tmp_path / "runs" / "a" / "progress.csv").read_text()
    b = (tmp_path / "runs" / "b" / "progress.csv").read_text()
    assert a == b and len(a.splitlines()) > 1
    cases = expand_cases(load_scenario("hard_brake"))
    sums = []
    for name in ("a", "b"):
        run = tmp_path / "runs" / name
        sums.append(summarize(rollout(cases, TrainedPolicy(run, load_run_config(run))).trajectories,
                              cases))
    pd.testing.assert_frame_equal(sums[0], sums[1])


@pytest.mark.parametrize("extra, field", [
    (EXTRA["ddpg"] + "\nsb3: {warp_speed: 9}", "sb3.warp_speed"),
    (EXTRA["ddpg"] + "\ncolour: red", "colour"),
    ("entropy: {initial_log_alpha: -2.0, target_entropy: -2.0, learning_rate: 1.0e-3}", "entropy"),
    (EXTRA["ddpg"] + "\naction_span: effective", "action_span"),  # it needs max_change
    (EXTRA["ddpg"] + "\nmax_change: 1.0\naction_span: widest", "action_span"),
    (EXTRA["ddpg"] + "\nsmoothness: {temporal: -1}", "smoothness.temporal"),
    (EXTRA["ddpg"] + "\nsmoothness: {temporal: .inf}", "smoothness.temporal"),
    (EXTRA["ddpg"] + "\nsmoothness: {spatial: 1, spatial_sd: 0}", "smoothness.spatial_sd"),
    (EXTRA["ddpg"] + "\nsmoothness: {temporal: 1}\nsb3: {n_steps: 3}", "smoothness.temporal"),
    (EXTRA["ddpg"] + "\npre_tanh_penalty: -0.01", "pre_tanh_penalty"),
    (EXTRA["ddpg"] + "\npre_tanh_penalty: .nan", "pre_tanh_penalty"),
    (EXTRA["ddpg"] + "\nsb3: {pre_tanh_penalty: 0.1}", "sb3.pre_tanh_penalty"),
    (EXTRA["ddpg"] + "\nresidual: {span: 1.0}", "needs max_change"),
    (EXTRA["ddpg"] + "\nmax_change: 0.25\nresidual: {base: glosa}", "residual.base"),
    (EXTRA["ddpg"] + "\nmax_change: 0.25\nresidual: {base: 'idm:T=-1'}", "residual.base"),
    (EXTRA["ddpg"] + "\nmax_change: 0.25\nresidual: {span: 0}", "residual.span"),
    (EXTRA["ddpg"] + "\nmax_change: 0.25\nresidual: {span: .inf}", "residual.span"),
])
def test_bad_config_exits_2(cli, tmp_path, extra, field):
    r = train(cli, tmp_path, small_config(tmp_path, extra=extra), "run")
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "runs" / "run").exists()


@pytest.mark.parametrize("suffix", ["", "-pure"])
def test_shipped_configs_hold_the_papers_hyperparameters(suffix):
    ddpg = load_algo_config("ddpg" + suffix)
    h = ddpg.hyperparameters
    assert (h.actor_learning_rate, h.critic_learning_rate, h.gamma, h.batch_size, h.buffer_size,
            h.net_arch) == (1e-3, 1.5e-3, 0.99, 256, 150000, [30, 30, 30])
    assert (ddpg.noise.initial_variance, ddpg.noise.decay) == (3.0, 0.0005)
    sac = load_algo_config("sac" + suffix)
    assert (sac.hyperparameters.actor_learning_rate, sac.hyperparameters.critic_learning_rate,
            sac.hyperparameters.buffer_size) == (1e-3, 2e-3, 300000)
    assert sac.entropy.target_entropy == -2 and sac.entropy.initial_log_alpha == -2
    td3 = load_algo_config("td3" + suffix)      # its SB3 pass-through keys are accepted
    assert td3.sb3 == {"policy_delay": 2, "target_policy_noise": 0.2, "target_noise_clip": 0.5}
    for cfg in (ddpg, sac, td3):
        assert cfg.max_change == 1.0 and cfg.decision_interval == 0.4


def test_algo_names_the_direct_residual_and_pure_names_no_base_law():
    """`--algo ddpg|sac|td3` is the recipe docs/results.md shows competent: a correction of at most
    0.5 m/s^2 set directly on the tuned IDM, 10,000 decisions, selection held to IDM's pace; the
    `-pure` files act alone on the change of acceleration for 20,000 (docs/training.md)."""
    for algo in ("ddpg", "sac", "td3"):
        default, pure = load_algo_config(algo), load_algo_config(f"{algo}-pure")
        assert default.algo == pure.algo == algo
        assert (default.residual.base, default.residual.span, default.residual.action) == (
            TUNED_IDM, 0.5, "target")
        assert default.max_change >= 2 * default.residual.span  # set directly: the clip never binds
        assert default.total_timesteps == 10000 and default.selection.pace
        assert default.selection.trained_only and default.action_span == "limits"
        assert default.pre_tanh_penalty == (0.0 if algo == "sac" else 0.1)
        assert pure.residual is None and pure.total_timesteps == 20000
        assert not pure.selection.pace and pure.pre_tanh_penalty == 0.0
    assert load_algo_config("td3-pure").action_span == "effective"
    assert load_algo_config("ddpg-pure").action_span == "limits"
    assert load_algo_config("sac-pure").action_span == "limits"


@pytest.mark.parametrize("algo", ["ddpg", "sac"])
def test_learning_rates_fall_linearly_to_the_final_fraction(tmp_path, algo):
    from sicontrol.training.run import build_model, make_env
    path = small_config(tmp_path, algo, extra=EXTRA[algo] + "\n")
    text = path.read_text().replace("learning_starts: 50", "learning_starts: 50\n  "
                                    "final_learning_rate_fraction: 0.25")
    path.write_text(text)
    config = load_algo_config(path)
    model = build_model(config, make_env(config), tmp_path)
    from stable_baselines3.common.logger import configure
    model.set_logger(configure(None, []))
    optimizers = [model.actor.optimizer, model.critic.optimizer]
    if algo == "sac":
        optimizers.append(model.ent_coef_optimizer)
    # Half-way (progress_remaining 0.5) the factor is 0.25 + 0.75 * 0.5 = 0.625 of each start rate;
    # SAC's temperature rate is not scheduled.
    for remaining, factor in ((1.0, 1.0), (0.5, 0.625), (0.0, 0.25)):
        model._current_progress_remaining = remaining
        model._update_learning_rate(optimizers)
        lrs = [opt.param_groups[0]["lr"] for opt in optimizers]
        assert lrs[0] == pytest.approx(1e-3 * factor, rel=1e-12)
        assert lrs[1] == pytest.approx(1.5e-3 * factor, rel=1e-12)
        if algo == "sac":
            assert lrs[2] == 1e-3


def test_a_schedule_over_timesteps_with_an_episode_limit_is_warned(tmp_path):
    from sicontrol.inputs import InputWarning
    from sicontrol.training.config import check_training_inputs
    path = small_config(tmp_path, "ddpg", extra=EXTRA["ddpg"] + "\ntotal_episodes: 5")
    path.write_text(path.read_text().replace(
        "learning_starts: 50", "learning_starts: 50\n  final_learning_rate_fraction: 0.5"))
    with pytest.warns(InputWarning) as record:
        check_training_inputs(load_algo_config(path))
    w = [r.message for r in record if "total_episodes" in str(r.message)]
    assert len(w) == 1 and w[0].field == "hyperparameters.final_learning_rate_fraction"
    assert w[0].line is not None and "300 decisions" in w[0].message


@pytest.mark.parametrize("block, warned", [("smoothness: {}", True),
                                            ("smoothness: {temporal: 0, spatial_sd: 0.1}", True),
                                            ("smoothness: {spatial: 0.5}", False),
                                            ("smoothness: null", False)])
def test_a_smoothness_block_that_does_nothing_is_warned(tmp_path, block, warned):
    import warnings

    from sicontrol.inputs import InputWarning
    from sicontrol.training.config import check_training_inputs
    path = small_config(tmp_path, "ddpg", extra=EXTRA["ddpg"] + "\n" + block)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        check_training_inputs(load_algo_config(path))
    w = [r.message for r in record if isinstance(r.message, InputWarning)
         and r.message.field == "smoothness"]
    assert len(w) == int(warned)
    if warned:
        assert "regulariser is off" in w[0].message
        assert w[0].line == path.read_text().splitlines().index(block) + 1


@pytest.mark.parametrize("bad", ["1.5", "-0.1", ".nan", "fast"])
def test_a_bad_final_learning_rate_fraction_names_file_line_and_field(tmp_path, bad):
    from sicontrol.inputs import InputError
    path = small_config(tmp_path, "ddpg")
    path.write_text(path.read_text().replace(
        "learning_starts: 50", f"learning_starts: 50\n  final_learning_rate_fraction: {bad}"))
    with pytest.raises(InputError) as err:
        load_algo_config(path)
    msg = str(err.value)
    assert "hyperparameters.final_learning_rate_fraction" in msg and "ddpg.yaml: line 19" in msg  # the line written above


def _model_with_replay(tmp_path, algo, smoothness, more=""):
    """A small model whose replay buffer holds 400 random transitions (no training yet)."""
    from stable_baselines3.common.logger import configure

    from sicontrol.training.run import build_model, make_env
    path = small_config(tmp_path, algo, extra=EXTRA[algo] + f"\nsmoothness: {smoothness}\n{more}")
    config = load_algo_config(path)
    model = build_model(config, make_env(config), tmp_path)
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    d = model.observation_space.shape[0]
    for _ in range(400):
        obs = rng.uniform(0, 2, (1, d)).astype(np.float32)
        model.replay_buffer.add(obs, rng.uniform(0, 2, (1, d)).astype(np.float32),
                                rng.uniform(-1, 1, (1, 1)).astype(np.float32), np.zeros(1),
                                np.zeros(1), [{}])
    return model


def _mean_step(model):
    """Mean |mu(s) - mu(s')| over the whole buffer (one action dimension)."""
    import torch as th
    n = model.replay_buffer.size()
    obs = th.as_tensor(model.replay_buffer.observations[:n, 0])
    nxt = th.as_tensor(model.replay_buffer.next_observations[:n, 0])
    with th.no_grad():
        return float((model._mean_action(obs) - model._mean_action(nxt)).abs().mean())


@pytest.mark.parametrize("algo", ["ddpg", "sac"])
def test_the_temporal_smoothness_term_alone_drives_consecutive_actions_together(tmp_path, algo):
    # Optimiser steps with no loss of their own: only the pre-step hook gives a gradient, so the
    # actor descends ||mu(s) - mu(s')|| alone and consecutive actions must draw together.
    model = _model_with_replay(tmp_path, algo, "{temporal: 1.0}")
    before = _mean_step(model)
    for _ in range(300):
        model.actor.optimizer.zero_grad()
        model.actor.optimizer.step()
    assert before > 0.01 and _mean_step(model) < 0.2 * before


def test_without_smoothness_the_actor_step_adds_no_gradient(tmp_path):
    import torch as th
    model = _model_with_replay(tmp_path, "ddpg", "null")
    weights = [p.detach().clone() for p in model.actor.parameters()]
    model.actor.optimizer.zero_grad()
    model.actor.optimizer.step()
    assert all(th.equal(a, b) for a, b in zip(weights, model.actor.parameters()))


def _hook_gradient_and_its_batch(model):
    """The gradient the regulariser hook adds to each actor weight (on top of an actor-loss
    gradient of 0.25 already there), and the replay batch it drew, drawn again with the same
    seeds (the test recomputes the terms on it)."""
    import torch as th
    params = list(model.actor.parameters())
    for p in params:
        p.grad = th.full_like(p, 0.25)
    np.random.seed(5), th.manual_seed(5)
    model._add_regulariser_gradient(model.actor.optimizer, (), {})
    hook = [p.grad - 0.25 for p in params]
    np.random.seed(5), th.manual_seed(5)
    return params, hook, model.replay_buffer.sample(model.batch_size)


def _assert_same_gradients(hook, expected, atol=1e-7, rtol=1e-5):
    import torch as th
    assert sum(x is not None for x in expected) >= 4
    for g, x in zip(hook, expected):
        assert th.allclose(g, th.zeros_like(g) if x is None else x, atol=atol, rtol=rtol)


def test_the_smoothness_gradient_is_that_of_the_caps_loss(tmp_path):
    # SAC's deterministic action: the hook's gradient on each weight equals autograd's of
    # temporal * mean|mu(s) - mu(s')| + spatial * mean|mu(s) - mu(s + e)|, recomputed here on the
    # same batch and the same draw of e.
    import torch as th
    model = _model_with_replay(tmp_path, "sac", "{temporal: 0.7, spatial: 0.3, spatial_sd: 0.1}")
    params, hook, data = _hook_gradient_and_its_batch(model)
    mu = model.actor.get_action_dist_params  # mean_actions, log_std, kwargs
    squash = lambda x: th.tanh(mu(x)[0])  # noqa: E731
    a = squash(data.observations)
    e = 0.1 * th.randn_like(data.observations)
    loss = 0.7 * (a - squash(data.next_observations)).abs().mean() \
        + 0.3 * (a - squash(data.observations + e)).abs().mean()
    expected = th.autograd.grad(loss, params, allow_unused=True)  # log_std: not in the mean
    _assert_same_gradients(hook, expected)


@pytest.mark.parametrize("smoothness, samples", [("null", 4), ("{temporal: 1.0}", 4 + 4 // 2)])
def test_the_smoothness_term_comes_only_with_td3s_delayed_actor_steps(tmp_path, smoothness,
                                                                        samples):
    # TD3 steps its actor every policy_delay = 2 critic updates: 4 gradient steps sample 4
    # batches for the critic and, with the term, one more for each of the 2 actor steps.
    model = _model_with_replay(tmp_path, "td3", smoothness)
    assert model.policy_delay == 2
    sample, calls = model.replay_buffer.sample, []
    model.replay_buffer.sample = lambda *a, **k: calls.append(1) or sample(*a, **k)
    model.train(gradient_steps=4, batch_size=model.batch_size)
    assert len(calls) == samples


@pytest.mark.parametrize("algo", ["ddpg", "sac"])
def test_the_pre_tanh_gradient_is_that_of_the_mean_square_before_the_squash(tmp_path, algo):
    # x recovered from the actor's public output, atanh(mu(s)) (SAC: its deterministic action,
    # the squashed mean), not from the layers the hook reads
    import torch as th
    model = _model_with_replay(tmp_path, algo, "null", "pre_tanh_penalty: 0.3")
    params, hook, data = _hook_gradient_and_its_batch(model)
    u = model._mean_action(data.observations)
    assert u.abs().max() < 0.999  # atanh is well conditioned here
    expected = th.autograd.grad(0.3 * th.atanh(u).square().mean(), params, allow_unused=True)
    _assert_same_gradients(hook, expected, atol=1e-5, rtol=1e-3)


def test_at_saturation_the_pre_tanh_gradient_is_large_where_the_squashed_one_vanishes(tmp_path):
    # A DDPG actor pushed into saturation (output bias +6: u = tanh(x) ~ 1, tanh'(x) ~ 1e-5). The
    # hook's gradient on that bias must be d/db of 0.1 mean x^2 = 0.2 mean x (about 1.2), with x
    # read from the Tanh's input by a forward hook, not by the code under test. A penalty on the
    # squashed u would give 0.2 mean u tanh'(x), about 1e-5, and a hook that ignored the weight
    # another multiple.
    import torch as th
    model = _model_with_replay(tmp_path, "ddpg", "null", "pre_tanh_penalty: 0.1")
    bias = model.actor.mu[-2].bias
    with th.no_grad():
        bias.fill_(6.0)
    for p in model.actor.parameters():
        p.grad = None
    np.random.seed(5), th.manual_seed(5)
    model._add_regulariser_gradient(model.actor.optimizer, (), {})
    seen = []
    handle = model.actor.mu[-1].register_forward_hook(lambda m, inp, out: seen.append(inp[0]))
    np.random.seed(5), th.manual_seed(5)
    with th.no_grad():
        u = model.actor(model.replay_buffer.sample(model.batch_size).observations)
    handle.remove()
    x = seen[0]
    assert u.min() > 0.999 and x.mean() > 4
    assert bias.grad.item() == pytest.approx(0.2 * x.mean().item(), rel=1e-4)


def test_a_resumed_model_keeps_its_pre_tanh_penalty(tmp_path):
    import torch as th
    model = _model_with_replay(tmp_path, "td3", "null", "pre_tanh_penalty: 0.05")
    model.save(tmp_path / "m.zip")
    loaded = algorithm_class("td3").load(tmp_path / "m.zip", device="cpu")
    assert loaded.pre_tanh_penalty == 0.05
    loaded.replay_buffer = model.replay_buffer
    loaded.set_logger(model.logger)
    weights = [p.detach().clone() for p in loaded.actor.parameters()]
    loaded.actor.optimizer.zero_grad()
    loaded.actor.optimizer.step()  # the hook alone moves the actor
    assert not all(th.equal(a, b) for a, b in zip(weights, loaded.actor.parameters()))


def test_a_resumed_model_keeps_its_smoothness_term(tmp_path):
    model = _model_with_replay(tmp_path, "td3", "{temporal: 1.0}")
    model.save(tmp_path / "m.zip")
    loaded = algorithm_class("td3").load(tmp_path / "m.zip", device="cpu")
    assert tuple(loaded.smoothness) == (1.0, 0.0, 0.05)
    loaded.replay_buffer = model.replay_buffer
    loaded.set_logger(model.logger)
    before = _mean_step(loaded)
    for _ in range(300):
        loaded.actor.optimizer.zero_grad()
        loaded.actor.optimizer.step()
    assert _mean_step(loaded) < 0.2 * before
