"""Accuracy of the pNEUMA importer on the noisy SUMO file against the noise-free truth.

Run: .venv/bin/python benchmarks/import_accuracy.py [--windows 0.5 1.0 1.5 2.0 3.0]
Imports ../shared/data/sumo_signalised_approach/pneuma_format_noisy.csv.gz with the shipped corridor
(and the smoother windows given), matches every imported sample to the long-format truth by track and
time (truth front bumper minus half the vehicle length = the centre the drone sees), and prints RMS
errors of position, speed and acceleration, smoothed and raw. Targets: 0.3 m, 0.3 m/s, 0.5 m/s^2.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from sicontrol.data.corridor import load_corridor
from sicontrol.data.pairs import import_pneuma

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data" / "sumo_signalised_approach"


def truth_table() -> pd.DataFrame:
    long = pd.read_csv(SHARED / "trajectories_long.csv.gz")
    meta = pd.read_csv(SHARED / "pairs.csv")
    ids = pd.concat([
        pd.DataFrame({"pair_id": meta["pair_id"], "role": "leader", "track": meta["leader_track_id"],
                      "length": meta["leader_length"]}),
        pd.DataFrame({"pair_id": meta["pair_id"], "role": "follower",
                      "track": meta["follower_track_id"], "length": meta["follower_length"]})])
    long = long.merge(ids, on=["pair_id", "role"])
    long["x_centre"] = long["x"] - long["length"] / 2
    long["frame"] = np.round(long["t"] / 0.04).astype(int)
    return long[["track", "frame", "x_centre", "v", "a"]]


def errors(dataset: Path, truth: pd.DataFrame) -> dict[str, float]:
    data = pd.read_parquet(dataset / "pairs.parquet")
    table = pd.read_csv(dataset / "pairs.csv")
    rows = []
    for who, col in (("lv", "lv_track_id"), ("fv", "fv_track_id")):
        part = data.merge(table[["pair_id", col]], on="pair_id")
        rows.append(pd.DataFrame({
            "track": part[col], "frame": np.round(part["t"] / 0.04).astype(int),
            "x": part[f"{who}_x"], "v": part[f"{who}_v"], "a": part[f"{who}_a"],
            "x_raw": part[f"{who}_x_raw"], "v_raw": part[f"{who}_v_raw"],
            "a_raw": part[f"{who}_a_raw"]}))
    got = pd.concat(rows).merge(truth, on=["track", "frame"], how="inner")
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    # After the merge, *_x columns are ours and *_y the truth's.
    return {"samples": len(got), "x": rms(got["x"] - got["x_centre"]), "v": rms(got["v_x"] - got["v_y"]),
            "a": rms(got["a_x"] - got["a_y"]), "x_raw": rms(got["x_raw"] - got["x_centre"]),
            "v_raw": rms(got["v_raw"] - got["v_y"]), "a_raw": rms(got["a_raw"] - got["a_y"])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=float, nargs="*", default=[0.5, 1.0, 1.5, 2.0, 3.0])
    args = ap.parse_args()
    corridor = load_corridor(ROOT / "data" / "corridors" / "sumo_signalised_approach.yaml")
    truth = truth_table()
    print("window (s)  samples   RMS x (m)  RMS v (m/s)  RMS a (m/s^2)   raw: x, v (file), a (file)")
    for w in args.windows:
        c = corridor.model_copy(update={"smoother": corridor.smoother.model_copy(update={"window": w})})
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "ds"
            import_pneuma([SHARED / "pneuma_format_noisy.csv.gz"], c, out)
            e = errors(out, truth)
        print(f"{w:>9.2f}  {e['samples']:>8}   {e['x']:9.3f}  {e['v']:11.3f}  {e['a']:13.3f}   "
              f"{e['x_raw']:.3f}, {e['v_raw']:.3f}, {e['a_raw']:.3f}")


if __name__ == "__main__":
    main()
