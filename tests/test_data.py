import gzip
import math

import numpy as np
import pandas as pd
import pytest
import yaml

from sicontrol.inputs import InputError
from sicontrol.controllers import make_controller
from sicontrol.data.corridor import CorridorGeometry, load_corridor
from sicontrol.data.pairs import smooth
from sicontrol.data.pneuma import HEADER, read_pneuma
from sicontrol.metrics import summarize
from sicontrol.rollout import rollout
from sicontrol.scenario import expand_cases, load_scenario

from conftest import ROOT

# The SUMO set's mapping, written out independently of sicontrol's projection code.
LAT0, LON0, BEARING = 37.9795, 23.733, math.radians(325.0)
M_RADIUS, N_RADIUS = 6359607.428, 6386237.036


def to_latlon(s, y):
    """Metres along (s) and to the left of (y) a straight road through the stop line."""
    s, y = np.asarray(s, float), np.asarray(y, float)
    e = s * math.sin(BEARING) - y * math.cos(BEARING)
    n = s * math.cos(BEARING) + y * math.sin(BEARING)
    return LAT0 + np.degrees(n / M_RADIUS), LON0 + np.degrees(e / (N_RADIUS * math.cos(math.radians(LAT0))))


CORRIDOR = """name: test
polyline: [[{a0}, {a1}], [{b0}, {b1}]]
stop_line: [37.9795, 23.733]
lanes:
  - {{name: inner, left: 3.2, right: 0.0}}
  - {{name: outer, left: 0.0, right: -3.2}}
vehicle_types: [Car, Taxi]
signal: {{offset: 0, influence_distance: 200}}
exit_distance: 50
min_pair_duration: 20
smoother: {{window: 1.0, polyorder: 3}}
"""


def write_corridor(tmp_path):
    (a0, a1), (b0, b1) = zip(*to_latlon([-400, 200], [0, 0]))
    p = tmp_path / "corridor.yaml"
    p.write_text(CORRIDOR.format(a0=a0, a1=a1, b0=b0, b1=b1))
    return p


def track_line(tid, vtype, t, x, y, v=None):
    lat, lon = to_latlon(x, y)
    v = np.full(len(t), 10.0) if v is None else v
    fields = [str(tid), vtype, "0.0", "36.0"]
    for i in range(len(t)):
        fields += [f"{lat[i]:.7f}", f"{lon[i]:.7f}", f"{3.6 * v[i]:.4f}", "0.0000", "0.0000", f"{t[i]:.2f}"]
    return "; ".join(fields) + "; \n"


def write_pneuma(path, lines, gz=False):
    text = "; ".join(HEADER) + "\n" + "".join(lines)
    if gz:
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


def scene_lines():
    t = np.arange(0, 36, 0.04)
    lane_in, lane_out = 1.6, -1.6
    d_lane = np.where(t < 12, lane_in, lane_out)          # D changes lane at 12 s
    return [
        track_line(1, "Car", t, -250 + 10 * t, np.full(len(t), lane_in)),   # A
        track_line(2, "Taxi", t, -270 + 10 * t, np.full(len(t), lane_in)),  # B behind A
        track_line(3, "Car", t, -180 + 10 * t, np.full(len(t), lane_out)),  # C, lane 2
        track_line(4, "Car", t, -290 + 10 * t, d_lane),                     # D: lane 1, then 2
        track_line(5, "Bus", t, -310 + 10 * t, np.full(len(t), lane_in)),   # a bus: not kept
    ]


def test_projection_recovers_road_coordinates(tmp_path):
    corridor = load_corridor(write_corridor(tmp_path))
    geo = CorridorGeometry(corridor)
    x = np.array([-350.0, -100.0, 0.0, 37.5, 150.0])
    y = np.array([1.2, -2.5, 0.0, 0.4, -0.8])
    lat, lon = to_latlon(x, y)
    gx, gy, inside = geo.to_road(lat, lon)
    assert np.abs(gx - x).max() < 0.01 and np.abs(gy - y).max() < 0.01 and inside.all()
    assert geo.length == pytest.approx(600.0, abs=0.05)


