import warnings

import numpy as np
import pytest

from sicontrol.controllers import IDMParams, idm_acceleration
from sicontrol.physics import (braking_distance, integrate, reach_distance, safe_distance,
                               stopping_sight_distance, time_to_collision)


def test_integrate_hand_computed_steps():
    # v = 10, a = 2, dt = 0.04: v' = 10.08, x' = 10*0.04 + 2*0.04^2/2 = 0.4016
    x, v, a = integrate(np.array([0.0]), np.array([10.0]), np.array([2.0]), 0.04)
    assert v[0] == pytest.approx(10.08)
    assert x[0] == pytest.approx(0.4016)
    assert a[0] == pytest.approx(2.0)
    # Two more steps at a = -1: v = 10.04, 10.00; x += 0.04*(10.08+10.04)/2 + 0.04*(10.04+10)/2
    x, v, _ = integrate(x, v, np.array([-1.0]), 0.04)
    x, v, _ = integrate(x, v, np.array([-1.0]), 0.04)
    assert v[0] == pytest.approx(10.0)
    assert x[0] == pytest.approx(0.4016 + 0.4024 + 0.4008)


def test_integrate_never_reverses():
    # v = 0.1 with a = -4: stops within the step after 0.025 s; realised a = -0.1/0.04 = -2.5,
    # x' = (0.1 + 0)/2 * 0.04 = 0.002
    x, v, a = integrate(np.array([5.0]), np.array([0.1]), np.array([-4.0]), 0.04)
    assert v[0] == 0.0
    assert a[0] == pytest.approx(-2.5)
    assert x[0] == pytest.approx(5.002)
    x, v, a = integrate(x, v, np.array([-4.0]), 0.04)
    assert (x[0], v[0], a[0]) == (pytest.approx(5.002), 0.0, 0.0)


def test_ttc_only_when_closing():
    ttc = time_to_collision(np.array([20.0, 20.0, 20.0]), np.array([15.0, 10.0, 5.0]),
                            np.array([10.0, 10.0, 10.0]))
    assert ttc[0] == pytest.approx(4.0)
    assert np.isinf(ttc[1]) and np.isinf(ttc[2])


def test_ttc_of_a_vanishing_closing_speed_is_inf_without_a_warning():
    # 20 m / 5e-324 m/s overflows: the quotient's limit, +inf, is the TTC; grids printed
    # "overflow encountered in divide" for it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ttc = time_to_collision(np.array([20.0]), np.array([5e-324]), np.array([0.0]))
    assert np.isposinf(ttc[0])


def test_ssd_and_safe_distance_paper_numbers():
    # SSD at 15 m/s, T_r 1.5 s, a_comf -2: 22.5 + 225/4 = 78.75 m (the figure)
    assert stopping_sight_distance(np.array(15.0), 1.5, -2.0) == pytest.approx(78.75)
    # d_safe with |a_min| = 4: 15*1.5 + (225 - 100)/8 = 22.5 + 15.625
    assert safe_distance(np.array(15.0), np.array(10.0), 1.5, -4.0) == pytest.approx(38.125)
    assert braking_distance(np.array(15.0), -4.0) == pytest.approx(28.125)


def test_reach_distance_accelerates_then_cruises():
    # From 10 m/s at 2 m/s^2 to 15 m/s takes 2.5 s (31.25 m), then 0.5 s at 15 (7.5 m)
    assert reach_distance(np.array(10.0), np.array(3.0), 2.0, 15.0) == pytest.approx(38.75)
    # Short horizon: 10*1 + 1 = 11 m
    assert reach_distance(np.array(10.0), np.array(1.0), 2.0, 15.0) == pytest.approx(11.0)
    # At the limit: cruise 15 * 3 = 45 m (the clearing reach); no acceleration: cruise
    assert reach_distance(np.array(15.0), np.array(3.0), 2.0, 15.0) == pytest.approx(45.0)
    assert reach_distance(np.array(10.0), np.array(3.0), 0.0, 15.0) == pytest.approx(30.0)


def test_idm_hand_computed():
    p = IDMParams()
    # v = 10, gap 30, leader 8: s* = 2 + 15 + 10*2/(2*2) = 22; a = 2(1 - (10/15)^4 - (22/30)^2)
    expected = 2 * (1 - (10 / 15) ** 4 - (22 / 30) ** 2)
    assert idm_acceleration(np.array([10.0]), np.array([30.0]), np.array([8.0]), p)[0] == \
        pytest.approx(expected)
    # Free road
    assert idm_acceleration(np.array([0.0]), np.array([np.inf]), np.array([0.0]), p)[0] == 2.0
    # Much faster leader: the dynamic term cannot push s* below s0
    a = idm_acceleration(np.array([5.0]), np.array([4.0]), np.array([30.0]), p)[0]
    assert a == pytest.approx(2 * (1 - (5 / 15) ** 4 - (2 / 4) ** 2))
