"""Training throughput and wall time to a competent policy at several `--n-envs`.

Run: .venv/bin/python benchmarks/bench_training.py [--algos sac-pure ddpg-pure] [--n-envs 1 4 16]
                                                   [--seeds 0 1 2] [--prefix bench]
Each algorithm file x n_envs x seed trains (`sictl train --algo A --seed S --n-envs N`, A a
shipped file's name: by default the pure files, with no base law), one run at a time, then is
judged by the competence bars of docs/results.md (`sicontrol.experiments.competence`) on the test
scenarios. Runs are runs/PREFIX-ALGO-nN-seedS;
finished ones are judged again, not retrained, and interrupted ones resumed, so the benchmark
resumes. Tables: runs/PREFIX-training-ALGOS-runs.csv and runs/PREFIX-training-ALGOS-summary.csv.
decisions/s is total decisions over the training's own wall time (timing.csv, which includes the
model selection's validation rollouts); "to competent" is the median wall time of the competent
seeds. The update-to-data ratio is gradient_steps / (train_freq x n_envs).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from sicontrol.experiments.competence import TEST_SCENARIOS, comfort_bar, competent, judge, measure
from sicontrol.training.policy import TrainedPolicy
from sicontrol.training.run import load_run_config


def train_wall(run: Path) -> float:
    """Seconds of training over all sessions of a run (timing.csv: wall, decisions per session)."""
    return sum(float(line.split(",")[0]) for line in (run / "timing.csv").read_text().split())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--algos", nargs="*", default=["sac-pure", "ddpg-pure"])
    ap.add_argument("--n-envs", nargs="*", type=int, default=[1, 4, 16])
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--prefix", default="bench")
    args = ap.parse_args()
    runs_dir = Path("runs")
    bar = comfort_bar()
    rows = []
    for algo in args.algos:
        for n in args.n_envs:
            for seed in args.seeds:
                run = runs_dir / f"{args.prefix}-{algo}-n{n}-seed{seed}"
                if not (run / "model.zip").exists():
                    cmd = [sys.executable, "-m", "sicontrol.cli", "train", "--algo", algo,
                           "--seed", str(seed), "--n-envs", str(n), "--name", run.name]
                    if run.exists():
                        cmd = [sys.executable, "-m", "sicontrol.cli", "train", "--resume", str(run)]
                    t0 = time.perf_counter()
                    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                    print(f"trained {run.name} in {time.perf_counter() - t0:.0f} s", flush=True)
                config = load_run_config(run)
                h = config.hyperparameters
                wall = train_wall(run)
                verdict = judge(measure(TrainedPolicy(run, config), TEST_SCENARIOS),
                                TEST_SCENARIOS, bar)
                rows.append({"algo": algo, "n_envs": n, "seed": seed,
                             "utd": h.gradient_steps / (h.train_freq * n),
                             "decisions": config.total_timesteps, "wall_s": round(wall, 1),
                             "decisions_per_s": round(config.total_timesteps / wall, 1),
                             "competent": competent(verdict),
                             "failed": "; ".join(f"{r.scenario}: {r.failed}" for r in
                                                 verdict.itertuples() if r.failed)})
                table_name = f"{args.prefix}-training-{'-'.join(args.algos)}"
                pd.DataFrame(rows).to_csv(runs_dir / f"{table_name}-runs.csv", index=False)
    df = pd.DataFrame(rows)
    table = []
    for (algo, n), g in df.groupby(["algo", "n_envs"], sort=False):
        ok = g[g["competent"]]
        table.append({"algo": algo, "n_envs": n, "update-to-data": g["utd"].iloc[0],
                      "decisions/s (median)": statistics.median(g["decisions_per_s"]),
                      "wall s (median)": statistics.median(g["wall_s"]),
                      "competent": f"{len(ok)}/{len(g)}",
                      "wall s to competent (median)":
                          statistics.median(ok["wall_s"]) if len(ok) else float("nan")})
    out = pd.DataFrame(table)
    out.to_csv(runs_dir / f"{args.prefix}-training-{'-'.join(args.algos)}-summary.csv", index=False)
    pd.set_option("display.width", 200)
    print(f"comfort bar (bare IDM's mean |jerk| on hard_brake): {bar:.3f} m/s^3")
    print(out.to_string(index=False))
    print(df[["algo", "n_envs", "seed", "wall_s", "competent", "failed"]].to_string(index=False))


if __name__ == "__main__":
    main()