def test_pairs_lane_change_types_and_duration(tmp_path, cli):
    corridor = write_corridor(tmp_path)
    src = write_pneuma(tmp_path / "rec.csv.gz", scene_lines(), gz=True)
    out = tmp_path / "ds"
    r = cli("data", "import-pneuma", str(src), "--corridor", str(corridor), "--out", str(out))
    assert r.returncode == 0, r.stderr
    table = pd.read_csv(out / "pairs.csv")
    pairs = sorted(zip(table["lv_track_id"], table["fv_track_id"], table["lane"]))
    # A leads B; D's 3 s behind B before its lane change are too short; then C leads D
    assert pairs == [(1, 2, "inner"), (3, 4, "outer")]
    row = table[table["fv_track_id"] == 2].iloc[0]
    # B is in the zone from x = -200 (t = 7 s) to x = +50 (t = 32 s)
    assert row["start_time"] == pytest.approx(7.0, abs=0.05)
    assert row["end_time"] == pytest.approx(32.0, abs=0.05)
    assert row["phase_on_arrival"] == "green" and row["source"] == str(src)
    data = pd.read_parquet(out / "pairs.parquet")
    b = data[data["pair_id"] == row["pair_id"]]
    assert np.abs(b["lv_x"] - b["fv_x"] - 20.0).max() < 0.02      # the 20 m spacing
    assert np.abs(b["fv_v"] - 10.0).max() < 0.02 and np.abs(b["fv_a"]).max() < 0.05
    for col in ("fv_x_raw", "fv_v_raw", "fv_a_raw", "lv_x_raw", "fv_j", "lane"):
        assert col in data.columns
    meta = yaml.safe_load((out / "dataset.yaml").read_text())
    assert meta["counts"]["pairs"] == 2 and meta["sources"] == [str(src)]
    again = cli("data", "import-pneuma", str(src), "--corridor", str(corridor), "--out", str(out))
    assert again.returncode == 2 and "never" in again.stderr
    slim = cli("data", "import-pneuma", str(src), "--corridor", str(corridor), "--out",
               str(tmp_path / "slim"), "--slim")
    assert slim.returncode == 0, slim.stderr
    small = pd.read_parquet(tmp_path / "slim" / "pairs.parquet")
    kept = [c for c in data.columns if not c.endswith(("_raw", "_j"))]
    assert list(small.columns) == kept == ["pair_id", "t", "lv_x", "lv_v", "lv_a", "fv_x", "fv_v",
                                           "fv_a", "lane"]
    pd.testing.assert_frame_equal(small, data[kept])
    assert yaml.safe_load((tmp_path / "slim" / "dataset.yaml").read_text())["slim"] is True


