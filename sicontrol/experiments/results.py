"""The results page, regenerated from a training grid: `sictl sweep results runs/<grid> --out
docs/results.md` (and the grid's own report.md, written by `sictl sweep train`).

Every table comes from the grid's result.json files (the runs' figures on the test and stress
scenarios, written by `training_grid.run_metrics`), their timing.csv and config.yaml, and IDM with
and without the shield measured afresh by the same code; the statistics are rliable's
(`experiments.statistics`). The page records the commit, the machine and the wall times.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from sicontrol.experiments.competence import (COMFORT_SCENARIO, FIGURES, IDM_BASELINES, MIN_GAP,
                                              OVER_LIMIT, PACE, PACE_CHECK, SHIELD_SHARE,
                                              SHIELD_SHARE_STRESS, STOP_SHORT, SIGNAL_FIGURES,
                                              TEST_SCENARIOS, TUNED_IDM, checks, figures_of,
                                              pace_bars, stress_scenarios)
from sicontrol.inputs import InputError
from sicontrol.runs import cpu_model, git_commit, write_csv, write_text

FINISHED = ("finished", "skipped (finished)")


def load_grid(grid_dir: Path, progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """The result.json of every finished run in a grid directory, with its training wall time
    (timing.csv: seconds per session, summed), decisions and commit.

    A run whose result.json lacks a figure of the current measures (`competence.FIGURES`: it was
    evaluated by older code) is evaluated anew and its result.json and eval/ rewritten, so that
    every figure on a page is what this code gives; `progress(done, total)` after each."""
    from sicontrol.experiments.training_grid import run_metrics

    if not grid_dir.is_dir():
        raise InputError("not a grid directory", file=grid_dir)
    files = sorted(grid_dir.glob("*/result.json"))
    results = [json.loads(f.read_text()) for f in files]
    stale = [i for i, r in enumerate(results) if _stale(r)]
    if stale and progress is not None:
        progress(0, len(stale))
    for done, i in enumerate(stale, 1):
        results[i].update(run_metrics(files[i].parent))
        write_text(files[i], json.dumps(results[i], indent=1))
        if progress is not None:
            progress(done, len(stale))
    out = []
    for f, r in zip(files, results):
        out.append({**r, **_provenance(f.parent)})
        out[-1].setdefault("status", "finished")
    return out


def _stale(result: dict) -> bool:
    """A finished run's figures miss one of the current measures."""
    if result.get("status", "finished") not in FINISHED:
        return False
    from sicontrol.experiments.training_grid import eval_scenarios

    def wanted(s: str) -> tuple[str, ...]:
        return FIGURES + SIGNAL_FIGURES if f"{s}/crossed_pct" in result else FIGURES
    return any(f"{s}/{fig}" not in result for s in eval_scenarios() for fig in wanted(s))


def machine() -> str:
    return f"{platform.node()}: {cpu_model()}, {os.cpu_count()} cores, {platform.platform()}"


def _training_cpus(done: list[dict]) -> list[str]:
    """The CPU models the runs were trained on, from their provenance (older runs lack it)."""
    return sorted({r.get("cpu", "not recorded") for r in done})


def _label(r: dict) -> str:
    v = r.get("variant", "default")
    return r["algo"] + ("" if v in ("default", "reference") else f"-{v}")


def markdown_table(df: pd.DataFrame) -> str:
    """A Markdown table of `df`: floats to 3 significant figures, NaN empty, booleans yes/no."""
    if df.empty:
        return "(none)"

    def fmt(v) -> str:
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            if np.isnan(v):
                return ""
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def verdicts(r: dict, names, bar: float, stress) -> dict[str, list[str]]:
    """The failed checks of a run (or reference row) per scenario it has figures for."""
    out = {}
    for name in names:
        f = figures_of(name, r)
        if f:
            out[name] = [k for k, ok in checks(name, f, bar, stress=name in stress).items() if not ok]
    return out


