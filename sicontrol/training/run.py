"""`sictl train`: one run directory per training, checkpoints with the replay buffer, resume.

A run directory holds config.yaml (the fully resolved algorithm config, scenario, rewards, seed,
`--episodes`, package versions and git commit), progress.csv (a row per episode), checkpoints/ (one
atomic unit, `training/checkpoint.py`: at the start, every `checkpoint_every` decisions, on Ctrl-C
and at the end), tb/ (TensorBoard), timing.csv, and model.zip and training_curve.png once finished.
A resumed run continues exactly as the uninterrupted one (docs/training.md).
"""

from __future__ import annotations

import csv
import enum
import shutil
import signal as _signal
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, PositiveInt, ValidationError
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule, set_random_seed

from sicontrol.inputs import InputError, read_yaml, validation_to_input_error
from sicontrol.runs import (atomic_write, file_record, locked_dir, provenance, remove_stale_temp_files,
                            write_yaml)
from sicontrol.training.algorithms import DecayingGaussianNoise, algorithm_class
from sicontrol.training.checkpoint import (CHECKPOINT_DIR, read_checkpoint, restore_model,
                                           restore_progress, write_checkpoint)
from sicontrol.training.config import AlgoConfig, Hyperparameters, TrainingInputs, check_training_inputs
from sicontrol.training.selection import ModelSelection
from sicontrol.training.vec_env import LoopVecEnv

CHECKPOINT = f"{CHECKPOINT_DIR}/model.zip"
BEST = "best/model.zip"  # the policy model selection kept (training/selection.py)


def make_env(config: AlgoConfig, inputs: TrainingInputs | None = None) -> LoopVecEnv:
    """The training VecEnv: `n_envs` slots of the decision loop on the config's scenario (as
    loaded once by `check_training_inputs`)."""
    inputs = inputs or check_training_inputs(config)
    return LoopVecEnv(config.n_envs, reward_scale=config.reward_scale, scenario=inputs.scenario,
                      rewards=inputs.rewards, decision_interval=config.decision_interval,
                      max_change=config.max_change, observation=config.observation,
                      action_span=config.action_span, residual=config.residual)


def action_scale(env: LoopVecEnv) -> float:
    """m/s^2 per unit of the normalised action, (a_max - a_min)/2, from the training cases' own
    limits (the widest span where the cases differ, so the noise is never larger than asked)."""
    spans = {(c.scenario.vehicle.a_max - c.scenario.vehicle.a_min) / 2.0 for c in env.setup.cases}
    return max(spans)


def learning_rate_schedule(h: Hyperparameters) -> float | LinearSchedule:
    """The actor's rate as a function of SB3's progress_remaining (1 at the start, 0 at
    total_timesteps, kept across resumes); the critic's follows it (algorithms._CriticRate)."""
    if h.final_learning_rate_fraction == 1.0:
        return h.actor_learning_rate
    return LinearSchedule(h.actor_learning_rate, h.actor_learning_rate * h.final_learning_rate_fraction,
                          end_fraction=1.0)


def build_model(config: AlgoConfig, env: LoopVecEnv, run_dir: Path):
    h = config.hyperparameters
    cls = algorithm_class(config.algo)
    kwargs: dict[str, Any] = dict(
        learning_rate=learning_rate_schedule(h), critic_learning_rate=h.critic_learning_rate,
        buffer_size=h.buffer_size, learning_starts=h.learning_starts, batch_size=h.batch_size,
        tau=h.tau, gamma=h.gamma, train_freq=h.train_freq, gradient_steps=h.gradient_steps,
        policy_kwargs={"net_arch": list(h.net_arch)}, seed=config.seed, verbose=0, device="cpu",
        tensorboard_log=str(run_dir / "tb"))
    noise = config.noise
    if config.algo == "sac":
        e = config.entropy
        if e is not None:
            kwargs.update(ent_coef=f"auto_{float(np.exp(e.initial_log_alpha))}",
                          target_entropy=e.target_entropy, entropy_learning_rate=e.learning_rate)
    if noise is not None:
        kwargs["action_noise"] = DecayingGaussianNoise(
            noise.initial_variance, noise.decay, noise.min_variance,
            accel_per_unit=action_scale(env), n_envs=config.n_envs, seed=config.seed)
    if config.smoothness is not None:
        m = config.smoothness
        kwargs["smoothness"] = (m.temporal, m.spatial, m.spatial_sd)
    if config.pre_tanh_penalty > 0:
        kwargs["pre_tanh_penalty"] = config.pre_tanh_penalty
    kwargs.update(config.sb3)
    return cls("MlpPolicy", env, **kwargs)


