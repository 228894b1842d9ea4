"""How a pair's leader replay departs from its smoothed recording, under three monotone rules.

For every pair of a dataset, the leader's recorded track (x, v) is made monotone by
- `drop` (what the replay does, `leaders.resample`): its backward steps dropped;
- `hold`: held at its farthest point so far (the rule before, which grid 13 was trained with);
- `isotonic`: the best monotone fit (least squares, scipy's isotonic_regression);
and each is measured: the largest |x - x_recorded|, the longest time it stands (does not advance)
while its recording reads over 0.1 m/s, its speed where it starts again, and its recorded speed
where it stands. docs/model.md ("The guarantee also assumes ...") quotes the output.

Run:  .venv/bin/python benchmarks/leader_drift.py [data/pairs/sumo_signalised_approach]
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.optimize import isotonic_regression

from sicontrol.data.dataset import load_dataset
from sicontrol.leaders import resample

MOVING = 0.1  # m/s: a recording reading more than this is taken as moving


def longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def main(path: str) -> None:
    ds = load_dataset(path)
    rows: dict[str, list[tuple[float, float, float, float]]] = {"drop": [], "hold": [], "isotonic": []}
    drifting = 0
    for pid in ds.pair_ids():
        p = ds.pair(pid)
        dt = float(p.t[1] - p.t[0])
        x_rec, v_rec = p.lv_x, np.maximum(p.lv_v, 0.0)
        drifting += bool((np.diff(x_rec) < 0).any())
        n = len(p.t) - 1
        drop_x = resample(p, n, dt)[0][: n + 1]
        for rule, x in (("drop", drop_x), ("hold", np.maximum.accumulate(x_rec)),
                        ("isotonic", isotonic_regression(x_rec).x)):
            stands = np.concatenate([[False], np.diff(x) <= 0])
            starts = np.flatnonzero(stands[:-1] & ~stands[1:]) + 1
            rows[rule].append((float(np.abs(x - x_rec).max()),
                               longest_run(stands & (v_rec > MOVING)) * dt,
                               float(v_rec[starts].max()) if len(starts) else 0.0,
                               float(v_rec[stands].max()) if stands.any() else 0.0))
    print(f"{path}: {len(ds.pair_ids())} pairs, {drifting} with a backward step")
    print(f"{'rule':9s} {'max |dx| m':>10s} {'p90 |dx| m':>10s} {'stands while moving s':>22s} "
          f"{'v at start m/s':>15s} {'v standing m/s':>15s}")
    for rule, r in rows.items():
        a = np.array(r)
        drift = a[a[:, 0] > 1e-9, 0]
        print(f"{rule:9s} {a[:, 0].max():10.2f} {np.percentile(drift, 90):10.2f} {a[:, 1].max():22.2f} "
              f"{a[:, 2].max():15.2f} {a[:, 3].max():15.2f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "data/pairs/sumo_signalised_approach")
