import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sicontrol.experiments.training_grid import GridTask, aggregate, parse_seeds, run_grid

from conftest import cli_env
from test_training import small_config


def test_seed_lists_and_statistics():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4] and parse_seeds("1,3") == [1, 3]
    # per metric over seeds: mean and IQM with rliable's bootstrap CIs
    results = [{"algo": "a", "variant": "v", "seed": s, "status": "finished", "x/m": float(v),
                "x/k": 5.0} for s, v in enumerate([0, 1, 2, 3, 4, 5, 6, 100])]
    agg = aggregate(results, reps=500).set_index("metric")
    assert agg.loc["x/m", "iqm"] == pytest.approx(np.mean([2, 3, 4, 5]))
    assert agg.loc["x/m", "mean"] == pytest.approx(121 / 8) and agg.loc["x/m", "seeds"] == 8
    assert agg.loc["x/m", "ci_low"] < agg.loc["x/m", "mean"] < agg.loc["x/m", "ci_high"]
    assert agg.loc["x/k", "ci_low"] == agg.loc["x/k", "ci_high"] == 5.0


def test_local_grid_with_a_failing_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = str(small_config(tmp_path, steps=150))
    tasks = [GridTask(str(tmp_path / "g"), "ddpg", s, "small", cfg) for s in (0, 1)]
    tasks.append(GridTask(str(tmp_path / "g"), "ddpg", 2, "broken", str(tmp_path / "nope.yaml")))
    results = run_grid(tasks, "local", workers=2)
    assert [r["status"] for r in results] == ["finished", "finished", "failed"]
    assert "nope.yaml" in results[2]["error"]
    agg = aggregate(results)
    row = agg[agg["metric"] == "signal_matrix/red_violations"].iloc[0]
    assert row["seeds"] == 2 and row["ci_low"] <= row["mean"] <= row["ci_high"]
    # Run again: both finished runs are skipped, untouched
    before = {t.seed: (t.run_dir / "result.json").stat().st_mtime_ns for t in tasks[:2]}
    again = run_grid(tasks[:2], "local", workers=2)
    assert [r["status"] for r in again] == ["skipped (finished)"] * 2
    assert before == {t.seed: (t.run_dir / "result.json").stat().st_mtime_ns for t in tasks[:2]}
    # The results page from this grid: one command, every table, commit, machine, wall times
    # A run evaluated by older code (without a figure the bars now read) is measured anew
    old_file = tasks[1].run_dir / "result.json"
    fresh = json.loads(old_file.read_text())
    old_file.write_text(json.dumps({k: v for k, v in fresh.items()
                                    if not k.endswith("/over_limit_pct")}))
    page = tmp_path / "docs" / "results.md"
    arm = tasks[0].run_dir  # a training run shown beside the grid, as the paper arm is
    # 150 decisions draw no learning curve: give it one, to see it copied beside the page
    curve = b"\x89PNG stand-in"
    (arm / "training_curve.png").write_bytes(curve)
    r = subprocess.run([sys.executable, "-m", "sicontrol.cli", "sweep", "results",
                        str(tmp_path / "g"), "--out", str(page), "--model", str(arm)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(old_file.read_text()) == fresh
    text = page.read_text()
    beside = text[text.index("## Runs beside the grid"):]
    assert f"| {arm.name} | " in beside and f"--model {arm}" in text
    assert (tmp_path / "docs" / "results_figures" / f"{arm.name}_training_curve.png").read_bytes() \
        == curve
    # evaluated afresh, the arm's figures are the grid's for the same run
    res = json.loads((arm / "result.json").read_text())
    row = next(line for line in beside.splitlines() if line.startswith(f"| {arm.name} |"))
    assert f"{res['signal_matrix/red_violations']:.0f}, {res['signal_matrix/crossed_pct']:.0f}, " in row
    delay = res["signal_matrix/mean_delay_s"]  # the cell ends with it, or '–' where none crossed
    assert f"{delay:.1f} |" in row if np.isfinite(delay) else ", – |" in row
    for part in ("sictl sweep results", "at commit", "machine (this page)", "training wall time",
                 "What keeps runs from competence",
                 "IDM with and without the shield", "idm:shield=off", "ddpg-small", "IQM [95 % CI]",
                 "P(X > Y)", "stress/cut_in", "profiles.png"):
        assert part in text, part
    assert (tmp_path / "docs" / "results_figures" / "profiles.png").exists()
    from sicontrol.runs import cpu_model
    assert f"- trained on: {cpu_model()}. Training is deterministic" in text  # from the runs
    assert "| ddpg-small | 2 | 0 | 0 | 0 |" in text  # 2 runs of 150 decisions: neither competent
    assert "slower than IDM on" in text and "The **pace check**" in text
    from sicontrol.experiments.competence import TUNED_IDM
    # the tuned IDM: a reference row held to every bar, and a row among the runs
    assert f"| {TUNED_IDM} | hard_brake |" in text and "| idm-tuned (reference) | 0 |" in text
    r = subprocess.run([sys.executable, "-m", "sicontrol.cli", "sweep", "results",
                        str(tmp_path / "nothing"), "--out", str(page)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "not a grid directory" in r.stderr
    r = subprocess.run([sys.executable, "-m", "sicontrol.cli", "sweep", "results",
                        str(tmp_path / "g"), "--out", str(page), "--model", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "nope" in r.stderr and "Traceback" not in r.stderr


def test_grid_killed_midway_and_rerun_completes(tmp_path):
    cfg = small_config(tmp_path, steps=600)
    cmd = [sys.executable, "-m", "sicontrol.cli", "sweep", "train", "--algo", "ddpg", "--seeds", "0-2",
           "--config", str(cfg), "--workers", "2", "--name", "g"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=cli_env())
    grid = tmp_path / "runs" / "g"
    deadline = time.time() + 300
    while time.time() < deadline and not list(grid.glob("*/checkpoints/state.json")):
        time.sleep(0.5)
    time.sleep(1)
    os.killpg(proc.pid, signal.SIGKILL)      # the whole grid, workers included
    proc.wait()
    done_before = {p.parent.name for p in grid.glob("*/result.json")}
    assert len(done_before) < 3
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env=cli_env())
    assert r.returncode == 0, r.stderr
    runs = sorted(p.name for p in grid.iterdir() if (p / "config.yaml").exists())
    assert runs == ["ddpg-ddpg-seed0", "ddpg-ddpg-seed1", "ddpg-ddpg-seed2"]
    for run in runs:
        result = json.loads((grid / run / "result.json").read_text())
        assert result["status"] == "finished"
        progress = pd.read_csv(grid / run / "progress.csv")
        assert progress["episode"].tolist() == list(range(1, len(progress) + 1))
    agg = pd.read_csv(grid / "aggregate.csv")
    ddpg = agg[agg["algo"] == "ddpg"]
    # a mean delay is undefined for a seed whose policy crosses no case of the scenario (these
    # 600-decision policies often do not): aggregated over the seeds that have it
    delay = ddpg["metric"].str.endswith("/mean_delay_s")
    assert set(ddpg[~delay]["seeds"]) == {3} and set(ddpg[delay]["seeds"]) <= {1, 2, 3}
    assert {"idm", "idm-bare", "human"} <= set(agg["algo"])  # the references beside the runs
    assert (grid / "report.md").exists() and (grid / "report_figures" / "profiles.png").exists()


def _stat(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (state first), None if gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _workers(pid: int) -> set[int]:
    """The live multiprocessing workers of process `pid` (not its resource tracker)."""
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        fields = _stat(int(stat.parent.name))
        if fields and int(fields[1]) == pid and fields[0] != "Z":
            cmd = Path(stat.parent, "cmdline").read_bytes()
            if b"spawn_main" in cmd and b"resource_tracker" not in cmd:
                kids.add(int(stat.parent.name))
    return kids


def _alive(pids: set[int]) -> set[int]:
    return {p for p in pids if (f := _stat(p)) is not None and f[0] != "Z"}


def _decisions(run: Path) -> int:
    state = run / "checkpoints" / "state.json"
    return json.loads(state.read_text())["num_timesteps"] if state.exists() else -1


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_a_grid_stops_cleanly_on_sigterm_and_its_workers_outlive_no_killed_grid(tmp_path):
    cfg = small_config(tmp_path, steps=1000)
    for name, steps in (("short", 150), ("long", 100000)):
        (tmp_path / f"{name}.yaml").write_text(
            cfg.read_text().replace("total_timesteps: 1000", f"total_timesteps: {steps}"))
    # SIGTERM comes once both runs have a checkpoint: at 25 decisions, far from the end at 1,000
    cfg.write_text(cfg.read_text().replace("checkpoint_every: 100", "checkpoint_every: 25"))
    grid = tmp_path / "runs" / "g"
    runs = [grid / f"ddpg-ddpg-seed{s}" for s in range(3)]

    def cmd(seeds, configs=(cfg,), name="g"):
        return [sys.executable, "-m", "sicontrol.cli", "sweep", "train", "--algo", "ddpg",
                "--seeds", seeds, *[a for c in configs for a in ("--config", str(c))],
                "--workers", "2", "--name", name]

    def start(command, ready):
        proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True,
                                env=cli_env())
        deadline = time.time() + 300
        while time.time() < deadline and not ready():
            time.sleep(0.2)
        return proc, _workers(proc.pid)

    # The grid process killed alone (SIGKILL: no chance to stop its workers) while one worker
    # trains and the other, its short run finished, waits for work: the training one finds it
    # gone, checkpoints its run and exits; the idle one exits.
    quick, slow = (tmp_path / "runs" / "k" / f"ddpg-{n}-seed0" for n in ("short", "long"))
    proc, workers = start(cmd("0", (tmp_path / "long.yaml", tmp_path / "short.yaml"), "k"),
                          lambda: (quick / "result.json").exists() and _decisions(slow) > 0)
    assert len(workers) == 2
    proc.kill()
    proc.wait()
    deadline = time.time() + 120
    while time.time() < deadline and _alive(workers):
        time.sleep(0.5)
    assert not _alive(workers)
    assert (slow / "timing.csv").exists()  # written by a run that returned, not one killed
    assert not (slow / "result.json").exists() and 0 < _decisions(slow) < 100000
    # SIGTERM to the grid process alone (as `kill` or a scheduler sends it): a clean stop while
    # both workers train, seed 2 queued
    proc, workers = start(cmd("0-2"), lambda: _decisions(runs[0]) > 0 and _decisions(runs[1]) > 0)
    assert len(workers) == 2
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err
    assert "stopping" in err and "interrupted: 0 of 3 run(s) finished, 3 not" in out, out
    assert "Traceback" not in err and not _alive(workers)
    assert not runs[2].exists() and not (grid / "aggregate.csv").exists()
    assert all(0 < _decisions(r) < 1000 and (r / "timing.csv").exists() for r in runs[:2])
    # ... and the same command goes on to the end, every run's episodes counted once
    r = subprocess.run(cmd("0-2"), cwd=tmp_path, capture_output=True, text=True, timeout=900,
                       env=cli_env())
    assert r.returncode == 0, r.stderr
    for run in runs:
        assert json.loads((run / "result.json").read_text())["status"] == "finished"
        progress = pd.read_csv(run / "progress.csv")
        assert progress["episode"].tolist() == list(range(1, len(progress) + 1))
        assert _decisions(run) == 1000


def test_ray_backend_runs_a_two_run_grid(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PYTHONPATH", cli_env()["PYTHONPATH"])  # Ray's workers import this checkout
    cfg = str(small_config(tmp_path, steps=150))
    tasks = [GridTask(str(tmp_path / "g"), "ddpg", s, "small", cfg) for s in (0, 1)]
    results = run_grid(tasks, "ray", workers=2)
    assert [r["status"] for r in results] == ["finished", "finished"]
    assert all((t.run_dir / "result.json").exists() for t in tasks)


def test_failure_counts_per_check_and_algorithm():
    from sicontrol.experiments.results import failure_counts

    hb = {"cases": 1, "collisions": 0, "red_violations": 0, "shield_pct": 0.0, "min_gap": 3.0,
          "max_decel": 3.0, "max_accel": 1.0, "mean_abs_jerk": 0.05, "rms_jerk_10hz": 0.3,
          "max_speed": 11.0, "over_limit_pct": 0.0}

    def run(algo, seed, **f):
        return {"algo": algo, "seed": seed, "variant": "default",
                **{f"hard_brake/{k}": v for k, v in (hb | f).items()}}
    done = [run("sac", 0, min_gap=1.0, mean_abs_jerk=0.2),  # fails min gap and the comfort bar
            run("sac", 1, mean_abs_jerk=0.2),  # the comfort bar only
            run("td3", 0, red_violations=2),  # a red violation
            run("td3", 1)]  # passes
    t = failure_counts(done, ["hard_brake"], 0.112, ()).set_index("check")
    assert t.to_dict("index") == {"smoother than bare IDM": {"sac": 2, "td3": 0},
                                  "min gap >= 1.5 m": {"sac": 1, "td3": 0},
                                  "no red violation": {"sac": 0, "td3": 1}}
    # the most often failed first, ties by name
    assert list(t.index) == ["smoother than bare IDM", "min gap >= 1.5 m", "no red violation"]
    assert failure_counts(done[3:], ["hard_brake"], 0.112, ()).empty  # no run fails a check


def test_the_results_page_states_the_grid_training_command_from_its_runs():
    from sicontrol.experiments.results import train_command

    def run(algo, seed, config=None, rewards=None):
        return {"algo": algo, "seed": seed, "config": config, "rewards": rewards,
                "scenario": None, "timesteps": None}
    plain = [run(a, s) for a in ("ddpg", "sac", "td3") for s in range(10)]
    assert train_command(plain) == ("sictl sweep train --algo ddpg sac td3 --seeds 0-9 "
                                    "--workers 2 --name <grid>")
    variants = [run("sac", s, "algos/sac-residual.yaml", "r.yaml") for s in (0, 2, 5)]
    variants.append(run("td3", 2, "algos/td3-residual.yaml", "r.yaml"))
    assert train_command(variants) == (
        "sictl sweep train --algo sac td3 --config algos/sac-residual.yaml --config "
        "algos/td3-residual.yaml --rewards r.yaml --seeds 0,2,5 --workers 2 --name <grid>")


def test_the_results_page_judges_the_pace_apart_from_competence():
    """A run 12 % slower than bare IDM on signal_matrix (bar 10 s: 11.2 s) and as fast on a stress
    scenario is "slower than IDM on signal_matrix"; pairs_test's delay (not every case must
    cross) is no pace check however slow; a run without the delay figure cannot show its pace and
    counts as slower (`load_grid` measures such older runs anew)."""
    from sicontrol.experiments.results import slower

    pace = {"signal_matrix": 10.0, "stress/long": 20.0, "pairs_test": 1.0}
    sm = {"collisions": 0, "red_violations": 0, "shield_pct": 0.0, "crossed_pct": 100.0,
          "over_limit_pct": 0.0, "max_stop_distance": 2.0}
    run = {**{f"signal_matrix/{k}": v for k, v in (sm | {"mean_delay_s": 11.2}).items()},
           **{f"stress/long/{k}": v for k, v in (sm | {"mean_delay_s": 21.9}).items()},
           **{f"pairs_test/{k}": v for k, v in (sm | {"mean_delay_s": 99.0}).items()}}
    names = ["signal_matrix", "pairs_test", "stress/long"]
    assert slower(run, names, pace, ["stress/long"]) == ["signal_matrix"]
    run["stress/long/mean_delay_s"] = 22.1
    assert slower(run, names, pace, ["stress/long"]) == ["signal_matrix", "stress/long"]
    assert slower({k: v for k, v in run.items() if "delay" not in k}, names, pace,
                  ["stress/long"]) == ["signal_matrix", "stress/long"]
