"""Simulation speed: single-env steps/s and batched vehicle-steps/s at N = 1, 128, 4096.

Run: .venv/bin/python benchmarks/bench_simulator.py [--seconds 3]
Single env: `gymnasium.make` of the registered env on the default scenario, constant action,
resets included. Batched: the simulator stepping N signal-matrix cases (OU leaders, signal) under
IDM, leader traces prebuilt (their cost is reported separately).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sicontrol
from sicontrol.controllers import make_controller
from sicontrol.leaders import build_leader_traces
from sicontrol.scenario import load_scenario
from sicontrol.simulator import Simulator

from _cases import replicated_cases


def bench_env(seconds: float) -> tuple[float, float]:
    env = gym.make(sicontrol.ENV_ID)
    env.reset(seed=0)
    action = np.array([0.2], dtype=np.float32)
    steps, resets = 0, 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(action)
        steps += 1
        if term or trunc:
            env.reset()
            resets += 1
    elapsed = time.perf_counter() - t0
    return steps / elapsed, steps / max(resets, 1)


def bench_batch(n: int, seconds: float, duration: float = 60.0) -> tuple[float, float]:
    scenario = load_scenario("signal_matrix")
    cases = replicated_cases("signal_matrix", n, seed0=1000, duration=duration)
    t0 = time.perf_counter()
    leaders = build_leader_traces(cases, int(round(duration / scenario.dt)), scenario.dt)
    build = time.perf_counter() - t0
    sim = Simulator(cases, leaders)
    idm = make_controller("idm")
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        state = sim.reset()
        while not sim.all_done and time.perf_counter() - t0 < seconds:
            state = sim.step(idm.act(state)).state
            steps += 1
    elapsed = time.perf_counter() - t0
    return n * steps / elapsed, build


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    rate, per_episode = bench_env(args.seconds)
    print(f"single env (gymnasium.make, resets included): {rate:,.0f} steps/s "
          f"({per_episode:,.0f} steps per episode); {rate / 200:,.0f}x highway-env's ~200 steps/s")
    for n in (1, 128, 4096):
        rate, build = bench_batch(n, args.seconds)
        print(f"batched simulator + IDM, N = {n:>4}: {rate:,.0f} vehicle-steps/s "
              f"(leader traces for 60 s built in {build:.2f} s)")


if __name__ == "__main__":
    main()
