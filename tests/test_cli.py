import numpy as np
import pandas as pd
import pytest
import yaml

from sicontrol.rollout import TRAJECTORY_COLUMNS

from conftest import ROOT, write_scenario

GOOD = """name: t
duration: 4
signal: {offset: 10}
leader: {kind: profile, initial_speed: 10, initial_position: -40}
follower: {speed: 10, gap: 20}
grid:
  follower.speed: [8, 10]
"""

BAD = [
    ("missing field", GOOD.replace("duration: 4\n", ""), "duration", "required field is missing"),
    ("unknown field", GOOD + "colour: red\n", "colour", "line 8"),
    ("wrong type", GOOD.replace("initial_speed: 10", "initial_speed: fast"), "leader.initial_speed",
     "line 4"),
    ("dt <= 0", GOOD + "dt: -0.04\n", "dt", "greater than 0"),
    ("zero phase", GOOD.replace("signal: {offset: 10}",
                                "signal:\n  phases: [{name: green, duration: 0}]"),
     "signal.phases.0.duration", "line 4"),
    ("bad grid path", GOOD.replace("follower.speed:", "follower.sped:"), "grid.follower.sped",
     "names no field"),
    ("bad yaml", GOOD + "grid: [unclosed\n", None, "invalid YAML"),
]


@pytest.mark.parametrize("label, text, field, expected", BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_exit_2_with_field_and_no_traceback(cli, tmp_path, label, text, field, expected):
    p = write_scenario(tmp_path, text)
    for args in (["scenarios", "validate", str(p)], ["eval", "--scenario", str(p), "--out",
                                                     str(tmp_path / "out")]):
        r = cli(*args)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr + r.stdout
        assert str(p) in r.stderr
        if field:
            assert field in r.stderr
        assert expected in r.stderr


def test_missing_file_and_bad_controller_exit_2(cli, tmp_path):
    r = cli("eval", "--scenario", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "no such scenario" in r.stderr and "Traceback" not in r.stderr
    r = cli("eval", "--scenario", "hard_brake", "--controller", "idm:T=abc", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "T" in r.stderr and "Traceback" not in r.stderr
    for spec, field in (("idm:s0=1e12", "s0"), ("constant:accel=1e9", "accel")):  # absurd
        r = cli("eval", "--scenario", "hard_brake", "--controller", spec, "--out", str(tmp_path / "o"))
        assert r.returncode == 2 and f": {field}: Input should be less than" in r.stderr, r.stderr
    r = cli("eval", "--scenario", "hard_brake", "--controller", "pid", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "unknown controller" in r.stderr


def test_eval_writes_results_and_never_overwrites(cli, tmp_path):
    p = write_scenario(tmp_path, GOOD)
    out = tmp_path / "run"
    r = cli("eval", "--scenario", str(p), "--controller", "idm", "--out", str(out), "--plot")
    assert r.returncode == 0, r.stderr
    traj = pd.read_parquet(out / "trajectories.parquet")
    terms = ["signal", "ttc", "efficiency", "acceleration", "jerk", "speed", "collision"]
    assert list(traj.columns) == (TRAJECTORY_COLUMNS + [f"r_{t}" for t in terms] + ["reward"]
                                  + ["power", "fuel_rate", "ev_power"])
    assert np.allclose(traj[[f"r_{t}" for t in terms]].sum(axis=1), traj["reward"])
    assert set(traj["case"]) == {0, 1} and len(traj) == 2 * 101
    summary = pd.read_csv(out / "summary.csv")
    for col in ("case", "follower.speed", "collision", "red_violation", "min_gap", "min_ttc",
                "max_decel", "max_accel", "mean_abs_jerk", "crossed_at", "crossed_phase",
                "shield_steps", "steps"):
        assert col in summary.columns
    assert summary["steps"].tolist() == [100, 100]
    returns = traj[traj["t"] > 0].groupby("case")["reward"].sum()
    assert summary["return"].to_numpy() == pytest.approx(returns.to_numpy())
    assert "return_efficiency" in summary.columns
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["scenario"]["grid"] == {"follower.speed": [8, 10]}
    assert config["controller"] == "idm" and "versions" in config["provenance"]
    from sicontrol.runs import cpu_model
    assert config["provenance"]["versions"]["cpu"] == cpu_model() != ""
    assert (out / "plots" / "case_000.png").stat().st_size > 1000
    assert "2 case(s): 0 collision(s)" in r.stdout
    again = cli("eval", "--scenario", str(p), "--out", str(out))
    assert again.returncode == 2 and "never" in again.stderr


def test_scenarios_list_and_show(cli):
    r = cli("scenarios", "list")
    assert r.returncode == 0 and "signal_matrix" in r.stdout and "128" in r.stdout
    assert "stress/cut_in.yaml" in r.stdout and "validation/pairs_validation.yaml" in r.stdout
    r = cli("scenarios", "show", "signal-matrix")
    assert r.returncode == 0 and "128 case(s)" in r.stdout and "follower.acceleration" in r.stdout


def test_rewards_file_precedence(cli, tmp_path):
    only_speed = "terms:\n  speed: {weight: 1, params: {v_limit: 1.0}}\n  collision: {weight: 50, params: {}}\n"
    (tmp_path / "mine.yaml").write_text(only_speed)
    (tmp_path / "other.yaml").write_text(only_speed.replace("speed:", "acceleration:").replace(
        "{v_limit: 1.0}", "{a_min: -4, a_max: 2, accel: applied}"))
    p = write_scenario(tmp_path, GOOD + "rewards: mine.yaml\n")
    r = cli("eval", "--scenario", str(p), "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    cols = pd.read_parquet(tmp_path / "a" / "trajectories.parquet").columns
    assert "r_speed" in cols and "r_ttc" not in cols
    r = cli("eval", "--scenario", str(p), "--rewards", str(tmp_path / "other.yaml"),
            "--out", str(tmp_path / "b"))
    cols = pd.read_parquet(tmp_path / "b" / "trajectories.parquet").columns
    assert "r_acceleration" in cols and "r_speed" not in cols
    config = yaml.safe_load((tmp_path / "b" / "config.yaml").read_text())
    assert config["rewards"]["source"].endswith("other.yaml")


def test_rewards_show_and_plot(cli, tmp_path):
    r = cli("rewards", "show")
    assert r.returncode == 0
    # Every term of rewards.yaml, in its order, with its weight in the weight column
    import re
    shown = re.findall(r"^│ (\w+)\s+│ ([\d.]+)\s+│", r.stdout, re.M)
    terms = yaml.safe_load((ROOT / "rewards.yaml").read_text())["terms"]
    assert [(t, float(w)) for t, w in shown] == [(t, float(v["weight"])) for t, v in terms.items()]
    r = cli("rewards", "plot", "--out", str(tmp_path / "r.png"))
    assert r.returncode == 0 and (tmp_path / "r.png").stat().st_size > 10000
