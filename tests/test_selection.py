"""Model selection: validation scenarios disjoint from training and testing, the documented score,
and the best policy becoming the run's model.zip."""

import json

import numpy as np
import pandas as pd
import pytest

from sicontrol.experiments.competence import TEST_SCENARIOS, stress_scenarios
from sicontrol.scenario import SCENARIO_DIR, expand_cases, load_scenario
from sicontrol.training.config import VALIDATION_SCENARIOS
from sicontrol.training.selection import ModelSelection, validation_score

from test_training import SMALL, EXTRA, train


def _pairs(name):
    return {c.values["pair_id"] for c in expand_cases(load_scenario(name))}


def test_validation_scenarios_are_disjoint_from_training_and_testing():
    val, train_ids, test = _pairs("validation/pairs_validation"), _pairs("pairs_train"), \
        _pairs("pairs_test")
    assert len(val) == 16 and not val & train_ids and not val & test
    table = pd.read_csv("data/pairs/sumo_signalised_approach/pairs.csv")
    assert val | train_ids == set(table.loc[table["split"] == "train", "pair_id"])

    def entries(name):
        return {(c.scenario.signal.offset % c.scenario.signal.cycle, c.scenario.follower.speed,
                 c.scenario.follower.position) for c in expand_cases(load_scenario(name))}

    assert not entries("validation/signal_matrix_validation") & entries("signal_matrix")
    hb = [c.scenario.leader for c in expand_cases(load_scenario("validation/hard_brake_validation"))]
    test_hb = load_scenario("hard_brake").leader
    assert all(l.segments != test_hb.segments or l.initial_speed != test_hb.initial_speed for l in hb)
    ou_val, ou_test, ou_train = (load_scenario(n) for n in ("validation/ou_validation", "ou_leader",
                                                            "ou_training"))
    assert ou_val.seed not in (ou_test.seed, ou_train.seed)  # other OU leaders
    assert not set(ou_val.grid["signal.offset"]) & set(ou_test.grid["signal.offset"])
    assert not set(ou_val.grid["leader.initial_speed"]) & set(ou_test.grid["leader.initial_speed"])
    assert not set(VALIDATION_SCENARIOS) & set(TEST_SCENARIOS + stress_scenarios())


def test_training_mix_holds_no_stress_scenario():
    """The stress scenarios are never trained on (issue 11): the training mix includes only the
    train pairs and the OU templates, and no stress scenario replays a dataset split."""
    mix = load_scenario("training")
    assert sorted(mix.include) == ["ou_training.yaml", "pairs_train.yaml"]
    for name in stress_scenarios():
        s = load_scenario(name)
        assert s.leader.kind != "recorded" or "split" not in s.leader.model_fields_set, name


def test_validation_score_by_hand():
    f = {"collisions": 0, "red_violations": 1, "shield_pct": 0.5, "min_gap": 1.0, "max_decel": 3.0,
         "max_accel": 2.0, "mean_abs_jerk": 0.3, "rms_jerk_10hz": 1.0,
         "max_speed": 12.0, "over_limit_pct": 0.0}
    metrics = {f"validation/hard_brake_validation/{k}": v for k, v in f.items()}
    # fails: a red violation, min gap < 1.5 m, not smoother than the bar 0.2: F = 3; J = 0.3
    v = validation_score(metrics, ["validation/hard_brake_validation"],
                         {"validation/hard_brake_validation": 0.2})
    assert (v.failed, v.uncrossed, v.jerk) == (3, 0.0, 0.3) and v.score == -3
    assert v.key == (-3, -0.3)


