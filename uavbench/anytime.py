"""Anytime curves (docs/usage.md, "Anytime curves"): what a method had reached by each
moment of its run, on one time axis for every method.

A curve is a list of points ``(wall_s, cpu_s, evals, best_ee_bit_per_j)``: the wall and
CPU seconds since the method started, the shared evaluator's calls so far, and the best
EE of a *feasible* plan it had by then (None before it had one). A method offers its
current plan (or the metrics it already scored) at its natural steps: a PSO iteration,
an IPOPT iteration, an SCA iteration, an MPC solve, a learner's greedy evaluation every
k episodes; a heuristic has one point. The recorder scores an offered plan with the
evaluator and keeps that scoring *off* the clock (its time is subtracted from every later
point), so a curve measures the method, not the recording. Times are those of one job on
one thread (the timing protocol, :func:`timing_protocol`), written with the machine.

The report reads curves through :func:`best_at` (the step function), :func:`time_to`
(the first time a target is reached) and :func:`performance_ratios` (Dolan and More).
"""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import dataclass, field

import numpy as np

FIELDS = ("wall_s", "cpu_s", "evals", "best_ee_bit_per_j")
"""The columns of a curve's points."""


def best_so_far(best: float | None, ee_bit_per_j: float, feasible: bool) -> float | None:
    """A curve's best feasible EE after a plan of ``ee_bit_per_j``: raised to it when the plan
    is feasible, finite and higher, else ``best`` (None: no feasible plan yet)."""
    if not feasible or not math.isfinite(ee_bit_per_j):
        return best
    return float(ee_bit_per_j) if best is None else max(best, float(ee_bit_per_j))


@dataclass
class AnytimeRecorder:
    """Points of one run's anytime curve (module doc). ``offer_plan`` scores a plan in
    ``scenario`` (and ``world``, SPEC 10-11) off the clock; ``offer`` takes metrics the
    method scored itself (its own evaluator calls, already counted)."""

    scenario: object
    world: object = None
    points: list[list] = field(default_factory=list)
    _wall0: float = 0.0
    _cpu0: float = 0.0
    _paused_wall: float = 0.0
    _paused_cpu: float = 0.0
    _best: float | None = None

    def __post_init__(self) -> None:
        self._wall0, self._cpu0 = time.perf_counter(), time.process_time()

    def clock(self) -> tuple[float, float]:
        """(wall s, CPU s) of the method so far, the recorder's own scoring left out."""
        wall = time.perf_counter() - self._wall0 - self._paused_wall
        cpu = time.process_time() - self._cpu0 - self._paused_cpu
        return wall, cpu

    def offer(self, ee_bit_per_j: float, feasible: bool, evals: int) -> None:
        """A point now: the best feasible EE so far rises to ``ee_bit_per_j`` when
        ``feasible`` and higher."""
        wall, cpu = self.clock()
        self._best = best_so_far(self._best, ee_bit_per_j, feasible)
        self.points.append([wall, cpu, int(evals), self._best])

    def offer_plan(self, plan, evals: int) -> None:
        """A point now for ``plan``, scored by the evaluator off the clock."""
        from .evaluator import evaluate  # lazy: the recorder is imported by light modules

        wall0, cpu0 = time.perf_counter(), time.process_time()
        metrics = evaluate(self.scenario, plan, self.world)
        ee, ok = float(metrics.ee), bool(metrics.feasible)
        self._paused_wall += time.perf_counter() - wall0
        self._paused_cpu += time.process_time() - cpu0
        self.offer(ee, ok, evals)

    def to_dict(self) -> dict:
        """The JSON form a record keeps: ``{"fields": FIELDS, "points": [...]}``."""
        return {"fields": list(FIELDS), "points": [list(p) for p in self.points]}


def single_point(wall_s: float, cpu_s: float, evals: int, ee: float, feasible: bool) -> dict:
    """The curve of a run that offered no point (a heuristic): one point at its end."""
    best = best_so_far(None, ee, feasible)
    return {"fields": list(FIELDS), "points": [[float(wall_s), float(cpu_s), int(evals), best]]}


def check_curve(curve: dict) -> None:
    """A ValueError naming the first problem: fields, 4-number points, times and evals
    non-decreasing, best EE non-decreasing once set (the record's curve is trusted)."""
    if not isinstance(curve, dict) or curve.get("fields") != list(FIELDS):
        raise ValueError(f"an anytime curve needs fields {list(FIELDS)}")
    points = curve.get("points")
    if not isinstance(points, list) or not points:
        raise ValueError("an anytime curve needs at least one point")
    previous = None
    for i, p in enumerate(points):
        if not isinstance(p, list) or len(p) != 4:
            raise ValueError(f"anytime point {i} is not [wall_s, cpu_s, evals, best_ee]")
        if previous is not None:
            if p[0] < previous[0] or p[2] < previous[2]:
                raise ValueError(f"anytime point {i} goes back in time or in evaluator calls")
            if previous[3] is not None and (p[3] is None or p[3] < previous[3]):
                raise ValueError(f"anytime point {i}: the best feasible EE fell")
        previous = p


def best_at(curve: dict, wall_s: float) -> float | None:
    """The best feasible EE the run had at ``wall_s`` (None: none yet)."""
    best = None
    for wall, _, _, ee in curve["points"]:
        if wall > wall_s:
            break
        best = ee
    return best


def time_to(curve: dict, target_ee: float) -> float:
    """The first wall time at which the run had a feasible EE >= ``target_ee`` (inf:
    never)."""
    for wall, _, _, ee in curve["points"]:
        if ee is not None and ee >= target_ee:
            return float(wall)
    return math.inf


def performance_ratios(times: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Dolan and More's ratios: method -> (P,) time on each problem over the best
    method's time there (inf where the method never reached the target; a problem no
    method solved gives inf for all). ``times``: method -> (P,) times, one order."""
    stacked = np.vstack([np.asarray(t, dtype=float) for t in times.values()])
    best = stacked.min(axis=0)
    ratios = np.full_like(stacked, np.inf)
    solved = np.isfinite(best)
    ratios[:, solved] = stacked[:, solved] / np.maximum(best[solved], 1e-12)
    return dict(zip(times, ratios, strict=True))


def timing_protocol() -> dict:
    """What a timed run states (the timing protocol): one job per worker on one thread
    (the BLAS and OpenMP thread counts as set), and the machine."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    return {
        "threads": {name: os.environ.get(name) for name in names},
        "machine": {
            "processor": _cpu_model(),
            "cores": os.cpu_count(),
            "system": platform.system(),
        },
    }


def _cpu_model() -> str:
    """The CPU's model name (Linux: ``/proc/cpuinfo``), else the architecture."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
