"""The report's tuning section: each tuned method's default against its tuned budget on
held-out layouts and seeds, with the budget the tuning had (:mod:`uavbench.tuning`).

A method is compared in every experiment that holds jobs of it with ``budget: tuned``
(resolved to ``{"tuned": settings}`` in the record) and jobs of it without: the EE, the
feasible runs and the violations pooled over that experiment's scenarios and seeds (the
held-out ones: :func:`uavbench.tuning.check_held_out` keeps the tuning layouts and seeds
out of them). The tuning columns come from ``<store>/tuned/<method>.json``.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from ..tuning import is_tuned
from .tables import _fmt, mean_ci, ok_records

TEXT = (
    "Equal tuning budgets: every method is tuned by `python -m uavbench tune` (Ray Tune, "
    "Optuna searcher; trial 0 is the default) with the same number of trials and wall-time "
    "budget, on training user layouts and seeds, and scored here on held-out ones. "
    "**tuning score** is the mean over the training runs of the EE in Mbit/J for a feasible "
    "plan and minus its violation percentages otherwise (`uavbench.tuning.run_score`); "
    "**default** and **tuned** are the held-out EE of the default and the tuned budget, "
    "with their feasible runs."
)


def tuning_table(records, tuned: list[dict]) -> pd.DataFrame:
    """One row per (experiment, method) with default and tuned runs (module docstring)."""
    files = {t["method"]: t for t in tuned}
    cells: dict[tuple, dict[str, list]] = defaultdict(lambda: {"default": [], "tuned": []})
    for r in ok_records(records):
        side = "tuned" if is_tuned(r.job["budget"]) else "default"
        cells[(r.job["experiment"], r.job["method"])][side].append(r)
    rows = []
    for (exp, method), sides in sorted(cells.items()):
        if not sides["tuned"] or not sides["default"]:
            continue
        info = files.get(method, {})
        rows.append(_row(exp, method, sides["default"], sides["tuned"], info))
    return pd.DataFrame(rows)


def _row(exp: str, method: str, default: list, tuned: list, info: dict) -> dict:
    d_ee, t_ee = _ee(default), _ee(tuned)
    protocol = info.get("protocol", {})
    trials = info.get("trials", [])
    return {
        "experiment": exp,
        "method": method,
        "default EE (Mbit/J)": _cell(d_ee),
        "tuned EE (Mbit/J)": _cell(t_ee),
        "change (%)": _fmt(100.0 * (np.mean(t_ee) / np.mean(d_ee) - 1.0), 3),
        "default feasible": _feasible(default),
        "tuned feasible": _feasible(tuned),
        "tuning score default": _fmt((info.get("default") or {}).get("score"), 4),
        "tuning score best": _fmt((info.get("best") or {}).get("score"), 4),
        "trials": f"{len(trials)}/{protocol.get('trials', '-')}",
        "tuning wall (s)": _fmt(info.get("wall_s"), 3),
    }


def _ee(records) -> list[float]:
    return [float(r.metrics["ee"]) for r in records]


def _cell(values: list[float]) -> str:
    mean, lo, hi = mean_ci(values)
    ci = "" if np.isnan(lo) else f" [{lo / 1e6:.3f}, {hi / 1e6:.3f}]"
    return f"{mean / 1e6:.3f}{ci} (n={len(values)})"


def _feasible(records) -> str:
    return f"{sum(bool(r.metrics['feasible']) for r in records)}/{len(records)}"


def best_settings_lines(tuned: list[dict]) -> list[str]:
    """One line per tuned method: its protocol and the settings the best trial changed."""
    lines = []
    for info in sorted(tuned, key=lambda t: t["method"]):
        p = info["protocol"]
        best = info["best"]["params"]
        shown = ", ".join(f"{k} = {_show(v)}" for k, v in sorted(best.items()))
        budget = "none" if p.get("time_budget_s") is None else f"{_fmt(p['time_budget_s'], 4)} s"
        lines.append(
            f"`{info['method']}` on {p['scenario']} (base budget {p['base_budget']}, layouts "
            f"{p['layouts']}, seeds {p['seeds']}, {p['trials']} trials, time budget "
            f"{budget}): {shown}"
        )
    return lines


def _show(value) -> str:
    if isinstance(value, float):
        return _fmt(value, 3)
    return str(value)


def markdown(records, tuned: list[dict]) -> str:
    """The section's Markdown (empty without tuned methods)."""
    if not tuned:
        return ""
    table = tuning_table(records, tuned)
    from .tables import to_markdown

    lines = ["## Tuning", "", TEXT, "", to_markdown(table), "Best settings found:", ""]
    lines += [f"- {line}" for line in best_settings_lines(tuned)] + [""]
    return "\n".join(lines)
