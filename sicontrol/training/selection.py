"""Model selection during training: the deterministic policy is evaluated on validation scenarios
(disjoint from the test and stress scenarios, and from the training mix) every `every` decisions
and once more at the end; the best by `validation_score` is kept, and becomes the run's model.zip.

Run directory: best/model.zip (the best so far) and best/state.json (its score and decision count,
so that a resumed run keeps competing against it), validation.csv (a row per evaluation) and, with
`keep_all`, candidates/<decisions>.zip (every evaluated policy, the kept one included).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from sicontrol.runs import atomic_write, write_text
from sicontrol.training.config import AlgoConfig

BEST = "best/model.zip"
BEST_STATE = "best/state.json"
CANDIDATE = "best/candidate.zip"
CANDIDATES = "candidates"
LOG = "validation.csv"


@dataclass(frozen=True)
class ValidationScore:
    """A policy's validation result: F failed checks, U the weighted share of cases left short of
    the line, J the mean |jerk| on the hard-brake variants (m/s^3). Compare policies by `key`."""

    failed: int
    uncrossed: float
    jerk: float
    failures: tuple[str, ...] = ()  # "<scenario>: <check>" of each failed check

    @property
    def score(self) -> float:
        """-(F + U): the primary criterion, higher is better."""
        return 0.0 - (self.failed + self.uncrossed)  # 0.0 - x: a perfect policy scores 0, not -0

    @property
    def key(self) -> tuple[float, float]:
        """The order of policies, higher is better: by score, then by lower J."""
        return (self.score, -self.jerk)


def validation_score(metrics: dict[str, float], names: list[str], comfort_bars: dict[str, float],
                     pace_bars: dict[str, float] | None = None,
                     bars_of: dict[str, str] | None = None) -> ValidationScore:
    """F, U and J of a policy's validation figures; policies are ordered by (-(F + U), -J).

    F counts the competence checks (`experiments.competence.checks`, each validation scenario held
    to the bars of the test scenario it varies, the hard-brake variants' comfort bar being bare
    IDM's mean |jerk| on them) that fail over all validation scenarios; J is the mean |jerk| on
    the hard-brake variants (m/s^3). U = sum over the scenarios whose every case must cross of
    (share of cases that did not cross) x (that scenario's number of checks): where a policy never
    reaches the line it passes most of the scenario's other checks, so without U a policy that
    stands still fails one or two checks there and beats most that drive. J only breaks ties of
    F + U (lexicographic): comfort never buys a failed check or a case left short. With
    `pace_bars` (`selection.pace`: bare IDM's mean delay per scenario, s) F counts the pace checks.
    `bars_of` (`selection.bars`) names the test scenario a scenario of the user's is held to.
    """
    from sicontrol.experiments.competence import CROSSES, checks, figures_of, held_to

    failures, uncrossed, jerks = [], 0.0, []
    for name in names:
        f = figures_of(name, metrics)
        c = checks(held_to(name, bars_of), f, comfort_bars.get(name),
                   pace_bar=(pace_bars or {}).get(name))
        failures += [f"{name}: {check}" for check, ok in c.items() if not ok]
        if CROSSES in c:
            uncrossed += (1.0 - f["crossed_pct"] / 100.0) * len(c)
        if name in comfort_bars:
            jerks.append(f["mean_abs_jerk"])
    jerk = sum(jerks) / len(jerks) if jerks else 0.0
    return ValidationScore(len(failures), uncrossed, jerk, tuple(failures))


def _write_rows(path: Path, fields: list[str], rows: list[dict]) -> None:
    """Replace the log atomically (a missing column empty, one no longer logged dropped)."""
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, restval="", extrasaction="ignore",
                               lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
    atomic_write(path, write)


class ModelSelection(BaseCallback):
    """Evaluate, compare, keep the best (see the module docstring)."""

    def __init__(self, run_dir: Path, config: AlgoConfig):
        super().__init__()
        from sicontrol.experiments.competence import COMFORT_SCENARIO, held_to

        assert config.selection is not None
        self.run_dir, self.config = run_dir, config
        self.names = list(config.selection.scenarios)
        self.bars_of = dict(config.selection.bars)
        self.every = config.selection.every
        self.comfort_names = [n for n in self.names
                              if held_to(n, self.bars_of) == COMFORT_SCENARIO]
        self.comfort_bars: dict[str, float] | None = None
        self.pace_bars: dict[str, float] = {}
        self.best_key: tuple[float, float] = (float("-inf"), float("-inf"))
        self.last = 0  # the grid point (a multiple of every) of the last evaluation
        self.evaluated_at: int | None = None  # the decision count it ran at
        self.kept_at: int | None = None  # a resumed run: the decision count of its kept policy

    def _on_training_start(self) -> None:
        if (self.run_dir / BEST).exists():
            # A resumed run's best policy is evaluated again, not taken at its saved score: the
            # bars may have changed since it was kept (a run from before the speed bar, or the
            # lexicographic order). Deterministic: with the same bars, the same key as then.
            self.best_key = self._measure(self.run_dir / BEST).key
            state = self.run_dir / BEST_STATE  # absent if killed between the two writes below
            self.kept_at = json.loads(state.read_text()).get("num_timesteps") \
                if state.is_file() else None
        # Evaluations on a fixed grid of decisions (every, 2 every, ...), so that a resumed run
        # evaluates where the uninterrupted one did; rows a killed run logged after the checkpoint
        # it resumes from are dropped (they are evaluated again, identically).
        self._mark()
        self._drop_rows_after(self.num_timesteps)

    def _mark(self) -> None:
        """Record the grid point (a multiple of every) this decision count falls in."""
        self.last = self.num_timesteps // self.every * self.every

    def _drop_rows_after(self, timesteps: int) -> None:
        path = self.run_dir / LOG
        if not path.exists():
            return
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        kept = [r for r in rows if int(r["timesteps"]) <= timesteps]
        if len(kept) < len(rows):
            _write_rows(path, list(rows[0]), kept)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.every:
            # TD3 (and DDPG, TD3 with a delay of 1) first updates the actor at its policy_delay-th
            # gradient step; SAC at its first.
            if not self.config.selection.trained_only or \
                    self.model._n_updates >= getattr(self.model, "policy_delay", 1):
                self.evaluate()
            else:  # an untrained actor: skip this grid point
                self._mark()
        return True

    def _bars(self) -> dict[str, float]:
        """Bare IDM's mean |jerk| on the hard-brake variants (and, with `pace`, its mean delay on
        the scenarios whose every case must cross, in `pace_bars`), measured once."""
        if self.comfort_bars is None:
            from sicontrol.controllers import make_controller
            from sicontrol.experiments.competence import IDM_BASELINES, figures_of, measure, pace_bars

            pace = self.config.selection.pace
            bare = measure(make_controller(IDM_BASELINES[1]),
                           self.names if pace else self.comfort_names)
            self.comfort_bars = {n: figures_of(n, bare)["mean_abs_jerk"] for n in self.comfort_names}
            self.pace_bars = pace_bars(self.names, bare_idm=bare, bars_of=self.bars_of) \
                if pace else {}
        return self.comfort_bars

    def _measure(self, model: Path) -> ValidationScore:
        from sicontrol.experiments.competence import measure
        from sicontrol.training.policy import TrainedPolicy

        metrics = measure(TrainedPolicy(self.run_dir, self.config, model_path=model), self.names)
        comfort = self._bars()
        return validation_score(metrics, self.names, comfort, self.pace_bars, self.bars_of)

    def evaluate(self) -> ValidationScore:
        """Evaluate the current policy; keep it if it beats the best so far."""
        self._mark()
        self.evaluated_at = self.num_timesteps
        candidate = self.run_dir / CANDIDATE
        atomic_write(candidate, lambda p: self.model.save(p))
        result = self._measure(candidate)
        if self.config.selection.keep_all:
            # Named by the decision count, so a resumed run that evaluates again where a killed
            # one had logged rows replaces those files with the same policies.
            kept = self.run_dir / CANDIDATES / f"{self.num_timesteps}.zip"
            atomic_write(kept, lambda p: shutil.copyfile(candidate, p))
        best = result.key > self.best_key
        # Kept after the checkpoint this run resumed from, and evaluated again here: the same
        # policy (training is deterministic), so best/ stands and the row says it was kept, as
        # the uninterrupted run's row does.
        again = self.num_timesteps == self.kept_at and result.key == self.best_key
        if best:
            os.replace(candidate, self.run_dir / BEST)
            self.best_key = result.key
            write_text(self.run_dir / BEST_STATE, json.dumps(
                {"score": result.score, "failed_checks": result.failed,
                 "uncrossed": result.uncrossed, "jerk": result.jerk,
                 "num_timesteps": self.num_timesteps}))
        else:
            candidate.unlink(missing_ok=True)
        self._log({"timesteps": self.num_timesteps, "score": result.score,
                   "failed_checks": result.failed, "uncrossed": result.uncrossed,
                   "hard_brake_jerk": result.jerk, "best": int(best or again),
                   "failed": "; ".join(result.failures) or "-"})
        return result

    def _log(self, row: dict) -> None:
        path = self.run_dir / LOG
        fields = list(row)
        if path.exists():
            with open(path, newline="") as f:
                reader = csv.DictReader(f)
                rows = list(reader)
            if reader.fieldnames != fields:  # a run resumed from an older version: new columns
                _write_rows(path, fields, rows)
        new = not path.exists()
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
            if new:
                w.writeheader()
            w.writerow(row)

    def finish(self) -> Path:
        """The final evaluation (unless this policy was just evaluated); returns the best model's
        file (the run's model.zip is a copy)."""
        if self.num_timesteps != self.evaluated_at or not (self.run_dir / BEST).exists():
            self.evaluate()
        return self.run_dir / BEST
