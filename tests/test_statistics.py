"""rliable statistics against hand-computed and scipy-computed values."""

import numpy as np
import pytest
from rliable import metrics as rlm
from scipy import stats

from sicontrol.experiments.statistics import (SMOOTHNESS_CAP, improvement, interval_estimates,
                                              per_task_estimates, performance_profiles,
                                              probability_of_improvement, score_matrices)


def test_iqm_and_mean_by_hand():
    scores = {"a": np.array([0, 1, 2, 3, 4, 5, 6, 100.0]).reshape(4, 2),
              "ref": np.array([[0.5, 0.5]])}
    est = interval_estimates(scores, reps=500).set_index("algo")
    assert est.loc["a", "iqm"] == pytest.approx(np.mean([2, 3, 4, 5]))  # the middle half of 8
    assert est.loc["a", "mean"] == pytest.approx(121 / 8)
    assert est.loc["a", "iqm_low"] <= est.loc["a", "iqm"] <= est.loc["a", "iqm_high"]
    # one deterministic run: nothing to resample
    assert est.loc["ref", "iqm_low"] == est.loc["ref", "iqm_high"] == 0.5
    assert (est.loc["a", "runs"], est.loc["a", "tasks"]) == (4, 2)


def test_bootstrap_ci_of_the_mean_agrees_with_scipy():
    x = np.random.default_rng(3).normal(10.0, 2.0, size=12)
    ours = per_task_estimates(x[:, None], reps=10000).iloc[0]
    ref = stats.bootstrap((x,), np.mean, n_resamples=10000, method="percentile",
                          random_state=np.random.default_rng(1)).confidence_interval
    assert ours["mean"] == pytest.approx(x.mean())
    assert ours["mean_low"] == pytest.approx(ref.low, abs=0.08)
    assert ours["mean_high"] == pytest.approx(ref.high, abs=0.08)
    assert ours["iqm"] == pytest.approx(stats.trim_mean(x, 0.25))


def test_per_task_estimates_treat_each_column_on_its_own():
    m = np.column_stack([np.arange(8.0), np.full(8, 3.0)])
    est = per_task_estimates(m, reps=500)
    assert est["mean"].tolist() == pytest.approx([3.5, 3.0])
    assert est.loc[1, "mean_low"] == est.loc[1, "mean_high"] == 3.0


def test_probability_of_improvement_by_hand_and_against_rliable():
    # 1 > 0; 1 < 2; 2 > 0; 2 = 2 (a half); 3 > 0; 3 > 2: 4.5 of 6 pairs
    x, y = np.array([[1.0], [2.0], [3.0]]), np.array([[0.0], [2.0]])
    assert improvement(x, y) == pytest.approx(0.75)
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 4, (7, 5)).astype(float), rng.integers(0, 4, (3, 5)).astype(float)
    assert improvement(a, b) == pytest.approx(rlm.probability_of_improvement(a, b))
    table = probability_of_improvement({"x": x, "y": y}, [("x", "y")], reps=500)
    row = table.iloc[0]
    assert (row["x"], row["y"], row["p"]) == ("x", "y", pytest.approx(0.75))
    assert row["p_low"] <= 0.75 <= row["p_high"]


def test_performance_profile_by_hand():
    scores = {"a": np.array([[0.1, 0.5], [0.9, 0.5]])}
    taus = np.array([0.0, 0.4, 0.5, 0.95])
    prof, cis = performance_profiles(scores, taus, reps=300)
    assert prof["a"].tolist() == pytest.approx([1.0, 0.75, 0.25, 0.0])  # share strictly above tau
    assert cis["a"].shape == (2, 4)


def _row(algo, jerk, reds=0, variant="default", delay=10.0, crossed=100.0):
    return {"algo": algo, "variant": variant, "seed": 0, "status": "finished",
            "hard_brake/collisions": 0, "hard_brake/red_violations": 0, "hard_brake/shield_pct": 0.0,
            "hard_brake/min_gap": 3.0, "hard_brake/max_decel": 3.0, "hard_brake/max_accel": 1.0,
            "hard_brake/mean_abs_jerk": jerk, "hard_brake/rms_jerk_10hz": 0.5,
            "signal_matrix/collisions": 0, "signal_matrix/red_violations": reds,
            "signal_matrix/shield_pct": 0.0, "signal_matrix/min_gap": 400.0,
            "signal_matrix/max_decel": 3.0, "signal_matrix/max_accel": 2.0,
            "signal_matrix/mean_abs_jerk": 0.2, "signal_matrix/rms_jerk_10hz": 1.0,
            "signal_matrix/crossed_pct": crossed, "signal_matrix/max_stop_distance": 2.0,
            "hard_brake/max_speed": 12.0, "hard_brake/over_limit_pct": 0.0,
            "signal_matrix/max_speed": 15.0, "signal_matrix/over_limit_pct": 0.0,
            "signal_matrix/mean_delay_s": delay}


def test_score_matrices_by_hand():
    refs = [_row("idm-bare", 0.1, variant="reference"), _row("idm", 0.11, variant="reference")]
    runs = [_row("sac", 0.2, delay=12.5), _row("sac", 0.01, reds=2, delay=float("nan"))]
    sc = score_matrices(runs, refs, ["hard_brake", "signal_matrix"], None)
    # hard_brake: 6 checks without the comfort one, all pass; signal_matrix: 6 checks (no
    # collision, no red, shield, speed limit, stands <= 5 m, every case crosses): the second run
    # fails one
    assert np.allclose(sc["compliance"]["sac"], [[1.0, 1.0], [1.0, 5 / 6]])
    # smoothness: bare IDM's jerk over the run's, capped
    assert sc["smoothness"]["sac"][:, 0].tolist() == pytest.approx([0.5, SMOOTHNESS_CAP])
    assert sc["smoothness"]["sac"][:, 1].tolist() == pytest.approx([1.0, 1.0])
    assert sc["smoothness"]["idm"][0].tolist() == pytest.approx([0.1 / 0.11, 1.0])
    # pace: bare IDM's delay (10 s) over the run's, on signal_matrix only (every case must cross);
    # no case crossed: 0; capped at 2
    assert sc["pace"]["sac"].tolist() == [[pytest.approx(0.8)], [0.0]]
    assert sc["pace"]["idm-bare"].tolist() == [[1.0]]
    tuned = score_matrices(runs, refs + [_row("idm-tuned", 0.05, variant="reference", delay=11.0)],
                           ["hard_brake", "signal_matrix"], None)
    assert tuned["smoothness"]["idm-tuned"][0].tolist() == pytest.approx([2.0, 1.0])
    assert tuned["pace"]["idm-tuned"].tolist() == [[pytest.approx(10 / 11)]]
    fast = score_matrices([_row("td3", 0.1, delay=1.0)], refs, ["hard_brake", "signal_matrix"], None)
    assert fast["pace"]["td3"].tolist() == [[2.0]]
    # times the share that crosses: half the cases at IDM's delay score 0.5, not 1
    half = score_matrices([_row("td3", 0.1, delay=10.0, crossed=50.0)], refs,
                          ["hard_brake", "signal_matrix"], None)
    assert half["pace"]["td3"].tolist() == [[0.5]]
