"""Runs, checkpoints and command-line faults (issue 12: paths, torn checkpoints, exits 2).

Training here is tiny (400 decisions of a 3-case, 8 s scenario, a 16x16 net): one reference run,
trained once, against which every interrupted and resumed run is compared bit for bit.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import random
import shutil
import signal
import stat
import subprocess
import sys
import time
import zipfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
import torch

from sicontrol.cli import main
from sicontrol.runs import (KILL_BEFORE_COMMIT_ENV, StagedOutput, check_name, default_name,
                            locked_dir, remove_stale_staging)
from sicontrol.training.checkpoint import FAULT_ENV, read_checkpoint

from conftest import cli_env
from test_cli import GOOD
from test_training import EXTRA, SMALL

# 3 cases of 8 s (20 decisions each); the small DDPG config of test_training, checkpointing every
# 60 decisions
SCENARIO = GOOD.replace("duration: 4", "duration: 8").replace("[8, 10]", "[8, 10, 12]")
CONFIG = SMALL.format(algo="ddpg", steps=400, extra=EXTRA["ddpg"]).replace(
    "checkpoint_every: 100", "checkpoint_every: 60")


def sictl(cwd: Path, *args: str) -> tuple[int, str, str]:
    """`sictl ARGS` in this process (no interpreter start-up): exit code, stdout, stderr. Any
    exception other than the exit escapes and fails the test: that would be a traceback."""
    old_cwd, old_argv = Path.cwd(), sys.argv
    out, err = io.StringIO(), io.StringIO()
    os.chdir(cwd)
    sys.argv = ["sictl", *map(str, args)]
    try:
        with redirect_stdout(out), redirect_stderr(err):
            main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        os.chdir(old_cwd)
        sys.argv = old_argv
    return code, out.getvalue(), err.getvalue()


def launch(cwd: Path, *args: str, **env: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sicontrol.cli", *map(str, args)], cwd=cwd,
                            env=cli_env(**env), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def tree(root: Path) -> dict[str, int]:
    """Every path under `root` with its size (0 for directories)."""
    return {str(p.relative_to(root)): (p.stat().st_size if p.is_file() else 0)
            for p in sorted(root.rglob("*"))}


def one_error_line(err: str, *expected: str) -> None:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for text in expected:
        assert text in lines[0], (text, err)


def weights(model_zip: Path) -> dict[str, torch.Tensor]:
    with zipfile.ZipFile(model_zip) as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu")


def assert_same_run(a: Path, b: Path) -> None:
    """Two runs of one config are the same run: progress.csv, final weights, replay buffer."""
    assert (b / "progress.csv").read_bytes() == (a / "progress.csv").read_bytes()
    wa, wb = weights(a / "model.zip"), weights(b / "model.zip")
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    ba, bb = (pickle.loads((r / "checkpoints" / "replay_buffer.pkl").read_bytes()) for r in (a, b))
    assert (ba.pos, ba.full) == (bb.pos, bb.full)
    for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        assert np.array_equal(getattr(ba, k), getattr(bb, k)), k


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, Path]:
    """A folder with the scenario and config, and the uninterrupted reference run `runs/ref`."""
    root = tmp_path_factory.mktemp("faults")
    (root / "tiny.yaml").write_text(SCENARIO)
    (root / "ddpg.yaml").write_text(CONFIG.replace("scenario: signal_matrix",
                                                   f"scenario: {root / 'tiny.yaml'}"))
    code, out, err = sictl(root, "train", "--config", "ddpg.yaml", "--name", "ref")
    assert code == 0, err
    ref = root / "runs" / "ref"
    rows = (ref / "progress.csv").read_text().splitlines()
    assert len(rows) > 10  # enough episodes that a lost or repeated row would show
    return {"root": root, "config": root / "ddpg.yaml", "scenario": root / "tiny.yaml", "ref": ref}


@pytest.fixture
def work(base, tmp_path) -> Path:
    """A fresh folder holding the scenario, the config and a copy of the reference run."""
    shutil.copy(base["scenario"], tmp_path / "tiny.yaml")
    (tmp_path / "ddpg.yaml").write_text(base["config"].read_text().replace(
        str(base["scenario"]), str(tmp_path / "tiny.yaml")))
    shutil.copytree(base["ref"], tmp_path / "runs" / "ref")
    return tmp_path


# -- class 4: names never reach outside runs/ ----------------------------------------------------
@pytest.mark.parametrize("name", ["../../x", "ABSOLUTE", "", ".hidden", "a/b", "-rf", "x" * 200])
def test_a_run_name_is_one_safe_component(work, name):
    # an absolute path named after this test's folder, so that nothing else can make it exist
    absolute = work.parent / f"absolute-{work.name}"
    name = str(absolute) if name == "ABSOLUTE" else name
    before, parent = tree(work), sorted(os.listdir(work.parent))
    code, out, err = sictl(work, "train", "--config", "ddpg.yaml", "--name", name)
    assert code == 2
    one_error_line(err, "--name")
    assert tree(work) == before and sorted(os.listdir(work.parent)) == parent
    assert not absolute.exists()
    code, out, err = sictl(work, "sweep", "train", "--algo", "ddpg", "--config", "ddpg.yaml",
                           "--name", name)
    assert code == 2
    one_error_line(err, "--name")
    assert tree(work) == before and not absolute.exists()


def test_a_scenario_name_cannot_send_the_default_output_outside_runs(work):
    (work / "evil.yaml").write_text(SCENARIO.replace("name: t\n", "name: ../../evil/x\n"))
    before = sorted(os.listdir(work.parent))
    code, out, err = sictl(work, "eval", "--scenario", "evil.yaml")
    assert code == 0, err
    made = [p for p in (work / "runs").iterdir() if p.name.startswith("eval-")]
    assert len(made) == 1 and (made[0] / "summary.csv").is_file()
    assert made[0].parent == work / "runs" and check_name(made[0].name, "x")
    assert sorted(os.listdir(work.parent)) == before and not (work / "evil").exists()


def test_default_names_are_safe_and_names_the_user_gives_are_checked():
    for parts in (("eval", "../../x", "idm"), ("report", "/abs/path"), ("a b\x00c",), ("..",)):
        name = default_name(*parts)
        assert check_name(name, "name") == name and "/" not in name and name not in (".", "..")
    assert default_name("eval", "../x", "idm") == "eval-.._x-idm"


# -- class 7: options and run files give exit 2 with one located line ----------------------------
@pytest.mark.parametrize("args, field", [
    (["train", "--config", "ddpg.yaml", "--timesteps", "0"], "--timesteps"),
    (["train", "--config", "ddpg.yaml", "--n-envs", "0"], "--n-envs"),
    (["train", "--config", "ddpg.yaml", "--seed", "-1"], "--seed"),
    (["train", "--config", "ddpg.yaml", "--seed", str(2**40)], "--seed"),
    (["train", "--config", "ddpg.yaml", "--episodes", "0"], "--episodes"),
    (["train", "--resume", "runs/ref", "--seed", "1"], "--seed"),
    (["sweep", "train", "--algo", "ddpg", "--config", "ddpg.yaml", "--workers", "0"], "--workers"),
    (["sweep", "train", "--algo", "ddpg", "--config", "ddpg.yaml", "--timesteps", "0"],
     "--timesteps"),
    (["train", "--resume", "runs/nope"], "runs/nope"),
])
def test_bad_options_exit_2_before_anything_is_written(work, args, field):
    before = tree(work)
    code, out, err = sictl(work, *args)
    assert code == 2
    one_error_line(err, field)
    assert tree(work) == before


def test_resume_of_an_eval_directory_exits_2(work):
    assert sictl(work, "eval", "-s", "tiny.yaml", "--out", "ev")[0] == 0
    before = tree(work)
    code, out, err = sictl(work, "train", "--resume", "ev")
    assert code == 2
    one_error_line(err, "ev/config.yaml", "not a training run")
    assert tree(work) == before


def _truncate(path: Path, size: int = 200) -> None:
    with open(path, "r+b") as f:
        f.truncate(size)


@pytest.mark.parametrize("damage, named", [
    (lambda run: _truncate(run / "checkpoints" / "replay_buffer.pkl"), "replay_buffer.pkl"),
    (lambda run: (run / "checkpoints" / "model.zip").unlink(), "checkpoints/model.zip"),
    (lambda run: _truncate(run / "checkpoints" / "session.pkl"), "session.pkl"),
    (lambda run: (run / "checkpoints" / "state.json").unlink(), "checkpoints"),
    (lambda run: _truncate(run / "config.yaml", 300), "config.yaml"),
    (lambda run: (run / "config.yaml").unlink(), "no config.yaml"),
])
def test_resume_verifies_every_file_first_also_on_a_finished_run(work, damage, named):
    run = work / "runs" / "ref"
    damage(run)
    before = tree(work)
    code, out, err = sictl(work, "train", "--resume", "runs/ref")
    assert code == 2
    one_error_line(err, named)
    assert tree(work) == before


def test_a_state_json_that_counts_fewer_episodes_deletes_no_row(work):
    run = work / "runs" / "ref"
    manifest = run / "checkpoints" / "state.json"
    state = json.loads(manifest.read_text())
    state["episodes"] -= 3
    manifest.write_text(json.dumps(state))
    progress = (run / "progress.csv").read_bytes()
    code, out, err = sictl(work, "train", "--resume", "runs/ref")
    assert code == 2
    one_error_line(err, "state.json", "episode")
    assert (run / "progress.csv").read_bytes() == progress


@pytest.mark.parametrize("file", ["model.zip", "config.yaml"])
def test_eval_sweep_and_report_on_a_truncated_run_exit_2_and_leave_nothing(work, file):
    run = work / "runs" / "ref"
    _truncate(run / file, 300)
    before = tree(work)
    for args in (["eval", "-s", "tiny.yaml", "--model", "runs/ref", "--out", "ev"],
                 ["eval", "-s", "tiny.yaml", "--model", "runs/ref"],
                 ["sweep", "tiny.yaml", "--model", "runs/ref", "--out", "sw"],
                 ["report", "runs/ref", "-s", "tiny.yaml", "--out", "rep"],
                 ["report", "runs/ref", "-s", "tiny.yaml"]):
        code, out, err = sictl(work, *args)
        assert code == 2, (args, err)
        one_error_line(err, f"runs/ref/{file}")
        assert tree(work) == before, args


def test_report_on_a_truncated_eval_exits_2_and_leaves_nothing(work):
    assert sictl(work, "eval", "-s", "tiny.yaml", "--out", "ev")[0] == 0
    _truncate(work / "ev" / "trajectories.parquet", 500)
    before = tree(work)
    code, out, err = sictl(work, "report", "ev", "-s", "tiny.yaml")
    assert code == 2
    one_error_line(err, "ev/trajectories.parquet", "truncated or corrupt")
    assert tree(work) == before


def test_report_of_an_unknown_case_exits_2_and_leaves_nothing(work):
    before = tree(work)
    for args in (["report", "runs/ref", "-s", "tiny.yaml", "--case", "9999", "--out", "rep"],
                 ["report", "--baseline", "idm", "-s", "tiny.yaml", "--case", "9999"]):
        code, out, err = sictl(work, *args)
        assert code == 2
        one_error_line(err, "--case", "9999", "3 case(s)")
        assert tree(work) == before
    # An eval directory as the first source: its cases are checked before any output
    assert sictl(work, "eval", "-s", "tiny.yaml", "--out", "ev")[0] == 0
    before = tree(work)
    code, out, err = sictl(work, "report", "ev", "-s", "tiny.yaml", "--case", "7")
    assert code == 2
    one_error_line(err, "--case", "7")
    assert tree(work) == before


def test_an_output_that_cannot_be_created_exits_2(work):
    (work / "afile").write_text("in the way")
    before = tree(work)
    for args in (["eval", "-s", "tiny.yaml", "--out", "afile/ev"],
                 ["report", "--baseline", "idm", "-s", "tiny.yaml", "--out", "afile/rep"]):
        code, out, err = sictl(work, *args)
        assert code == 2
        one_error_line(err, "afile")
        assert tree(work) == before
    # runs/ itself is blocked for train and for default eval directories
    other = work / "blocked"
    other.mkdir()
    shutil.copy(work / "tiny.yaml", other)
    shutil.copy(work / "ddpg.yaml", other)
    (other / "runs").write_text("not a folder")
    before = tree(other)
    for args in (["train", "--config", "ddpg.yaml", "--name", "x"], ["eval", "-s", "tiny.yaml"]):
        code, out, err = sictl(other, *args)
        assert code == 2
        one_error_line(err, "runs")
        assert tree(other) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_exits_2(work):
    ro = work / "ro"
    ro.mkdir()
    for f in ("tiny.yaml", "ddpg.yaml"):
        shutil.copy(work / f, ro)
    ro.chmod(0o555)
    try:
        for args, named in ((["eval", "-s", "tiny.yaml"], "runs"),
                            (["train", "--config", "ddpg.yaml", "--name", "x"], "runs"),
                            (["eval", "-s", "tiny.yaml", "--out", "ev"], "ev")):
            code, out, err = sictl(ro, *args)
            assert code == 2
            one_error_line(err, named, "Permission denied")
        assert sorted(os.listdir(ro)) == ["ddpg.yaml", "tiny.yaml"]
    finally:
        ro.chmod(0o755)


# -- class 6: checkpoints -------------------------------------------------------------------------
def test_resume_of_a_finished_run_reports_it_and_touches_nothing(work):
    run = work / "runs" / "ref"
    stamps = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in run.rglob("*") if p.is_file()}
    code, out, err = sictl(work, "train", "--resume", "runs/ref")
    assert code == 0, err
    assert "already finished" in out and err == ""
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in run.rglob("*") if p.is_file()} \
        == stamps
    # A kill between the final checkpoint and model.zip: resume writes the model, the same one
    (run / "model.zip").unlink()
    code, out, err = sictl(work, "train", "--resume", "runs/ref")
    assert code == 0 and "already finished" in out
    assert (run / "model.zip").read_bytes() == (run / "checkpoints" / "model.zip").read_bytes()


def test_files_keep_the_umask_and_progress_has_one_line_ending(base, work):
    ref = base["ref"]
    for p in [ref / "config.yaml", ref / "progress.csv", ref / "model.zip",
              *(ref / "checkpoints").iterdir()]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_umask(), p
    assert b"\r" not in (ref / "progress.csv").read_bytes()
    old = os.umask(0o027)
    try:
        assert sictl(work, "eval", "-s", "tiny.yaml", "--out", "ev")[0] == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((work / "ev").stat().st_mode) == 0o750
    for p in (work / "ev").iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o640, p


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


def test_a_second_process_on_one_run_is_refused(work):
    run = work / "runs" / "ref"
    before = tree(work)
    with locked_dir(run):
        code, out, err = sictl(work, "train", "--resume", "runs/ref")
    assert code == 2
    one_error_line(err, "runs/ref", "another sictl process")
    assert tree(work) == before


def test_kill_9_inside_each_checkpoint_stage_then_resume_equals_the_uninterrupted_run(base, work):
    """One run killed (SIGKILL) inside a different stage of a checkpoint write in each session; each
    resume starts from the newest complete checkpoint, and the finished run is the reference."""
    run = work / "runs" / "b"
    # (fault in this session, the decision the next session resumes from). Checkpoints are written
    # at 0, 60, 120, ...; a resumed session's first write is the first multiple after its start.
    chain = [("2:model.zip/half", 0),     # torn model file in the new checkpoint: the old stands
             ("2:session.pkl", 60),       # killed between two files
             ("2:state.json", 120),       # complete but not swapped in: the old one stands
             ("2:swap", 240),             # between the two renames: the complete new one wins
             ("2:replay_buffer.pkl", 300)]
    stale = [run / ".progress.csv.deadbeef.tmp", run / ".checkpoints.new-deadbeef"]
    proc = launch(work, "train", "--config", "ddpg.yaml", "--name", "b", **{FAULT_ENV: chain[0][0]})
    for i in range(len(chain) + 1):
        out, err = proc.communicate(timeout=300)
        assert "Traceback" not in err, err
        if i > 0:
            assert f"from decision {chain[i - 1][1]}," in out, out
        if i == 4:
            assert not any(p.exists() for p in stale)
        if i == len(chain):
            break
        assert proc.returncode == -signal.SIGKILL, err
        if i == 3:  # leftovers of an earlier kill: the resume removes them before it trains
            stale[0].write_text("stale")
            stale[1].mkdir()
        fault = {FAULT_ENV: chain[i + 1][0]} if i + 1 < len(chain) else {}
        proc = launch(work, "train", "--resume", run, **fault)
    assert proc.returncode == 0, err
    assert "finished" in out and not list(run.glob(".*"))
    assert_same_run(base["ref"], run)


def _checkpointed(run: Path) -> int:
    """The decision of the run's checkpoint as another process sees it (0 while there is none)."""
    try:
        return json.loads((run / "checkpoints" / "state.json").read_text())["num_timesteps"]
    except (OSError, ValueError, KeyError):
        return 0


