"""The method contract and ``ub.run_method`` (see docs/architecture.md, "Methods").

A method is a :class:`MethodSpec`: a name, a ``solve(problem, settings, seed)``
function returning a :class:`Solution`, its settings dataclass, and named
budgets (at least ``quick`` and ``paper``). A budget is a name; the settings are
the validated dataclass instance it resolves to (:meth:`MethodSpec.resolve_budget`):
a user's dict is merged over ``quick``, and an unknown key, a wrong type or a
value out of range is an error before any work starts.

The problem every method receives is the scenario plus its deployment: the
deployment with deployment seed 0 and the clustering the settings name
(``settings.clustering``), so all methods and all seeds of one scenario start
from the same positions. The method seed drives only the method's own randomness.

:func:`run_method` times ``solve`` and fills the common timing fields; a
method reports only its own split (``Solution.offline_s``, ``online_s``) and
its measured operation counts, and its spec may evaluate the paper's
complexity formula for the run (``op_formula``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .anytime import check_curve, single_point, timing_protocol
from .deploy import DEPLOY_SEED, Deployment, deploy
from .evaluator import Metrics, evaluate
from .plan import Plan
from .plancache import solve_once
from .problems import Dims, Problem, Solution
from .registry import get_method
from .settings import CLUSTERINGS, SettingsError, as_dict, check_choice, field_names


@dataclass
class Result:
    """``run_method``'s answer: the plan, the evaluator's metrics of it, stats and curves.

    ``stats`` holds the method's own stats plus the common fields: ``wall_total_s``,
    ``wall_offline_s``, ``wall_online_s``, ``online_per_slot_s``, ``op_counts``,
    ``formula_ops`` (the paper's formula for this run, when the method has one),
    ``paper_ops_key``, ``settings`` and ``n_uavs``.
    """

    plan: Plan
    metrics: Metrics
    stats: dict
    curves: dict[str, list] | None = None
    deployment: Deployment | None = None
    dims: Dims | None = None


FAMILIES = ("heuristic", "PSO", "whole-horizon solver", "MARL")
"""The families of the registered methods; a new method may name another."""


@dataclass(frozen=True)
class MethodSpec:
    """A registered method (see :mod:`uavbench.registry`)."""

    name: str
    solve: Callable[[Problem, Any, int], Solution]
    settings_type: type
    """Frozen dataclass of every setting, validated in its ``__post_init__``; it has a
    ``clustering`` attribute (takm | ckm) naming the deployment the method starts from."""
    budgets: dict[str, dict]
    """Named budgets: field values of ``settings_type`` (missing fields take its defaults)."""
    family: str
    """What kind of method it is (:data:`FAMILIES`, or a new name): the report pools a
    family's methods (P(MARL > family)) and names the leader's family."""
    description: str
    """What the method is, in one line: the report's methods table prints it."""
    op_formula: Callable[[dict, Dims], dict] | None = None
    """The paper's complexity formula evaluated for one run: (op_counts, dims) ->
    {"offline": ops, "online": ops}."""
    paper_ops_key: str | None = None
    """Key of the paper's published operation counts (paper reference ``operations``)."""
    bytes_per_link: float = 0.0
    """Memory the method holds per (slot, UAV, user) link at once, bytes (0: it works in
    chunks); :func:`check_memory` refuses a problem that would not fit."""
    memory_bytes: Callable[[Any, Dims], float] | None = None
    """(settings, dims) -> bytes a run holds at once, replacing the ``bytes_per_link``
    estimate for a method whose footprint depends on its settings (the SCA's blocks)."""
    memory_hint: str = ""
    """What :func:`check_memory`'s refusal suggests besides a smaller scenario."""
    controller: Callable[[Problem, Any, int], Any] | None = None
    """The method's feedback form for the closed-loop track, (problem, settings, seed) ->
    :class:`~uavbench.closedloop.Controller` (``controller: replan``); None: the method
    only flies its offline plan (``replay`` or ``track``)."""
    search_space: Callable[[Any], dict] | None = None
    """Its tunable settings: base settings -> {name: distribution} (:mod:`uavbench.tuning`,
    ``python -m uavbench tune``); None: nothing to tune."""
    world_solver: Callable[[Problem, Any, Any, Plan], Solution] | None = None
    """(problem, world, settings, warm plan) -> a whole-horizon solve in a realised world
    (SPEC 10-11), the ``clairvoyant`` reference of :mod:`uavbench.closedloop`; None: the
    method has none."""
    plan_seeded: Callable[[Any], bool] | None = None
    """settings -> whether the offline plan depends on the seed; None: it does. The plan
    cache (:mod:`uavbench.plancache`) keys a seed-free plan without the seed, so the
    seeds of an experiment share one solve."""

    def __post_init__(self) -> None:
        for name in ("family", "description"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"method {self.name!r}: {name} must be a non-empty string")

    def plan_depends_on_seed(self, settings) -> bool:
        """Whether ``solve(problem, settings, seed)`` can give another plan for another
        seed (``plan_seeded``; True when the method does not say)."""
        return True if self.plan_seeded is None else bool(self.plan_seeded(settings))

    def resolve_budget(self, budget: str | dict = "quick", config: dict | None = None):
        """The settings of one run: a named budget, a dict merged over ``quick``, or
        ``{"tuned": settings}`` (complete settings that ``python -m uavbench tune`` found,
        :func:`uavbench.tuned.resolve_tuned_jobs`), with ``config`` on top; a
        ``settings_type`` instance."""
        if isinstance(budget, dict) and set(budget) == {"tuned"}:
            if not isinstance(budget["tuned"], dict):
                raise SettingsError(f"{self.name}: a tuned budget must be a mapping of settings")
            values = dict(budget["tuned"])
        elif isinstance(budget, str):
            if budget not in self.budgets:
                raise SettingsError(
                    f"{self.name}: unknown budget {budget!r}; choose from {sorted(self.budgets)}"
                )
            values = dict(self.budgets[budget])
        elif isinstance(budget, dict):
            values = {**self.budgets["quick"], **budget}
        else:
            raise SettingsError(f"{self.name}: budget must be a name or a dict, got {budget!r}")
        values.update(config or {})
        allowed = field_names(self.settings_type)
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise SettingsError(f"{self.name}: unknown setting(s) {unknown}; allowed: {allowed}")
        try:
            return self.settings_type(**values)
        except SettingsError as exc:
            raise SettingsError(f"{self.name}: {exc}") from None


@dataclass(frozen=True)
class NoSettings:
    """Settings of a method that has none but the deployment it starts from."""

    clustering: str = "takm"
    """Deployment clustering the method starts from: takm | ckm."""

    def __post_init__(self) -> None:
        check_choice(self, "clustering", CLUSTERINGS)


def deployment_ops(dims: Dims) -> int:
    """The deployment terms every paper formula starts with: O(M K I) k-means plus O(M^3)
    Hungarian matching."""
    return dims.n_uavs * dims.n_users * dims.kmeans_iterations + dims.n_uavs**3


BYTES_PER_USER_SLOT = 64.0
"""The evaluator's per-plan outputs (rates, association and their temporaries), bytes per
(slot, user)."""


def available_memory_bytes() -> int | None:
    """Memory the OS can give now (Linux ``SC_AVPHYS_PAGES``), None where unknown."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_estimate_bytes(spec: MethodSpec, dims: Dims, settings=None) -> float:
    """What a run holds at once: T x M x K links at the method's ``bytes_per_link`` plus
    the evaluator's T x K outputs (documented in docs/performance.md), or the method's
    own ``memory_bytes(settings, dims)`` where it has one and ``settings`` are given."""
    if spec.memory_bytes is not None and settings is not None:
        return spec.memory_bytes(settings, dims)
    links = dims.n_slots * dims.n_uavs * dims.n_users
    return links * spec.bytes_per_link + dims.n_slots * dims.n_users * BYTES_PER_USER_SLOT


def decomposable_memory_bytes(bytes_per_user_slot: float) -> Callable[[Any, Dims], float]:
    """``MethodSpec.memory_bytes`` of a solver with a ``block_uavs`` setting: the
    ``bytes_per_link`` estimate for its whole-horizon form (``block_uavs == 0``); for its
    decomposition, ``bytes_per_user_slot`` plus the evaluator's per (slot, user), and
    nothing per (slot, UAV, user)."""

    def estimate(settings, dims: Dims) -> float:
        if not settings.block_uavs:
            return memory_estimate_bytes(get_method(settings.method_name), dims)
        return dims.n_slots * dims.n_users * (bytes_per_user_slot + BYTES_PER_USER_SLOT)

    return estimate


def check_memory(spec: MethodSpec, dims: Dims, available: int | None = None, settings=None) -> None:
    """:class:`SettingsError` when the run's :func:`memory_estimate_bytes` (of ``settings``
    where given) exceeds 80 % of the available memory (or ``available``)."""
    available = available_memory_bytes() if available is None else available
    need = memory_estimate_bytes(spec, dims, settings)
    if available is not None and need > 0.8 * available:
        raise SettingsError(
            f"{spec.name}: T x M x K = {dims.n_slots} x {dims.n_uavs} x {dims.n_users} links "
            f"need about {need / 2**30:.1f} GiB, {available / 2**30:.1f} GiB are available; "
            f"use a smaller scenario{spec.memory_hint} or a method that works in chunks"
        )


LINK_EVALS_LIMIT = 1e11
"""Default ``max_link_evals`` of the methods whose work grows as T x M x K times their
budget (PSO, learners): about 40 min at the evaluator's 4e7 links/s."""


