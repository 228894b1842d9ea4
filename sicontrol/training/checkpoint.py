"""Training checkpoints: one directory, replaced as a unit, verified before anything resumes from it.

`runs/<id>/checkpoints/` holds

- `model.zip`: stable-baselines3's save (weights, optimisers, step and update counters, the action
  noise with its generator, the last observation);
- `replay_buffer.pkl`: the replay buffer;
- `session.pkl`: the training environment as it stands (each slot's simulator, leader and
  `np_random`) and the process's random generators (python `random`, numpy's global generator,
  torch's, the action space's);
- `progress.csv`: the run's progress.csv as of the checkpoint;
- `state.json`, written last: the counters (decisions, episodes, the partial episodes' sums) and
  each file's size and SHA-256.

A new checkpoint is built in `.checkpoints.new-*` and swapped in (`runs.replace_dir`); a process
killed at any moment leaves either the old or the new one complete, which `read_checkpoint`
recovers, verifies and returns. Resuming from it continues exactly as the uninterrupted run would
have (docs/training.md, "Resume").

The pickles are code: load only runs you trust.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
import signal
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import torch

from sicontrol.inputs import InputError
from sicontrol.runs import file_record, recover_dir, replace_dir, staging_dir, verify_files, write_bytes

CHECKPOINT_DIR = "checkpoints"
MANIFEST = "state.json"
FORMAT = 2
FILES = ("model.zip", "replay_buffer.pkl", "session.pkl", "progress.csv")

# Fault injection for the tests: "N:STAGE" kills this process (SIGKILL) in its Nth checkpoint
# write right after STAGE: a file name (written), "FILE/half" (written, then cut to half its size),
# "state.json" (manifest written, not yet swapped in) or "swap" (old moved aside, new not yet in).
FAULT_ENV = "SICONTROL_TEST_KILL_IN_CHECKPOINT"
_writes = 0


def _fault(stage: str, path: Path | None = None) -> None:
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    n, _, at = spec.partition(":")
    if int(n) != _writes:
        return
    if at == f"{stage}/half" and path is not None:
        with open(path, "r+b") as f:
            f.truncate(path.stat().st_size // 2)
    elif at != stage:
        return
    os.kill(os.getpid(), signal.SIGKILL)


def _rng_state(model) -> dict[str, Any]:
    return {"python": random.getstate(), "numpy": np.random.get_state(),
            "torch": torch.get_rng_state(),
            "action_space": model.action_space.np_random.bit_generator.state}


def _set_rng_state(model, state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    model.action_space.np_random.bit_generator.state = state["action_space"]


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def write_checkpoint(run_dir: Path, model, progress: bytes, counters: dict[str, Any]) -> None:
    """Write the model, its replay buffer, the environment and RNG states and `progress` (the
    bytes of progress.csv so far) as one new checkpoint replacing the last.

    Call it only between two decisions (the callback's rollout start), when every transition so
    far is in the buffer and every update done: the state is then exactly the one a resumed
    `learn()` starts from.
    """
    global _writes
    _writes += 1
    target = checkpoint_dir(run_dir)
    new = staging_dir(target)
    try:
        writers = {
            "model.zip": lambda p: model.save(p),
            "replay_buffer.pkl": lambda p: model.save_replay_buffer(p),
            "session.pkl": lambda p: p.write_bytes(cloudpickle.dumps(
                {"env": model.get_env(), "rng": _rng_state(model)})),
            "progress.csv": lambda p: p.write_bytes(progress),
        }
        records = {}
        for name in FILES:
            path = new / name
            writers[name](path)
            with open(path, "rb+") as f:
                os.fsync(f.fileno())
            _fault(name, path)
            records[name] = file_record(path)
        write_bytes(new / MANIFEST, json.dumps(
            {"format": FORMAT, **counters, "files": records}, indent=1).encode())
        _fault(MANIFEST)
        replace_dir(new, target, between=lambda: _fault("swap"))
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        raise


def read_checkpoint(run_dir: Path) -> dict[str, Any] | None:
    """The verified state of a run's checkpoint, or None if the run has none yet.

    First puts back a checkpoint whose swap a killed process interrupted and removes leftovers
    (the caller holds the run's lock). Every file the manifest names must have its recorded size
    and SHA-256, and the checkpoint's progress.csv as many rows as it counts episodes; anything
    else is an InputError naming the file.
    """
    target = checkpoint_dir(run_dir)
    recover_dir(target, complete=lambda d: (d / MANIFEST).is_file())
    if not target.exists():
        return None
    manifest = target / MANIFEST
    if not manifest.is_file():
        raise InputError("checkpoint without its state.json: torn by an older sicontrol, or "
                         "changed by hand; it cannot be verified", file=target)
    try:
        state = json.loads(manifest.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc})", file=manifest) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise InputError("written by an older sicontrol (no file hashes): it cannot be verified, "
                         "so it is not resumed; `sictl eval --model` still reads its model",
                         file=manifest)
    files = state.get("files", {})
    missing = [f for f in FILES if f not in files]
    if missing or not all(isinstance(state.get(k), int) for k in ("num_timesteps", "episodes")) \
            or not isinstance(state.get("partial"), list):
        raise InputError(f"incomplete manifest (lacks {', '.join(missing) or 'its counters'})",
                         file=manifest)
    verify_files(target, files, manifest)
    rows = progress_rows((target / "progress.csv").read_bytes())
    if rows != state["episodes"]:
        raise InputError(f"counts {state['episodes']} episode(s) but the checkpoint's progress.csv "
                         f"has {rows} row(s)", file=manifest)
    return state


def progress_rows(progress: bytes) -> int:
    """The episodes a progress.csv's bytes hold: its lines after the header."""
    lines = progress.count(b"\n")
    return max(lines - 1, 0)


def restore_progress(run_dir: Path) -> bool:
    """Make the run's progress.csv the checkpoint's: rows a killed run logged after its checkpoint
    are dropped (the resumed run logs them again, identically). True if the file changed."""
    saved = (checkpoint_dir(run_dir) / "progress.csv").read_bytes()
    live = Path(run_dir) / "progress.csv"
    if live.is_file() and live.read_bytes() == saved:
        return False
    write_bytes(live, saved)
    return True


def restore_model(run_dir: Path, cls, tensorboard_log: Path):
    """The model of a verified checkpoint with its replay buffer, environment and RNG states, ready
    to `learn(reset_num_timesteps=False)` on."""
    target = checkpoint_dir(run_dir)
    try:
        with open(target / "session.pkl", "rb") as f:
            session = pickle.load(f)  # noqa: S301 - a run's own checkpoint (trust boundary documented)
        # Loading without the env keeps stable-baselines3 from re-seeding it; set_env keeps the
        # last observation, so learn() goes on from the saved step instead of resetting.
        model = cls.load(target / "model.zip", env=None, device="cpu")
        model.set_env(session["env"], force_reset=False)
        model.load_replay_buffer(target / "replay_buffer.pkl")
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - verified files that still do not load
        raise InputError(f"cannot load the checkpoint ({type(exc).__name__}: {exc})",
                         file=target) from None
    model.tensorboard_log = str(tensorboard_log)
    _set_rng_state(model, session["rng"])  # load() seeded every generator afresh
    return model