class Outcome(enum.Enum):
    """How a `train` or `resume` call ended."""

    FINISHED = "finished"
    ALREADY_FINISHED = "already finished"  # a resume of a run that had nothing left to do
    INTERRUPTED = "interrupted"  # Ctrl-C, SIGTERM: a checkpoint was saved; `--resume` continues


class Interrupt:
    """Ctrl-C or SIGTERM during training asks for a checkpoint and a clean stop at the next
    decision; a second signal raises KeyboardInterrupt at once (the last complete checkpoint stands).

    SIGTERM is what a cluster's scheduler sends at a job's time limit (Slurm, before SIGKILL); it
    is taken only where nothing else handles it (a Ray worker's handler, or a grid worker's, which
    reaches training through `stop`, stays). `stop()`, where given, is asked at each decision too:
    a grid worker's stop (its grid stopping, or its grid's process gone), which counts as no
    signal."""

    SIGNALS = (_signal.SIGINT, _signal.SIGTERM)

    def __init__(self, stop: Callable[[], bool] | None = None) -> None:
        self.signalled = False
        self._stop = stop
        self._old: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        return self.signalled or (self._stop is not None and self._stop())

    def _handler(self, signum, frame) -> None:
        if self.signalled:
            raise KeyboardInterrupt
        self.signalled = True

    def __enter__(self) -> Interrupt:
        for sig in self.SIGNALS:
            if sig == _signal.SIGTERM and _signal.getsignal(sig) is not _signal.SIG_DFL:
                continue
            try:
                self._old[sig] = _signal.signal(sig, self._handler)
            except ValueError:  # not the main thread: no signal to catch
                break
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            _signal.signal(sig, old)


