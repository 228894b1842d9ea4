"""Does the validation score predict the test? The kept policy's failed validation checks against
its failed checks on the test and stress scenarios, over the finished runs of training grids.

For each run directory of each grid (`<grid>/<run>/result.json` and `best/state.json`, as
`sictl sweep train` writes them) it reads the failed checks of the kept policy on validation (F of
`training.selection.validation_score`, saved when the policy was kept) and judges the grid's
evaluation of that policy with the present bars (`experiments.competence.judge`). Nothing is
trained or run. The table gives, per number of failed validation checks, the runs, their mean
failed checks on the test and stress scenarios, and how many pass every one of them; then the
failed checks of the runs kept at 0. docs/training.md ("Model selection") quotes it.

Run:  .venv/bin/python benchmarks/selection_predicts.py runs/grid17 [runs/grid18 ...]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict
from pathlib import Path

from sicontrol.experiments import competence as C


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grids", nargs="+", type=Path)
    ap.add_argument("--cap", type=int, default=4, help="pool validation failures >= cap")
    args = ap.parse_args()
    bar = C.comfort_bar()
    stress = C.stress_scenarios()
    names = C.TEST_SCENARIOS + stress
    by_val: dict[int, list[int]] = defaultdict(list)
    at_zero: Counter = Counter()
    for grid in args.grids:
        for result in sorted(grid.glob("*/result.json")):
            state = result.parent / "best" / "state.json"
            if not state.exists():
                continue
            val = json.loads(state.read_text())["failed_checks"]
            verdict = C.judge(json.loads(result.read_text()), names, bar, stress=stress)
            fails = [c for row in verdict["failed"] if row for c in row.split(", ")]
            by_val[min(val, args.cap)].append(len(fails))
            if val == 0:
                at_zero.update(c.split(" on ")[0] for c in fails)
    print("| failed validation checks | runs | mean failed checks, test and stress | pass every check |")
    print("|---|---|---|---|")
    for k in sorted(by_val):
        x = by_val[k]
        label = f"{k}+" if k == args.cap else str(k)
        print(f"| {label} | {len(x)} | {sum(x) / len(x):.2f} | {sum(1 for n in x if n == 0)} |")
    if at_zero:
        print("\nChecks failed on test and stress by the runs kept at 0 failed validation checks:")
        for check, n in at_zero.most_common():
            print(f"- {check}: {n}")


if __name__ == "__main__":
    main()
