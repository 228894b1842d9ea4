import numpy as np
import pandas as pd
import pytest

from sicontrol.data.dataset import RecordedTrace, read_trajectory
from sicontrol.leaders import ou_speeds, ou_traces, profile_traces, resample
from sicontrol.scenario import OULeader, ProfileLeader, Segment, load_scenario, expand_cases
from sicontrol.simulator import Simulator


def _profile(**kw):
    return ProfileLeader(kind="profile", **kw)


def test_profile_hard_brake_speeds_and_standstill():
    s = load_scenario("hard_brake")
    _, v, a = profile_traces([s.leader], s.n_steps, s.dt)
    v = v[0]
    t = np.arange(s.n_steps + 1) * s.dt

    def at(time):
        return v[int(round(time / s.dt))]
    assert at(18.0) == pytest.approx(11.0)
    assert at(25.0) == pytest.approx(7.5)      # 11 - 0.5 * 7
    assert at(55.0) == pytest.approx(12.5)     # 7.5 + 1 * 5
    # -6 from 62 s: standstill after 12.5 / 6 = 2.083 s, then it stays stopped until 70 s
    stopped = t[(t > 62) & (v <= 0)]
    assert stopped[0] == pytest.approx(62 + 12.5 / 6, abs=0.04)
    assert np.all(v[(t > 64.2) & (t <= 70.0)] == 0.0)
    assert at(81.0) == pytest.approx(11.0)     # restart at +1 for 11 s
    assert np.all(v >= 0.0)
    assert a.min() >= -6.0 - 1e-9


def test_profile_until_stop_never_negative_and_speed_cap():
    ld = _profile(initial_speed=3.0, v_max=4.0,
                  segments=[Segment(**{"from": 0, "until_stop": True, "accel": -4.0}),
                            Segment(**{"from": 2, "to": 10, "accel": 1.0})])
    _, v, _ = profile_traces([ld], 300, 0.04)
    assert v.min() >= 0.0
    # until_stop ends at rest (0.75 s); from 2 s it accelerates and is capped at 4 m/s
    assert v[0, int(1.5 / 0.04)] == 0.0
    assert v.max() == pytest.approx(4.0)


def test_ou_stationary_mean_and_sd_with_clips_off():
    ld = OULeader(kind="ou")
    n, dt = 400, 0.04
    noise = np.random.default_rng(0).standard_normal((n, int(200 / dt)))
    inf = (np.array(-np.inf), np.array(np.inf))
    v = ou_speeds(np.full(n, 7.5), ld.mu, ld.theta, ld.sigma, noise, dt, inf, inf)
    sample = v[:, int(60 / dt)::25]     # after 8 relaxation times, one sample per second
    sd_expected = ld.sigma / np.sqrt(2 * ld.theta)   # 7.5 m/s
    assert sample.mean() == pytest.approx(ld.mu, abs=0.3)
    assert sample.std() == pytest.approx(sd_expected, rel=0.05)


def test_ou_bounds_hold_with_clips_on():
    ld = OULeader(kind="ou")
    _, v, a = ou_traces([ld] * 50, list(range(50)), 3000, 0.04)
    assert v.min() >= 0.0 and v.max() <= 15.0 + 1e-9
    assert a.min() >= -2.0 - 1e-9 and a.max() <= 2.0 + 1e-9


def test_ou_is_seeded_and_smooth_variant_is_smoother():
    ld = OULeader(kind="ou")
    a1 = ou_traces([ld], [3], 500, 0.04)[1]
    a2 = ou_traces([ld], [3], 500, 0.04)[1]
    assert np.array_equal(a1, a2)
    smooth = OULeader(kind="ou", noise_interval=2.0)
    _, _, acc_fine = ou_traces([ld] * 20, list(range(20)), 2500, 0.04)
    _, _, acc_smooth = ou_traces([smooth] * 20, list(range(20)), 2500, 0.04)
    jerk = lambda acc: np.abs(np.diff(acc[:, 1:], axis=1)).mean() / 0.04
    assert jerk(acc_smooth) < 0.2 * jerk(acc_fine)


