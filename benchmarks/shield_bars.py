"""What the shield-share bars admit: the shield share of classical controllers under the filter.

A shield step is a step where the filter lowered the command by more than 0.1 m/s^2
(docs/model.md). The competence bars allow a policy `competence.SHIELD_SHARE` % of such steps on
each test scenario and `competence.SHIELD_SHARE_STRESS` % on each stress scenario. This script
measures, for each controller, its shield share on every test and stress scenario under the
scenarios' shield, and whether it collides or runs a red without the shield (`spec,shield=off`):
a controller that is safe on its own and needs the filter on a few % of steps is what the bars
are meant to pass, one that leans on it is what they are meant to catch. docs/model.md quotes
the figures ("The shield-share bars").

Run:  .venv/bin/python benchmarks/shield_bars.py [--controllers idm acc ...]
"""

from __future__ import annotations

import argparse

import pandas as pd

from sicontrol.controllers import bare_spec, make_controller
from sicontrol.experiments.competence import (SHIELD_SHARE, SHIELD_SHARE_STRESS, TEST_SCENARIOS,
                                              TUNED_IDM, measure, stress_scenarios)
from sicontrol.experiments.results import markdown_table

CONTROLLERS = ("idm", TUNED_IDM, "idm:T=1", "idm:T=2", "idm:b=3", "acc", "gipps:tau=0.667")


def row(spec: str, names: tuple[str, ...], stress: set[str]) -> dict:
    """The controller's shield share per scenario (%), its largest on the test and on the stress
    scenarios, and its collisions and red violations without the shield."""
    on = measure(make_controller(spec), names)
    off = measure(make_controller(bare_spec(spec)), names)
    out = {"controller": spec}
    for n in names:
        out[n] = round(on[f"{n}/shield_pct"], 3)
    out["max test %"] = max(out[n] for n in names if n not in stress)
    out["max stress %"] = max(out[n] for n in names if n in stress)
    out["unsafe bare on"] = ", ".join(n for n in names if off[f"{n}/collisions"] or
                                      off[f"{n}/red_violations"]) or "-"
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controllers", nargs="*", default=list(CONTROLLERS))
    args = ap.parse_args()
    stress = stress_scenarios()
    names = TEST_SCENARIOS + stress
    table = pd.DataFrame([row(spec, names, set(stress)) for spec in args.controllers])
    print(f"bars: {SHIELD_SHARE:g} % (test), {SHIELD_SHARE_STRESS:g} % (stress)")
    print(markdown_table(table))


if __name__ == "__main__":
    main()
