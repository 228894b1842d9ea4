"""The 128-case signal-matrix sweep with a trained policy: batched vs a case-by-case env loop.

Run: .venv/bin/python benchmarks/bench_sweep.py runs/<a trained run>
Batched: every case in lockstep on the simulator, one batched actor forward per decision (the sweep
path). Loop: each case alone through the gymnasium env, SB3's `model.predict` on each observation (the
usual stable-baselines3 evaluation). Both in this one process, process start excluded; the two must
agree on every case's number of steps.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sicontrol.env import SignalisedIntersectionEnv
from sicontrol.metrics import summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import expand_cases, load_scenario
from sicontrol.training.algorithms import algorithm_class
from sicontrol.training.policy import TrainedPolicy
from sicontrol.training.run import load_run_config


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    args = ap.parse_args()
    config = load_run_config(args.run)
    scenario = load_scenario("signal_matrix")
    cases = expand_cases(scenario)
    policy = TrainedPolicy(args.run, config)
    model = algorithm_class(config.algo).load(args.run / "model.zip", device="cpu")

    t0 = time.perf_counter()
    batch = summarize(rollout(cases, policy).trajectories, cases)
    t_batch = time.perf_counter() - t0

    t0 = time.perf_counter()
    steps = []
    for case in cases:
        env = SignalisedIntersectionEnv(scenario, rewards=lambda tr: {"reward": np.zeros(1)},
                                        decision_interval=config.decision_interval,
                                        max_change=config.max_change,
                                        observation=config.observation,
                                        action_span=config.action_span,
                                        residual=config.residual)
        obs, _ = env.reset(options={"case": case})
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
        steps.append(int(env.sim.k[0]))
    t_loop = time.perf_counter() - t0
    diff = np.flatnonzero(np.array(steps) != batch["steps"].to_numpy())
    same = len(diff) == 0
    if not same:
        print("differing cases", diff[:10], np.array(steps)[diff[:10]], batch["steps"].to_numpy()[diff[:10]])
    print(f"{len(cases)} cases, {config.algo} policy from {args.run}: batched sweep {t_batch:.2f} s, "
          f"case-by-case env loop {t_loop:.2f} s, ratio {t_loop / t_batch:.1f}x; "
          f"same steps per case: {same}")


if __name__ == "__main__":
    main()
