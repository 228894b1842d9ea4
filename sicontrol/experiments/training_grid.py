"""Training grids: algorithm x seed x variant, each run trained (or resumed) and then evaluated.

Backends: `local` (a process pool on this machine) and `ray` (each run a Ray task, on a local Ray or
an existing cluster via its address). A grid directory runs/<grid>/ holds one run directory per
task; a run is finished when its `result.json` exists. Running a grid again skips finished runs,
resumes runs that have a checkpoint and restarts the others; a failed run is reported with its error
and does not stop the rest.

Stopping a local grid: Ctrl-C or SIGTERM to the `sictl` process stops it cleanly, as one run's
Ctrl-C does. The runs in training save a checkpoint and stop (status "interrupted"), a run being
evaluated finishes its evaluation, queued runs do not start ("not started"). A worker whose grid
process is gone (killed with SIGKILL) checkpoints its run and exits by itself within seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sicontrol.inputs import InputError
from sicontrol.runs import write_text

STOPPED = ("interrupted", "not started")  # statuses of a stopped grid's unfinished runs


@dataclass(frozen=True)
class GridTask:
    grid_dir: str
    algo: str
    seed: int
    variant: str = "default"
    config: str | None = None  # algorithm config path (default: algos/<algo>.yaml)
    rewards: str | None = None
    scenario: str | None = None
    timesteps: int | None = None

    @property
    def run_dir(self) -> Path:
        return Path(self.grid_dir) / f"{self.algo}-{self.variant}-seed{self.seed}"


def parse_seeds(text: str) -> list[int]:
    """'0-4' -> [0, 1, 2, 3, 4]; '0,2,5' -> [0, 2, 5]."""
    seeds: list[int] = []
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            if "-" in part:
                lo, hi = part.split("-", 1)
                seeds.extend(range(int(lo), int(hi) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise InputError(f"'{text}' is not a seed list like 0-4 or 0,1,2", field="--seeds") from None
    if not seeds:
        raise InputError("no seeds given", field="--seeds")
    return seeds


def eval_scenarios() -> tuple[str, ...]:
    """What a grid evaluates each finished run on: the test scenarios and scenarios/stress."""
    from sicontrol.experiments.competence import TEST_SCENARIOS, stress_scenarios

    return TEST_SCENARIOS + stress_scenarios()


def run_metrics(run_dir: Path, write_eval: bool = True) -> dict[str, float]:
    """Evaluate a finished run's policy on the evaluation scenarios; the figures per scenario.

    With `write_eval`, the per-case summaries go to run_dir/eval/<scenario>.csv (a grid's runs)."""
    from sicontrol.experiments.competence import scenario_metrics, summaries
    from sicontrol.runs import write_csv
    from sicontrol.training.policy import TrainedPolicy
    from sicontrol.training.run import load_run_config

    config = load_run_config(run_dir)
    out: dict[str, float] = {}
    sms = summaries(TrainedPolicy(run_dir, config), eval_scenarios())
    for name, sm in sms.items():
        if write_eval:
            write_csv(run_dir / "eval" / f"{name}.csv", sm)
        out.update(scenario_metrics(name, sm, sm.attrs["has_signal"]))
    return out


def run_task(task: GridTask, stop: Callable[[], bool] | None = None) -> dict:
    """Train (or resume) one run and evaluate it; never raises: errors come back in the result.
    A true `stop()` ends its training at a checkpoint (status "interrupted")."""
    run_dir = task.run_dir
    result_file = run_dir / "result.json"
    try:
        if result_file.exists():
            return {**json.loads(result_file.read_text()), "status": "skipped (finished)"}
        import torch

        from sicontrol.training.config import load_algo_config
        from sicontrol.training.run import Outcome, resume, train

        torch.set_num_threads(1)
        if (run_dir / "config.yaml").exists():
            # resume() finishes what a killed run left: from its checkpoint, or from scratch
            outcome = resume(run_dir, show_progress=False, stop=stop)
        else:
            if run_dir.exists():
                shutil.rmtree(run_dir)  # a start killed before it wrote its config
            cfg = load_algo_config(task.config or task.algo)
            updates = {k: v for k, v in {"seed": task.seed, "rewards": task.rewards,
                                          "scenario": task.scenario,
                                          "total_timesteps": task.timesteps}.items()
                       if v is not None}
            cfg = cfg.model_validate({**cfg.model_dump(), **updates})
            run_dir.mkdir(parents=True)
            outcome = train(cfg, run_dir, show_progress=False, stop=stop)
        if outcome is Outcome.INTERRUPTED:
            return {**asdict(task), "status": "interrupted"}
        metrics = run_metrics(run_dir)
        result = {**asdict(task), "run_dir": str(run_dir), "status": "finished", **metrics}
        write_text(result_file, json.dumps(result, indent=1))
        return result
    except KeyboardInterrupt:  # a second Ctrl-C: the run's last complete checkpoint stands
        return {**asdict(task), "status": "interrupted"}
    except BaseException as exc:  # noqa: BLE001 - a failed run must not stop the grid
        return {**asdict(task), "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=5)}


# A local grid worker's state: the grid's stop event, its grid process, whether a run is in hand
# and whether the worker itself was signalled.
_worker: dict = {}


def _start_worker(stop_event, parent: int) -> None:
    """A local grid worker. Outside training (`Interrupt` catches them there) a terminal's Ctrl-C
    is ignored and a SIGTERM (a scheduler's, sent to every process of the job) asks the worker to
    stop like the grid's event, a second one at once: neither kills it between runs or in an
    evaluation, which would break the pool. A thread watches for the grid process to be gone:
    then the run in hand stops at a checkpoint, and an idle worker exits at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    _worker.update(event=stop_event, parent=parent, busy=False, signalled=False)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        if not _worker["busy"]:
            os._exit(0)  # idle, waiting for a run nobody will send

    threading.Thread(target=watch, daemon=True).start()


def _on_sigterm(signum, frame) -> None:
    if _worker["signalled"]:
        raise KeyboardInterrupt
    _worker["signalled"] = True


def _orphaned() -> bool:
    return os.getppid() != _worker["parent"]


def _worker_stop() -> bool:
    return _worker["signalled"] or _orphaned() or _worker["event"].is_set()


def _worker_task(task: GridTask) -> dict:
    _worker["busy"] = True
    try:
        if _worker_stop():
            return _unstarted(task)
        return run_task(task, stop=_worker_stop)
    finally:
        if _orphaned():
            os._exit(0)  # nobody to report to; the run is at a checkpoint or finished
        _worker["busy"] = False


def _unstarted(task: GridTask) -> dict:
    """A run a stopping grid did not start: as finished where it already was."""
    result_file = task.run_dir / "result.json"
    if result_file.exists():
        return {**json.loads(result_file.read_text()), "status": "skipped (finished)"}
    return {**asdict(task), "status": "not started"}


class _GridStop:
    """While a local grid runs: Ctrl-C or SIGTERM to this process sets the workers' stop event
    and cancels the queued runs (once; the runs stop at their next decision)."""

    def __init__(self, event, on_stop: Callable[[], None] | None) -> None:
        self.event, self.on_stop, self.futures = event, on_stop, []
        self._old: dict[int, object] = {}

    def _handler(self, signum, frame) -> None:
        if not self.event.is_set():
            self.event.set()
            for fut in self.futures:
                fut.cancel()
            if self.on_stop is not None:
                self.on_stop()

    def __enter__(self) -> _GridStop:
        if threading.current_thread() is threading.main_thread():
            self._old = {sig: signal.signal(sig, self._handler)
                         for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_grid(tasks: list[GridTask], backend: str = "local", workers: int = 2,
             address: str | None = None, on_result: Callable[[dict], None] | None = None,
             on_stop: Callable[[], None] | None = None) -> list[dict]:
    """Run every task on the chosen backend; results in task order. A local grid stops cleanly
    on Ctrl-C or SIGTERM (`on_stop()` is then called once); its unfinished runs come back with a
    status in STOPPED."""
    if backend == "local":
        import multiprocessing as mp
        from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed

        ctx = mp.get_context("spawn")
        results: dict[int, dict] = {}
        with _GridStop(ctx.Event(), on_stop) as stop, ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_start_worker,
                initargs=(stop.event, os.getpid())) as pool:
            futures = {pool.submit(_worker_task, t): i for i, t in enumerate(tasks)}
            stop.futures = list(futures)
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except CancelledError:
                    results[i] = _unstarted(tasks[i])
                except BaseException as exc:  # noqa: BLE001 - a killed worker process
                    # once stopping, a worker lost (a second signal) is a stopped run, not a fault
                    status = "interrupted" if stop.event.is_set() else "failed"
                    results[i] = {**asdict(tasks[i]), "status": status, "error": repr(exc)}
                if on_result is not None:
                    on_result(results[i])
        return [results[i] for i in range(len(tasks))]
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise InputError("the ray backend needs Ray: pip install 'sicontrol[ray]'",
                             field="--backend") from None
        started = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            started = True
        try:
            # A lost worker or node re-runs the task, which resumes from its last checkpoint.
            remote = ray.remote(num_cpus=1, max_retries=2)(run_task)
            refs = [remote.remote(t) for t in tasks]
            results = []
            for t, ref in zip(tasks, refs):
                try:
                    r = ray.get(ref)
                except Exception as exc:  # noqa: BLE001
                    r = {**asdict(t), "status": "failed", "error": repr(exc)}
                if on_result is not None:
                    on_result(r)
                results.append(r)
            return results
        finally:
            if started:
                ray.shutdown()
    raise InputError(f"unknown backend '{backend}'; expected local or ray", field="--backend")


def reference_rows() -> list[dict]:
    """IDM with and without the shield and IDM tuned on validation (`competence.TUNED_IDM`, with
    the shield) on every evaluation scenario, and the recorded human followers on the recorded
    pairs, measured like the runs (deterministic: one 'seed' each)."""
    from sicontrol.controllers import make_controller
    from sicontrol.experiments.competence import IDM_BASELINES, TUNED_IDM, measure

    rows = []
    references = [(spec, eval_scenarios()) for spec in (*IDM_BASELINES, TUNED_IDM)] + \
        [("human", ("pairs_test",))]
    names = {IDM_BASELINES[1]: "idm-bare", TUNED_IDM: "idm-tuned"}
    for spec, scenarios in references:
        metrics = measure(make_controller(spec), scenarios)
        name = names.get(spec, spec)
        rows.append({"algo": name, "variant": "reference", "seed": 0, "status": "finished", **metrics})
    return rows


def aggregate(results: list[dict], reps: int | None = None) -> pd.DataFrame:
    """Per algorithm-variant and metric over seeds: mean and IQM, each with its 95 % stratified
    bootstrap CI (rliable, `experiments.statistics`), and the number of seeds."""
    from sicontrol.experiments.statistics import REPS, per_task_estimates

    done = pd.DataFrame([r for r in results if r.get("status") in ("finished", "skipped (finished)")])
    if done.empty:
        return pd.DataFrame()
    metrics = [c for c in done.columns if "/" in c]
    rows = []
    for (algo, variant), g in done.groupby(["algo", "variant"], sort=False):
        values = g[metrics].to_numpy(dtype=float)
        # metrics every seed has go through one bootstrap; any other on its own seeds
        full = ~np.isnan(values).any(axis=0)
        parts = [(np.flatnonzero(full), values[:, full])]
        parts += [([j], values[~np.isnan(values[:, j]), j][:, None])
                  for j in np.flatnonzero(~full) if (~np.isnan(values[:, j])).any()]
        for cols, matrix in parts:
            if not len(cols):
                continue
            est = per_task_estimates(matrix, reps or REPS)
            for j, e in zip(cols, est.itertuples()):
                rows.append({"algo": algo, "variant": variant, "metric": metrics[j],
                             "mean": e.mean, "ci_low": e.mean_low, "ci_high": e.mean_high,
                             "iqm": e.iqm, "iqm_low": e.iqm_low, "iqm_high": e.iqm_high,
                             "seeds": len(matrix)})
    return pd.DataFrame(rows)


def wide_table(agg: pd.DataFrame) -> pd.DataFrame:
    """Metrics as rows, algorithm-variants as columns, cells 'IQM [95% CI] (mean, n seeds)'."""
    if agg.empty:
        return agg

    def cell(r) -> str:
        if r["seeds"] == 1:
            return f"{r['mean']:.3g}"
        return (f"{r['iqm']:.3g} [{r['iqm_low']:.3g}, {r['iqm_high']:.3g}] "
                f"(mean {r['mean']:.3g}, n={r['seeds']})")

    agg = agg.assign(column=agg["algo"] + np.where(agg["variant"].isin(["default", "reference"]), "",
                                                   "-" + agg["variant"]), cell=agg.apply(cell, axis=1))
    return agg.pivot(index="metric", columns="column", values="cell").reset_index()
