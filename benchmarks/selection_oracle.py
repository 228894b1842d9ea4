"""Is model selection or training what stands between a run and a competent policy? Every policy
a run evaluated on validation (kept with `selection: {keep_all: true}` as
candidates/<decisions>.zip) is judged on the test and stress scenarios, and set beside its
validation result.

For each run of each grid: the kept policy's failed checks on test and stress (as the grid's
`failed checks` column counts them under the present bars, `experiments.results.verdicts`), the
failed checks of the last policy, the fewest any of its candidates fails (an oracle that selects
on the test scenarios themselves: a bound on what any choice among the evaluated policies could
buy, not a method), how many candidates pass every check,
and the Spearman rank correlation, within the run, between the candidates' failed validation checks
and their failed test and stress checks. The re-evaluated kept policy must give the grid's own
figure (evaluation is deterministic); a run where it does not is reported.

Each candidate's judgement is a row of --out (CSV), which a rerun reads back instead of evaluating
again (keyed by `<grid>/<run>`, the two directories' names). Evaluations run on --workers
processes (320 candidates took 27 minutes on two here). A run with a validation row but no
candidate file for it (resumed from a version before `keep_all`) is reported and left out.

Run:  .venv/bin/python benchmarks/selection_oracle.py runs/grid22 --out runs/grid22/oracle.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from sicontrol.experiments import competence as C
from sicontrol.experiments.results import verdicts

FIELDS = ["run", "algo", "seed", "timesteps", "val_failed", "kept", "failed_checks", "failed"]


def _key(run: Path) -> str:
    return f"{run.parent.name}/{run.name}"


def _fails(metrics: dict, names, bar, stress) -> list[str]:
    """"<scenario>: <check>" of each failed check, as the grid page's `failed checks` column."""
    return [f"{n}: {c}" for n, cs in verdicts(metrics, names, bar, stress).items() for c in cs]


