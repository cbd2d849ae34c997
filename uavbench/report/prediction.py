"""Does a qualification set predict the full profile (docs/results.md, "The standard
profile")? Kendall's tau between a store's per-method ranking and the seed-0 table of the
paper's budgets (``uavbench/data/seed0_paper.json``, docs/results.md), per scenario of
the ``main`` experiment.

A method's score ranks feasible runs first: its mean EE over the store's paper-budget
runs of ``main`` with an infeasible run scoring 0 (as the report's IQM does), against the
seed-0 EE, 0 where that run was infeasible. Only methods in both are ranked; tau-b (ties
allowed) and its two-sided p-value come from :func:`scipy.stats.kendalltau`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from importlib import resources

import numpy as np
import pandas as pd

from ..store import Record
from .tables import ok_records, to_markdown

EXPERIMENT = "main"
MIN_METHODS = 3
"""Fewer methods in common than this give no tau."""


def seed0_table() -> dict:
    """The seed-0 paper-budget table (module doc), as shipped."""
    text = resources.files("uavbench").joinpath("data/seed0_paper.json").read_text("utf-8")
    return json.loads(text)


def _scores(records: list[Record]) -> dict[str, dict[str, float]]:
    """scenario -> label -> mean EE of the paper-budget ``main`` runs, an infeasible 0."""
    runs: dict = defaultdict(lambda: defaultdict(list))
    for r in ok_records(records):
        if r.experiment == EXPERIMENT and r.job.get("budget") == "paper" and not r.controller:
            runs[r.scenario_label][r.label].append(r.ee_bit_per_j if r.feasible else 0.0)
    return {s: {m: float(np.mean(v)) for m, v in ms.items()} for s, ms in runs.items()}


def tau_table(records: list[Record]) -> pd.DataFrame:
    """Per scenario of both: methods in common, Kendall's tau-b, its p-value and the two
    rankings (best first)."""
    from scipy.stats import kendalltau  # lazy: scipy.stats loads in ~0.3 s

    ref = seed0_table()
    rows = []
    for scenario, mine in sorted(_scores(records).items()):
        theirs = ref["ee_bit_per_j"].get(scenario)
        if theirs is None:
            continue
        feasible = ref["feasible"][scenario]
        common = sorted(set(mine) & set(theirs))
        if len(common) < MIN_METHODS:
            continue
        a = [mine[m] for m in common]
        b = [theirs[m] if feasible[m] else 0.0 for m in common]
        tau, p = kendalltau(a, b)
        rows.append(
            {
                "scenario": scenario,
                "methods": len(common),
                "Kendall tau": f"{tau:.2f}",
                "p": f"{p:.3f}",
                "this store (best first)": ", ".join(sorted(common, key=lambda m: -mine[m])),
                "seed-0 paper table": ", ".join(
                    sorted(common, key=lambda m: -(theirs[m] if feasible[m] else 0.0))
                ),
            }
        )
    return pd.DataFrame(rows)


PREDICTION_TEXT = (
    "Does this store's ranking predict the full `paper` profile's? Kendall's tau between "
    "each method's mean EE on `main` (an infeasible run 0) and the seed-0 paper-budget table "
    "of docs/results.md (`uavbench/data/seed0_paper.json`, commit `{commit}`), over the "
    "methods in both."
)


def prediction_lines(records: list[Record]) -> list[str]:
    """The section's Markdown (none without paper-budget ``main`` runs to compare)."""
    table = tau_table(records)
    if not len(table):
        return []
    text = PREDICTION_TEXT.format(commit=seed0_table()["commit"])
    return ["## Prediction check", "", text, "", to_markdown(table), ""]