def failure_counts(done: list[dict], names, bar: float, stress) -> pd.DataFrame:
    """Per check (its name without the scenario) and algorithm: the number of runs that fail it
    on at least one of `names`; the checks failed most often first (ties by name)."""
    fails: dict[str, dict[str, int]] = {}
    algos = list(dict.fromkeys(_label(r) for r in done))
    for r in done:
        failed = {c for cs in verdicts(r, names, bar, stress).values() for c in cs}
        for check in sorted(failed):
            row = fails.setdefault(check, dict.fromkeys(algos, 0))
            row[_label(r)] += 1
    if not fails:
        return pd.DataFrame()
    table = pd.DataFrame.from_dict(fails, orient="index")[algos].rename_axis("check").reset_index()
    table["total"] = table[algos].sum(axis=1)
    table = table.sort_values(["total", "check"], ascending=[False, True], kind="stable")
    return table.drop(columns="total").reset_index(drop=True)


def _scenario_row(who: str, name: str, f: dict, failed: list[str]) -> dict:
    return {"controller": who, "scenario": name, "cases": f.get("cases"),
            "collisions": f["collisions"], "red violations": f["red_violations"],
            "crossed %": f.get("crossed_pct", np.nan), "shield %": f["shield_pct"],
            "min gap (m)": f["min_gap"], "mean \\|jerk\\| (m/s³)": f["mean_abs_jerk"],
            "RMS jerk 10 Hz (m/s³)": f["rms_jerk_10hz"],
            "max stop distance (m)": f.get("max_stop_distance", np.nan),
            "mean delay (s)": f.get("mean_delay_s", np.nan),
            "max speed (m/s)": f["max_speed"], "over limit (%)": f["over_limit_pct"],
            "failed": ", ".join(failed) or "-"}


def _delay(f: dict) -> str:
    """A scenario's mean delay (s), or '–' where no case crossed (or older figures lack it)."""
    d = f.get("mean_delay_s", np.nan)
    return "–" if d is None or not np.isfinite(d) else f"{d:.1f}"


def slower(r: dict, names, pace: dict[str, float], stress) -> list[str]:
    """The scenarios on which a run (or reference row) fails the pace check (`pace`: bare IDM's
    mean delay per scenario, `competence.pace_bars`)."""
    out = []
    for name in names:
        f = figures_of(name, r)
        if f and name in pace and not checks(name, f, None, stress=name in stress,
                                             pace_bar=pace[name]).get(PACE_CHECK, True):
            out.append(name)
    return out


def _run_row(r: dict, names, bar: float, stress, pace: dict[str, float]) -> dict:
    """A run's row of the competence table: its key figures, the checks it failed and the
    scenarios where it is slower than IDM (the pace check, judged apart from competence)."""
    v = verdicts(r, names, bar, stress)
    test_failed = [f"{n}: {c}" for n in TEST_SCENARIOS for c in v.get(n, [])]
    stress_failed = [f"{n.split('/', 1)[1]}: {c}" for n in stress for c in v.get(n, [])]
    hb = figures_of("hard_brake", r)
    sm = figures_of("signal_matrix", r)
    return {
        "algorithm": _label(r), "seed": r["seed"], "train wall (s)": r.get("train_wall_s"),
        "decisions": r.get("decisions"),
        "hard_brake min gap, mean \\|jerk\\|, RMS 10 Hz": (
            f"{hb['min_gap']:.2f} m, {hb['mean_abs_jerk']:.3f}, {hb['rms_jerk_10hz']:.3f}"
            if hb else ""),
        "signal_matrix reds, crossed %, max stop (m), mean delay (s)": (
            f"{sm['red_violations']:.0f}, {sm['crossed_pct']:.0f}, {sm['max_stop_distance']:.1f}, "
            f"{_delay(sm)}" if sm else ""),
        "max speed, test (m/s)": np.nanmax([figures_of(n, r).get("max_speed", np.nan)
                                            for n in TEST_SCENARIOS]),
        "competent (test)": not test_failed and all(n in v for n in TEST_SCENARIOS),
        "competent (stress)": not stress_failed and all(n in v for n in stress),
        "failed checks": "; ".join(test_failed + stress_failed) or "-",
        "slower than IDM on": ", ".join(s.split("/", 1)[-1] for s in slower(r, names, pace, stress))
                              or "-"}


