"""Why a trained policy stands short of the line: its critic's Q(s, u) over the action at a stand.

For each case where the run's policy stands more than `--short` m before the line at red with
nothing ahead (the `stop_distance` of the summary, its nearest stand), the case is driven again by
the same policy in the gymnasium env until the FV has stood for `--after` decisions at its first
stand more than `--short` m short (which may be an earlier, farther one); at that observation the
critic (the first of SAC's and TD3's two) is evaluated over u = -1, -0.8, ..., 1 and printed beside
the actor's own u. docs/training.md ("Standing short of the line") quotes its output.

Run:  .venv/bin/python benchmarks/critic_probe.py runs/grid12/ddpg-default-seed2 signal_matrix
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from sicontrol.env import SignalisedIntersectionEnv
from sicontrol.metrics import STOP_SPEED, summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import load_cases
from sicontrol.signal import RED
from sicontrol.training.algorithms import algorithm_class
from sicontrol.training.policy import TrainedPolicy, model_file
from sicontrol.training.run import load_run_config

ACTIONS = np.linspace(-1.0, 1.0, 11)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("scenario")
    ap.add_argument("--short", type=float, default=5.0, help="stands farther back than this (m)")
    ap.add_argument("--after", type=int, default=3, help="decisions into the stand")
    ap.add_argument("--cases", type=int, default=3, help="stands probed")
    args = ap.parse_args()
    cfg = load_run_config(args.run)
    policy = TrainedPolicy(args.run, cfg)
    model = algorithm_class(cfg.algo).load(model_file(args.run), device="cpu")
    loaded = load_cases(args.scenario)
    summary = summarize(rollout(loaded.cases, policy).trajectories, loaded.cases)
    short = summary.index[summary["stop_distance"] > args.short][:args.cases]
    env = SignalisedIntersectionEnv(loaded, rewards=cfg.rewards, decision_interval=cfg.decision_interval,
                                    max_change=cfg.max_change, observation=cfg.observation,
                                    action_span=cfg.action_span, residual=cfg.residual)
    for case in short:
        obs, _ = env.reset(options={"case": int(case)})
        stood, done = 0, False
        while not done:
            s = env.loop.sim.state
            standing = (s.fv_v[0] < STOP_SPEED and s.phase[0] == RED
                        and args.short < s.d_tl[0] and s.gap[0] >= s.d_tl[0])
            stood = stood + 1 if standing else 0
            if stood > args.after:
                break
            obs, _, term, trunc, _ = env.step(policy.actions(obs[None]).astype(np.float32))
            done = term or trunc
        if done:
            print(f"case {case}: the env replay did not reach the stand")
            continue
        with torch.no_grad():
            o = torch.as_tensor(obs)[None].repeat(len(ACTIONS), 1)
            q = model.critic(o, torch.as_tensor(ACTIONS, dtype=torch.float32)[:, None])[0]
        q = q.numpy().ravel()
        u = float(policy.actions(obs[None])[0])
        print(f"case {case}: stands {s.d_tl[0]:.2f} m short, actor u = {u:+.2f}, critic's best "
              f"u = {ACTIONS[q.argmax()]:+.1f} (by {q.max() - np.interp(u, ACTIONS, q):.2f}); Q over u "
              + " ".join(f"{x:.2f}" for x in q))


if __name__ == "__main__":
    main()