class TrainingCallback(BaseCallback):
    """Per-episode progress.csv, checkpoints, the rich progress bar, and stopping (Ctrl-C,
    `--episodes`).

    Checkpoints are written at a rollout's start, the one moment between two decisions at which
    every transition so far is stored and every update done, so a resume starts from a state the
    uninterrupted run also passed through. A stop is also taken there: the checkpoint is written,
    and the next step (already taken by stable-baselines3, not yet stored) ends `learn()` unlogged.
    """

    def __init__(self, run_dir: Path, config: AlgoConfig, total: int, interrupt: Interrupt,
                 progress=None, state: dict[str, Any] | None = None,
                 max_episodes: int | None = None):
        super().__init__()
        self.run_dir, self.config, self.total = run_dir, config, total
        self.interrupt, self.progress, self.max_episodes = interrupt, progress, max_episodes
        self.task = None
        self.episodes = state["episodes"] if state else 0
        self.partial: list[dict[str, float]] | None = state["partial"] if state else None
        self.saved: dict[str, Any] | None = state  # the counters of the last checkpoint
        every = config.checkpoint_every
        self.next_checkpoint = (state["num_timesteps"] // every + 1) * every if state else 0
        self.stopping = False
        self.acc: list[dict[str, float]] = []
        self.recent: list[float] = []
        self._file = None
        self._columns: list[str] | None = None

    def _on_training_start(self) -> None:
        self.acc = self.partial or [self._blank() for _ in range(self.training_env.num_envs)]
        path = self.run_dir / "progress.csv"
        if path.exists() and path.stat().st_size > 0:
            with open(path, newline="") as f:
                self._columns = next(csv.reader(f))
        self._file = open(path, "a", newline="")
        if self.progress is not None:
            self.task = self.progress.add_task("training", total=self.total,
                                               completed=self.num_timesteps, episodes=self.episodes,
                                               rolling="-")

    @staticmethod
    def _blank() -> dict[str, float]:
        return {"return": 0.0, "length": 0, "collision": 0, "red_violation": 0, "shield_steps": 0}

    def _stop_wanted(self) -> bool:
        return self.interrupt.requested or (self.max_episodes is not None
                                            and self.episodes >= self.max_episodes)

    def _on_rollout_start(self) -> None:
        stop = self._stop_wanted()
        if stop or self.num_timesteps >= self.next_checkpoint:
            self.save_checkpoint()
        self.stopping = stop

    def _on_step(self) -> bool:
        if self.stopping:
            return False
        for i, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            a = self.acc[i]
            a["length"] += 1
            a["return"] += info.get("reward", 0.0)
            for k, v in info.items():
                if k.startswith("r_"):
                    a["sum_" + k[2:]] = a.get("sum_" + k[2:], 0.0) + v
            a["collision"] |= int(info.get("collision", False))
            a["red_violation"] |= int(info.get("red_violation", False))
            a["shield_steps"] += int(info.get("shield", False))
            if done:
                self._write_row(a)
                self.acc[i] = self._blank()
        if self.progress is not None and self.n_calls % 50 == 0:
            rolling = f"{np.mean(self.recent[-50:]):.1f}" if self.recent else "-"
            self.progress.update(self.task, completed=self.num_timesteps, episodes=self.episodes,
                                 rolling=rolling)
        return True

    def _write_row(self, a: dict[str, float]) -> None:
        self.episodes += 1
        row = {"episode": self.episodes, "timesteps": self.num_timesteps, **a}
        writer = csv.writer(self._file, lineterminator="\n")
        if self._columns is None:
            self._columns = list(row)
            writer.writerow(self._columns)
        writer.writerow([row.get(c, 0.0) for c in self._columns])
        self._file.flush()
        self.recent.append(a["return"])

    def save_checkpoint(self) -> None:
        """A checkpoint of the present state, unless the last one already is."""
        if self.saved is not None and self.saved["num_timesteps"] == self.num_timesteps:
            return
        if self._file is not None:
            self._file.flush()
        counters = {"num_timesteps": self.num_timesteps, "episodes": self.episodes,
                    "partial": [dict(a) for a in self.acc]}
        write_checkpoint(self.run_dir, self.model, (self.run_dir / "progress.csv").read_bytes(),
                         counters)
        self.saved = counters
        every = self.config.checkpoint_every
        self.next_checkpoint = (self.num_timesteps // every + 1) * every

    def close(self) -> None:
        if self._file:
            self._file.close()
            self._file = None


class RunFile(BaseModel):
    """The part of a run's config.yaml that training reads back."""

    model_config = ConfigDict(extra="ignore")

    algorithm: AlgoConfig
    max_episodes: PositiveInt | None = None


def _run_config(config: AlgoConfig, max_episodes: int | None, inputs: TrainingInputs
                ) -> dict[str, Any]:
    scenario, rewards = inputs.scenario.scenario, inputs.rewards
    return {"algorithm": config.model_dump(mode="json"),
            "scenario": scenario.model_dump(mode="json", by_alias=True),
            "scenario_file": str(scenario.source),
            "rewards": rewards.to_dict(), "seed": config.seed, "max_episodes": max_episodes,
            "provenance": provenance()}


def _finished(state: dict[str, Any], config: AlgoConfig, max_episodes: int | None) -> bool:
    return state["num_timesteps"] >= config.total_timesteps or (
        max_episodes is not None and state["episodes"] >= max_episodes)


def _finish(run_dir: Path, trained: bool, selected: Path | None = None) -> None:
    """The finished run's model.zip (the selected best policy, else its last checkpoint's) and
    training curve: redrawn after training, else only written where a kill left them missing or
    different."""
    final = run_dir / "model.zip"
    source = selected if selected is not None else run_dir / CHECKPOINT
    if selected is None and (run_dir / BEST).is_file():
        source = run_dir / BEST
    if not final.is_file() or file_record(final) != file_record(source):
        atomic_write(final, lambda p: shutil.copyfile(source, p))
    if trained or not (run_dir / "training_curve.png").is_file():
        plot_training_curve(run_dir)


def _learn(model, config: AlgoConfig, run_dir: Path, callback: TrainingCallback,
           max_episodes: int | None) -> Outcome:
    selection = ModelSelection(run_dir, config) if config.selection is not None else None
    try:
        model.learn(total_timesteps=config.total_timesteps - model.num_timesteps,
                    callback=[callback] + [selection] * bool(selection),
                    reset_num_timesteps=False, tb_log_name="tb", progress_bar=False)
    finally:
        callback.close()
    if not callback.stopping:  # learn() ran to total_timesteps and ended between two decisions
        callback.save_checkpoint()
    if _finished(callback.saved, config, max_episodes):
        best = None
        if selection is not None:  # model.zip is the best policy on the validation scenarios
            if selection.model is None:
                selection.init_callback(model)
            best = selection.finish()
        _finish(run_dir, trained=True, selected=best)
        return Outcome.FINISHED
    return Outcome.INTERRUPTED


def _progress_columns():
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total} decisions"),
                    TextColumn("episodes {task.fields[episodes]}"),
                    TextColumn("rolling return {task.fields[rolling]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), transient=False)


def override(config: AlgoConfig, options: dict[str, tuple[str, Any]]) -> AlgoConfig:
    """`config` with command-line options applied, {option: (field, value)}; a value of None is
    not given. Each is validated like the file's field; an error names the option (`--seed`)."""
    updates = {field: value for field, value in options.values() if value is not None}
    try:
        new = AlgoConfig.model_validate({**config.model_dump(), **updates})
        # Still the file's config: its messages name the file and line.
        new._source, new._yaml = config._source, config._yaml
        return new
    except ValidationError as exc:
        err = validation_to_input_error(exc, None, data=updates)
        top = (err.field or "").split(".")[0]
        option = next((o for o, (f, v) in options.items() if f == top and v is not None), None)
        if option is None:
            raise err from None
        raise InputError(err.message, field=option) from None


def _new_model(config: AlgoConfig, run_dir: Path, inputs: TrainingInputs | None = None):
    set_random_seed(config.seed)
    env = make_env(config, inputs)
    env.seed(config.seed)
    return build_model(config, env, run_dir)


def train(config: AlgoConfig, run_dir: Path, show_progress: bool = True,
          max_episodes: int | None = None, inputs: TrainingInputs | None = None,
          stop: Callable[[], bool] | None = None) -> Outcome:
    """Train from scratch into a new, empty `run_dir`; Ctrl-C, SIGTERM or a true `stop()` saves a
    checkpoint and returns INTERRUPTED. A failure before the first checkpoint (at step 0) removes
    `run_dir` again.

    `max_episodes` (default: the config's total_episodes) ends training after that many episodes
    (or at total_timesteps, if sooner); `inputs`: the config's scenario and rewards as
    `check_training_inputs` loaded them.
    """
    run_dir = Path(run_dir)
    max_episodes = max_episodes or config.total_episodes
    try:
        with locked_dir(run_dir), Interrupt(stop) as interrupt:
            torch.set_num_threads(1)
            inputs = inputs or check_training_inputs(config)
            write_yaml(run_dir / "config.yaml", _run_config(config, max_episodes, inputs))
            model = _new_model(config, run_dir, inputs)
            return _run(model, config, run_dir, show_progress, interrupt, None, max_episodes)
    except BaseException:
        if run_dir.is_dir() and not (run_dir / CHECKPOINT_DIR).exists():
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _run(model, config, run_dir, show_progress, interrupt, state, max_episodes) -> Outcome:
    progress = _progress_columns() if show_progress else None
    callback = TrainingCallback(run_dir, config, config.total_timesteps, interrupt, progress, state,
                                max_episodes)
    start = time.time()
    try:
        if progress is not None:
            with progress:
                return _learn(model, config, run_dir, callback, max_episodes)
        return _learn(model, config, run_dir, callback, max_episodes)
    finally:
        # decisions at the session's end: its last checkpoint's (where a resume goes on from)
        decisions = callback.saved["num_timesteps"] if callback.saved else model.num_timesteps
        with open(run_dir / "timing.csv", "a", newline="") as f:
            f.write(f"{time.time() - start:.1f},{decisions}\n")


def load_run_file(run_dir: Path) -> RunFile:
    """A training run's config.yaml, validated; InputError naming the file and field if it is
    missing, truncated or not a training run's."""
    run_dir = Path(run_dir)
    path = run_dir / "config.yaml"
    if not run_dir.is_dir():
        raise InputError("no such run directory", file=run_dir)
    if not path.is_file():
        raise InputError("not a training run (no config.yaml)", file=run_dir)
    data, root = read_yaml(path)
    if not isinstance(data, dict) or "algorithm" not in data:
        raise InputError("not a training run's config (no 'algorithm' section): an eval, sweep or "
                         "report directory, or a truncated file", file=path)
    try:
        return RunFile.model_validate(data)
    except ValidationError as exc:
        raise validation_to_input_error(exc, path, root, data) from None


def load_run_config(run_dir: Path) -> AlgoConfig:
    return load_run_file(run_dir).algorithm


def resume(run_dir: Path, show_progress: bool = True,
           on_start: Callable[[dict[str, Any] | None], None] | None = None,
           stop: Callable[[], bool] | None = None) -> Outcome:
    """Continue a run from its last checkpoint, exactly as it would have gone on uninterrupted.

    Before anything else the run's config.yaml and every checkpoint file are verified (a missing,
    truncated or changed file is an InputError naming it). A finished run is completed where a kill
    left it short (model.zip, the curve) and reported ALREADY_FINISHED, its files untouched
    otherwise. A run killed before its first checkpoint starts again from scratch.
    `on_start(state)` is told the verified checkpoint's counters (None: from scratch) before
    training goes on; `stop` as in `train`.
    """
    run_dir = Path(run_dir)
    run_file = load_run_file(run_dir)
    config, max_episodes = run_file.algorithm, run_file.max_episodes
    with locked_dir(run_dir), Interrupt(stop) as interrupt:
        state = read_checkpoint(run_dir)
        remove_stale_temp_files(run_dir)
        torch.set_num_threads(1)
        if on_start is not None and (state is None or not _finished(state, config, max_episodes)):
            on_start(state)
        if state is None:
            for leftover in ("progress.csv", "timing.csv", "tb"):
                path = run_dir / leftover
                shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)
            model = _new_model(config, run_dir)
            return _run(model, config, run_dir, show_progress, interrupt, None, max_episodes)
        if _finished(state, config, max_episodes):
            restore_progress(run_dir)
            _finish(run_dir, trained=False)
            return Outcome.ALREADY_FINISHED
        restore_progress(run_dir)
        model = restore_model(run_dir, algorithm_class(config.algo), run_dir / "tb")
        return _run(model, config, run_dir, show_progress, interrupt, state, max_episodes)


def load_policy(run_dir: Path, model: Path | None = None):
    """A run's trained policy (model.zip, else its checkpoint's; or `model`, another of its files
    such as candidates/3750.zip) as a controller; a missing, truncated or corrupt model or
    config.yaml is an InputError naming it."""
    from sicontrol.training.policy import TrainedPolicy, model_file

    config = load_run_config(run_dir)
    path = model_file(Path(run_dir)) if model is None else Path(model)
    if not path.is_file():
        raise InputError("no such model file", file=path)
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except (OSError, zipfile.BadZipFile) as exc:
        raise InputError(f"not a complete model file (truncated or corrupt?): {exc}",
                         file=path) from None
    if bad is not None:
        raise InputError(f"corrupt model file (bad CRC in {bad})", file=path)
    try:
        return TrainedPolicy(Path(run_dir), config, path)
    except Exception as exc:  # noqa: BLE001 - a readable zip that is not a model of this run
        raise InputError(f"cannot load the model ({type(exc).__name__}: {exc})", file=path) from None


def plot_training_curve(run_dir: Path, window: int = 50) -> Path | None:
    import pandas as pd

    from sicontrol.plots import plot_training_curves
    from sicontrol.runs import save_figure

    path = run_dir / "progress.csv"
    if not path.exists() or path.stat().st_size == 0:
        return None
    fig = plot_training_curves({run_dir.name: pd.read_csv(path)}, window)
    out = save_figure(run_dir / "training_curve.png", fig)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return out


def default_run_name(config: AlgoConfig) -> str:
    from sicontrol.runs import default_name, timestamp

    return default_name(config.algo, Path(config.scenario).stem, timestamp())
