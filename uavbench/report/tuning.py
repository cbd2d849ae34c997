"""The report's tuning section: each tuned method's default against its tuned budget on
held-out layouts and seeds, with the budget the tuning had (:mod:`uavbench.tuning`).

A method is compared in every experiment that holds jobs of it with ``budget: tuned``
(resolved to ``{"tuned": settings}`` in the record) and jobs of it without, on the runs
the two sides share: the same scenario and seed (the held-out ones:
:func:`uavbench.tuning.check_held_out` keeps the tuning layouts and seeds out of them).
Only current records count: a tuned run with the settings of the store's tuned file (an
older tuning's runs stay in ``runs/`` under their own hash), a default run whose settings
this code still resolves its budget to. **change** is the mean over the shared runs of
tuned EE / default EE - 1, with its 95 % bootstrap interval. The tuning columns come from
``<store>/tuned/<method>.json``.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from ..freshness import stale_record
from ..registry import get_method
from ..settings import as_dict, changed_fields
from ..tuned import is_tuned
from .tables import fmt, mean_ci, ok_records, to_markdown

TEXT = (
    "Equal tuning budgets: every method is tuned by `python -m uavbench tune` (Ray Tune, "
    "Optuna searcher; trial 0 is the default) with the same number of trials and wall-time "
    "budget, on training user layouts and seeds, and scored here on held-out ones. "
    "**tuning score** is the mean over the training runs of the EE in Mbit/J for a feasible "
    "plan and minus its violation percentages otherwise (`uavbench.tuning.run_score`); "
    "**default** and **tuned** are the held-out EE of the default and the tuned budget on "
    "the same scenarios and seeds (only runs of today's settings and of the store's tuned "
    "file), with their feasible runs; **change** is the mean over those runs of tuned / "
    "default EE - 1, with a 95 % bootstrap interval; **trials** counts the trials that "
    "finished within the time budget against those asked for, and the trials that crashed "
    "(an error other than refused settings; left out of the best trial), if any; **tuning "
    "wall** is the wall time of the tuning, or of its last sitting when it was resumed."
)


def tuning_table(records, tuned: list[dict]) -> pd.DataFrame:
    """One row per (experiment, method) with default and tuned runs (module docstring)."""
    files = {t["method"]: t for t in tuned}
    cells: dict[tuple, dict[str, dict]] = defaultdict(lambda: {"default": {}, "tuned": {}})
    for r in ok_records(records):
        side = "tuned" if is_tuned(r.job["budget"]) else "default"
        if not is_current(r, side, files.get(r.method)):
            continue
        run = (r.scenario_label, r.seed)
        cells[(r.experiment, r.method)][side][run] = r
    rows = []
    for (exp, method), sides in sorted(cells.items()):
        shared = sorted(set(sides["default"]) & set(sides["tuned"]))
        if not shared:
            continue
        default = [sides["default"][k] for k in shared]
        tuned_runs = [sides["tuned"][k] for k in shared]
        rows.append(_row(exp, method, default, tuned_runs, files.get(method, {})))
    return pd.DataFrame(rows)


def is_current(record, side: str, info: dict | None) -> bool:
    """Whether a record belongs to the comparison today (module docstring)."""
    if side == "default":
        return stale_record(record) is None
    if not info:
        return False
    defaults = as_dict(get_method(record.method).settings_type())
    ran = (record.stats or {}).get("settings", {})
    return not changed_fields(ran, info["settings"], defaults)


def _row(exp: str, method: str, default: list, tuned: list, info: dict) -> dict:
    d_ee, t_ee = _ee(default), _ee(tuned)
    protocol = info.get("protocol", {})
    trials, crashed = info.get("trials", []), info.get("crashed", [])
    change = mean_ci([100.0 * (t / d - 1.0) for t, d in zip(t_ee, d_ee, strict=True)])
    ci = "" if np.isnan(change[1]) else f" [{fmt(change[1], 3)}, {fmt(change[2], 3)}]"
    return {
        "experiment": exp,
        "method": method,
        "default EE (Mbit/J)": _cell(d_ee),
        "tuned EE (Mbit/J)": _cell(t_ee),
        "change (%) [95% CI]": f"{fmt(change[0], 3)}{ci}",
        "default feasible": _feasible(default),
        "tuned feasible": _feasible(tuned),
        "tuning score default": fmt((info.get("default") or {}).get("score"), 4),
        "tuning score best": fmt((info.get("best") or {}).get("score"), 4),
        "trials": f"{len(trials)}/{protocol.get('trials', '-')}"
        + (f" ({len(crashed)} crashed)" if crashed else ""),
        "tuning wall (s)": fmt(info.get("wall_s"), 3)
        + (" (resumed)" if info.get("resumed") else ""),
    }


def _ee(records) -> list[float]:
    return [r.ee_bit_per_j for r in records]


def _cell(values: list[float]) -> str:
    mean, lo, hi = mean_ci(values)
    ci = "" if np.isnan(lo) else f" [{lo / 1e6:.3f}, {hi / 1e6:.3f}]"
    return f"{mean / 1e6:.3f}{ci} (n={len(values)})"


def _feasible(records) -> str:
    return f"{sum(r.feasible for r in records)}/{len(records)}"


def best_settings_lines(tuned: list[dict]) -> list[str]:
    """One line per tuned method: its protocol and the settings the best trial changed."""
    lines = []
    for info in sorted(tuned, key=lambda t: t["method"]):
        p = info["protocol"]
        best = info["best"]["params"]
        shown = ", ".join(f"{k} = {_show(v)}" for k, v in sorted(best.items()))
        budget = "none" if p.get("time_budget_s") is None else f"{fmt(p['time_budget_s'], 4)} s"
        lines.append(
            f"`{info['method']}` on {p['scenario']} (base budget {p['base_budget']}, layouts "
            f"{p['layouts']}, seeds {p['seeds']}, {p['trials']} trials, time budget "
            f"{budget}): {shown}"
        )
    return lines


def _show(value) -> str:
    if isinstance(value, float):
        return fmt(value, 3)
    return str(value)


def markdown(records, tuned: list[dict]) -> str:
    """The section's Markdown (empty without tuned methods)."""
    if not tuned:
        return ""
    table = tuning_table(records, tuned)
    lines = ["## Tuning", "", TEXT, "", to_markdown(table), "Best settings found:", ""]
    lines += [f"- {line}" for line in best_settings_lines(tuned)] + [""]
    return "\n".join(lines)