def run_record(run: Path) -> dict:
    """A training run's record as a grid's result.json holds it (algorithm, seed, the figures on
    the test and stress scenarios, measured now by `training_grid.run_metrics`), with its training
    wall time, decisions, episodes and commit: for runs shown beside a grid (the paper arm)."""
    from sicontrol.experiments.training_grid import run_metrics
    from sicontrol.training.checkpoint import progress_rows
    from sicontrol.training.run import load_run_config

    config = load_run_config(run)
    progress = run / "progress.csv"
    return {"algo": config.algo, "seed": config.seed, "variant": run.name, "run_dir": str(run),
            "episodes": progress_rows(progress.read_bytes()) if progress.exists() else None,
            **_provenance(run), **run_metrics(run, write_eval=False)}


def _provenance(run: Path) -> dict:
    """Training wall time and decisions (timing.csv: seconds per session, summed), commit and
    platform (config.yaml) of a run."""
    r: dict = {}
    timing = run / "timing.csv"
    if timing.exists():
        t = pd.read_csv(timing, header=None, names=["wall_s", "decisions"])
        r["train_wall_s"] = float(t["wall_s"].sum())
        r["decisions"] = int(t["decisions"].iloc[-1])
    cfg = run / "config.yaml"
    if cfg.exists():
        prov = (yaml.safe_load(cfg.read_text()) or {}).get("provenance", {})
        r["commit"] = prov.get("git_commit")
        r["platform"] = (prov.get("versions") or {}).get("platform")
        # the first session's CPU (a run resumed elsewhere records no other)
        r["cpu"] = (prov.get("versions") or {}).get("cpu", "not recorded")
    return r


def _arms_section(arms, names, bar: float, stress, pace: dict[str, float], figures_dir: Path,
                  rel: str) -> list[str]:
    """Markdown lines for runs shown beside the grid: their competence rows (evaluated at this
    commit) and learning curves (their training_curve.png, copied beside the page)."""
    if not arms:
        return []
    records = [run_record(Path(a)) for a in arms]
    rows = []
    for r in records:
        row = _run_row(r, names, bar, stress, pace)
        del row["algorithm"]  # the run's name says it
        rows.append({"run": r["variant"], "episodes": r.get("episodes"),
                     "trained at commit": str(r.get("commit"))[:10], **row})
    md = ["## Runs beside the grid (the paper arm)", "",
          "Trained on their own (`sictl train --config FILE`), not part of the grid, evaluated on "
          "the same scenarios and bars at this page's commit. docs/training.md says what each "
          "configuration is.", "", markdown_table(pd.DataFrame(rows)), ""]
    for r in records:
        curve = Path(r["run_dir"]) / "training_curve.png"
        if curve.exists():
            name = f"{r['variant']}_training_curve.png"
            shutil.copyfile(curve, figures_dir / name)
            md += [f"![learning curve of {r['variant']}]({rel}/{name})", ""]
    return md


def _seed_list(seeds: list[int]) -> str:
    """`0-9` for a run of consecutive seeds, else `0,2,5`."""
    seeds = sorted(set(seeds))
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def train_command(results: list[dict]) -> str:
    """The `sictl sweep train` command of a grid's runs: its algorithms in order, its config,
    rewards, scenario and decision variants, its seeds."""
    def each(key: str) -> list[str]:
        return list(dict.fromkeys(str(r[key]) for r in results if r.get(key) is not None))

    parts = ["sictl sweep train", "--algo", *(each("algo") or ["ddpg", "sac", "td3"])]
    for key, flag in (("config", "--config"), ("rewards", "--rewards")):
        for value in each(key):
            parts += [flag, value]
    for key, flag in (("scenario", "--scenario"), ("timesteps", "--timesteps")):
        parts += [x for value in each(key)[:1] for x in (flag, value)]
    seeds = [int(r["seed"]) for r in results if r.get("seed") is not None]
    parts += ["--seeds", _seed_list(seeds) if seeds else "0-9", "--workers", "2",
              "--name", "<grid>"]
    return " ".join(parts)