def test_a_users_validation_scenarios_are_held_to_the_bars_selection_bars_names():
    """A validation scenario of the user's, given by path, is held to the bars of every scenario
    unless `selection.bars` names the test scenario it varies: then a hard-brake variant has the
    gap, limits and comfort checks, a signal-matrix variant "every case crosses" (U counts its
    cases left short) and a pace bar, as the shipped ones have."""
    from sicontrol.experiments.competence import CROSSES, pace_bars

    hb, sm = "/data/my_brake.yaml", "/data/my_matrix.yaml"
    base = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "max_decel": 3.0,
            "max_accel": 1.0, "rms_jerk_10hz": 0.5, "max_speed": 11.0, "over_limit_pct": 0.0}
    metrics = {f"{hb}/{k}": v for k, v in (base | {"min_gap": 1.0, "mean_abs_jerk": 0.3}).items()}
    metrics |= {f"{sm}/{k}": v for k, v in (base | {"min_gap": 50.0, "mean_abs_jerk": 0.1,
                                                    "crossed_pct": 50.0, "max_stop_distance": 2.0,
                                                    "mean_delay_s": 12.0}).items()}
    names, comfort = [hb, sm], {hb: 0.2}
    plain = validation_score(metrics, names, comfort)
    assert (plain.failed, plain.uncrossed) == (0, 0.0)  # nothing but the common bars: all pass
    bars_of = {hb: "hard_brake", sm: "signal_matrix"}
    held = validation_score(metrics, names, comfort, bars_of=bars_of)
    # min gap 1.0 < 1.5 m and 0.3 not below the comfort bar 0.2; half the matrix left short
    assert held.failed == 3 and f"{sm}: {CROSSES}" in held.failures
    assert held.uncrossed == pytest.approx(0.5 * 6)  # 6 checks on a signal-matrix variant
    assert pace_bars(names, bare_idm=metrics) == {}
    paced = pace_bars(names, bare_idm=metrics, bars_of=bars_of)
    assert paced == {sm: 12.0}
    # held to that bar: 12.0 s is within 10 % of itself; 13.3 s is not
    assert validation_score(metrics, names, comfort, paced, bars_of).failed == 3
    slow = metrics | {f"{sm}/mean_delay_s": 13.3}
    assert validation_score(slow, names, comfort, paced, bars_of).failed == 4


def test_model_selection_takes_comfort_bars_where_selection_bars_says(tmp_path):
    from sicontrol.training.config import load_algo_config

    path = str(SCENARIO_DIR / "validation" / "hard_brake_validation.yaml")
    config = load_algo_config("ddpg-pure")

    def selecting(bars):
        return config.model_copy(update={"selection": config.selection.model_copy(
            update={"scenarios": [path], "bars": bars})})
    assert ModelSelection(tmp_path, selecting({path: "hard_brake"})).comfort_names == [path]
    assert ModelSelection(tmp_path, selecting({})).comfort_names == []


def test_model_selection_scores_with_the_bars_selection_bars_names(tmp_path, monkeypatch):
    """The wiring: a run's `selection.bars` reaches the comfort bar, the pace bars and the score.
    The figures are fixed (bare IDM: 0.1 m/s^3 and 10 s; the policy: a 1 m gap, 0.3 m/s^3, half
    the cases crossed, 12 s), so the failed checks are known by hand."""
    import sicontrol.experiments.competence as C
    import sicontrol.training.policy as P
    from sicontrol.experiments.competence import CROSSES, PACE_CHECK
    from sicontrol.training.config import load_algo_config

    hb, sm = "/data/my_brake.yaml", "/data/my_matrix.yaml"
    base = {"cases": 1, "collisions": 0, "red_violations": 0, "shield_pct": 0.0, "max_decel": 3.0,
            "max_accel": 1.0, "rms_jerk_10hz": 0.5, "max_speed": 11.0, "over_limit_pct": 0.0}

    def figures(policy: bool) -> dict:
        f_hb = base | {"min_gap": 1.0 if policy else 3.0, "mean_abs_jerk": 0.3 if policy else 0.1}
        f_sm = base | {"min_gap": 50.0, "mean_abs_jerk": 0.1, "max_stop_distance": 2.0,
                       "crossed_pct": 50.0 if policy else 100.0,
                       "mean_delay_s": 12.0 if policy else 10.0}
        return {f"{hb}/{k}": v for k, v in f_hb.items()} | {f"{sm}/{k}": v for k, v in f_sm.items()}

    class FakePolicy:
        def __init__(self, *args, **kwargs):
            pass
    monkeypatch.setattr(P, "TrainedPolicy", FakePolicy)
    monkeypatch.setattr(C, "measure", lambda driver, names: figures(isinstance(driver, FakePolicy)))
    config = load_algo_config("ddpg-pure")
    sel = config.selection.model_copy(update={"scenarios": [hb, sm], "pace": True,
                                              "bars": {hb: "hard_brake", sm: "signal_matrix"}})
    score = ModelSelection(tmp_path, config.model_copy(update={"selection": sel}))._measure(
        tmp_path / "model.zip")
    assert set(score.failures) == {f"{hb}: min gap >= 1.5 m", f"{hb}: smoother than bare IDM",
                                   f"{sm}: {CROSSES}", f"{sm}: {PACE_CHECK}"}  # 12 > 11 s
    assert score.uncrossed == pytest.approx(0.5 * 7)  # 7 checks with the pace