def _bad_file(tmp_path, kind):
    good = scene_lines()[:2]
    if kind == "truncated":
        text = good[0] + good[1][: len(good[1]) // 2]   # the file ends inside the line
        lines = [good[0], good[1][: len(good[1]) // 2]]
        p = tmp_path / "bad.csv"
        p.write_text("; ".join(HEADER) + "\n" + text)
        return p, 3
    if kind == "field count":
        lines = [good[0], good[1].replace("; 0.0000; 0.0000; 0.04;", "; 0.0000; 0.04;", 1)]
    elif kind == "non-numeric":
        lines = [good[0], good[1].replace("; 0.0000; 0.0000; 0.08;", "; 0.0000; abc; 0.08;", 1)]
    elif kind == "time backwards":
        lines = [good[0], good[1].replace("; 0.08; ", "; 0.02; ", 1)]
    return write_pneuma(tmp_path / "bad.csv", lines), 3


@pytest.mark.parametrize("kind, words", [("truncated", "truncated"), ("field count", "4 + 6k"),
                                         ("non-numeric", "not a number"),
                                         ("time backwards", "time does not increase")])
def test_malformed_lines_exit_2_or_are_skipped(tmp_path, cli, kind, words):
    corridor = write_corridor(tmp_path)
    p, line = _bad_file(tmp_path, kind)
    r = cli("data", "import-pneuma", str(p), "--corridor", str(corridor), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{p}: line {line}" in r.stderr and words in r.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(InputError):
        list(read_pneuma(p))
    from sicontrol.data.pneuma import BadRows
    bad = BadRows()
    tracks = list(read_pneuma(p, skip_bad_rows=True, bad=bad))
    assert [t.track_id for t in tracks] == [1] and bad.rows[0][0] == line
    r = cli("data", "import-pneuma", str(p), "--corridor", str(corridor), "--out", str(tmp_path / "o2"),
            "--skip-bad-rows")
    # one track left: no pair, which is itself an error; its one line says what was skipped
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1
    assert "no leader-follower pair" in lines[0] and f"1 bad line(s) skipped: {line}" in lines[0]


def test_missing_file_no_corridor_samples_and_bad_header(tmp_path, cli):
    corridor = write_corridor(tmp_path)
    r = cli("data", "import-pneuma", str(tmp_path / "none.csv"), "--corridor", str(corridor),
            "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "file not found" in r.stderr
    far = [track_line(1, "Car", np.arange(0, 5, 0.04), np.zeros(125) + 5000, np.zeros(125))]
    p = write_pneuma(tmp_path / "far.csv", far)
    r = cli("data", "import-pneuma", str(p), "--corridor", str(corridor), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "no sample lies on the corridor" in r.stderr
    (tmp_path / "h.csv").write_text("id;x;y\n1;2;3\n")
    r = cli("data", "import-pneuma", str(tmp_path / "h.csv"), "--corridor", str(corridor),
            "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "line 1" in r.stderr and "not a pNEUMA file" in r.stderr


def test_savgol_recovers_a_cubic_exactly():
    t = np.arange(0, 10, 0.04)
    x = 3 + 2 * t + 0.5 * t**2 + 0.1 * t**3
    xs, v, a, j = smooth(t, x, 0.04, 1.0, 3)
    assert np.allclose(xs, x) and np.allclose(v, 2 + t + 0.3 * t**2)
    assert np.allclose(a, 1 + 0.6 * t) and np.allclose(j, 0.6)


def test_import_csv_long_format(tmp_path, cli):
    (tmp_path / "c.yaml").write_text("""name: lin
linear: {stop_line_x: 1000, scale: 0.3048, direction: 1}
lanes: [{name: "1", left: 1, right: -1}]
signal: {offset: 0, influence_distance: 200}
min_pair_duration: 10
sample_interval: 0.1
""")
    t = np.arange(0, 30, 0.1)
    rows = [pd.DataFrame({"veh": vid, "time_ms": t * 1000, "pos_ft": x0 + 10 / 0.3048 * t, "ln": "1"})
            for vid, x0 in ((7, 500.0), (8, 400.0))]
    pd.concat(rows).to_csv(tmp_path / "rec.csv", index=False)
    out = tmp_path / "ds"
    r = cli("data", "import-csv", str(tmp_path / "rec.csv"), "--corridor", str(tmp_path / "c.yaml"),
            "--out", str(out), "--id-col", "veh", "--time-col", "time_ms", "--x-col", "pos_ft",
            "--lane-col", "ln", "--time-scale", "0.001")
    assert r.returncode == 0, r.stderr
    data = pd.read_parquet(out / "pairs.parquet")
    assert np.allclose(data["lv_x"] - data["fv_x"], 100 * 0.3048, atol=1e-3)
    assert np.allclose(data["fv_v"], 10.0, atol=1e-3)
    r = cli("data", "import-csv", str(tmp_path / "rec.csv"), "--corridor", str(tmp_path / "c.yaml"),
            "--out", str(tmp_path / "o2"), "--id-col", "vehicle")
    assert r.returncode == 2 and "missing column" in r.stderr
    (tmp_path / "c2.yaml").write_text((tmp_path / "c.yaml").read_text().replace("0.1\n", "0.04\n"))
    r = cli("data", "import-csv", str(tmp_path / "rec.csv"), "--corridor", str(tmp_path / "c2.yaml"),
            "--out", str(tmp_path / "o3"), "--id-col", "veh", "--time-col", "time_ms",
            "--x-col", "pos_ft", "--lane-col", "ln", "--time-scale", "0.001")
    assert r.returncode == 2 and "sample_interval" in r.stderr and "0.1 s" in r.stderr


def test_shipped_dataset_split_and_scenarios():
    table = pd.read_csv(ROOT / "data" / "pairs" / "sumo_signalised_approach" / "pairs.csv")
    assert len(table) == 160
    assert (table["split"] == "train").sum() == 96 and (table["split"] == "test").sum() == 64
    rng = np.random.default_rng(0).permutation(160)
    assert sorted(table.loc[rng[:96], "pair_id"]) == sorted(table[table["split"] == "train"]["pair_id"])
    test_cases = expand_cases(load_scenario("pairs_test"))
    assert sorted(c.values["pair_id"] for c in test_cases) == \
        sorted(table[table["split"] == "test"]["pair_id"])
    # 16 of the 96 train pairs are held back for model selection (scenarios/validation)
    assert len(expand_cases(load_scenario("pairs_train"))) == 80
    mix = expand_cases(load_scenario("training"))
    assert len(mix) == 80 + 200 and [c.index for c in mix] == list(range(280))
    assert {c.values["scenario"] for c in mix} == {"pairs_train", "ou_training"}


def test_human_replays_the_recorded_follower():
    cases = expand_cases(load_scenario("pairs_test"))[:8]
    res = rollout(cases, make_controller("human"))
    traj = res.trajectories
    for case in cases:
        pair = case.pair
        got = traj[traj["case"] == case.index]
        n = min(len(got), len(pair.t))
        assert np.abs(got["fv_v"].to_numpy()[:n] - np.maximum(pair.fv_v[:n], 0)).max() < 1e-6
        assert np.abs(got["fv_x"].to_numpy()[:n] - pair.fv_x[:n]).max() < 0.05
        # the leader as recorded, less its backward steps (docs/model.md)
        dropped = np.concatenate([[0.0], np.cumsum(np.maximum(-np.diff(pair.lv_x[:n]), 0.0))])
        assert np.abs(got["lv_x"].to_numpy()[:n] - (pair.lv_x[:n] + dropped)).max() < 1e-4
    sm = summarize(traj, cases)
    assert not sm["collision"].any() and sm["shield_steps"].sum() == 0


def test_human_needs_a_dataset(cli, tmp_path):
    r = cli("eval", "--scenario", "hard_brake", "--controller", "human", cwd=tmp_path)
    assert r.returncode == 2 and "dataset" in r.stderr and "Traceback" not in r.stderr
