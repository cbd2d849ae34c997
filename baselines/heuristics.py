"""Physical heuristics: the floor every optimiser and learner must beat.

* ``hover``: every UAV stays at its TAKM deployment point and transmits P_max.
* ``loiter``: every UAV flies one closed circle per episode at the minimum-power
  speed v* of SPEC 4 (about 5.76 m/s, or V_max if that is lower) and transmits
  P_max, rate-repaired.

This module holds only the method specs; the plans themselves (circle choice, rate
repair, warm starts) are built in the core, :mod:`uavbench.trajectories`, whose
docstring describes them, so that the environment and the references can use them
without importing a method. The constructions are re-exported here.
"""

from __future__ import annotations

from uavbench.energy import min_power_speed_mps
from uavbench.methods import MethodSpec, NoSettings, Problem, Solution
from uavbench.trajectories import (
    N_DIRECTIONS,
    WARM_STARTS,
    circle_path,
    hover_plan,
    loiter_plan,
    warm_plan,
)

__all__ = [
    "HOVER",
    "LOITER",
    "N_DIRECTIONS",
    "WARM_STARTS",
    "circle_path",
    "hover_plan",
    "loiter_plan",
    "warm_plan",
]


def _solve_hover(problem: Problem, settings: NoSettings, seed: int) -> Solution:
    return Solution(hover_plan(problem), {"status": "ok"})


def _solve_loiter(problem: Problem, settings: NoSettings, seed: int) -> Solution:
    plan, stats = loiter_plan(problem)
    p = problem.scenario.params
    return Solution(
        plan,
        {
            "status": "ok",
            **stats,
            "speed_mps": min(min_power_speed_mps(p), p.v_max_mps),
        },
    )


HOVER = MethodSpec(
    name="hover",
    solve=_solve_hover,
    settings_type=NoSettings,
    budgets={"quick": {}, "paper": {}},
    family="heuristic",
    description="every UAV holds its TAKM deployment point at P_max; no optimisation, the floor",
)
LOITER = MethodSpec(
    name="loiter",
    solve=_solve_loiter,
    settings_type=NoSettings,
    budgets={"quick": {}, "paper": {}},
    family="heuristic",
    description=(
        "every UAV flies one closed circle per episode through its TAKM point at the "
        "minimum-power speed v*, at P_max; a closed-form heuristic, no optimisation"
    ),
)
