"""Energy of the follower from its speed and acceleration: fuel of a petrol car (VT-CPFM-1) and
battery power of an electric car (VT-CPEM), as pure functions over numpy arrays.

Units: speed m/s, acceleration m/s^2, power kW, fuel rate mL/s, road grade as rise over run.
docs/model.md ("Energy") states every equation, the parameter values and their sources, and our
reading of the doubtful points.

A trajectory row at t holds the speed at t and the acceleration over (t - dt, t]; its energy is
that of the step (t - dt, t], evaluated at the step's mean speed (v_{t-dt} + v_t) / 2. With that
choice the inertial work m a v_mean dt of a step is exactly the change of kinetic energy
m (v_t^2 - v_{t-dt}^2) / 2. Row t = 0 holds the rate at the initial speed and acceleration and
covers no time.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pandas as pd
from pydantic import Field

from sicontrol.inputs import StrictModel

G = 9.8066  # m/s^2, the value both models are published with
KMH = 3.6  # (km/h) / (m/s)


def _f(default: float, description: str, **bounds) -> Any:
    return Field(default, description=description, allow_inf_nan=False, **bounds)


class PetrolCar(StrictModel):
    """VT-CPFM-1 (Rakha et al. 2011) parameters of a light-duty petrol car (docs/model.md)."""

    name: str = Field("Honda Accord (2.4 L petrol), VT-CPFM-1 calibration",
                      description="what the parameters describe (reported, not used)")
    mass: float = _f(1453.0, "vehicle mass m (kg)", gt=0, le=60000)
    drag_coefficient: float = _f(0.30, "C_D", gt=0, le=2)
    frontal_area: float = _f(2.32, "A_f (m^2)", gt=0, le=20)
    driveline_efficiency: float = _f(0.92, "eta_d", gt=0, le=1)
    rotational_allowance: float = _f(0.04, "lambda: inertia of the rotating parts, (1 + lambda) m a",
                                     ge=0, le=1)
    rolling_cr: float = _f(1.75, "C_r, road surface (1.75: concrete or asphalt in good condition)",
                           ge=0, le=10)
    rolling_c1: float = _f(0.0328, "c_1 of the rolling resistance, per km/h", ge=0, le=1)
    rolling_c2: float = _f(4.575, "c_2 of the rolling resistance", ge=0, le=100)
    altitude: float = _f(0.0, "altitude H (m): C_h = 1 - 0.085 H/1000", ge=-500, le=5000)
    alpha0: float = _f(5.9217e-4, "alpha_0: the idling fuel rate (L/s)", gt=0, le=0.01)
    alpha1: float = _f(4.2709e-5, "alpha_1 (L/s per kW)", ge=0, le=0.01)
    alpha2: float = _f(1.0e-6, "alpha_2 (L/s per kW^2)", ge=0, le=0.001)


class ElectricCar(StrictModel):
    """VT-CPEM (Fiori, Ahn and Rakha 2016) parameters of their Nissan Leaf (docs/model.md)."""

    name: str = Field("Nissan Leaf, VT-CPEM calibration", description="reported, not used")
    mass: float = _f(1521.0, "vehicle mass m (kg)", gt=0, le=60000)
    drag_coefficient: float = _f(0.28, "C_D", gt=0, le=2)
    frontal_area: float = _f(2.3316, "A_f (m^2)", gt=0, le=20)
    rolling_cr: float = _f(1.75, "C_r", ge=0, le=10)
    rolling_c1: float = _f(0.0328, "c_1 of the rolling resistance (times v in m/s, as printed)",
                           ge=0, le=1)
    rolling_c2: float = _f(4.575, "c_2 of the rolling resistance", ge=0, le=100)
    driveline_efficiency: float = _f(0.92, "eta_driveline", gt=0, le=1)
    motor_efficiency: float = _f(0.91, "eta_EM", gt=0, le=1)
    regen_lambda: float = _f(0.0411, "lambda of eta_rb = exp(-lambda/|a|) (m/s^2)", ge=0, le=10)
    auxiliary_power: float = _f(0.0, "P_aux drawn from the battery at all times (kW)", ge=0, le=20)


class EnergyConfig(StrictModel):
    """The scenario's `vehicle.energy` block: the road and the two documented vehicles."""

    grade: float = _f(0.0, "road grade G (rise over run; 0.02 is 2 % uphill)", ge=-0.3, le=0.3)
    air_density: float = _f(1.2256, "rho (kg/m^3)", gt=0.5, le=1.5)
    car: PetrolCar = Field(default_factory=PetrolCar)
    ev: ElectricCar = Field(default_factory=ElectricCar)


