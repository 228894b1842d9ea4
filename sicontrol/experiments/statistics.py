"""Statistics over seeds after Agarwal et al. 2021 ("Deep RL at the edge of the statistical
precipice", the rliable package): interquartile mean (IQM) and mean with stratified bootstrap 95 %
confidence intervals, performance profiles and the probability of improvement.

Scores are (runs x tasks) matrices per algorithm, higher is better; a task here is an evaluation
scenario. A deterministic reference (IDM) is one run. The point estimates are rliable's
(`rliable.metrics.aggregate_iqm`, `aggregate_mean`, `probability_of_improvement`) and the figures
use `rliable.plot_utils`. The bootstrap is rliable's scheme, run here: `rliable.library` needs
`arch` < 8, which does not import under pandas 3 (and arch 8 changed the bootstrap API rliable
calls), so its StratifiedBootstrap cannot run in this environment. Stratified: in each replicate
every task's runs are resampled with replacement, independently per task (and, for the probability
of improvement, X's and Y's runs independently of each other); the interval is the 2.5 and 97.5
percentiles of the replicates (rliable's default `percentile` method). Seeded: reproducible.

Three scores per (run, scenario), from the grid's result.json figures (docs/results.md):
- `compliance`: the share of the scenario's competence checks that pass (0-1; every bar of
  `experiments.competence` but the comfort one);
- `smoothness`: bare IDM's mean |jerk| on the scenario over the run's (1 = as smooth as IDM
  without the shield; capped at SMOOTHNESS_CAP so that a policy that hardly moves cannot dominate);
- `pace`: bare IDM's mean delay over the run's, on the scenarios whose every case must cross
  (1 = as fast as IDM; capped at PACE_CAP), times the share of cases that cross (0 where none
  does): smoothness bought with time shows here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pandas as pd
from rliable import metrics as rlm
from scipy.stats import trim_mean

REPS = 2000  # bootstrap replicates (rliable's README uses 2,000 for profiles)
SMOOTHNESS_CAP = 5.0
PACE_CAP = 2.0
CONFIDENCE = 0.95
IDM_REFERENCES = ("idm", "idm-bare", "idm-tuned")  # reference rows scored beside the runs


def stratified_resamples(scores: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, runs, tasks): in each replicate, each task's runs drawn with replacement."""
    runs, tasks = scores.shape
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    return np.take_along_axis(scores[None, :, :], idx, axis=1)