def test_kill_9_at_random_moments_then_resume_equals_the_uninterrupted_run(base, work):
    """Each session is killed a random fraction of a second after its checkpoint passed a random
    decision (so at a random point of training, a checkpoint write included), then resumed."""
    run = work / "runs" / "c"
    rng = random.Random(12)
    thresholds = sorted(rng.sample(range(60, 360, 60), 2))
    resumed_from: list[int] = []
    for threshold in thresholds + [None]:
        if (run / "config.yaml").exists():
            proc = launch(work, "train", "--resume", run)
        else:  # killed before the run had its config: its name is still free
            assert not run.exists() or not any(run.iterdir())
            proc = launch(work, "train", "--config", "ddpg.yaml", "--name", "c")
        if threshold is not None:
            while proc.poll() is None and _checkpointed(run) < threshold:
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 0.3))
            proc.kill()
        out, err = proc.communicate(timeout=300)
        assert "Traceback" not in err, err
        resumed_from += [int(line.split("from decision ")[1].split(",")[0])
                         for line in out.splitlines() if "from decision" in line]
    assert proc.returncode == 0, err
    assert resumed_from and min(resumed_from) >= thresholds[0]
    assert_same_run(base["ref"], run)
    assert read_checkpoint(run)["num_timesteps"] == 400


