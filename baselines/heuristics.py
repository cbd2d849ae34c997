"""Physical heuristics: the floor every optimiser and learner must beat.

* ``hover``: every UAV stays at its TAKM deployment point and transmits P_max.
* ``loiter``: every UAV flies one closed circle per episode at the minimum-power
  speed v* of SPEC 4 (about 5.76 m/s, or V_max if that is lower) and transmits
  P_max. Since P(v*) ~ 15.69 W < P(0) ~ 20.71 W, loitering costs less energy
  than hovering, at a rate loss of a few metres of displacement.

The circle passes through the deployment point (the plan's start) and its
centre lies on the side away from the nearest threat, so a TAKM centroid on a
threat's buffered edge loiters outward. Of 16 candidate directions the first
whose circle stays clear of every buffered threat, the area edge and the other
UAVs' circles (by d_min) is used; a UAV with no such direction hovers, and the
stats say how many did.
"""

from __future__ import annotations

import numpy as np

from uavbench.energy import min_power_speed_mps
from uavbench.evaluator import DIST_TOL_M
from uavbench.geometry import inside_area, separated
from uavbench.methods import MethodSpec, NoSettings, Problem, Solution
from uavbench.plan import Plan

N_DIRECTIONS = 16


WARM_STARTS = ("loiter", "hover")
"""The heuristic plans a solver's ``warm_start`` setting may name."""


def warm_plan(problem: Problem, warm_start: str = "loiter") -> Plan:
    """The plan a solver starts from: the problem's own warm start (the closed-loop
    re-solves pass one), else the heuristic ``warm_start`` names (WARM_STARTS)."""
    if problem.warm_start is not None:
        return problem.warm_start
    return loiter_plan(problem)[0] if warm_start == "loiter" else hover_plan(problem)


def hover_plan(problem: Problem) -> Plan:
    """UAVs hold their start positions at P_max for the whole episode."""
    p = problem.scenario.params
    t, m = p.n_slots, problem.n_uavs
    positions = np.broadcast_to(problem.start, (t + 1, m, 2)).copy()
    return Plan(positions=positions, tx_power_w=np.full((t, m), p.p_max_w))


def circle_path(start: np.ndarray, direction_rad: float, speed_mps: float, p) -> np.ndarray:
    """(T+1, 2) circle through ``start``, travelled at exactly ``speed_mps``.

    The heading turns by ``theta = 2 pi / T`` per slot, so the T-th step returns to
    the start, with radius ``R = v dt / (2 sin(theta / 2))`` (every chord is v dt
    long). A turn changes the move by ``2 v dt sin(theta / 2)``; when the scenario's
    acceleration limit (SPEC 10) allows less, theta shrinks to fit and the path is an
    arc of a larger circle that does not close.
    """
    t = p.n_slots
    step_m = speed_mps * p.slot_s
    theta = 2.0 * np.pi / t
    if p.max_step_change_m is not None and step_m > 0:
        ratio = min(1.0, max(p.max_step_change_m - 1e-6, 0.0) / (2.0 * step_m))
        theta = min(theta, 2.0 * np.arcsin(ratio))
    if theta <= 0.0:  # no turn allowed at all: fly straight
        heading = direction_rad + 0.5 * np.pi
        offsets = step_m * np.arange(t + 1)[:, None] * np.array([np.cos(heading), np.sin(heading)])
        return start + offsets
    radius = step_m / (2.0 * np.sin(0.5 * theta))
    centre = start + radius * np.array([np.cos(direction_rad), np.sin(direction_rad)])
    phase0 = direction_rad + np.pi  # angle of start seen from the centre
    closes = theta == 2.0 * np.pi / t
    turns = 2.0 * np.pi * np.arange(t + 1) / t if closes else theta * np.arange(t + 1)
    angles = phase0 + turns
    path = centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    path[0] = start
    if closes:
        path[-1] = start
    return path


def _clear(path: np.ndarray, scenario) -> bool:
    inside = inside_area(path, scenario.params.area_m).all()
    return bool(inside and scenario.outside_threats(path, tol_m=DIST_TOL_M).all())


def _directions(start: np.ndarray, scenario) -> np.ndarray:
    """Candidate circle directions, the one pointing away from the nearest threat first."""
    base = 0.0
    if len(scenario.threats):
        gap = np.linalg.norm(scenario.threat_centers_m - start, axis=1) - scenario.threat_radii_m
        away = start - scenario.threat_centers_m[int(np.argmin(gap))]
        base = float(np.arctan2(away[1], away[0]))
    offsets = np.array([0.0] + [s * k for k in range(1, N_DIRECTIONS // 2 + 1) for s in (1, -1)])
    return base + offsets[:N_DIRECTIONS] * (2 * np.pi / N_DIRECTIONS)


def loiter_plan(problem: Problem) -> tuple[Plan, int]:
    """Circles at the minimum-power speed; returns the plan and how many UAVs had to hover."""
    sc = problem.scenario
    p = sc.params
    speed = min(min_power_speed_mps(p), p.v_max_mps)
    paths, hovering = [], 0
    for start in problem.start:  # one path per UAV; M is small and this is not a hot path
        chosen = None
        for direction in _directions(start, sc):
            path = circle_path(start, direction, speed, p)
            far = separated(np.stack([*paths, path], axis=1), p.d_min_m).all()
            if far and _clear(path, sc):
                chosen = path
                break
        if chosen is None:
            chosen = np.broadcast_to(start, (p.n_slots + 1, 2)).copy()
            hovering += 1
        paths.append(chosen)
    positions = np.stack(paths, axis=1)
    power = np.full((p.n_slots, problem.n_uavs), p.p_max_w)
    return Plan(positions=positions, tx_power_w=power), hovering


def _solve_hover(problem: Problem, settings: NoSettings, seed: int) -> Solution:
    return Solution(hover_plan(problem), {"status": "ok"})


def _solve_loiter(problem: Problem, settings: NoSettings, seed: int) -> Solution:
    plan, hovering = loiter_plan(problem)
    p = problem.scenario.params
    return Solution(
        plan,
        {
            "status": "ok",
            "uavs_hovering": hovering,
            "speed_mps": min(min_power_speed_mps(p), p.v_max_mps),
        },
    )


HOVER = MethodSpec(
    name="hover",
    solve=_solve_hover,
    settings_type=NoSettings,
    budgets={"quick": {}, "paper": {}},
    description="UAVs hover at the TAKM deployment at P_max",
)
LOITER = MethodSpec(
    name="loiter",
    solve=_solve_loiter,
    settings_type=NoSettings,
    budgets={"quick": {}, "paper": {}},
    description="UAVs circle their TAKM point at the minimum-power speed, P_max",
)