def build_page(grid_dir: Path, out: Path, results: list[dict] | None = None,
               references: list[dict] | None = None, reps: int | None = None,
               command: str | None = None, arms: list[Path] = ()) -> Path:
    """Write the results page `out` (Markdown) and its figures (in `<out stem>_figures/` beside
    it) from the grid's runs, with the training runs `arms` (the paper arm) beside them, each
    evaluated now and shown with its learning curve; returns the page's path."""
    from sicontrol.experiments.statistics import REPS, score_matrices, write_grid_statistics
    from sicontrol.experiments.training_grid import aggregate, reference_rows, wide_table

    start = time.perf_counter()
    commit = git_commit()  # before this page rewrites its own files, which would read as dirty
    results = load_grid(grid_dir) if results is None else results
    done = [r for r in results if r.get("status") in FINISHED]
    references = reference_rows() if references is None else references
    stress = stress_scenarios()
    names = TEST_SCENARIOS + stress
    bare = next(r for r in references if r["algo"] == "idm-bare")
    bar = figures_of(COMFORT_SCENARIO, bare)["mean_abs_jerk"]
    pace = pace_bars(names, stress, bare_idm=bare)
    figures_dir = out.parent / f"{out.stem}_figures"
    figures_dir.mkdir(parents=True, exist_ok=True)

    ref_rows = []
    tuned = [r for r in references if r["algo"] == "idm-tuned"]
    for r in references:
        who = {"idm-bare": IDM_BASELINES[1], "idm": IDM_BASELINES[0],
               "idm-tuned": TUNED_IDM}.get(r["algo"], "human (replayed)")
        # a reference is not held to its own jerk: no comfort bar for IDM and the human; the
        # tuned IDM is a contender, held to every bar (pace included) as a run is
        if r["algo"] == "idm-tuned":
            slowed = slower(r, names, pace, stress)
            failed_of = {n: fs + [PACE_CHECK] * (n in slowed)
                         for n, fs in verdicts(r, names, bar, stress).items()}
        else:
            failed_of = verdicts(r, names, None, stress)
        for name, failed in failed_of.items():
            ref_rows.append(_scenario_row(who, name, figures_of(name, r), failed))
    ref_table = pd.DataFrame(ref_rows).sort_values(["scenario", "controller"], kind="stable")

    run_rows = [_run_row(r, names, bar, stress, pace) for r in done]
    # the tuned IDM beside the runs, so that the counts below show what a tuned classical
    # controller achieves on the same bars
    run_rows += [{**_run_row(r, names, bar, stress, pace), "algorithm": "idm-tuned (reference)",
                  "train wall (s)": np.nan, "decisions": np.nan} for r in tuned if done]
    runs_table = pd.DataFrame(run_rows)
    rel = os.path.relpath(figures_dir, out.parent)
    arm_md = _arms_section(arms, names, bar, stress, pace, figures_dir, rel)
    if not runs_table.empty:
        both = runs_table["competent (test)"] & runs_table["competent (stress)"]
        runs_table["_both"] = both
        runs_table["_paced"] = both & (runs_table["slower than IDM on"] == "-")
        counts = runs_table.groupby("algorithm", sort=False).agg(
            runs=("seed", "size"), competent_test=("competent (test)", "sum"),
            competent_both=("_both", "sum"), paced=("_paced", "sum"),
            median_wall=("train wall (s)", "median"), max_wall=("train wall (s)", "max"))
        runs_table = runs_table.drop(columns=["_both", "_paced"])
        counts.columns = ["runs", "competent on the test scenarios", "competent on test and stress",
                          "competent on test and stress, at IDM's pace",
                          "median train wall (s)", "max train wall (s)"]
        counts = counts.reset_index()
    else:
        counts = pd.DataFrame()
    blockers = failure_counts(done, names, bar, stress)

    reps = reps or REPS
    stats_md, poi_md, figs = "(no finished runs)", "(no finished runs)", []
    if done:
        scores = score_matrices(done, references, names, bar, stress)
        tables = write_grid_statistics(scores, figures_dir, reps)
        st = tables["statistics"]
        stats_md = markdown_table(pd.DataFrame({
            "score": st["score"], "algorithm": st["algo"], "runs": st["runs"], "scenarios": st["tasks"],
            "IQM [95 % CI]": [f"{a:.3f} [{b:.3f}, {c:.3f}]" for a, b, c in
                              zip(st["iqm"], st["iqm_low"], st["iqm_high"])],
            "mean [95 % CI]": [f"{a:.3f} [{b:.3f}, {c:.3f}]" for a, b, c in
                               zip(st["mean"], st["mean_low"], st["mean_high"])]}))
        im = tables["improvement"]
        poi_md = markdown_table(pd.DataFrame({
            "score": im["score"], "X": im["x"], "Y": im["y"],
            "P(X > Y) [95 % CI]": [f"{a:.2f} [{b:.2f}, {c:.2f}]" for a, b, c in
                                   zip(im["p"], im["p_low"], im["p_high"])]}))
        figs = [p.name for p in (figures_dir / n for n in ("intervals.png", "profiles.png",
                                                            "improvement.png")) if p.exists()]
        agg = aggregate(done + references, reps)
        write_csv(figures_dir / "aggregate.csv", agg)
        scenario, figure = agg["metric"].str.rsplit("/", n=1).str[0], agg["metric"].str.rsplit("/", n=1).str[1]
        wide = wide_table(agg[scenario.isin(TEST_SCENARIOS) & (figure != "cases")])
    else:
        wide = pd.DataFrame()

    commits = sorted({str(r.get("commit")) for r in done}) or ["(no runs)"]
    walls = [r["train_wall_s"] for r in done if r.get("train_wall_s") is not None]
    cmd = command or "sictl sweep results runs/<grid> --out docs/results.md"
    md = [
        "# Results: what trained agents achieve", "",
        "<!-- generated by sicontrol.experiments.results; edit the generator, not this page -->", "",
        f"Regenerate every table and figure of this page with `{cmd}` from a grid trained by "
        f"`{train_command(results)}` (two runs at "
        "a time, one per core, torch on one thread each: the wall times below were measured with "
        "the other core busy; each run then evaluated on the test scenarios and on "
        "scenarios/stress).", "",
        f"- page written: {time.strftime('%Y-%m-%d %H:%M:%S')} at commit `{commit}`",
        f"- grid `{grid_dir}`: {len(done)} finished run(s) of {len(results)}; trained at commit(s) "
        f"{', '.join(f'`{c}`' for c in commits)}",
        f"- machine (this page): {machine()}",
        f"- trained on: {', '.join(_training_cpus(done)) or '(no runs)'}. Training is deterministic "
        "on one machine (the same commit, seed and CPU give the same policy bit for bit); on "
        "another CPU the BLAS kernels round differently and a seed trains to another policy, so "
        "compare the counts and intervals below, not one seed's row.",
        "- training wall time per run: " + (f"median {np.median(walls):.0f} s, max {max(walls):.0f} s, "
                                            f"total {sum(walls):.0f} s" if walls else "(no runs)"),
        "",
        "The shipped recorded data are **simulated** (SUMO drivers, see data/README.md). Earlier "
        "experiments, measured with code this page no longer reflects, are in "
        "[experiment-log.md](experiment-log.md); the eco-driving comparison (issue 13) is in "
        "[eco.md](eco.md).", "",
        "## The bars", "",
        "A policy is competent when, deterministically evaluated, every check passes on every test "
        f"scenario ({', '.join(TEST_SCENARIOS)}): no collision, no red violation, shield share "
        f"under {SHIELD_SHARE:g} % of steps, never more than {OVER_LIMIT:g} % above the speed "
        "limit (`over_limit`; a follower entering faster is judged from when it is down to the "
        "limit, or from its slowest step if it never gets there); with a signal, where the FV "
        f"stands at red with no vehicle ahead it stands at most {STOP_SHORT:g} m before the stop "
        "line (`stop_distance`); "
        f"on hard_brake min gap ≥ {MIN_GAP:g} m, accelerations within [-4, 2] m/s² and a lower mean "
        f"\\|jerk\\| than **IDM without the shield** ({bar:.3f} m/s³); on signal_matrix every case "
        "crosses. On the stress scenarios (scenarios/stress, never trained on): no collision, no "
        f"red violation, every signal case crosses, stands at most {STOP_SHORT:g} m short, within "
        f"{OVER_LIMIT:g} % of the speed limit, shield share under {SHIELD_SHARE_STRESS:g} %. "
        "A shield step is one where the shield lowered the command by more than 0.1 m/s² "
        "(docs/model.md, which says why the shield bars sit where they do, from "
        "`benchmarks/shield_bars.py`). The bars are "
        "`sicontrol.experiments.competence`. None of them judges efficiency, so a policy "
        "smoother than IDM only because it drives more slowly passes them. The **pace check** is "
        "judged beside them, as its own verdict (the column \"slower than IDM on\" and the "
        "count \"at IDM's pace\" below): on each scenario whose every case must cross (signal_matrix, and the "
        f"stress scenarios with a signal) the mean delay per case (the time to the stop line "
        f"beyond `d_0 / v_limit`) is at most {PACE:g} % above bare IDM's. On the other scenarios "
        "the mean delay (over the cases that cross: read it with crossed %, since a slower policy "
        "drops its slowest cases) stands beside IDM's below, as a figure.", "",
        "## IDM with and without the shield, and tuned", "",
        "`idm` drives under the scenarios' shield (the filter), `idm:shield=off` without it; "
        f"every other setting is the same. `{TUNED_IDM}`: IDM tuned as a trained agent is "
        "selected, on the validation scenarios by model selection's score with the pace check "
        "(`competence.TUNED_IDM`, chosen by `benchmarks/tune_idm.py`), under the shield; it is "
        "held to every bar, comfort and pace included, and stands as `idm-tuned (reference)` "
        "among the runs below: an agent that does not beat it has not beaten classical control, "
        "only its textbook parameters. `human (replayed)`: the recorded (SUMO) followers of the "
        "test pairs, replayed (limits and shield do not apply; their jerk carries the position "
        "noise of the recording).", "",
        markdown_table(ref_table), "",
        "## Competence per run", "",
        markdown_table(runs_table) if done else
        f"No finished run in `{grid_dir}`: train a grid (above) and run this command on it.", "",
        "## Competent runs per algorithm", "",
        markdown_table(counts), "",
        "What keeps runs from competence: per check, the runs that fail it on at least one test or "
        "stress scenario (a run can fail several).", "",
        markdown_table(blockers) if not blockers.empty else
        ("(no run fails a check)" if done else "(no finished runs)"), "",
        "## Statistics over seeds (rliable)", "",
        "Scores per run and scenario (test and stress): `compliance` = the share of the scenario's "
        "checks that pass (the comfort check aside); `smoothness` = bare IDM's mean \\|jerk\\| over "
        "the run's (1 = as smooth as IDM without the shield, capped at 5); `pace` = bare IDM's "
        "mean delay over the run's, on the scenarios whose every case must cross (1 = as fast as "
        "IDM, capped at 2), times the share of cases that cross: read smoothness with it. IQM and mean over all "
        "(run, scenario) scores with stratified bootstrap 95 % CIs; IDM (each of its three rows) is deterministic "
        "(one run).", "",
        stats_md, "",
        "Probability of improvement (per scenario P(X > Y), ties a half, averaged over scenarios):",
        "", poi_md, "",
    ]
    md += [f"![{f}]({rel}/{f})" for f in figs] + ([""] if figs else [])
    md += ["## Figures per metric on the test scenarios: IQM [95 % CI] over seeds", "",
           markdown_table(wide) if not wide.empty else "(no finished runs)", ""] + arm_md + [
           f"(This page took {time.perf_counter() - start:.0f} s to regenerate.)", ""]
    write_text(out, "\n".join(md))
    return out
