"""Shared by the benchmarks: a shipped scenario's cases cycled to any batch size."""

from __future__ import annotations

import copy

from sicontrol.scenario import Case, expand_cases, load_scenario


def replicated_cases(scenario: str, n: int, seed0: int = 0, **overrides) -> list[Case]:
    """n cases cycling through the scenario's own, each with its own index and seed (seed0 + i);
    `overrides` replace scenario fields (e.g. duration) in every case."""
    base = expand_cases(load_scenario(scenario))
    cases = []
    for i in range(n):
        c = copy.copy(base[i % len(base)])
        c.index, c.seed = i, seed0 + i
        if overrides:
            c.scenario = c.scenario.model_copy(update=overrides)
        cases.append(c)
    return cases
