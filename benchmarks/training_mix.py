"""How often does a scenario put the FV in front of the decisions a test scenario asks for?

Each case is driven by a controller (IDM by default, so the count does not depend on a policy) and
counted at two moments:
- an amber onset while the FV is upstream of the line: its distance to the line (m), whether the
  road to the line is free then (no LV between the FV and the line: gap >= d_tl), and whether the
  case has a stand at red with nothing ahead (an LV ahead at the onset may go through the red and
  leave the FV to stop for it alone);
- a stand at red with nothing ahead (metrics.stop_distance is set).
Per scenario and distance band the table reads "onsets (free at the onset / case stands free)",
then the free-road red stops. docs/training.md ("standing short after an amber stop") quotes it.

Run:  .venv/bin/python benchmarks/training_mix.py training signal_matrix pairs_test stress/long_cycle
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from sicontrol.controllers import make_controller
from sicontrol.metrics import summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import load_cases
from sicontrol.signal import AMBER, PHASE_LABELS

BANDS = [0.0, 20.0, 40.0, 90.0, 150.0, np.inf]  # m to the line at the amber onset


def amber_onsets(traj: pd.DataFrame) -> pd.DataFrame:
    """One row per amber onset with the FV upstream of the line: case, d_tl (m), free."""
    phase = traj["tl"].to_numpy()
    amber = PHASE_LABELS[AMBER]
    same_case = traj["case"].to_numpy()[1:] == traj["case"].to_numpy()[:-1]
    starts = np.r_[False, (phase[1:] == amber) & ((phase[:-1] != amber) | ~same_case)]
    starts |= np.r_[True, ~same_case] & (phase == amber)  # a case entered during the amber
    on = traj.loc[starts & (traj["fv_x"].to_numpy() < 0), ["case", "d_tl", "gap"]]
    return on.assign(free=on["gap"] >= on["d_tl"]).drop(columns="gap")


def mix_row(name: str, controller: str) -> dict:
    cases = load_cases(name).cases
    traj = rollout(cases, make_controller(controller)).trajectories
    onsets = amber_onsets(traj)
    stands_free = summarize(traj, cases)["stop_distance"].notna()
    onsets["stands_free"] = onsets["case"].map(stands_free).to_numpy(dtype=bool)
    band = pd.cut(onsets["d_tl"], BANDS, right=False)
    row: dict = {"scenario": name, "cases": len(cases), "amber onsets": len(onsets)}
    for interval, group in onsets.groupby(band, observed=False):
        label = f"{interval.left:.0f}-{interval.right:.0f} m"
        row[label] = f"{len(group)} ({int(group['free'].sum())}/{int(group['stands_free'].sum())})"
    row["free-road red stops"] = int(stands_free.sum())
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="+", help="scenario paths or shipped names")
    ap.add_argument("--controller", default="idm", help="controller spec (default idm)")
    args = ap.parse_args()
    table = pd.DataFrame([mix_row(s, args.controller) for s in args.scenarios])
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