def test_a_policy_that_stands_still_does_not_beat_one_that_drives():
    """Measured (issue 11): a DDPG policy that never moved failed 2 validation checks, as did later
    policies that drove but stood 5-6 m short; it was kept for its lower jerk. U counts each case
    it left short of the line against all six checks of the signal matrix."""
    sm = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 500.0,
          "max_decel": 1.0, "max_accel": 1.0, "mean_abs_jerk": 0.05, "rms_jerk_10hz": 0.1,
          "max_stop_distance": 0.0, "max_speed": 15.0, "over_limit_pct": 0.0}
    hb = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 3.0, "max_decel": 3.0,
          "max_accel": 1.0, "rms_jerk_10hz": 0.5, "max_speed": 11.0, "over_limit_pct": 0.0}
    names = ["validation/signal_matrix_validation", "validation/hard_brake_validation"]
    bars = {"validation/hard_brake_validation": 0.11}

    def metrics(crossed_pct, stop, hb_jerk):
        m = {f"{names[0]}/{k}": v for k, v in
             (sm | {"crossed_pct": crossed_pct, "max_stop_distance": stop}).items()}
        return m | {f"{names[1]}/{k}": v for k, v in (hb | {"mean_abs_jerk": hb_jerk}).items()}
    # standing still: fails "every case crosses" (and on hard_brake passes everything: jerk 0.04)
    still = validation_score(metrics(0.0, 0.0, 0.04), names, bars)
    # driving: every case crosses, stands 5.5 m short, a little rougher than the bar
    drives = validation_score(metrics(100.0, 5.5, 0.13), names, bars)
    assert still.failed == 1 and drives.failed == 2
    assert still.score == pytest.approx(-(1 + 6 * 1.0))  # 6 checks on signal_matrix
    assert drives.score == -2 and drives.key > still.key
    # a share left short counts in proportion: 1 case in 4 -> U = 6/4
    quarter = validation_score(metrics(75.0, 2.0, 0.10), names, bars)
    assert quarter.failed == 1 and quarter.score == pytest.approx(-(1 + 1.5))


def test_jerk_only_breaks_ties_of_failed_checks_and_cases_left_short():
    """Lexicographic: a smoother policy never beats one with a smaller F + U, however small the
    difference (1 case of 44 left short: U = 6/44), and wins only at equal F + U."""
    names = ["validation/signal_matrix_validation", "validation/hard_brake_validation"]
    sm = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 500.0,
          "max_decel": 1.0, "max_accel": 1.0, "mean_abs_jerk": 0.05, "rms_jerk_10hz": 0.1,
          "max_stop_distance": 2.0, "max_speed": 15.0, "over_limit_pct": 0.0}
    hb = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 3.0, "max_decel": 3.0,
          "max_accel": 1.0, "rms_jerk_10hz": 0.5, "max_speed": 11.0, "over_limit_pct": 0.0}
    bars = {names[1]: 0.11}

    def v(crossed_pct, hb_jerk):
        m = {f"{names[0]}/{k}": x for k, x in (sm | {"crossed_pct": crossed_pct}).items()}
        return validation_score(m | {f"{names[1]}/{k}": x for k, x in
                                     (hb | {"mean_abs_jerk": hb_jerk}).items()}, names, bars)
    # Both fail "every case crosses" and "smoother than bare IDM" (F = 2 each); A leaves 1 of
    # the 44 cases short and is rough, B leaves 2 short and is smooth. The older score
    # -(F + U + J/(1 + J)) preferred B (-2.439 against -2.970); the order prefers A.
    a, b = v(100.0 * 43 / 44, 5.0), v(100.0 * 42 / 44, 0.2)
    assert (a.failed, b.failed) == (2, 2)
    assert a.uncrossed == pytest.approx(6 / 44) and b.uncrossed == pytest.approx(12 / 44)
    assert -(b.failed + b.uncrossed + 0.2 / 1.2) > -(a.failed + a.uncrossed + 5 / 6)
    assert a.key > b.key
    assert v(100.0 * 43 / 44, 0.2).key > a.key  # equal F + U: the smoother wins