def test_ctrl_c_in_the_first_seconds_leaves_a_run_that_resumes(base, work):
    run = work / "runs" / "d"
    proc = launch(work, "train", "--config", "ddpg.yaml", "--name", "d")
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "config.yaml").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)  # while the model is built, before the first decision
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "--resume" in out and read_checkpoint(run)["num_timesteps"] < 400
    code, out, err = sictl(work, "train", "--resume", "runs/d")
    assert code == 0, err
    assert_same_run(base["ref"], run)


# -- outputs that are made once: staged, renamed into place ---------------------------------------
def test_a_killed_eval_leaves_no_output_and_its_staging_is_cleaned_later(work):
    # Killed with every output staged, right before the rename (deterministic, where a kill
    # after polling for the staging directory was a race with a loaded machine)
    proc = launch(work, "eval", "-s", "tiny.yaml", "--out", "ev", **{KILL_BEFORE_COMMIT_ENV: "1"})
    proc.communicate(timeout=600)
    assert proc.returncode == -signal.SIGKILL
    assert not (work / "ev").exists()
    staging = list(work.glob(".ev.partial-*"))
    assert len(staging) == 1 and (staging[0] / "ev" / "summary.csv").is_file()
    # The same --out is free; the killed command's staging goes once it is old enough
    code, out, err = sictl(work, "eval", "-s", "tiny.yaml", "--out", "ev")
    assert code == 0 and (work / "ev" / "summary.csv").is_file()
    os.utime(staging[0], (time.time() - 60, time.time() - 60))
    assert remove_stale_staging(work) == staging and not staging[0].exists()


def test_a_staged_output_is_all_or_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with StagedOutput(tmp_path / "a" / "b" / "out", tmp_path, "x") as stage:
            (stage.work / "config.yaml").write_text("half")
            raise RuntimeError("failed midway")
    assert list(tmp_path.iterdir()) == []          # nor the parents it made
    with StagedOutput(None, tmp_path / "runs", "x") as stage:
        (stage.work / "summary.csv").write_text("ok")
    with StagedOutput(None, tmp_path / "runs", "x") as second:
        (second.work / "summary.csv").write_text("ok")
    assert (stage.path.name, second.path.name) == ("x", "x-2")
    assert sorted(os.listdir(tmp_path / "runs")) == ["x", "x-2"]
