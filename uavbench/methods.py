"""The method contract and ``ub.run_method`` (DESIGN.md, "Methods").

A method is a :class:`MethodSpec`: a name, a ``solve(problem, budget, seed)``
function returning a :class:`Solution`, and named budgets (at least ``quick``
and ``paper``). Every setting a method reads lives in its budget dicts; a
user's dict is merged over ``quick`` and an unknown key is an error, so a typo
can never be silently ignored.

The problem every method receives is the scenario plus its deployment: the
TAKM deployment with deployment seed 0 unless the method asks for another
clustering, so all methods and all seeds of one scenario start from the same
positions. The method seed drives only the method's own randomness.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .deploy import DEPLOY_SEED, Deployment, deploy
from .evaluator import Metrics, evaluate
from .plan import Plan
from .registry import get_method


@dataclass(frozen=True, eq=False)
class Problem:
    """What a method is asked to solve: the scenario and its deployment (start positions)."""

    scenario: Any
    deployment: Deployment
    work_dir: Path | None = None
    """Where a method may cache artefacts between jobs (e.g. trained policies); None = none."""

    @property
    def start(self):
        """(M, 2) start positions, m: ``positions[0]`` of the plan."""
        return self.deployment.start

    @property
    def n_uavs(self) -> int:
        """M."""
        return self.deployment.n_uavs


@dataclass
class Solution:
    """What ``solve`` returns: the plan, JSON-ready stats, and optional per-episode curves.

    Conventional stats keys (the report reads them when present):
    ``wall_offline_s`` (training, compile), ``wall_online_s`` (deciding the
    plan), ``online_per_slot_s``, ``status``, ``iterations``,
    ``objective_evals``, ``op_counts`` (dict).
    """

    plan: Plan
    stats: dict = field(default_factory=dict)
    curves: dict[str, list] | None = None


@dataclass
class Result:
    """``run_method``'s answer: the plan, the evaluator's metrics of it, stats and curves."""

    plan: Plan
    metrics: Metrics
    stats: dict
    curves: dict[str, list] | None = None


@dataclass(frozen=True)
class MethodSpec:
    """A registered method (see :mod:`uavbench.registry`)."""

    name: str
    solve: Callable[[Problem, dict, int], Solution]
    budgets: dict[str, dict]
    description: str = ""
    clustering: str = "takm"
    """Clustering of the deployment the method starts from."""

    def resolve_budget(self, budget: str | dict = "quick", config: dict | None = None) -> dict:
        """The settings of one run: a named budget, or a dict merged over ``quick``."""
        if isinstance(budget, str):
            if budget not in self.budgets:
                raise ValueError(
                    f"{self.name}: unknown budget {budget!r}; choose from {sorted(self.budgets)}"
                )
            settings = dict(self.budgets[budget])
        elif isinstance(budget, dict):
            settings = {**self.budgets["quick"], **budget}
        else:
            raise ValueError(f"{self.name}: budget must be a name or a dict, got {budget!r}")
        settings.update(config or {})
        allowed = set().union(*self.budgets.values())
        unknown = set(settings) - allowed
        if unknown:
            raise ValueError(
                f"{self.name}: unknown setting(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
            )
        return settings


def make_problem(
    scenario, clustering: str = "takm", n_uavs: int | None = None, work_dir: Path | None = None
) -> Problem:
    """The shared problem of a scenario: its deployment with :data:`DEPLOY_SEED`."""
    dep = deploy(scenario, seed=DEPLOY_SEED, clustering=clustering, n_uavs=n_uavs)
    return Problem(scenario, dep, None if work_dir is None else Path(work_dir))


def run_method(
    name: str,
    scenario,
    seed: int = 0,
    budget: str | dict = "quick",
    config: dict | None = None,
    n_uavs: int | None = None,
    work_dir: str | Path | None = None,
) -> Result:
    """Solve ``scenario`` with method ``name`` and score the plan with the shared evaluator."""
    spec = get_method(name)
    settings = spec.resolve_budget(budget, config)
    clustering = settings.get("init", spec.clustering)
    if clustering not in ("takm", "ckm"):
        clustering = "takm"  # learners' preplace/random variants still need a fleet size
    problem = make_problem(scenario, clustering=clustering, n_uavs=n_uavs, work_dir=work_dir)
    t0 = time.perf_counter()
    solution = spec.solve(problem, settings, seed)
    stats = dict(solution.stats)
    stats.setdefault("wall_total_s", time.perf_counter() - t0)
    stats["settings"] = settings
    stats["n_uavs"] = problem.n_uavs
    return Result(solution.plan, evaluate(scenario, solution.plan), stats, solution.curves)