def test_best_validation_policy_becomes_model_zip(cli, tmp_path):
    cfg = tmp_path / "sel.yaml"
    cfg.write_text(SMALL.format(algo="ddpg", steps=300, extra=EXTRA["ddpg"])
                   + "selection: {every: 100, scenarios: [validation/hard_brake_validation]}\n")
    r = train(cli, tmp_path, cfg, "run")
    assert r.returncode == 0, r.stderr
    run = tmp_path / "runs" / "run"
    log = pd.read_csv(run / "validation.csv")
    assert log["timesteps"].tolist() == [100, 200, 300]
    best = json.loads((run / "best" / "state.json").read_text())
    assert list(log.columns) == ["timesteps", "score", "failed_checks", "uncrossed",
                                 "hard_brake_jerk", "best", "failed"]
    # the kept policy: the first of the highest score, and of those the lowest jerk
    top = log[log["score"] == log["score"].max()]
    top = top[top["hard_brake_jerk"] == top["hard_brake_jerk"].min()]
    assert best["num_timesteps"] == int(top["timesteps"].iloc[0])
    assert best["score"] == log["score"].max() and best["jerk"] == top["hard_brake_jerk"].iloc[0]
    assert log["score"].equals(-(log["failed_checks"] + log["uncrossed"]))
    assert (run / "model.zip").read_bytes() == (run / "best" / "model.zip").read_bytes()
    assert not (run / "candidates").exists()  # keep_all is off by default
    # Resumed from before the lexicographic order (state.json without U, its score mixing J in:
    # here a misleading perfect 0), the best policy is evaluated again and competes on its key.
    from types import SimpleNamespace

    from sicontrol.training.run import load_run_config
    from sicontrol.training.selection import BEST_STATE, ModelSelection

    (run / BEST_STATE).write_text(json.dumps({"score": 0.0, "failed_checks": 0, "jerk": 0.0,
                                              "num_timesteps": best["num_timesteps"]}))
    sel = ModelSelection(run, load_run_config(run))
    sel.model = SimpleNamespace(num_timesteps=300)
    sel.on_training_start({}, {})
    assert sel.best_key == (best["score"], -best["jerk"])
    # Without selection model.zip is the last policy, as the final checkpoint
    cfg.write_text(SMALL.format(algo="ddpg", steps=300, extra=EXTRA["ddpg"]) + "selection: null\n")
    assert train(cli, tmp_path, cfg, "last").returncode == 0
    last = tmp_path / "runs" / "last"
    assert not (last / "validation.csv").exists() and not (last / "best").exists()
    from sicontrol.training.algorithms import algorithm_class

    obs = np.random.default_rng(0).uniform(-1, 1, (5, 9)).astype(np.float32)
    final, ckpt = (algorithm_class("ddpg").load(p, device="cpu") for p in
                   (last / "model.zip", last / "checkpoints" / "model.zip"))
    assert np.array_equal(final.predict(obs, deterministic=True)[0],
                          ckpt.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("algo, learning_starts, evaluated", [
    ("ddpg", 199, [300, 400]), ("ddpg", 198, [200, 300, 400]), ("td3", 198, [300, 400])])
def test_trained_only_skips_the_untrained_actor(cli, tmp_path, algo, learning_starts, evaluated):
    """`trained_only`, every 100: SB3 takes a gradient step after each decision's callback once
    num_timesteps > learning_starts, so at the callback of decision 200 the actor has had
    200 - 1 - learning_starts of them: none with 199, one with 198. TD3 updates its actor at
    every second step only (policy_delay 2), so with 198 its actor at 200 is still the initial
    one. The initial actor is not evaluated."""
    cfg = tmp_path / "trained.yaml"
    cfg.write_text(SMALL.format(algo=algo, steps=400, extra=EXTRA[algo])
                   .replace("learning_starts: 50", f"learning_starts: {learning_starts}")
                   + "selection: {every: 100, trained_only: true, "
                     "scenarios: [validation/hard_brake_validation]}\n")
    assert train(cli, tmp_path, cfg, "run").returncode == 0
    run = tmp_path / "runs" / "run"
    assert pd.read_csv(run / "validation.csv")["timesteps"].tolist() == evaluated
    assert json.loads((run / "best" / "state.json").read_text())["num_timesteps"] in evaluated


def test_keep_all_keeps_every_evaluated_policy(cli, tmp_path):
    """`keep_all`: a file per validation row, named by its decisions; the kept one is byte for byte
    best/model.zip, and each file is the policy its row scored (re-evaluated: the same F and J)."""
    from sicontrol.training.policy import TrainedPolicy
    from sicontrol.training.run import load_run_config
    from sicontrol.training.selection import ModelSelection

    cfg = tmp_path / "all.yaml"
    cfg.write_text(SMALL.format(algo="ddpg", steps=300, extra=EXTRA["ddpg"])
                   + "selection: {every: 100, keep_all: true, "
                     "scenarios: [validation/hard_brake_validation]}\n")
    assert train(cli, tmp_path, cfg, "run").returncode == 0
    run = tmp_path / "runs" / "run"
    log = pd.read_csv(run / "validation.csv")
    files = sorted((run / "candidates").iterdir(), key=lambda p: int(p.stem))
    assert [p.name for p in files] == [f"{t}.zip" for t in log["timesteps"]] == \
        ["100.zip", "200.zip", "300.zip"]
    kept = json.loads((run / "best" / "state.json").read_text())["num_timesteps"]
    assert (run / "candidates" / f"{kept}.zip").read_bytes() == (run / "best/model.zip").read_bytes()
    sel = ModelSelection(run, load_run_config(run))
    for path, row in zip(files, log.itertuples()):
        again = sel._measure(path)
        assert (again.failed, again.jerk) == (row.failed_checks, pytest.approx(row.hard_brake_jerk))
    obs = np.random.default_rng(1).uniform(-1, 1, (7, 9)).astype(np.float32)
    acts = [TrainedPolicy(run, load_run_config(run), model_path=p).actions(obs) for p in files]
    assert not np.array_equal(acts[0], acts[-1])  # three policies, not one file thrice
    # load_policy drives any of them, and names a file that is not there
    from sicontrol.inputs import InputError
    from sicontrol.training.run import load_policy

    assert np.array_equal(load_policy(run, files[0]).actions(obs), acts[0])
    with pytest.raises(InputError, match="no such model file") as err:
        load_policy(run, run / "candidates" / "150.zip")
    assert "150.zip" in str(err.value)


def test_a_resumed_selection_evaluates_on_the_same_grid_and_drops_later_rows(tmp_path):
    """Resumed from decision 10,000 of a run killed at 13,000, the selection drops the rows logged
    after 10,000 and next evaluates at 11,250, as the uninterrupted run did (every = 1,250)."""
    from types import SimpleNamespace

    from sicontrol.training.config import load_algo_config
    from sicontrol.training.selection import LOG, ModelSelection

    sel = ModelSelection(tmp_path, load_algo_config("ddpg-pure"))
    rows = "timesteps,score\n2500,-3\n5000,-2\n7500,-2\n10000,-1\n12500,-1\n"
    (tmp_path / LOG).write_text(rows)
    sel.model = SimpleNamespace(num_timesteps=10_000)
    sel.on_training_start({}, {})
    assert (tmp_path / LOG).read_text() == "timesteps,score\n2500,-3\n5000,-2\n7500,-2\n10000,-1\n"
    assert sel.last == 10_000 and sel.every == 1250
    sel.model = SimpleNamespace(num_timesteps=10_003)  # resumed mid-interval (n_envs > 1)
    sel.on_training_start({}, {})
    assert sel.last == 10_000


def test_a_resumed_run_logs_its_kept_policy_as_kept_again(tmp_path, monkeypatch):
    """Killed after keeping the policy at 12,500 and resumed from 10,000: the evaluation at 12,500
    gives the same policy, so best/ stands and its row says best = 1, as the uninterrupted run's."""
    from pathlib import Path
    from types import SimpleNamespace

    from sicontrol.training.config import load_algo_config
    from sicontrol.training.selection import BEST, BEST_STATE, LOG, ModelSelection, ValidationScore

    (tmp_path / "best").mkdir()
    (tmp_path / BEST).write_bytes(b"kept at 12500")
    (tmp_path / BEST_STATE).write_text(json.dumps({"num_timesteps": 12_500}))
    kept, worse = ValidationScore(1, 0.0, 0.2), ValidationScore(2, 0.0, 0.1)
    scores = iter([kept, worse, kept, kept])  # best/ on resume, then 11,250, 12,500, 13,750
    sel = ModelSelection(tmp_path, load_algo_config("ddpg-pure"))
    monkeypatch.setattr(sel, "_measure", lambda path: next(scores))
    sel.model = SimpleNamespace(num_timesteps=10_000, save=lambda p: Path(p).write_bytes(b"new"))
    sel.on_training_start({}, {})
    for t in (11_250, 12_500, 13_750):
        sel.model.num_timesteps = t
        sel.on_step()  # due at each: every = 1,250
    log = pd.read_csv(tmp_path / LOG)
    assert log["timesteps"].tolist() == [11_250, 12_500, 13_750]
    assert log["best"].tolist() == [0, 1, 0]  # a later tie is not kept (the earliest policy is)
    assert (tmp_path / BEST).read_bytes() == b"kept at 12500"
    assert json.loads((tmp_path / BEST_STATE).read_text())["num_timesteps"] == 12_500


def test_validation_log_of_an_older_run_gains_the_new_columns(tmp_path):
    from sicontrol.training.config import load_algo_config
    from sicontrol.training.selection import LOG, ModelSelection

    (tmp_path / LOG).write_text("timesteps,score,failed_checks,hard_brake_jerk,best,failed\r\n"
                                "2500,-2.2,2,0.3,1,-\r\n")
    sel = ModelSelection(tmp_path, load_algo_config("ddpg-pure"))
    sel._log({"timesteps": 5000, "score": -1.0, "failed_checks": 1, "uncrossed": 0.0,
              "hard_brake_jerk": 0.2, "best": 1, "failed": "-"})
    assert (tmp_path / LOG).read_bytes() == (
        b"timesteps,score,failed_checks,uncrossed,hard_brake_jerk,best,failed\n"
        b"2500,-2.2,2,,0.3,1,-\n"
        b"5000,-1.0,1,0.0,0.2,1,-\n")


def test_the_pace_check_by_hand():
    """`selection.pace`: the validation matrix's mean delay at most 10 % above bare IDM's (here a
    bar of 10 s: 10.9 s passes, 11.1 s fails, no crossing fails); it counts in F and among the
    checks U weighs; without pace bars there is no such check."""
    from sicontrol.experiments.competence import PACE_CHECK, checks

    name = "validation/signal_matrix_validation"
    sm = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 500.0,
          "max_decel": 1.0, "max_accel": 1.0, "mean_abs_jerk": 0.05, "rms_jerk_10hz": 0.1,
          "max_stop_distance": 2.0, "max_speed": 15.0, "over_limit_pct": 0.0, "crossed_pct": 100.0}

    def v(delay, pace=None, crossed=100.0):
        m = {f"{name}/{k}": x for k, x in (sm | {"mean_delay_s": delay, "crossed_pct": crossed}).items()}
        return validation_score(m, [name], {}, pace)
    assert v(10.9, {name: 10.0}).failed == 0
    slow = v(11.1, {name: 10.0})
    assert slow.failed == 1 and slow.failures == (f"{name}: {PACE_CHECK}",)
    assert v(float("nan"), {name: 10.0}, crossed=0.0).failed == 2  # none crosses: nor the pace
    assert v(11.1).failed == 0  # no pace bars: no pace check
    assert v(10.9, {name: 10.0}, crossed=50.0).uncrossed == pytest.approx(0.5 * 7)  # 7 checks
    f = {k: x for k, x in (sm | {"mean_delay_s": 30.0}).items()}
    assert PACE_CHECK not in checks("hard_brake", f | {"crossed_pct": 100.0}, None, pace_bar=1.0)
    assert not checks("stress/x", f, None, stress=True, pace_bar=20.0)[PACE_CHECK]  # 30 > 22


