"""Cost of the composite reward relative to one batched simulator step.

Run: .venv/bin/python benchmarks/bench_reward.py [--n 4096] [--steps 1500] [--scaling]
Both are timed in the same loop on the same transitions (IDM driving the cases of a shipped
scenario, replicated to N with fresh leader seeds), so the ratio is robust to machine load. Two
workloads: the signal matrix (signal-dominated) and ou_leader (car-following through the signal).
Also printed: each term's own cost on the last transition (called alone, so with its inputs in cache);
`--scaling` repeats the ratio at N = 64 ... 16384 (fixed per-call overhead vs per-case work).
"""

from __future__ import annotations

import argparse
import time
import timeit

from sicontrol.controllers import make_controller
from sicontrol.rewards import CompositeReward, load_rewards
from sicontrol.simulator import Simulator

from _cases import replicated_cases


def measure(scenario: str, n: int, steps: int) -> tuple[float, float, dict[str, float]]:
    sim = Simulator(replicated_cases(scenario, n))
    idm = make_controller("idm")
    config = load_rewards()
    reward = CompositeReward(config)
    state = sim.reset()
    t_step = t_reward = 0.0
    done = 0
    while done < steps and not sim.all_done:
        accel = idm.act(state)
        t0 = time.perf_counter()
        tr = sim.step(accel)
        t1 = time.perf_counter()
        reward(tr)
        t2 = time.perf_counter()
        t_step += t1 - t0
        t_reward += t2 - t1
        state = tr.state
        done += 1
    per_term = {spec.name: timeit.timeit(lambda: spec.fn(tr, p), number=200) / 200
                for spec, _, p in config.terms}
    return t_step / done, t_reward / done, per_term


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--scaling", action="store_true", help="also N = 64, 512, 16384")
    args = ap.parse_args()
    for scenario in ("signal_matrix", "ou_leader"):
        step, rew, per_term = measure(scenario, args.n, args.steps)
        print(f"{scenario:<14} N = {args.n}: simulator step {1e3 * step:.3f} ms, composite reward "
              f"{1e3 * rew:.3f} ms, ratio reward/step = {rew / step:.2f}")
        print(" " * 15 + "terms alone (us): "
              + ", ".join(f"{name} {1e6 * t:.1f}" for name, t in per_term.items()))
        if args.scaling:
            for n in (64, 512, 16384):
                step, rew, _ = measure(scenario, n, min(args.steps, 600))
                print(f"{'':<14} N = {n}: step {1e3 * step:.3f} ms, reward {1e3 * rew:.3f} ms, "
                      f"ratio {rew / step:.2f}")


if __name__ == "__main__":
    main()
