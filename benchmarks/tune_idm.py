"""A tuned classical baseline: IDM's parameters chosen on the validation scenarios by the score
that model selection keeps a trained policy by, then judged on the test and stress scenarios.

A trained agent is selected on validation (`training/selection.py`); comparing it with IDM at its
textbook parameters alone gives the agent a tuning budget the baseline did not have. Here every
IDM of a grid (T, a_max, b; s0 = 2 m and v0 = 15 m/s, the speed limit, as shipped), driving
under the scenarios' shield as `idm` does, is scored on the shipped validation scenarios by
`validation_score` with the pace check (`selection: {pace: true}`), ordered as policies are, by
(-(F + U), -J), ties to the fewest parameters changed from IDM's defaults. The best is
`competence.TUNED_IDM`, the reference row `idm-tuned` of grids and of the results page. Printed:
the best candidates on validation, each candidate's verdict on test and stress (all bars,
comfort and pace included), and how many pass everything there.

Run:  .venv/bin/python benchmarks/tune_idm.py [--workers 2]
"""

from __future__ import annotations

import argparse
import functools
import itertools
from concurrent.futures import ProcessPoolExecutor

import pandas as pd

T = (1.0, 1.5, 2.0, 2.5, 3.0)  # s
A_MAX = (1.5, 2.0)  # m/s^2
B = (1.5, 2.0, 3.0)  # m/s^2
DEFAULTS = {"T": 1.5, "a_max": 2.0, "b": 2.0}


def candidates() -> list[str]:
    """Every grid point as a controller spec, the fewest changed parameters first."""
    points = [dict(zip(("T", "a_max", "b"), p)) for p in itertools.product(T, A_MAX, B)]
    points.sort(key=lambda p: sum(p[k] != v for k, v in DEFAULTS.items()))
    return ["idm:" + ",".join(f"{k}={v:g}" for k, v in p.items()) for p in points]


@functools.cache
def bars() -> tuple:
    """Bare IDM's comfort and pace bars on validation (as model selection measures them) and on
    test and stress (as the results page does), once per process."""
    from sicontrol.controllers import make_controller
    from sicontrol.experiments import competence as C
    from sicontrol.training.config import VALIDATION_SCENARIOS

    val = list(VALIDATION_SCENARIOS)
    bare = C.measure(make_controller(C.IDM_BASELINES[1]), val)
    comfort = {n: C.figures_of(n, bare)["mean_abs_jerk"] for n in val
               if C.BARS_OF.get(n, n) == C.COMFORT_SCENARIO}
    stress = C.stress_scenarios()
    names = C.TEST_SCENARIOS + stress
    return (val, comfort, C.pace_bars(val, bare_idm=bare), names, stress, C.comfort_bar(),
            C.pace_bars(names, stress))


def judge(spec: str) -> dict:
    from sicontrol.controllers import make_controller
    from sicontrol.experiments import competence as C
    from sicontrol.training.selection import validation_score

    val, comfort, val_pace, names, stress, bar, pace = bars()
    score = validation_score(C.measure(make_controller(spec), val), val, comfort, val_pace)
    verdict = C.judge(C.measure(make_controller(spec), names), names, bar, stress, pace)
    failed = [f"{r.scenario}: {r.failed}" for r in verdict.itertuples() if r.failed]
    return {"spec": spec, "val_failed": score.failed, "val_U": score.uncrossed,
            "val_J": score.jerk, "val_failures": "; ".join(score.failures) or "-",
            "test_stress_failed": "; ".join(failed) or "-", "passes_all": not failed}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    specs = candidates()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(judge, specs))
    df = pd.DataFrame(rows)
    df["order"] = range(len(df))
    df["val_score"] = -(df["val_failed"] + df["val_U"])  # ValidationScore.score
    df = df.sort_values(["val_score", "val_J", "order"], ascending=[False, True, True],
                        kind="stable")
    pd.set_option("display.width", 250)
    pd.set_option("display.max_colwidth", 120)
    print(df.drop(columns=["order", "val_score"]).head(10).to_string(index=False))
    print(f"\nchosen on validation: {df.iloc[0]['spec']}; on test and stress: "
          f"{df.iloc[0]['test_stress_failed']}")
    print(f"{int(df['passes_all'].sum())} of {len(df)} candidates pass every check of test and "
          f"stress (comfort and pace included); IDM's defaults: "
          f"{df.loc[df['spec'] == candidates()[0], 'test_stress_failed'].iloc[0]}")


if __name__ == "__main__":
    main()