def check_work(name: str, link_evals: float, limit: float, what: str) -> None:
    """:class:`SettingsError` (one line, before any work) when a run would evaluate more
    than ``limit`` links; ``what`` says how the count is made up."""
    if link_evals > limit:
        raise SettingsError(
            f"{name}: {what} = {link_evals:.3g} link evaluations exceed max_link_evals = "
            f"{limit:.3g} (about {link_evals / 4e7 / 3600:.1f} h at 4e7 links/s); lower the "
            "budget or raise max_link_evals"
        )


def check_accel_margin(name: str, params, margin_m: float) -> None:
    """:class:`SettingsError` (one line, before any work) when the acceleration limit's
    change of move per slot, a_max dt^2, is no larger than the margin a solver keeps
    below it: the solver could not keep the limit with its margin (SPEC 10)."""
    limit = params.max_step_change_m
    if limit is not None and limit <= margin_m:
        raise SettingsError(
            f"{name}: the acceleration limit allows {1e3 * limit:.3g} mm of change of move "
            f"per slot (a_max dt^2), no more than its {1e3 * margin_m:.3g} mm margin; raise "
            "a_max_mps2 or slot_s"
        )


def make_problem(
    scenario, clustering: str = "takm", n_uavs: int | None = None, work_dir: Path | None = None
) -> Problem:
    """The shared problem of a scenario: its deployment with :data:`DEPLOY_SEED`."""
    dep = deploy(scenario, seed=DEPLOY_SEED, clustering=clustering, n_uavs=n_uavs)
    return Problem(scenario, dep, None if work_dir is None else Path(work_dir))