def test_pace_bars_are_bare_idm_delays_where_every_case_must_cross():
    from sicontrol.experiments.competence import pace_bars

    bare = {"signal_matrix/crossed_pct": 100.0, "signal_matrix/mean_delay_s": 9.5,
            "pairs_test/crossed_pct": 80.0, "pairs_test/mean_delay_s": 7.0,
            "stress/long/crossed_pct": 100.0, "stress/long/mean_delay_s": 26.0,
            "validation/signal_matrix_validation/crossed_pct": 100.0,
            "validation/signal_matrix_validation/mean_delay_s": 10.0,
            "hard_brake/mean_abs_jerk": 0.1}
    names = ["signal_matrix", "pairs_test", "hard_brake", "stress/long",
             "validation/signal_matrix_validation"]
    assert pace_bars(names, ["stress/long"], bare_idm=bare) == {
        "signal_matrix": 9.5, "stress/long": 26.0, "validation/signal_matrix_validation": 10.0}
    # where bare IDM crossed no case (NaN) or had no delay, there is no relative bar
    odd = bare | {"stress/long/mean_delay_s": float("nan"), "signal_matrix/mean_delay_s": 0.0}
    assert pace_bars(names, ["stress/long"], bare_idm=odd) == {
        "validation/signal_matrix_validation": 10.0}
    # measured: bare IDM's delays, the mean of its per-case delay on the scenario
    from sicontrol.experiments.competence import _idm, summaries

    sm = summaries(_idm(bare=True), ["signal_matrix"])["signal_matrix"]
    assert pace_bars(["signal_matrix", "hard_brake"]) == {
        "signal_matrix": pytest.approx(float(np.nanmean(sm["delay_s"])))}


