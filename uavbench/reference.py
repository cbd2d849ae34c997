"""A straightforward per-user, per-UAV reference implementation of SPEC 2-7.

Written for clarity, not speed, with the ``math`` module and plain loops and
the formulas exactly as printed in SPEC.md (including the induced-power term
in its original nested-root form). The tests check the vectorised evaluator
against it, and ``benchmarks/bench_evaluator.py`` times both. Never use it to
score results: :mod:`uavbench.evaluator` is the one scorer.
"""

from __future__ import annotations

import math

from .params import SPEED_OF_LIGHT_MPS, SystemParams


def gain(h_m: float, p: SystemParams) -> float:
    """SPEC 2 channel gain for one link at horizontal distance h_m."""
    d = math.sqrt(h_m * h_m + p.altitude_m**2)
    theta = math.degrees(math.atan2(p.altitude_m, h_m))
    p_los = 1.0 / (1.0 + p.los_a * math.exp(-p.los_b * (theta - p.los_a)))
    loss = p_los * 10 ** (p.loss_los_db / 10) + (1 - p_los) * 10 ** (p.loss_nlos_db / 10)
    return (SPEED_OF_LIGHT_MPS / (4 * math.pi * p.carrier_hz * d)) ** 2 / loss


def propulsion(v: float, p: SystemParams) -> float:
    """SPEC 4 propulsion power, printed form."""
    v0 = p.hover_induced_velocity_mps
    return (
        p.blade_power_w * (1 + 3 * v * v / p.tip_speed_mps**2)
        + p.induced_power_w * math.sqrt(math.sqrt(1 + v**4 / (4 * v0**4)) - v * v / (2 * v0 * v0))
        + 0.5
        * p.fuselage_drag_ratio
        * p.air_density_kgpm3
        * p.rotor_solidity
        * p.rotor_disc_area_m2
        * v**3
    )


def slot(users, threats, p: SystemParams, pos, prev, power, active=None, wind=(0.0, 0.0)) -> dict:
    """One slot: users [(x, y)], threats [((x, y), r)], pos/prev [(x, y)] per UAV, power [W];
    SPEC 10: ``active`` [bool] per user (None: all on) and the slot's ``wind`` (x, y) m/s.

    Returns every field of the evaluator's ``SlotMetrics`` under the same name, for
    one slot (lists per UAV or per user, scalars otherwise).
    """
    m_count = len(pos)
    on = [True] * len(users) if active is None else [bool(a) for a in active]
    assoc, gains = [], []
    for k, q in enumerate(users):
        best, best_rx, best_g = 0, -1.0, 0.0
        if not on[k]:
            assoc.append(0)
            gains.append(0.0)
            continue
        for m in range(m_count):
            g = gain(math.dist(pos[m], q), p)
            if g * power[m] > best_rx:
                best, best_rx, best_g = m, g * power[m], g
        assoc.append(best)
        gains.append(best_g)
    counts = [sum(1 for k in range(len(users)) if on[k] and assoc[k] == m) for m in range(m_count)]
    rates = []
    for k in range(len(users)):
        if not on[k]:
            rates.append(0.0)
            continue
        n = counts[assoc[k]]
        snr = gains[k] * (power[assoc[k]] / n) / p.noise_w
        rates.append(p.bandwidth_hz / n * math.log2(1 + snr))
    air = [
        (
            (pos[m][0] - prev[m][0]) / p.slot_s - wind[0],
            (pos[m][1] - prev[m][1]) / p.slot_s - wind[1],
        )
        for m in range(m_count)
    ]
    speeds = [math.hypot(*u) for u in air]
    prop = [propulsion(v, p) for v in speeds]
    comm = [power[m] if counts[m] > 0 else 0.0 for m in range(m_count)]
    total = sum(prop) + sum(comm)
    ee = sum(rates) / total
    covered = sum(r >= p.r_min_bps for r, a in zip(rates, on, strict=True) if a)
    coverage = covered / sum(on) if any(on) else 1.0
    tol = 1e-6
    collision = any(
        math.dist(pos[i], pos[j]) < p.d_min_m - tol
        for i in range(m_count)
        for j in range(i + 1, m_count)
    )
    threat = any(math.dist(u, c) < r + p.d_safe_m - tol for u in pos for c, r in threats)
    x0, x1, y0, y1 = p.area_m
    bounds = any(not (x0 - tol <= x <= x1 + tol and y0 - tol <= y <= y1 + tol) for x, y in pos)
    safety = collision or threat or bounds
    speed_viol = sum(speeds[m] * p.slot_s > p.v_max_mps * p.slot_s + tol for m in range(m_count))
    power_viol = sum(w > 10 ** ((p.p_max_dbm - 30) / 10) + 1e-9 for w in power)
    reward = p.zeta_e / p.e_max_bit_per_j * ee - p.zeta_c * (1 - coverage) - p.zeta_saf * safety
    return {
        "rates_bps": rates,
        "association": assoc,
        "users_per_uav": counts,
        "speeds_mps": speeds,
        "propulsion_w": prop,
        "comm_power_w": comm,
        "sum_rate_bps": sum(rates),
        "total_power_w": total,
        "ee": ee,
        "coverage": coverage,
        "collision": collision,
        "threat": threat,
        "bounds": bounds,
        "safety": safety,
        "n_covered": covered,
        "speed_violations": speed_viol,
        "power_violations": power_viol,
        "reward": reward,
        "n_active": sum(on),
        "worst_rate_bps": min((r for r, a in zip(rates, on, strict=True) if a), default=math.inf),
    }
