"""The malformed-input corpus (issue 12): every input class refused with exit code 2 and one located
line (file, field, YAML line where known), no traceback, nothing written; the legitimate oddities
give one `warning:` line and go on. Plus generated scenario documents with random non-finite and
extreme values, run through `scenarios validate` and a short `eval`: never a traceback, never a
NaN in a summary.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import ROOT, cli_env, sictl_inprocess
from sicontrol.runs import KILL_BEFORE_COMMIT_ENV

SCENARIO = """name: t
duration: 10
leader: {kind: profile, initial_speed: 10, initial_position: 0}
follower: {speed: 10, position: -30}
"""
OU = """name: t
duration: 10
leader: {kind: ou, initial_position: 0}
follower: {speed: 10, gap: 20}
"""
SIGNAL = SCENARIO + "signal: {offset: 0}\n"
REWARDS = (ROOT / "rewards.yaml").read_text()
ALGO = """algo: td3
scenario: {dir}/s.yaml
total_timesteps: 100
decision_interval: 0.04
hyperparameters: {actor_learning_rate: 1.0e-3, critic_learning_rate: 1.0e-3, gamma: 0.99,
                  batch_size: 32, tau: 0.005, buffer_size: 1000, net_arch: [16, 16],
                  learning_starts: 10}
"""
CORRIDOR = """name: c
polyline: [[37.970, 23.730], [37.980, 23.730]]
stop_line: [37.975, 23.730]
lanes: [{name: a, left: 2, right: -2}]
signal: {offset: 0}
"""
LINEAR = """name: lin
linear: {stop_line_x: 0}
lanes: [{name: "1", left: 1, right: -1}]
signal: {offset: 0}
sample_interval: 0.1
min_pair_duration: 1
"""
PNEUMA_HEADER = "track_id; type; traveled_d; avg_speed; lat; lon; speed; lon_acc; lat_acc; time\n"


def _laughs() -> str:
    lines = ["name: t", "l0: &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, 9)]
    return "\n".join(lines) + "\n"


def _csv(rows: list[str]) -> str:
    return "id,t,x\n" + "".join(f"{r}\n" for r in rows)


GOOD_CSV = [f"{v},{k / 10:.1f},{x0 + k:.1f}" for v, x0 in ((1, -150), (2, -170)) for k in range(40)]
LV_CSV = "t,x,v\n" + "".join(f"{k / 10:.1f},{10 + k:.1f},10\n" for k in range(101))


def sub(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


# (id, {file: text or bytes}, command (with {dir}), the file named, the field named, words)
ERRORS = [
    # 1. non-finite numbers, and numbers beyond physical bounds
    ("nan-position", {"s.yaml": sub(SCENARIO, "initial_position: 0", "initial_position: .nan")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.initial_position", "finite"),
    ("nan-segment", {"s.yaml": sub(SCENARIO, "initial_position: 0",
                                   "segments: [{from: 0, to: 2, accel: .nan}]")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.segments.0.accel", "finite"),
    ("nan-ou-bounds", {"s.yaml": sub(OU, "initial_position: 0", "accel_bounds: [.nan, 2]")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.accel_bounds.0", "finite"),
    ("nan-offset", {"s.yaml": sub(SIGNAL, "offset: 0", "offset: .nan")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "signal.offset", "finite"),
    ("-inf-offset", {"s.yaml": sub(SIGNAL, "offset: 0", "offset: -.inf")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "signal.offset", "finite"),
    ("inf-dt", {"s.yaml": SCENARIO + "dt: .inf\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "dt", "finite"),
    ("inf-v-limit", {"s.yaml": SCENARIO + "vehicle: {v_limit: .inf}\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "vehicle.v_limit", "finite"),
    ("speed-bound", {"s.yaml": sub(SCENARIO, "{speed: 10,", "{speed: 1000,")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.speed", "100"),
    ("dt-bound", {"s.yaml": SCENARIO + "dt: 5\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "dt", "1"),
    ("accel-bound", {"s.yaml": SCENARIO + "vehicle: {a_min: -100}\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "vehicle.a_min", "-20"),
    ("position-bound", {"s.yaml": sub(SCENARIO, "position: -30", "position: -1.0e12")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.position", "100000"),
    ("nan-grid-value", {"s.yaml": SCENARIO + "grid:\n  follower.speed: [1, .nan]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.speed", "grid case 1"),
    ("nan-weight", {"r.yaml": sub(REWARDS, "weight: 2.0\n    params: {v_limit", "weight: .nan\n"
                                  "    params: {v_limit")},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms.speed.weight", "finite"),
    ("inf-weight", {"r.yaml": sub(REWARDS, "weight: 2.0\n    params: {v_limit", "weight: .inf\n"
                                  "    params: {v_limit")},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms.speed.weight", "finite"),
    ("nan-term-param", {"r.yaml": sub(REWARDS, "v_limit: 15.0", "v_limit: .nan")},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms.speed.params.v_limit", "finite"),
    ("inf-learning-rate", {"s.yaml": SCENARIO,
                           "a.yaml": sub(ALGO, "actor_learning_rate: 1.0e-3", "actor_learning_rate: .inf")},
     "train --config {dir}/a.yaml", "a.yaml", "hyperparameters.actor_learning_rate", "finite"),
    ("nan-sb3", {"s.yaml": SCENARIO, "a.yaml": ALGO + "sb3: {target_noise_clip: .nan}\n"},
     "train --config {dir}/a.yaml", "a.yaml", "sb3.target_noise_clip", "finite"),
    ("nan-corridor", {"c.yaml": sub(CORRIDOR, "[[37.970", "[[.nan"), "p.csv": PNEUMA_HEADER},
     "data import-pneuma {dir}/p.csv --corridor {dir}/c.yaml --out {dir}/ds", "c.yaml",
     "polyline.0.0", "finite"),
    # 2. finite nonsense
    ("collision-rewarded", {"r.yaml": sub(REWARDS, "weight: 50.0", "weight: -50.0")},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms.collision.weight", "rewarded"),
    ("all-weights-zero", {"r.yaml": "collision_term: collision\nterms:\n"
                                    "  collision: {weight: 0, params: {}}\n"
                                    "  speed: {weight: 0, params: {v_limit: 15}}\n"},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms", "every weight is 0"),
    ("batch-over-buffer", {"s.yaml": SCENARIO, "a.yaml": sub(ALGO, "batch_size: 32", "batch_size: 5000")},
     "train --config {dir}/a.yaml", "a.yaml", "hyperparameters.batch_size", "buffer_size"),
    ("decision-interval", {"s.yaml": SCENARIO,
                           "a.yaml": sub(ALGO, "decision_interval: 0.04", "decision_interval: 0.1")},
     "train --config {dir}/a.yaml", "a.yaml", "decision_interval", "dt 0.04"),
    ("follower-at-leader", {"s.yaml": sub(SCENARIO, "position: -30", "position: 0")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.position", "at or ahead"),
    ("follower-ahead", {"s.yaml": sub(SCENARIO, "position: -30", "position: 15")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.position", "at or ahead"),
    ("follower-ahead-in-grid", {"s.yaml": SCENARIO + "grid:\n  follower.position: [-10, 5]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.position", "grid case 1"),
    ("pair-inside-leader", {"s.yaml": "name: p\nduration: 60\nleader: {kind: recorded, dataset: "
                                      "data/pairs/sumo_signalised_approach, length: 30}\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.length", "pair"),
    ("theta-step", {"s.yaml": sub(OU, "initial_position: 0", "theta: 100")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.theta", "overshoots"),
    ("grid-over-dt", {"s.yaml": SCENARIO + "grid:\n  dt: [0.04, 0.1]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "grid.dt", "names no field"),
    # 3. unbounded work
    ("repeat", {"s.yaml": SCENARIO + "repeat: 10000000\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "repeat", "limits.max_cases"),
    ("grid-product", {"s.yaml": SCENARIO + "grid:\n  follower.speed: ["
                      + ", ".join(str(i % 15) for i in range(2000)) + "]\n  leader.initial_speed: ["
                      + ", ".join(str(i % 15) for i in range(100)) + "]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "grid.follower.speed", "200,000 cases"),
    ("case-steps", {"s.yaml": sub(SCENARIO, "duration: 10", "duration: 1000000") + "repeat: 10\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "duration", "limits.max_case_steps"),
    ("tiny-dt", {"s.yaml": SCENARIO + "dt: 5.0e-324\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "duration", "limits.max_case_steps"),
    ("duration-bound", {"s.yaml": sub(SCENARIO, "duration: 10", "duration: 1.0e12")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "duration", "1000000"),
    ("noise-interval", {"s.yaml": sub(OU, "initial_position: 0", "noise_interval: 1.0e-9")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.noise_interval", "finer than"),
    ("billion-laughs", {"s.yaml": _laughs()},
     "scenarios validate {dir}/s.yaml", "s.yaml", "l5", "aliases expand"),
    ("recursive-alias", {"s.yaml": "name: t\na: &a [1, *a]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "a.1", "recursive"),
    ("yaml-too-large", {"s.yaml": SCENARIO + ("#" * 1023 + "\n") * (17 * 1024)},
     "scenarios validate {dir}/s.yaml", "s.yaml", None, "bytes"),
    ("net-arch", {"s.yaml": SCENARIO, "a.yaml": sub(ALGO, "net_arch: [16, 16]", "net_arch: [100000, 100000]")},
     "train --config {dir}/a.yaml", "a.yaml", "hyperparameters.net_arch", "limits.max_parameters"),
    ("buffer", {"s.yaml": SCENARIO, "a.yaml": sub(ALGO, "buffer_size: 1000", "buffer_size: 1000000000000")},
     "train --config {dir}/a.yaml", "a.yaml", "hyperparameters.buffer_size", "limits.max_buffer_size"),
    # 5. include cycles
    ("include-self", {"s.yaml": "name: s\ninclude: [s.yaml]\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "include.0", "cycle"),
    ("include-a-b-a", {"a.yaml": "name: a\ninclude: [b.yaml]\n", "b.yaml": "name: b\ninclude: [a.yaml]\n"},
     "scenarios validate {dir}/a.yaml", "b.yaml", "include.0", "a.yaml -> b.yaml -> a.yaml"),
    # 9. located messages
    ("uniform-reversed", {"s.yaml": SCENARIO + "grid:\n  follower.speed: {uniform: [5, 1]}\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "grid.follower.speed.uniform", "lo 5 > hi 1"),
    ("duplicate-key", {"s.yaml": SCENARIO + "duration: 20\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "duration", "first on line 2, again on line 5"),
    ("recorded-missing", {"s.yaml": sub(SCENARIO, "{kind: profile, initial_speed: 10, initial_position: 0}",
                                        "{kind: recorded, path: lv.csv}")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.path", "not found"),
    ("recorded-no-v", {"s.yaml": sub(SCENARIO, "{kind: profile, initial_speed: 10, initial_position: 0}",
                                     "{kind: recorded, path: lv.csv}"), "lv.csv": "t,x\n0,1\n1,2\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.path", "missing column(s) ['v']"),
    ("start-time", {"s.yaml": sub(SCENARIO, "{kind: profile, initial_speed: 10, initial_position: 0}",
                                  "{kind: recorded, path: lv.csv, start_time: 50}"), "lv.csv": LV_CSV},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.start_time", "no sample"),
    ("rewards-missing", {"s.yaml": SCENARIO + "rewards: nope.yaml\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "rewards", "not found"),
    ("algo-scenario-missing", {"a.yaml": ALGO},
     "train --config {dir}/a.yaml", "a.yaml", "scenario", "no such scenario"),
    ("algo-rewards-missing", {"s.yaml": SCENARIO, "a.yaml": ALGO + "rewards: nope.yaml\n"},
     "train --config {dir}/a.yaml", "a.yaml", "rewards", "not found"),
    # 7. tracebacks before: encodings, import-csv, seeds, draws
    ("yaml-latin1", {"s.yaml": SCENARIO.encode() + b"description: caf\xe9\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", None, "not UTF-8"),
    ("trajectory-latin1", {"s.yaml": sub(SCENARIO, "{kind: profile, initial_speed: 10, initial_position: 0}",
                                         "{kind: recorded, path: lv.csv}"),
                           "lv.csv": b"t,x,v,note\n0,40,10,caf\xe9\n1,50,10,x\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.path", "UTF-8"),
    ("pneuma-latin1", {"c.yaml": CORRIDOR, "p.csv": PNEUMA_HEADER.encode()
                       + b"1; Caf\xe9; 0; 0; 37.971; 23.73; 10; 0; 0; 0.00; \n"},
     "data import-pneuma {dir}/p.csv --corridor {dir}/c.yaml --out {dir}/ds", "p.csv", None,
     "line 2: not UTF-8"),
    ("csv-nan", {"c.yaml": LINEAR, "r.csv": _csv(GOOD_CSV[:5] + ["1,0.5,nan"] + GOOD_CSV[6:])},
     "data import-csv {dir}/r.csv --corridor {dir}/c.yaml --out {dir}/ds", "r.csv", None,
     "line 7: column 'x'"),
    ("csv-inf", {"c.yaml": LINEAR, "r.csv": _csv(GOOD_CSV[:5] + ["1,inf,-145"] + GOOD_CSV[6:])},
     "data import-csv {dir}/r.csv --corridor {dir}/c.yaml --out {dir}/ds", "r.csv", None,
     "line 7: column 't'"),
    ("csv-short-line", {"c.yaml": LINEAR, "r.csv": _csv(GOOD_CSV[:5] + ["1,0.5"] + GOOD_CSV[6:])},
     "data import-csv {dir}/r.csv --corridor {dir}/c.yaml --out {dir}/ds", "r.csv", None,
     "line 7: column 'x'"),
    ("csv-long-line", {"c.yaml": LINEAR, "r.csv": _csv(GOOD_CSV[:5] + ["1,0.5,-145,9"] + GOOD_CSV[6:])},
     "data import-csv {dir}/r.csv --corridor {dir}/c.yaml --out {dir}/ds", "r.csv", None, "line 7"),
    ("csv-time-scale", {"c.yaml": LINEAR, "r.csv": _csv(GOOD_CSV)},
     "data import-csv {dir}/r.csv --corridor {dir}/c.yaml --out {dir}/ds --time-scale nan", None,
     "--time-scale", "finite"),
    ("seed-negative", {"s.yaml": SCENARIO + "seed: -1\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "seed", "greater than or equal to 0"),
    ("algo-bars-unknown", {"s.yaml": SCENARIO, "a.yaml": ALGO + "selection: {scenarios: [{dir}/s.yaml], "
                           "bars: {{dir}/s.yaml: hardbrake}}\n"},
     "train --config {dir}/a.yaml", "a.yaml", "selection.bars", "not a test scenario"),
    ("algo-bars-not-validated", {"s.yaml": SCENARIO, "a.yaml": ALGO + "selection: {bars: {{dir}/s.yaml: "
                                 "hard_brake}}\n"},
     "train --config {dir}/a.yaml", "a.yaml", "selection.bars", "not one of selection.scenarios"),
    ("algo-seed-negative", {"s.yaml": SCENARIO, "a.yaml": ALGO + "seed: -1\n"},
     "train --config {dir}/a.yaml", "a.yaml", "seed", "greater than or equal to 0"),
    ("uniform-nan", {"s.yaml": SCENARIO + "grid:\n  follower.speed: {uniform: [.nan, 1]}\n"},
     "scenarios validate {dir}/s.yaml", "s.yaml", "grid.follower.speed.uniform.0", "finite"),
    ("duration-inf", {"s.yaml": sub(SCENARIO, "duration: 10", "duration: .inf")},
     "eval -s {dir}/s.yaml --out {dir}/out", "s.yaml", "duration", "finite"),
]

WARNINGS = [
    ("above-speed-limit", {"s.yaml": sub(SCENARIO, "{speed: 10,", "{speed: 20,")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "follower.speed", "above vehicle.v_limit"),
    ("leader-jumps", {"s.yaml": sub(SCENARIO, "{kind: profile, initial_speed: 10, initial_position: 0}",
                                    "{kind: recorded, path: lv.csv}"),
                      "lv.csv": LV_CSV.replace("\n5.0,60.0,10\n", "\n5.0,75.0,10\n")},
     "scenarios validate {dir}/s.yaml", "s.yaml", "leader.path", "jumps 2 time(s), first at t = 4.9 s"),
    ("collision-free", {"r.yaml": sub(REWARDS, "weight: 50.0", "weight: 0")},
     "rewards show --rewards {dir}/r.yaml", "r.yaml", "terms.collision.weight", "costs nothing"),
]


def _write(d: Path, files: dict[str, str | bytes]) -> None:
    for name, text in files.items():
        (d / name).write_bytes(text if isinstance(text, bytes) else
                               text.replace("{dir}", str(d)).encode())


def _tree(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*")}


def _run(tmp_path: Path, monkeypatch, files, command: str) -> tuple[int, list[str], Path, bool]:
    d = tmp_path / "in"
    work = tmp_path / "work"
    d.mkdir()
    work.mkdir()
    _write(d, files)
    monkeypatch.chdir(work)  # a default output directory (runs/) would appear here
    before = _tree(tmp_path)
    code, _, err = sictl_inprocess(*command.format(dir=d).split())
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return code, lines, d, before == _tree(tmp_path)


@pytest.mark.parametrize("case", ERRORS, ids=[c[0] for c in ERRORS])
def test_bad_input_exits_2_with_one_located_line(tmp_path, monkeypatch, case):
    _, files, command, file, field, words = case
    code, lines, d, unchanged = _run(tmp_path, monkeypatch, files, command)
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    line = lines[0]
    if file is not None:
        assert f"{d / file}: " in line, line
    if field is not None:
        assert f" {field}: " in line or line.startswith(f"error: {field}: "), line
    assert words in line, line
    assert unchanged, "a refused command wrote something"


@pytest.mark.parametrize("case", WARNINGS, ids=[c[0] for c in WARNINGS])
def test_legitimate_oddities_give_one_warning_and_go_on(tmp_path, monkeypatch, case):
    _, files, command, file, field, words = case
    code, lines, d, _ = _run(tmp_path, monkeypatch, files, command)
    assert code == 0, lines
    warned = [ln for ln in lines if ln.startswith("warning: ")]
    assert len(warned) == 1, lines
    assert f"{d / file}: " in warned[0] and f" {field}: " in warned[0] and words in warned[0], warned


def test_a_legitimate_large_grid_validates():
    """10^5 cases (the documented default maximum) expand; one more is refused up front."""
    from sicontrol.inputs import InputError
    from sicontrol.scenario import Scenario, load_cases

    doc = yaml.safe_load(SIGNAL) | {"grid": {"signal.offset": list(range(100)),
                                             "follower.speed": list(range(10)),
                                             "follower.acceleration": {"uniform": [0, 1]}},
                                    "repeat": 100}
    loaded = load_cases(Scenario.model_validate(doc))
    assert len(loaded) == 100_000
    accel = np.array([c.scenario.follower.acceleration for c in loaded.cases])
    assert np.array_equal(accel, np.random.default_rng(0).uniform(0, 1, 100_000))
    assert loaded.cases[12_345].scenario.signal.offset == 12_345 // 10 % 100
    with pytest.raises(InputError, match="101,000 cases"):
        load_cases(Scenario.model_validate(doc | {"repeat": 101}))


# -- generated documents -------------------------------------------------------------------------
extreme = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-300, -1e-300, 1e300,
                           -1e300, 1e12, -1e12, 1e6, -1e6, 1e5, -1e5, 100.0, 20.0, 2.0**63,
                           5e-324])
number = st.one_of(extreme, st.floats(-1e3, 1e3, allow_nan=False), st.integers(-10**20, 10**20))


def _u(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False)


@st.composite
def scenario_document(draw) -> dict:
    """A plausible scenario of random shape (profile or OU leader, signal or none, a grid or not),
    with up to four of its numbers replaced by non-finite, extreme or arbitrary values."""
    kind = draw(st.sampled_from(["profile", "ou"]))
    leader = {"kind": kind, "initial_position": draw(_u(0, 200)), "initial_speed": draw(_u(0, 15))}
    if kind == "profile":
        start = draw(_u(0, 5))
        leader["segments"] = [{"from": start, "to": start + draw(_u(0.5, 5)),
                               "accel": draw(_u(-4, 2))}]
    else:
        leader |= {"mu": draw(_u(0, 15)), "theta": draw(_u(0.01, 1)), "sigma": draw(_u(0, 5)),
                   "accel_bounds": [draw(_u(-3, -0.5)), draw(_u(0.5, 3))]}
        if draw(st.booleans()):
            leader["noise_interval"] = draw(_u(0.5, 2))
    doc = {"name": "fuzz", "dt": draw(st.sampled_from([0.04, 0.1])), "duration": draw(_u(2, 20)),
           "leader": leader,
           "follower": {"speed": draw(_u(0, 15)), "acceleration": draw(_u(-2, 1)),
                        "gap": draw(_u(1, 80))},
           "vehicle": {"a_min": draw(_u(-6, -2)), "a_max": draw(_u(1, 3)),
                       "v_limit": draw(_u(10, 20)), "reaction_time": draw(_u(0, 2)),
                       "a_comf": draw(_u(-3, -1))},
           "end_position": draw(_u(0, 100))}
    paths = [("dt",), ("duration",), ("end_position",)]
    paths += [("leader", k) for k in leader if k not in ("kind", "segments", "accel_bounds")]
    paths += [("follower", k) for k in doc["follower"]] + [("vehicle", k) for k in doc["vehicle"]]
    if kind == "profile":
        paths += [("leader", "segments", 0, k) for k in ("from", "to", "accel")]
    else:
        paths += [("leader", "accel_bounds", 0)]
    if draw(st.booleans()):
        doc["signal"] = {"offset": draw(_u(0, 45)), "influence_distance": draw(_u(50, 300)),
                         "phases": [{"name": n, "duration": draw(_u(1, 30))}
                                    for n in ("green", "amber", "red")]}
        paths += [("signal", "offset"), ("signal", "influence_distance"),
                  ("signal", "phases", 1, "duration")]
    if draw(st.booleans()):
        doc["grid"] = {"follower.speed": {"uniform": [draw(_u(0, 5)), draw(_u(5, 15))]},
                       "leader.initial_position": [draw(_u(0, 100)), draw(_u(0, 100))]}
        paths += [("grid", "follower.speed", "uniform", 0), ("grid", "leader.initial_position", 1)]
    for path in draw(st.lists(st.sampled_from(paths), max_size=4, unique=True)):
        obj = doc
        for part in path[:-1]:
            obj = obj[part]
        obj[path[-1]] = draw(number)
    return doc


NUMERIC_SUMMARY = ["collision", "red_violation", "min_gap", "max_decel", "max_accel",
                   "mean_abs_jerk", "steps", "shield_steps", "return"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=scenario_document())
def test_generated_documents_never_trace_back_nor_score_nan(tmp_path_factory, doc):
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "s.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    code, _, err = sictl_inprocess("scenarios", "validate", str(path))
    assert "Traceback" not in err and code in (0, 2), err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith(f"error: {path}"), lines
        return
    import warnings

    from sicontrol.scenario import load_cases

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # seen above, through the command
        loaded = load_cases(path)
    if len(loaded) * loaded.n_steps > 20_000:  # a short eval only
        return
    code, _, err = sictl_inprocess("eval", "-s", str(path), "--out", str(d / "out"))
    assert "Traceback" not in err and code in (0, 2), err
    if code == 2:
        assert not (d / "out").exists() or not any((d / "out").iterdir())
        return
    summary = pd.read_csv(d / "out" / "summary.csv")
    assert not summary[NUMERIC_SUMMARY].isna().any().any(), summary
    traj = pd.read_parquet(d / "out" / "trajectories.parquet")
    state = traj[["lv_x", "lv_v", "fv_x", "fv_v", "fv_a", "gap"]].to_numpy()
    assert np.isfinite(state).all()


# -- imports -------------------------------------------------------------------------------------
def test_no_import_cycle_between_scenario_and_dataset():
    code = ("import sys, sicontrol.data.dataset; "
            "assert 'sicontrol.scenario' not in sys.modules, 'dataset imports scenario'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def test_load_cases_reads_each_file_once(monkeypatch):
    import sicontrol.inputs as inputs
    import sicontrol.scenario as scenario

    reads: list[str] = []
    datasets: list[str] = []
    real_read, real_dataset = inputs.read_yaml, scenario.load_dataset
    monkeypatch.setattr(inputs, "read_yaml", lambda p: reads.append(Path(p).name) or real_read(p))
    monkeypatch.setattr(scenario, "load_dataset",
                        lambda p: datasets.append(Path(p).name) or real_dataset(p))
    monkeypatch.setattr("sicontrol.data.dataset.read_yaml",
                        lambda p: reads.append(Path(p).name) or real_read(p))
    loaded = scenario.load_cases("training")  # a mix: pairs_train (a dataset) + ou_training
    assert sorted(reads) == ["dataset.yaml", "ou_training.yaml", "pairs_train.yaml", "training.yaml"]
    assert datasets == ["sumo_signalised_approach"]
    # 80 recorded pairs (16 of the 96 train pairs are held back for validation) and 200 OU cases
    assert len(loaded) == 280 and loaded.n_steps == 3000 and loaded.dt == 0.04
    pair_cases = [c for c in loaded.cases if c.pair is not None]
    assert len(pair_cases) == 80 and all(c.scenario.leader.kind == "recorded" for c in pair_cases)
    p = pair_cases[0].pair
    assert p.source.endswith("pneuma_format_noisy.csv.gz") and p.dataset.endswith("sumo_signalised_approach")
    assert pair_cases[0].scenario.follower.position == pytest.approx(float(p.fv_x[0]))
    reads.clear()
    again = scenario.expand_cases(loaded.scenario)
    assert reads == ["dataset.yaml"]  # expanding again reads no scenario YAML, only the data
    assert [c.values for c in again] == [c.values for c in loaded.cases]


# -- pNEUMA imports of several files -------------------------------------------------------------
def _pneuma_track(tid: int, t0: float, x0: float, n: int = 900) -> str:
    """A car at 10 m/s along the corridor of CORRIDOR (due north, stop line at 37.975)."""
    t = t0 + np.arange(n) * 0.04
    x = x0 + 10 * (t - t0)
    lat = 37.975 + np.degrees(x / 6359607.428)
    fields = [str(tid), "Car", "0.0", "36.0"]
    for i in range(n):
        fields += [f"{lat[i]:.8f}", "23.7300000", "36.0000", "0.0000", "0.0000", f"{t[i]:.2f}"]
    return "; ".join(fields) + "; \n"


@pytest.mark.parametrize("t1", [0.0, 500.0], ids=["same clock", "clocks apart"])
def test_several_pneuma_files_keep_tracks_apart(tmp_path, t1):
    from sicontrol.data.corridor import load_corridor
    from sicontrol.data.pairs import import_pneuma

    (tmp_path / "c.yaml").write_text(CORRIDOR + "min_pair_duration: 10\n")
    corridor = load_corridor(tmp_path / "c.yaml")
    # Both files use track ids 1 and 2; in the first, 2 follows 1 by 20 m, in the second by 30 m.
    a = tmp_path / "a.csv"
    b = tmp_path / "b.csv"
    a.write_text(PNEUMA_HEADER + _pneuma_track(1, 0.0, -230) + _pneuma_track(2, 0.0, -250))
    b.write_text(PNEUMA_HEADER + _pneuma_track(1, t1, -235) + _pneuma_track(2, t1, -265))
    table, _ = import_pneuma([a, b], corridor, tmp_path / "ds")
    assert sorted(table["source"]) == [str(a), str(b)]
    data = pd.read_parquet(tmp_path / "ds" / "pairs.parquet")
    for src, spacing in ((a, 20.0), (b, 30.0)):
        row = table[table["source"] == str(src)].iloc[0]
        assert (row["lv_track_id"], row["fv_track_id"]) == (1, 2)
        gap = data.loc[data["pair_id"] == row["pair_id"], "lv_x"] - \
            data.loc[data["pair_id"] == row["pair_id"], "fv_x"]
        assert np.abs(gap - spacing).max() < 0.01
        # the follower enters the zone (200 m upstream) after 5 s in a, 6.5 s in b
        assert row["start_time"] == pytest.approx(5.0 if src == a else t1 + 6.5, abs=0.05)
    meta = yaml.safe_load((tmp_path / "ds" / "dataset.yaml").read_text())
    assert meta["name"] == "ds" and meta["counts"]["pairs"] == 2


def test_killed_import_does_not_block_its_output(tmp_path):
    """kill -9 while the dataset is being written leaves no --out and no lasting staging dir."""
    (tmp_path / "c.yaml").write_text(CORRIDOR + "min_pair_duration: 10\n")
    src = tmp_path / "p.csv"
    src.write_text(PNEUMA_HEADER + "".join(_pneuma_track(i, 0.0, -190 - 12 * i) for i in range(60)))
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "sicontrol.cli", "data", "import-pneuma", str(src), "--corridor",
           str(tmp_path / "c.yaml"), "--out", str(out)]
    # Killed with the whole dataset staged, right before the rename: the moment a crash leaves
    # the most behind (deterministic, where polling for the staging directory was a race).
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env=cli_env(**{KILL_BEFORE_COMMIT_ENV: "1"}))
    assert proc.returncode == -9, proc.stderr
    stages = list(tmp_path.glob(".ds.partial-*"))
    assert len(stages) == 1 and (stages[0] / "ds" / "pairs.parquet").is_file()
    stage = stages[0]
    assert not out.exists()
    # Staging directories count as abandoned once their lock is free and they are a few seconds old
    # (runs.STALE_AFTER_S, so that one being created is never taken for stale): age this one.
    old = time.time() - 3600
    os.utime(stage, (old, old))
    code, _, err = sictl_inprocess("data", "import-pneuma", str(src), "--corridor",
                                   str(tmp_path / "c.yaml"), "--out", str(out))
    assert code == 0, err
    assert (out / "pairs.parquet").exists() and not stage.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
