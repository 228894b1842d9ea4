import numpy as np
import pytest

from sicontrol.scenario import Phase, SignalConfig
from sicontrol.signal import AMBER, GREEN, NONE, RED, PlanArrays


def test_phase_and_times_hand_computed():
    plan = PlanArrays.from_configs([SignalConfig(offset=0.0), SignalConfig(offset=17.0), None])
    code, left, to_red = plan.phase_at(np.array([10.0, 10.0, 10.0]))
    # case 0: cycle time 10 -> green, 6 s left, red in 6 + 3 = 9 s
    assert (code[0], left[0], to_red[0]) == (GREEN, pytest.approx(6.0), pytest.approx(9.0))
    # case 1: cycle time 27 -> red (19..45), 18 s left
    assert (code[1], left[1], to_red[1]) == (RED, pytest.approx(18.0), 0.0)
    assert code[2] == NONE and np.isinf(left[2]) and np.isinf(to_red[2])
    code, left, to_red = plan.phase_at(np.array([17.5, 0.0, 0.0]))
    assert code[0] == AMBER and left[0] == pytest.approx(1.5) and to_red[0] == pytest.approx(1.5)
    # Wrap-around: t = 46 is cycle time 1
    code, left, _ = plan.phase_at(np.array([46.0, 0.0, 0.0]))
    assert code[0] == GREEN and left[0] == pytest.approx(15.0)


def test_plans_of_different_lengths_and_time_grid():
    four = SignalConfig(phases=[Phase(name="red", duration=10), Phase(name="green", duration=20),
                                Phase(name="amber", duration=4), Phase(name="red", duration=6)])
    plan = PlanArrays.from_configs([four, SignalConfig()])
    t = np.broadcast_to(np.array([5.0, 12.0, 31.0, 36.0]), (2, 4))
    code, _, to_red = plan.phase_at(t)
    assert code[0].tolist() == [RED, GREEN, AMBER, RED]
    assert to_red[0].tolist() == [0.0, pytest.approx(22.0), pytest.approx(3.0), 0.0]
    assert code[1].tolist() == [GREEN, GREEN, RED, RED]