def _interval(replicates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    alpha = 100 * (1 - CONFIDENCE) / 2
    return np.percentile(replicates, alpha, axis=0), np.percentile(replicates, 100 - alpha, axis=0)


def bootstrap(scores: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray], reps: int = REPS,
              seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point, low, high) of `statistic` (a (runs, tasks) -> 1-D array function, applied to the
    data and to each stratified replicate)."""
    rng = np.random.default_rng(seed)
    point = np.atleast_1d(statistic(scores))
    reps_data = stratified_resamples(scores, reps, rng)
    replicates = np.stack([np.atleast_1d(statistic(r)) for r in reps_data])
    low, high = _interval(replicates)
    return point, low, high


def interval_estimates(scores: dict[str, np.ndarray], reps: int = REPS, seed: int = 0
                       ) -> pd.DataFrame:
    """Per algorithm: IQM and mean over all (run, task) scores, each with its stratified bootstrap
    95 % CI; `runs` and `tasks` give the matrix shape."""
    def both(x: np.ndarray) -> np.ndarray:
        return np.array([rlm.aggregate_iqm(x), rlm.aggregate_mean(x)])

    rows = []
    for a, x in scores.items():
        p, lo, hi = bootstrap(x, both, reps, seed)
        rows.append({"algo": a, "iqm": p[0], "iqm_low": lo[0], "iqm_high": hi[0], "mean": p[1],
                     "mean_low": lo[1], "mean_high": hi[1], "runs": x.shape[0], "tasks": x.shape[1]})
    return pd.DataFrame(rows)


def per_task_estimates(scores: np.ndarray, reps: int = REPS, seed: int = 0) -> pd.DataFrame:
    """For each column of a (runs x tasks) matrix on its own: IQM and mean over the runs with
    95 % CIs (the stratified bootstrap resamples each column's runs independently). A row per
    column."""
    rng = np.random.default_rng(seed)
    boot = stratified_resamples(scores, reps, rng)  # (reps, runs, tasks)
    out = {}
    for name, stat in (("iqm", lambda x, ax: trim_mean(x, 0.25, axis=ax)),
                       ("mean", lambda x, ax: np.mean(x, axis=ax))):
        low, high = _interval(stat(boot, 1))
        out.update({name: stat(scores, 0), f"{name}_low": low, f"{name}_high": high})
    return pd.DataFrame(out)


def performance_profiles(scores: dict[str, np.ndarray], taus: np.ndarray, reps: int = REPS,
                         seed: int = 0) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Score distributions (rliable's default profile): per algorithm the fraction of (run, task)
    scores above each tau, with stratified bootstrap 95 % CIs (2 x len(taus))."""
    taus = np.asarray(taus, dtype=float)

    def profile(x: np.ndarray) -> np.ndarray:
        return (x[..., None] > taus).mean(axis=tuple(range(x.ndim)))

    profiles, cis = {}, {}
    for a, x in scores.items():
        p, lo, hi = bootstrap(x, profile, reps, seed)
        profiles[a], cis[a] = p, np.stack([lo, hi])
    return profiles, cis


def improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks, ties counting a half: the statistic of
    `rliable.metrics.probability_of_improvement` (the Mann-Whitney U over n_X n_Y per task),
    computed over all pairs at once (rliable's calls scipy once per task, too slow to bootstrap)."""
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(gt + 0.5 * eq))


def probability_of_improvement(scores: dict[str, np.ndarray], pairs: Iterable[tuple[str, str]],
                               reps: int = REPS, seed: int = 0) -> pd.DataFrame:
    """P(X > Y) for each pair (rliable's statistic) with the 95 % CI of the stratified independent
    bootstrap (X's and Y's runs resampled separately, within each task)."""
    rows = []
    for x_name, y_name in pairs:
        x, y = scores[x_name], scores[y_name]
        rng = np.random.default_rng(seed)
        bx, by = stratified_resamples(x, reps, rng), stratified_resamples(y, reps, rng)
        low, high = _interval(np.array([improvement(a, b) for a, b in zip(bx, by)]))
        rows.append({"x": x_name, "y": y_name, "p": rlm.probability_of_improvement(x, y),
                     "p_low": float(low), "p_high": float(high)})
    return pd.DataFrame(rows, columns=["x", "y", "p", "p_low", "p_high"])


# -- the grid's scores ---------------------------------------------------------------------------
def score_matrices(results: list[dict], references: list[dict], scenarios: Iterable[str],
                   comfort_bar: float | None, stress: Iterable[str] = ()
                   ) -> dict[str, dict[str, np.ndarray]]:
    """{'compliance': {algo: (runs x scenarios)}, 'smoothness': {...}, 'pace': {algo: (runs x the
    scenarios whose every case must cross)}} from finished grid results and the reference rows
    (`training_grid.reference_rows`: 'idm', 'idm-bare', 'idm-tuned')."""
    from sicontrol.experiments.competence import checks, figures_of, pace_bars

    scenarios = list(scenarios)
    stress = set(stress)
    bare = next(r for r in references if r["algo"] == "idm-bare")
    rows: dict[str, list[dict]] = {}
    for r in results + [r for r in references if r["algo"] in IDM_REFERENCES]:
        if r.get("status") not in ("finished", "skipped (finished)"):
            continue
        label = r["algo"] + ("" if r.get("variant") in (None, "default", "reference")
                             else f"-{r['variant']}")
        rows.setdefault(label, []).append(r)
    paced = pace_bars(scenarios, stress, bare_idm=bare)
    out: dict[str, dict[str, np.ndarray]] = {"compliance": {}, "smoothness": {}, "pace": {}}
    for label, runs in rows.items():
        comp = np.full((len(runs), len(scenarios)), np.nan)
        smooth = np.full_like(comp, np.nan)
        pace = np.full((len(runs), len(paced)), np.nan)
        for i, r in enumerate(runs):
            for j, (name, ref) in enumerate(paced.items()):
                f = figures_of(name, r)
                if "mean_delay_s" not in f:
                    continue  # no figures for the scenario: the column is dropped below
                delay, crossed = f["mean_delay_s"], f["crossed_pct"] / 100.0
                # times the share that crosses: a few fast crossings do not make a fast policy
                pace[i, j] = crossed * min(ref / max(delay, 1e-12), PACE_CAP) \
                    if np.isfinite(delay) else 0.0
            for j, name in enumerate(scenarios):
                f = figures_of(name, r)
                if not f:
                    continue
                c = checks(name, f, None, stress=name in stress)
                comp[i, j] = np.mean(list(c.values()))
                ref = figures_of(name, bare)["mean_abs_jerk"]
                smooth[i, j] = min(ref / max(f["mean_abs_jerk"], 1e-12), SMOOTHNESS_CAP)
        keep = ~np.isnan(comp).any(axis=0)
        out["compliance"][label] = comp[:, keep]
        out["smoothness"][label] = smooth[:, keep]
        if pace.size:
            out["pace"][label] = pace[:, ~np.isnan(pace).any(axis=0)]
    return out


def write_grid_statistics(scores: dict[str, dict[str, np.ndarray]], out_dir: Path,
                          reps: int = REPS) -> dict[str, pd.DataFrame]:
    """statistics.csv (IQM and mean with CIs per score and algorithm), improvement.csv (P(X > Y)
    between every two algorithms and of each against IDM with and without the shield and tuned) and the
    figures intervals.png, profiles.png, improvement.png into `out_dir`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    from sicontrol.runs import save_figure, write_csv

    tables, pois, profiles = [], [], {}
    for name, by_algo in scores.items():
        if not by_algo:
            continue
        est = interval_estimates(by_algo, reps)
        tables.append(est.assign(score=name))
        algos = [a for a in by_algo if not a.startswith("idm")]
        pairs = [(x, y) for i, x in enumerate(algos) for y in algos[i + 1:]]
        pairs += [(x, ref) for x in algos for ref in IDM_REFERENCES if ref in by_algo]
        pois.append(probability_of_improvement(by_algo, pairs, reps).assign(score=name))
        hi = {"compliance": 1.0, "pace": PACE_CAP}.get(name, SMOOTHNESS_CAP)
        taus = np.linspace(0.0, hi, 41)
        profiles[name] = (taus, *performance_profiles(by_algo, taus, reps))
    stats = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    improvement = pd.concat(pois, ignore_index=True) if pois else pd.DataFrame()
    write_csv(out_dir / "statistics.csv", stats)
    write_csv(out_dir / "improvement.csv", improvement)
    if not stats.empty:
        fig, axes = plt.subplots(1, len(profiles), figsize=(6 * len(profiles), 4), squeeze=False)
        for ax, (name, (taus, prof, cis)) in zip(axes[0], profiles.items()):
            plot_utils.plot_performance_profiles(prof, taus, performance_profile_cis=cis, ax=ax,
                                                 xlabel=f"{name} score (τ)")
            ax.legend(fontsize=8)
        fig.tight_layout()
        save_figure(out_dir / "profiles.png", fig)
        plt.close(fig)
        fig, axes = plt.subplots(1, 2 * len(profiles), figsize=(3.2 * 2 * len(profiles), 2.5),
                                 squeeze=False)
        k = 0
        for name in profiles:
            part = stats[stats["score"] == name]
            for est, label in (("iqm", "IQM"), ("mean", "mean")):
                ax = axes[0, k]
                k += 1
                y = np.arange(len(part))
                ax.errorbar(part[est], y, xerr=[part[est] - part[f"{est}_low"],
                                                part[f"{est}_high"] - part[est]], fmt="o")
                ax.set_yticks(y, part["algo"])
                ax.set_title(f"{name}: {label}", fontsize=9)
                ax.grid(alpha=0.3)
        fig.tight_layout()
        save_figure(out_dir / "intervals.png", fig)
        plt.close(fig)
    if not improvement.empty:
        fig, ax = plt.subplots(figsize=(6, 0.45 * len(improvement) + 1))
        labels = [f"{r.score}: {r.x} > {r.y}" for r in improvement.itertuples()]
        y = np.arange(len(improvement))
        ax.errorbar(improvement["p"], y, xerr=[improvement["p"] - improvement["p_low"],
                                               improvement["p_high"] - improvement["p"]], fmt="o")
        ax.axvline(0.5, color="grey", ls=":")
        ax.set_yticks(y, labels, fontsize=8)
        ax.set_xlim(0, 1)
        ax.set_xlabel("P(X > Y), 95 % CI")
        fig.tight_layout()
        save_figure(out_dir / "improvement.png", fig)
        plt.close(fig)
    return {"statistics": stats, "improvement": improvement}
