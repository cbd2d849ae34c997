"""What a method is given and what it returns (docs/architecture.md, "Methods"): the
:class:`Problem` (a scenario and its deployment), its sizes :class:`Dims` (the variables
of the paper's complexity formulas) and the :class:`Solution` a method's ``solve``
returns. Below both :mod:`uavbench.methods` (the contract and
:func:`~uavbench.methods.run_method`) and :mod:`uavbench.plancache` (solves made once),
which both use them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .deploy import Deployment
from .plan import Plan


@dataclass(frozen=True)
class Dims:
    """Sizes of one problem, the variables of the paper's complexity formulas."""

    n_uavs: int
    """M."""
    n_users: int
    """K."""
    n_slots: int
    """T."""
    n_threats: int
    """N."""
    kmeans_iterations: int
    """I, Lloyd iterations of the deployment's clustering."""


@dataclass(frozen=True, eq=False)
class Problem:
    """What a method is asked to solve: the scenario and its deployment (start positions)."""

    scenario: Any
    deployment: Deployment
    work_dir: Path | None = None
    """Where a method may cache artefacts between jobs (trained policies; solved plans in
    ``plans/``, :mod:`uavbench.plancache`); None = none."""
    warm_start: Plan | None = None
    """A plan to start from instead of the method's own warm start (the closed-loop
    track's receding-horizon re-solves pass the rest of the previous solution)."""

    @property
    def start(self):
        """(M, 2) start positions, m: ``positions[0]`` of the plan."""
        return self.deployment.start

    @property
    def n_uavs(self) -> int:
        """M."""
        return self.deployment.n_uavs

    @property
    def dims(self) -> Dims:
        """M, K, T, N and the clustering's iterations."""
        sc = self.scenario
        return Dims(
            self.n_uavs,
            sc.n_users,
            sc.params.n_slots,
            len(sc.threats),
            self.deployment.kmeans_iterations,
        )


@dataclass
class Solution:
    """What ``solve`` returns.

    plan: the episode's plan; offline_s: training or compilation time, s;
    online_s: time to decide the plan, s (None: the rest of ``solve``'s wall
    time, as :func:`~uavbench.methods.run_method` measures it); op_counts: measured operation
    counts (numbers, named by what they count); stats: JSON-ready
    method-specific facts (status, iterations, ...); curves: optional
    per-episode or per-iteration columns of equal length.
    """

    plan: Plan
    stats: dict = field(default_factory=dict)
    curves: dict[str, list] | None = None
    offline_s: float = 0.0
    online_s: float | None = None
    op_counts: dict = field(default_factory=dict)