def test_recorded_resampling(tmp_path):
    df = pd.DataFrame({"t": [10.0, 11.0, 12.0], "x": [0.0, 10.0, 22.0], "v": [10.0, 10.0, 14.0]})
    p = tmp_path / "lv.csv"
    df.to_csv(p, index=False)
    x, v, a, horizon = resample(read_trajectory(p), 100, 0.5)
    assert horizon == 4                       # 2 s of recording at 0.5 s
    assert x[:5].tolist() == [0.0, 5.0, 10.0, 16.0, 22.0]
    assert v[3] == pytest.approx(12.0)
    assert a[4] == pytest.approx(4.0)         # (14 - 12) / 0.5


def test_recorded_leader_in_a_scenario_ends_at_the_recording(tmp_path):
    t = np.arange(0, 20.0001, 0.04)
    pd.DataFrame({"t": t, "x": 50 + 10 * t, "v": np.full_like(t, 10.0)}).to_parquet(tmp_path / "lv.parquet")
    (tmp_path / "s.yaml").write_text("""
name: rec
duration: 60
leader: {kind: recorded, path: lv.parquet}
follower: {speed: 10, gap: 30}
""")
    s = load_scenario(tmp_path / "s.yaml")
    sim = Simulator(expand_cases(s))
    assert sim.horizon[0] == 500
    assert sim.state.fv_x[0] == pytest.approx(20.0)


def test_profile_batch_equals_one_by_one():
    a = _profile(initial_speed=10.0, segments=[Segment(**{"from": 1, "until_stop": True, "accel": -5.0}),
                                              Segment(**{"from": 5, "to": 8, "accel": 1.0})])
    b = _profile(initial_speed=4.0, segments=[Segment(**{"from": 0, "to": 2, "accel": 1.0})])
    together = profile_traces([a, b], 300, 0.04)
    for i, ld in enumerate((a, b)):
        alone = profile_traces([ld], 300, 0.04)
        for k in range(3):
            assert np.allclose(together[k][i], alone[k][0])


def test_a_pairs_leader_never_moves_backwards_but_a_trace_may():
    from sicontrol.data.dataset import RecordedPair
    t = np.arange(0.0, 4.01, 0.5)
    # moves 10 m, drifts back 0.3 m while standing (smoothing overshoot), moves on
    lv_x = np.array([0.0, 5.0, 10.0, 9.8, 9.7, 9.7, 10.0, 12.0, 15.0])
    lv_v = np.array([10.0, 10.0, 0.0, -0.2, 0.0, 0.0, 0.5, 4.0, 6.0])
    zeros = np.zeros_like(t)
    lv_v[4] = 0.2  # the smoothed speed may say forward while the track goes back
    pair = RecordedPair(0, "d", "s", t, lv_x, lv_v, np.ones_like(t), zeros, zeros, zeros)
    x, v, a, _ = resample(pair, 8, 0.5)
    # the two backward steps (t = 1-2 s) dropped, standing at 10 m; from t = 2.5 s every forward
    # step as recorded (departs at once), 0.3 m ahead of the recording
    assert x == pytest.approx([0.0, 5.0, 10.0, 10.0, 10.0, 10.0, 10.3, 12.3, 15.3], abs=1e-12)
    assert (np.diff(x) >= 0).all()
    # standing at both ends of each dropped step (t = 1-2 s); the rest as recorded
    assert v.tolist() == [10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.5, 4.0, 6.0]
    assert a.tolist() == [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    trace = RecordedTrace("lv.csv", t, lv_x, lv_v, None)  # a user's trace: a jump back is a cut-in
    x, _, _, _ = resample(trace, 8, 0.5)
    assert x.tolist() == lv_x.tolist()
