"""Rotary-wing propulsion power (SPEC section 4; Zeng et al. 2019).

    P(v) = P0 (1 + 3 v^2 / U_tip^2)
         + Pi sqrt( sqrt(1 + v^4 / (4 v0^4)) - v^2 / (2 v0^2) )
         + 0.5 d0 rho s A v^3

The paper's eq. (14) omits the inner square root; SPEC 4 restores it. The
induced term is evaluated as ``Pi / sqrt(sqrt(1 + x^2) + x)`` with
``x = v^2 / (2 v0^2)``, an exact identity that avoids cancellation at speed.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from .params import SystemParams


def propulsion_power_w(speed_mps: np.ndarray | float, params: SystemParams) -> np.ndarray:
    """Propulsion power P(v) in W for speeds in m/s (any shape)."""
    v = np.asarray(speed_mps, dtype=np.float64)
    v2 = v * v
    blade = params.blade_power_w * (1.0 + 3.0 * v2 / params.tip_speed_mps**2)
    x = v2 / (2.0 * params.hover_induced_velocity_mps**2)
    induced = params.induced_power_w / np.sqrt(np.sqrt(1.0 + x * x) + x)
    parasite = (
        0.5
        * params.fuselage_drag_ratio
        * params.air_density_kgpm3
        * params.rotor_solidity
        * params.rotor_disc_area_m2
        * v2
        * v
    )
    return blade + induced + parasite


def min_power_speed_mps(params: SystemParams, max_speed_mps: float | None = None) -> float:
    """Speed that minimises P(v) on [0, max_speed_mps] (default: U_tip), m/s.

    With the paper's constants this is about 5.76 m/s, where P is about 15.69 W.
    """
    upper = params.tip_speed_mps if max_speed_mps is None else float(max_speed_mps)
    res = minimize_scalar(
        lambda v: float(propulsion_power_w(v, params)),
        bounds=(0.0, upper),
        method="bounded",
        options={"xatol": 1e-9},
    )
    return float(res.x)