def anytime_stats(method_stats: dict, wall_s: float, metrics) -> dict:
    """The run's anytime curve (:mod:`uavbench.anytime`; the method's own, or one point at
    the end of its solve) and the timing protocol it was measured under."""
    curve = method_stats.get("anytime")
    if curve is None:
        cpu_s = method_stats.get("solve_cpu_s", wall_s)
        curve = single_point(wall_s, cpu_s, 0, metrics.ee, metrics.feasible)
    check_curve(curve)
    return {"anytime": curve, "timing_protocol": timing_protocol()}


def run_method(
    name: str,
    scenario,
    seed: int = 0,
    budget: str | dict = "quick",
    config: dict | None = None,
    n_uavs: int | None = None,
    work_dir: str | Path | None = None,
) -> Result:
    """Solve ``scenario`` with method ``name`` and score the plan with the shared evaluator.
    With a ``work_dir`` the solve goes through the store's plan cache
    (:func:`uavbench.plancache.solve_once`): the same solve is made once."""
    spec = get_method(name)
    settings = spec.resolve_budget(budget, config)
    if scenario.disturbances.any:
        raise SettingsError(
            f"scenario {scenario.name!r} has disturbances: score it in closed loop "
            "(uavbench.closedloop.run_closed_loop, or an experiment with closed_loop: true)"
        )
    problem = make_problem(
        scenario, clustering=settings.clustering, n_uavs=n_uavs, work_dir=work_dir
    )
    check_memory(spec, problem.dims, settings=settings)
    solution, wall = solve_once(spec, problem, settings, seed)
    wall -= float(
        solution.stats.get("anytime_scoring_s", 0.0)
    )  # building the curve: not the method
    online = wall - solution.offline_s if solution.online_s is None else solution.online_s
    dims = problem.dims
    metrics = evaluate(scenario, solution.plan)
    stats = {
        **solution.stats,
        **anytime_stats(solution.stats, wall, metrics),
        "wall_total_s": wall,
        "wall_offline_s": solution.offline_s,
        "wall_online_s": online,
        "online_per_slot_s": online / dims.n_slots,
        "op_counts": solution.op_counts,
        "formula_ops": spec.op_formula(solution.op_counts, dims) if spec.op_formula else {},
        "paper_ops_key": spec.paper_ops_key,
        "settings": as_dict(settings),
        "n_uavs": problem.n_uavs,
    }
    return Result(
        solution.plan,
        metrics,
        stats,
        solution.curves,
        problem.deployment,
        dims,
    )
