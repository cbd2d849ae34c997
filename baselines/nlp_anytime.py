"""The whole-horizon NLP's anytime curve (docs/usage.md, "Anytime curves"): a point for its
warm start, one per IPOPT iteration of every round (CasADi's ``iteration_callback``) and one
for each round's scored plan.

``baselines/nlp.py`` builds every NLP with an :class:`IpoptIterates` hook and runs with an
:class:`NlpCurve`. During a solve the hook only notes each iterate and the clock; the plan
the NLP would make of an iterate (``nlp.repair``) is built and scored when the run ends
(:meth:`NlpCurve.stats`), so none of it is on the curve's clock and the solve is that of a
run without the hook, bit for bit (tests/test_anytime_solvers.py). Its own module: casadi and
numpy only (``nlp_blocks`` would bring cvxpy into every NLP run), and ``nlp.py`` is full.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from uavbench.anytime import FIELDS, best_so_far
from uavbench.evaluator import evaluate
from uavbench.methods import Problem
from uavbench.plan import PlanError


class IpoptIterates(ca.Callback):
    """IPOPT's per-iteration hook of the whole-horizon NLP (``baselines/nlp.py``; CasADi's
    ``iteration_callback``, called after every IPOPT iteration with its iterate): hands
    the iterate's stacked variables (a numpy copy) to ``on_iterate`` when set. It never
    stops the solve nor changes an iterate (tests/test_anytime_solvers.py)."""

    def __init__(self, nx: int, ng: int, n_par: int):
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": n_par, "lam_p": n_par}
        self.on_iterate: Callable | None = None
        self.construct("nlp_iterates", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int):
        return ca.Sparsity.dense(self.sizes.get(ca.nlpsol_out(i), 1), 1)  # f: a scalar

    def eval(self, arg):
        if self.on_iterate is not None:
            self.on_iterate(np.array(arg[0], dtype=np.float64).ravel())
        return [0]


class NlpCurve:
    """The whole-horizon NLP's anytime curve (docs/usage.md, "Anytime curves"): a point for
    every plan it scores itself (:meth:`scored`: its warm start, each round's plan) and for
    every IPOPT iterate (:meth:`watch`; none in a closed-loop re-solve, ``iterates`` False,
    whose curve is a point per solve). The run only notes each iterate and the clock; the
    iterates' plans are built (as the NLP builds its plan, ``nlp.repair``) and scored by
    :meth:`stats`, after it, so none of that is on the curve's clock."""

    def __init__(self, iterates: bool = True):
        self.iterates, self.evals = iterates, 0
        self.marks: list[list] = []
        """[wall_s, cpu_s, evals, (ee, feasible) or (problem, scaled variables)] each."""
        self._start = (time.perf_counter(), time.process_time())

    def _mark(self, what: tuple) -> None:
        wall, cpu = time.perf_counter() - self._start[0], time.process_time() - self._start[1]
        self.marks.append([wall, cpu, self.evals, what])

    def scored(self, metrics) -> None:
        """A plan the NLP scored (``metrics``; one evaluator call): a point."""
        self.evals += 1
        self._mark((float(metrics.ee), bool(metrics.feasible)))

    def watch(self, nlp, problem: Problem) -> None:
        """Note the iterates of the coming solve of ``nlp`` (``nlp.BuiltNlp``)."""
        if self.iterates:
            n = 3 * problem.scenario.params.n_slots * problem.n_uavs  # x, y, pn; no slacks
            nlp.iterates.on_iterate = lambda x: self._mark((problem, x[:n].copy()))

    def stats(self) -> dict:
        """The curve, its iterates scored now (``anytime``), and the wall s that scoring
        took (``anytime_scoring_s``, part of the solve's wall time, none of the curve's)."""
        t0, points, best = time.perf_counter(), [], None
        for wall, cpu, evals, what in self.marks:
            ee, ok = score_iterate(*what) if isinstance(what[0], Problem) else what
            best = best_so_far(best, ee, ok)
            points.append([wall, cpu, evals, best])
        curve = {"fields": list(FIELDS), "points": points}
        return {"anytime": curve, "anytime_scoring_s": time.perf_counter() - t0}


def score_iterate(problem: Problem, x: np.ndarray) -> tuple[float, bool]:
    """(EE bit/J, feasible) of the plan the NLP makes of IPOPT's stacked variables ``x``
    (x, y, pn, each (T, M) column-major): ``nlp.repair``'s; a non-finite one is infeasible."""
    from uavbench.baselines.nlp import repair  # lazy: nlp imports this module

    t, m = problem.scenario.params.n_slots, problem.n_uavs
    values = tuple(x[i * t * m : (i + 1) * t * m].reshape((t, m), order="F") for i in range(3))
    try:
        metrics = evaluate(problem.scenario, repair(problem, values)[0])
    except PlanError:
        return math.nan, False
    return float(metrics.ee), bool(metrics.feasible)