def test_a_run_with_pace_selection_logs_the_pace_check(cli, tmp_path):
    """`selection: {pace: true}` measures bare IDM's delay on the validation matrix once and holds
    each evaluated policy to it: a row fails the pace check exactly when the policy's mean delay
    there (re-measured) is more than 10 % above it."""
    from sicontrol.experiments.competence import PACE_CHECK, _idm, measure
    from sicontrol.training.policy import TrainedPolicy
    from sicontrol.training.run import load_run_config
    from sicontrol.training.selection import ModelSelection

    name = "validation/signal_matrix_validation"
    cfg = tmp_path / "pace.yaml"
    cfg.write_text(SMALL.format(algo="ddpg", steps=200, extra=EXTRA["ddpg"])
                   + f"selection: {{every: 100, pace: true, keep_all: true, scenarios: [{name}]}}\n")
    assert train(cli, tmp_path, cfg, "run").returncode == 0
    run, config = tmp_path / "runs" / "run", load_run_config(tmp_path / "runs" / "run")
    log = pd.read_csv(run / "validation.csv")
    bar = measure(_idm(bare=True), [name])[f"{name}/mean_delay_s"]
    for row in log.itertuples():
        policy = TrainedPolicy(run, config, model_path=run / "candidates" / f"{row.timesteps}.zip")
        delay = measure(policy, [name])[f"{name}/mean_delay_s"]
        assert (PACE_CHECK in str(row.failed)) == (not delay <= 1.1 * bar)
    sel = ModelSelection(run, config)
    kept = log[log["best"] == 1].iloc[-1]  # the last row that became the best is best/
    assert sel._measure(run / "best" / "model.zip").failed == kept["failed_checks"]
    assert sel.pace_bars == {name: pytest.approx(bar)}
