"""Would another array engine make the reward cheaper? The shipped numpy terms against the same
expressions in numexpr, numba and torch.compile, on one real transition of ou_leader at N = 4096.

Run: .venv/bin/python benchmarks/reward_kernels.py
Engines that are not installed are skipped (none is a dependency of sicontrol: install numexpr or
numba into the venv to compare them). All timings single-threaded, each expression called alone.
"""

from __future__ import annotations

import math
import time
import timeit

import numpy as np

from sicontrol.controllers import make_controller
from sicontrol.rewards import load_rewards
from sicontrol.simulator import Simulator

from _cases import replicated_cases

N, STEPS = 4096, 400


def transition():
    sim = Simulator(replicated_cases("ou_leader", N))
    idm = make_controller("idm")
    state = sim.reset()
    for _ in range(STEPS):
        tr = sim.step(idm.act(state))
        state = tr.state
    return tr


def us(fn, number: int = 500) -> float:
    return 1e6 * timeit.timeit(fn, number=number) / number


def main() -> None:
    tr = transition()
    s = tr.state
    terms = {spec.name: (spec, p) for spec, _, p in load_rewards().terms}
    j_scale, c = tr.dt / 6.0, -0.5
    a, j, gap, v = s.fv_a, tr.jerk, s.gap, s.fv_v
    rows = {name: {"numpy (shipped)": us(lambda spec=spec, p=p: spec.fn(tr, p))}
            for name, (spec, p) in terms.items() if name in ("acceleration", "jerk", "efficiency")}

    try:
        import numexpr as ne
        ne.set_num_threads(1)
        rows["acceleration"]["numexpr"] = us(lambda: ne.evaluate(
            "-sqrt(where(a / 2 > a / -4, a / 2, a / -4))", local_dict={"a": a}))
        rows["jerk"]["numexpr"] = us(lambda: ne.evaluate(
            "-sqrt(sqrt(where(abs(j) * k < 1, abs(j) * k, 1)))", local_dict={"j": j, "k": j_scale}))
        rows["efficiency"]["numexpr"] = us(lambda: ne.evaluate(
            "where(gap <= 200, exp(-0.5 * log(where(gap > 0, gap, 0) / (2 + v * 1.5)) ** 2), 0)",
            local_dict={"gap": gap, "v": v}))
    except ImportError:
        print("numexpr not installed: skipped")

    try:
        import numba

        @numba.njit(cache=False)
        def acc_nb(a, out):
            for i in range(a.size):
                out[i] = -math.sqrt(min(max(a[i] / 2.0, a[i] / -4.0), 1.0))

        @numba.njit(cache=False)
        def jerk_nb(j, k, out):
            for i in range(j.size):
                out[i] = -math.sqrt(math.sqrt(min(abs(j[i]) * k, 1.0)))

        @numba.njit(cache=False)
        def eff_nb(gap, v, out):
            for i in range(gap.size):
                g = gap[i]
                if 0.0 < g <= 200.0:
                    u = math.log(g / (2.0 + v[i] * 1.5))
                    out[i] = math.exp(-0.5 * u * u)
                else:
                    out[i] = 0.0
        out = np.empty(N)  # the first calls compile
        acc_nb(a, out)
        jerk_nb(j, j_scale, out)
        eff_nb(gap, v, out)
        rows["acceleration"]["numba"] = us(lambda: acc_nb(a, np.empty(N)))
        rows["jerk"]["numba"] = us(lambda: jerk_nb(j, j_scale, np.empty(N)))
        rows["efficiency"]["numba"] = us(lambda: eff_nb(gap, v, np.empty(N)))
    except ImportError:
        print("numba not installed: skipped")

    import torch
    torch.set_num_threads(1)

    def fused(a, j, gap, v):
        acc = -torch.sqrt(torch.clamp(torch.maximum(a * 0.5, a * -0.25), max=1.0))
        jerk = -torch.sqrt(torch.sqrt(torch.clamp(torch.abs(j) * j_scale, max=1.0)))
        u = torch.log(torch.clamp(gap / (2 + v * 1.5), min=0.0))
        eff = torch.where(gap <= 200, torch.exp(u * u * c), 0.0)
        return torch.stack([acc, jerk, eff])

    tensors = [torch.from_numpy(x) for x in (a, j, gap, v)]
    t0 = time.perf_counter()
    compiled = torch.compile(fused, dynamic=False)
    compiled(*tensors)
    compile_s = time.perf_counter() - t0
    fused_us = us(lambda: compiled(*[torch.from_numpy(x) for x in (a, j, gap, v)]).numpy())
    numpy_sum = sum(r["numpy (shipped)"] for r in rows.values())

    for name, r in rows.items():
        print(f"{name:<13} " + ", ".join(f"{engine} {t:.1f} us" for engine, t in r.items()))
    print(f"acceleration + jerk + efficiency: numpy {numpy_sum:.1f} us; torch.compile, one fused "
          f"kernel with conversions, {fused_us:.1f} us after {compile_s:.0f} s of compiling")


if __name__ == "__main__":
    main()