@dataclass(frozen=True)
class EnergyArrays:
    """The parameters of N cases as (N,) arrays (or of one vehicle as scalars)."""

    grade: np.ndarray
    rho: np.ndarray
    car_m: np.ndarray
    car_cd: np.ndarray
    car_af: np.ndarray
    car_eta: np.ndarray
    car_lambda: np.ndarray
    car_cr: np.ndarray
    car_c1: np.ndarray
    car_c2: np.ndarray
    car_ch: np.ndarray
    alpha0: np.ndarray
    alpha1: np.ndarray
    alpha2: np.ndarray
    ev_m: np.ndarray
    ev_cd: np.ndarray
    ev_af: np.ndarray
    ev_cr: np.ndarray
    ev_c1: np.ndarray
    ev_c2: np.ndarray
    ev_eta: np.ndarray
    ev_lambda: np.ndarray
    ev_aux: np.ndarray

    @classmethod
    def from_configs(cls, configs: list[EnergyConfig]) -> EnergyArrays:
        def col(f) -> np.ndarray:
            return np.array([f(c) for c in configs], dtype=float)

        return cls(
            grade=col(lambda c: c.grade), rho=col(lambda c: c.air_density),
            car_m=col(lambda c: c.car.mass), car_cd=col(lambda c: c.car.drag_coefficient),
            car_af=col(lambda c: c.car.frontal_area), car_eta=col(lambda c: c.car.driveline_efficiency),
            car_lambda=col(lambda c: c.car.rotational_allowance), car_cr=col(lambda c: c.car.rolling_cr),
            car_c1=col(lambda c: c.car.rolling_c1), car_c2=col(lambda c: c.car.rolling_c2),
            car_ch=col(lambda c: 1.0 - 0.085 * c.car.altitude / 1000.0),
            alpha0=col(lambda c: c.car.alpha0), alpha1=col(lambda c: c.car.alpha1),
            alpha2=col(lambda c: c.car.alpha2),
            ev_m=col(lambda c: c.ev.mass), ev_cd=col(lambda c: c.ev.drag_coefficient),
            ev_af=col(lambda c: c.ev.frontal_area), ev_cr=col(lambda c: c.ev.rolling_cr),
            ev_c1=col(lambda c: c.ev.rolling_c1), ev_c2=col(lambda c: c.ev.rolling_c2),
            ev_eta=col(lambda c: c.ev.driveline_efficiency * c.ev.motor_efficiency),
            ev_lambda=col(lambda c: c.ev.regen_lambda), ev_aux=col(lambda c: c.ev.auxiliary_power),
        )

    def take(self, idx: np.ndarray) -> EnergyArrays:
        """The parameters of the cases at positions `idx` (one entry per trajectory row)."""
        return EnergyArrays(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


DEFAULT_VEHICLES = EnergyArrays.from_configs([EnergyConfig()])


def car_wheel_power(v: np.ndarray, a: np.ndarray, p: EnergyArrays) -> np.ndarray:
    """VT-CPFM-1 tractive power at the petrol car's wheels (kW), negative when braking.

    R = rho/25.92 C_D C_h A_f V^2 + g m C_r/1000 (c_1 V + c_2) + g m G   (N, V = 3.6 v in km/h)
    P_wheels = (R + (1 + lambda) m a) V / 3600
    """
    vk = v * KMH
    resistance = (p.rho / 25.92 * p.car_cd * p.car_ch * p.car_af * vk * vk
                  + G * p.car_m * p.car_cr / 1000.0 * (p.car_c1 * vk + p.car_c2)
                  + G * p.car_m * p.grade)
    return (resistance + (1.0 + p.car_lambda) * p.car_m * a) * vk / 3600.0


def fuel_rate(wheel_power: np.ndarray, p: EnergyArrays) -> np.ndarray:
    """VT-CPFM-1 fuel rate (mL/s) from the wheel power (kW): with the engine power
    P = P_wheels / eta_d, FC = alpha_0 + alpha_1 P + alpha_2 P^2 for P >= 0, else alpha_0 (L/s)."""
    power = np.maximum(wheel_power / p.car_eta, 0.0)
    return 1000.0 * (p.alpha0 + p.alpha1 * power + p.alpha2 * power * power)


def ev_battery_power(v: np.ndarray, a: np.ndarray, p: EnergyArrays) -> np.ndarray:
    """VT-CPEM power drawn from the battery (kW), negative when regenerating.

    theta = arctan G;  P_wheels = (m a + m g cos(theta) C_r/1000 (c_1 v + c_2)
                                   + rho/2 A_f C_D v^2 + m g sin(theta)) v          (W, v in m/s)
    traction (P_wheels >= 0): P_motor = P_wheels / (eta_driveline eta_EM)
    regeneration (P_wheels < 0): P_motor = eta_rb P_wheels, eta_rb = exp(-lambda/|a|) for a < 0,
    0 otherwise;   P_battery = P_motor + P_aux.
    """
    theta = np.arctan(p.grade)
    wheels = (p.ev_m * a
              + p.ev_m * G * np.cos(theta) * p.ev_cr / 1000.0 * (p.ev_c1 * v + p.ev_c2)
              + 0.5 * p.rho * p.ev_af * p.ev_cd * v * v
              + p.ev_m * G * np.sin(theta)) * v / 1000.0
    # a subnormal |a| (IDM's approach to rest) overflows lambda/|a|: exp(-inf) = 0 is the limit
    with np.errstate(divide="ignore", over="ignore"):
        eta_rb = np.where(a < 0, np.exp(-p.ev_lambda / np.abs(a)), 0.0)
    motor = np.where(wheels >= 0, wheels / p.ev_eta, wheels * eta_rb)
    return motor + p.ev_aux


def step_energy(v_mean: np.ndarray, a: np.ndarray, p: EnergyArrays
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(power kW at the petrol car's wheels, fuel rate mL/s, EV battery power kW) of steps driven at
    mean speed `v_mean` with acceleration `a`."""
    v_mean = np.maximum(v_mean, 0.0)
    wheels = car_wheel_power(v_mean, a, p)
    return wheels, fuel_rate(wheels, p), ev_battery_power(v_mean, a, p)


ENERGY_COLUMNS = ("power", "fuel_rate", "ev_power")


def case_energy_arrays(cases) -> tuple[pd.Index, EnergyArrays]:
    """The cases' indices and their `vehicle.energy` parameters as arrays."""
    index = pd.Index([c.index for c in cases], name="case")
    return index, EnergyArrays.from_configs([c.scenario.vehicle.energy for c in cases])


def add_energy_columns(traj: pd.DataFrame, cases) -> pd.DataFrame:
    """The trajectories with `power` (kW at the petrol car's wheels), `fuel_rate` (mL/s) and
    `ev_power` (kW at the EV's battery) per row, for every controller and the human replay alike.

    Rows must be grouped by case in time order (as rollouts write them); each case's `vehicle.energy`
    parameters apply to its rows.
    """
    index, params = case_energy_arrays(cases)
    pos = index.get_indexer(traj["case"].to_numpy())
    if (pos < 0).any():
        missing = sorted(set(traj["case"].to_numpy()[pos < 0]))
        raise ValueError(f"trajectories hold cases {missing[:5]} that are not among the cases given")
    v = traj["fv_v"].to_numpy(dtype=float)
    case = traj["case"].to_numpy()
    same = np.r_[False, case[1:] == case[:-1]]
    v_prev = np.where(same, np.r_[v[:1], v[:-1]], v)
    power, fuel, ev = step_energy(0.5 * (v + v_prev), traj["fv_a"].to_numpy(dtype=float),
                                  params.take(pos))
    return traj.assign(power=power, fuel_rate=fuel, ev_power=ev)
