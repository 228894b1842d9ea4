"""Is the actor the bottleneck? A trained run judged with its own actor and with its critic's argmax.

The second policy picks, at every decision, the action u in {-1, -0.9, ..., 1} that the run's
critic (the first of SAC's and TD3's two) rates highest, from the same observation; nothing is
trained. Both are judged by the competence bars (`sicontrol.experiments.competence`) on the test
and stress scenarios. A diagnostic for docs/training.md's standstill plateau, not a controller
that sicontrol ships.

Run:  .venv/bin/python benchmarks/critic_argmax.py runs/grid13/ddpg-default-seed{0,1,2}
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from sicontrol.experiments import competence as C
from sicontrol.training.algorithms import algorithm_class
from sicontrol.training.policy import TrainedPolicy, model_file
from sicontrol.training.run import load_run_config

ACTIONS = np.round(np.linspace(-1.0, 1.0, 21), 10)


class CriticArgmax:
    """The run's critic maximised over a grid of actions, with the run's decision settings."""

    def __init__(self, run: Path):
        cfg = load_run_config(run)
        self.critic = algorithm_class(cfg.algo).load(model_file(run), device="cpu").critic
        self.name = f"argmax:{run.name}"
        self.observation, self.decision_interval = cfg.observation, cfg.decision_interval
        self.max_change, self.action_span = cfg.max_change, cfg.action_span
        self.residual = cfg.residual

    def actions(self, obs: np.ndarray) -> np.ndarray:
        n, k = len(obs), len(ACTIONS)
        with torch.no_grad():
            o = torch.as_tensor(obs, dtype=torch.float32).repeat_interleave(k, dim=0)
            u = torch.as_tensor(np.tile(ACTIONS, n), dtype=torch.float32)[:, None]
            q = self.critic(o, u)[0].numpy().reshape(n, k)
        return ACTIONS[q.argmax(axis=1)]


def judged(policy) -> tuple[int, list[str]]:
    names = C.TEST_SCENARIOS + C.stress_scenarios()
    verdict = C.judge(C.measure(policy, names), names, C.comfort_bar(), stress=C.stress_scenarios())
    fails = [f"{s.split('/')[-1]}: {c}" for s, f in zip(verdict["scenario"], verdict["failed"])
             if f for c in f.split(", ")]
    return len(fails), fails


def main() -> None:
    torch.set_num_threads(1)
    for run in map(Path, sys.argv[1:]):
        cfg = load_run_config(run)
        for label, policy in (("actor", TrainedPolicy(run, cfg)), ("argmax", CriticArgmax(run))):
            n, fails = judged(policy)
            print(f"{run.name} {label}: {n} failed checks: {'; '.join(fails) or '-'}", flush=True)


if __name__ == "__main__":
    main()