def judge_candidate(job: tuple[str, str, float]) -> dict:
    """Failed test and stress checks of one candidate policy file."""
    import warnings

    import torch

    from sicontrol.training.policy import TrainedPolicy
    from sicontrol.training.run import load_run_config

    torch.set_num_threads(1)  # one core per worker process
    run, model, bar = Path(job[0]), Path(job[1]), job[2]
    warnings.simplefilter("ignore")  # the stress scenarios' documented input warnings, per process
    stress = C.stress_scenarios()
    names = list(C.TEST_SCENARIOS) + list(stress)
    metrics = C.measure(TrainedPolicy(run, load_run_config(run), model_path=model), names)
    fails = _fails(metrics, names, bar, stress)
    return {"run": _key(run), "timesteps": int(model.stem), "failed_checks": len(fails),
            "failed": "; ".join(fails) or "-"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grids", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="CSV of the judged candidates")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    bar = C.comfort_bar()
    stress = C.stress_scenarios()
    names = list(C.TEST_SCENARIOS) + list(stress)
    done = {}
    if args.out.exists():
        with open(args.out, newline="") as f:
            done = {(r["run"], int(r["timesteps"])): r for r in csv.DictReader(f)}
    runs, jobs = [], []
    for grid in args.grids:
        for result in sorted(grid.glob("*/result.json")):
            run = result.parent.resolve()  # so that _key names the grid however it is given
            r = json.loads(result.read_text())
            if r.get("status") != "finished" or not (run / "candidates").is_dir():
                continue
            with open(run / "validation.csv", newline="") as f:
                val = {int(row["timesteps"]): int(row["failed_checks"])
                       for row in csv.DictReader(f)}
            kept = json.loads((run / "best" / "state.json").read_text())["num_timesteps"]
            missing = [t for t in val if not (run / "candidates" / f"{t}.zip").is_file()]
            if missing:
                print(f"NOTE {run.name}: no candidate file for {len(missing)} validation row(s) "
                      f"(first at {min(missing)} decisions); the run is left out")
                continue
            runs.append((run, r, val, kept, len(_fails(r, names, bar, stress))))
            jobs += [(str(run), str(run / "candidates" / f"{t}.zip"), bar) for t in sorted(val)
                     if (_key(run), t) not in done]
    new = not args.out.exists()
    with open(args.out, "a", newline="") as f, ProcessPoolExecutor(args.workers) as pool:
        w = csv.DictWriter(f, fieldnames=FIELDS, lineterminator="\n")
        if new:
            w.writeheader()
        info = {_key(run): (r, val, kept) for run, r, val, kept, _ in runs}
        for i, row in enumerate(pool.map(judge_candidate, jobs), 1):
            r, val, kept = info[row["run"]]
            row.update(algo=r["algo"], seed=r["seed"], val_failed=val[row["timesteps"]],
                       kept=int(row["timesteps"] == kept))
            w.writerow(row)
            f.flush()
            os.fsync(f.fileno())
            done[(row["run"], row["timesteps"])] = row
            print(f"{i}/{len(jobs)} {Path(row['run']).name} {row['timesteps']}: "
                  f"{row['failed_checks']} failed", flush=True)
    summarize(runs, done)


def summarize(runs: list, done: dict) -> None:
    """The per-run table, the per-algorithm table, failed checks per validation F over all
    candidates, and the checks that the oracle's picks still fail."""
    print("\n| run | kept at | failed checks: kept | last policy | fewest of any candidate (at) "
          "| candidates passing every check | Spearman (validation, test and stress) |")
    print("|---|---|---|---|---|---|---|")
    by_algo: dict[str, list] = {}
    by_val: dict[int, list[int]] = {}
    left: Counter = Counter()  # runs whose best policy fails a check, per check
    unfixed = 0
    for run, r, val, kept, grid_fails in runs:
        steps = sorted(val)
        rows = [done[(_key(run), t)] for t in steps]
        fv = np.array([int(x["val_failed"]) for x in rows])
        ft = np.array([int(x["failed_checks"]) for x in rows])
        kept_f = int(done[(_key(run), kept)]["failed_checks"])
        if kept_f != grid_fails:
            print(f"NOTE {run.name}: the kept policy re-evaluated fails {kept_f}, the grid says "
                  f"{grid_fails}")
        for a, b in zip(fv, ft):
            by_val.setdefault(min(int(a), 6), []).append(int(b))
        best = int(ft.argmin())  # the earliest of the run's best policies
        if ft[best]:
            unfixed += 1
            left.update({c.split(": ")[1] for c in rows[best]["failed"].split("; ")})
        at = ", ".join(str(t) for t, n in zip(steps, ft) if n == ft[best])
        rho = spearmanr(fv, ft).statistic if len(set(fv)) > 1 and len(set(ft)) > 1 else np.nan
        by_algo.setdefault(r["algo"], []).append((kept_f, ft[-1], ft.min(), int((ft == 0).sum()),
                                                  len(ft), rho))
        print(f"| {run.name} | {kept} | {kept_f} | {ft[-1]} | {ft.min()} (at {at}) "
              f"| {int((ft == 0).sum())} of {len(ft)} | {rho:.2f} |")
    print("\nMean failed checks on test and stress, per run (runs with a candidate that passes "
          "every check):\n")
    print("| algo | runs | kept | last policy | fewest of any candidate | candidates passing "
          "every check | median Spearman |")
    print("|---|---|---|---|---|---|---|")
    for algo, xs in by_algo.items():
        a = np.array(xs, dtype=float)
        print(f"| {algo} | {len(xs)} | {a[:, 0].mean():.2f} | {a[:, 1].mean():.2f} | "
              f"{a[:, 2].mean():.2f} ({int((a[:, 2] == 0).sum())}) | {int(a[:, 3].sum())} of "
              f"{int(a[:, 4].sum())} | {np.nanmedian(a[:, 5]):.2f} |")
    print("\nAll candidates, by failed validation checks:\n")
    print("| failed validation checks | candidates | mean failed checks, test and stress | "
          "pass every check |")
    print("|---|---|---|---|")
    for k in sorted(by_val):
        x = by_val[k]
        print(f"| {k}{'+' if k == 6 else ''} | {len(x)} | {np.mean(x):.2f} | "
              f"{sum(1 for n in x if n == 0)} |")
    print(f"\nRuns whose best policy (the earliest, where several tie) still fails a check: "
          f"{unfixed}; of them, failing each check:")
    for check, n in left.most_common():
        print(f"- {check}: {n}")


if __name__ == "__main__":
    main()
