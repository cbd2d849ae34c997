"""The report's RL-standard statistics (Agarwal et al., NeurIPS 2021), one comparison per
experiment.

An open-loop experiment is a grid of methods x scenarios x seeds, so it is a comparison
on one task set: a task is one of its scenarios, the task's runs are the seeds, and every
method of the experiment has run every task (per-method seed lists aside). Pooling
experiments instead would give a method run by two experiments on the same problem
twice the weight there, and methods that run more experiments more tasks. Per
experiment with at least two methods the report gives

* the IQM of the normalised EE with its stratified-bootstrap interval
  (:func:`iqm_table`);
* the probability of improvement between every pair of learners (the learner
  comparison, :func:`learner_improvement_table`) and between every pair of method
  families, MARL against the solvers and heuristics (:func:`family_improvement_table`);
* a performance profile per method (:func:`profile_curves`).

Normalised EE: a run's EE over its problem's certified reachable bound (its own world's,
where the world depends on the seed), or over the best known feasible EE of the store
where no bound is stored; an infeasible run scores 0 (it
failed the task's constraints, SPEC 10), so no aggregate lifts it above a feasible one.
A problem with neither a bound nor a feasible run has no reference; its runs are left
out and named (:attr:`Scores.dropped`).
"""

from __future__ import annotations

import functools
from collections import defaultdict
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import pandas as pd

from ..registry import MethodError, get_method
from ..store import Record, problem_key
from .rlstats import iqm_ci, performance_profile, probability_of_improvement
from .tables import best_known, ok_records, run_bound


@functools.cache
def spec_of(method: str):
    """The method's :class:`~uavbench.methods.MethodSpec`, or None when this installation
    does not have it (the report is built from records alone)."""
    try:
        return get_method(method)
    except MethodError:
        return None


def family(method: str) -> str:
    """The family the method's spec names (``MethodSpec.family``); a method this
    installation does not have is a family of its own."""
    spec = spec_of(method)
    return method if spec is None else spec.family


@dataclass
class Scores:
    """Normalised EE of the open-loop runs, per experiment."""

    runs: dict[str, dict[str, dict[str, np.ndarray]]] = field(default_factory=dict)
    """experiment -> method label -> task (scenario label) -> (seeds,) normalised EE."""
    how: dict[str, str] = field(default_factory=dict)
    """task -> "bound" or "best known": what its EE was divided by."""
    methods: dict[str, str] = field(default_factory=dict)
    """method label -> registered method (for its family)."""
    dropped: list[str] = field(default_factory=list)
    """Tasks ("experiment/scenario") without a reference, left out."""

    def compared(self) -> dict[str, dict[str, dict[str, np.ndarray]]]:
        """The experiments with at least two methods: the ones compared."""
        return {exp: labels for exp, labels in self.runs.items() if len(labels) >= 2}

    def family_of(self, label: str) -> str:
        return family(self.methods.get(label, label))


def normalised_scores(records: list[Record], references: dict[str, dict]) -> Scores:
    """The :class:`Scores` of the records (module docstring); ``references``: problem key
    -> stored references (bounds)."""
    best = best_known(records)
    runs: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    out = Scores()
    for r in ok_records(records):
        job = r.job
        key = problem_key(job)
        bound = run_bound(references, r)  # its own world's where the world has one
        ref = bound["value"] if bound else best.get(key, (None,))[0]
        task = job["scenario_label"]
        if not ref:
            name = f"{job['experiment']}/{task}"
            if name not in out.dropped:
                out.dropped.append(name)
            continue
        out.how[task] = "bound" if bound else "best known"
        out.methods[job["label"]] = job["method"]
        feasible = bool(r.feasible)
        score = r.ee_bit_per_j / ref if feasible else 0.0
        runs[job["experiment"]][job["label"]][task].append(score)
    out.runs = {
        exp: {
            label: {t: np.asarray(v) for t, v in tasks.items()} for label, tasks in labels.items()
        }
        for exp, labels in runs.items()
    }
    return out


def iqm_table(scores: Scores) -> pd.DataFrame:
    """Per compared experiment and method: IQM of the normalised EE over its runs, the 95 %
    stratified bootstrap interval, and the runs and tasks it rests on."""
    rows = []
    for exp, labels in scores.compared().items():
        for label, tasks in sorted(labels.items()):
            point, low, high = iqm_ci(tasks)
            rows.append(
                {
                    "experiment": exp,
                    "method": label,
                    "family": scores.family_of(label),
                    "IQM of EE / reference [95% CI]": f"{point:.4f} [{low:.4f}, {high:.4f}]",
                    "runs": int(sum(len(x) for x in tasks.values())),
                    "tasks": len(tasks),
                }
            )
    return pd.DataFrame(rows)


def _improvement_rows(exp: str, groups: dict[str, dict[str, np.ndarray]]) -> list[dict]:
    """P(X > Y) for every pair of ``groups`` (name -> task -> runs), X before Y by name."""
    rows = []
    for x, y in combinations(sorted(groups), 2):
        point, low, high = probability_of_improvement(groups[x], groups[y])
        shared = len(set(groups[x]) & set(groups[y]))
        rows.append(
            {
                "experiment": exp,
                "X": x,
                "Y": y,
                "P(X > Y) [95% CI]": "-"
                if np.isnan(point)
                else f"{point:.2f} [{low:.2f}, {high:.2f}]",
                "tasks": shared,
            }
        )
    return rows


def learner_improvement_table(scores: Scores) -> pd.DataFrame:
    """The learner comparison: P(X > Y) between every pair of MARL methods of each
    compared experiment that has two or more."""
    rows = []
    for exp, labels in scores.compared().items():
        marl = {k: v for k, v in labels.items() if scores.family_of(k) == "MARL"}
        if len(marl) >= 2:
            rows += _improvement_rows(exp, marl)
    return pd.DataFrame(rows)


def family_improvement_table(scores: Scores) -> pd.DataFrame:
    """Learners against solvers: P(X > Y) between every pair of method families of each
    compared experiment, a family's runs on a task being those of all its methods."""
    rows = []
    for exp, labels in scores.compared().items():
        pooled: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        for label, tasks in labels.items():
            for task, x in tasks.items():
                pooled[scores.family_of(label)][task].extend(x.tolist())
        if len(pooled) >= 2:
            groups = {f: {t: np.asarray(v) for t, v in ts.items()} for f, ts in pooled.items()}
            rows += _improvement_rows(exp, groups)
    return pd.DataFrame(rows)


def profile_grid(labels: dict[str, dict[str, np.ndarray]], n: int = 201) -> np.ndarray:
    """Thresholds spanning the experiment's positive scores (from just below the lowest
    to 1), fine enough to tell close methods apart."""
    positive = np.concatenate([x for tasks in labels.values() for x in tasks.values()])
    positive = positive[positive > 0]
    low = max(0.0, float(positive.min()) - 0.005) if positive.size else 0.0
    high = max(1.0, float(positive.max())) if positive.size else 1.0
    return np.linspace(low, high, n)


def profile_curves(labels: dict[str, dict[str, np.ndarray]], tau: np.ndarray) -> dict:
    """Per method, ``"label (n runs, t tasks)"`` -> (fraction above, low, high) on ``tau``."""
    out = {}
    for label, tasks in sorted(labels.items()):
        runs = sum(len(x) for x in tasks.values())
        out[f"{label} ({runs} runs, {len(tasks)} tasks)"] = performance_profile(tasks, tau)
    return out
