"""The hover and loiter plans: the physical heuristics' constructions, in the core.

The methods ``hover`` and ``loiter`` (:mod:`uavbench.baselines.heuristics`), the
solvers' warm starts (``nlp``, ``sca``), the environment's residual base
(:mod:`uavbench.env`) and the power sweep (:mod:`uavbench.references`) all build their
plans here, so the core never imports a method (tests/test_layers.py).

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

Rate repair (a decision of this suite; SPEC 8 leaves the heuristic's details open). A
circle takes a UAV up to 2R (about 55 m) from its deployment point, and on a dense map
(``city-20k``) that can pull a neighbour cluster's users onto it (association is by the
strongest received power), so that one of its users falls below R_min. So the plan is
scored by the evaluator, and when a user-slot misses R_min while hovering at the TAKM
points would serve everyone (as at Algorithm 2's M), every UAV to blame (the serving
UAV of a user-slot below R_min, and that user's deployment UAV) takes its next clear,
separated direction, or hovers when none is left; this repeats until no user-slot
misses R_min or every UAV to blame hovers (or has no separated circle left). The
repaired plan is kept only when it serves everyone: otherwise (or when hover misses
R_min too, e.g. a fleet far below Algorithm 2's M) the plain circles are returned, whose
EE is higher, and ``stats["repair"]`` says why. Where the first circles miss nothing
(every non-city scenario of the suite) the plan is the plain one, after one evaluation.
"""

from __future__ import annotations

import numpy as np

from .energy import min_power_speed_mps
from .evaluator import DIST_TOL_M, evaluate
from .geometry import inside_area, separated
from .plan import Plan
from .problems import Problem
from .sim import static_world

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


def loiter_plan(problem: Problem) -> tuple[Plan, dict]:
    """Circles at the minimum-power speed, rate-repaired (module docstring); returns the
    plan and its stats: ``uavs_hovering``, ``uavs_rerouted`` (flying another circle than
    their first choice), ``repair_rounds``, ``rate_misses`` (the plan's user-slots below
    R_min) and ``repair`` (not needed | repaired | hover misses R_min | failed)."""
    sc = problem.scenario
    p = sc.params
    speed = min(min_power_speed_mps(p), p.v_max_mps)
    options = [  # per UAV: its clear circles in order of preference, then hover
        [c for c in (circle_path(s, d, speed, p) for d in _directions(s, sc)) if _clear(c, sc)]
        + [np.broadcast_to(s, (p.n_slots + 1, 2))]
        for s in problem.start
    ]
    choice, paths = [], []
    for m, opts in enumerate(options):  # M is small and this is not a hot path
        found = _first_separated(opts, 0, paths, p.d_min_m)
        choice.append(len(opts) - 1 if found is None else found)  # hover, as it always did
        paths.append(opts[choice[m]])
    plain = _loiter(paths, p)
    assignment = problem.deployment.assignment
    blamed, misses = _rate_blame(sc, plain, assignment)
    stats = _loiter_stats(choice, choice, options, 0, misses, "not needed")
    if not misses:
        return plain, stats
    if _rate_blame(sc, hover_plan(problem), assignment)[1]:
        return plain, {**stats, "repair": "hover misses R_min"}
    repaired, rounds = list(choice), 0
    stuck: set[int] = set()
    while misses:
        movable = [m for m in blamed if repaired[m] < len(options[m]) - 1 and m not in stuck]
        if not movable:
            return plain, {**stats, "repair_rounds": rounds, "repair": "failed"}
        rounds += 1
        for m in movable:
            others = paths[:m] + paths[m + 1 :]
            found = _first_separated(options[m], repaired[m] + 1, others, p.d_min_m)
            if found is None:  # nothing later is separated from the others: keep this one
                stuck.add(m)
            else:
                repaired[m], paths[m] = found, options[m][found]
        plan = _loiter(paths, p)
        blamed, misses = _rate_blame(sc, plan, assignment)
    return plan, _loiter_stats(repaired, choice, options, rounds, 0, "repaired")


def _loiter(paths: list, p) -> Plan:
    """The plan of one (T+1, 2) path per UAV at P_max."""
    power = np.full((p.n_slots, len(paths)), p.p_max_w)
    return Plan(positions=np.stack(paths, axis=1), tx_power_w=power)


def _loiter_stats(choice, first, options, rounds: int, misses: int, repair: str) -> dict:
    hover = [len(o) - 1 for o in options]
    return {
        "uavs_hovering": sum(c == h for c, h in zip(choice, hover, strict=True)),
        "uavs_rerouted": sum(c not in (f, h) for c, f, h in zip(choice, first, hover, strict=True)),
        "repair_rounds": rounds,
        "rate_misses": misses,
        "repair": repair,
    }


def _first_separated(options: list, start: int, others: list, d_min_m: float) -> int | None:
    """Index of the first path in ``options[start:]`` at least d_min from every path in
    ``others`` in every slot, the last option (hover) included; None when there is none.
    The plain heuristic never checked hover, so the initial choice falls back to it."""
    for i in range(start, len(options)):
        if not others or separated(np.stack([*others, options[i]], axis=1), d_min_m).all():
            return i
    return None


def _rate_blame(scenario, plan: Plan, assignment: np.ndarray) -> tuple[list[int], int]:
    """The UAVs to blame for the plan's user-slots below R_min (each one's serving UAV and
    its deployment UAV), ascending, and the number of such user-slots. Scored in the calm
    world (SPEC 1-9) on purpose: the loiter plan is an offline plan, also when the
    environment builds its residual base on a disturbed scenario."""
    metrics = evaluate(scenario, plan, static_world(scenario, plan.n_uavs))
    t, k = np.nonzero(metrics.rates_bps < scenario.params.r_min_bps)
    blamed = np.union1d(metrics.association[t, k], assignment[k])
    return [int(m) for m in blamed], len(k)
