"""The pool of generated instances, tiered (docs/hard.md): per instance its knobs, the
certified bound, the best known feasible EE and who found it, and its tier; per tier and
family the counts; per dynamic family how far the replayed offline plan falls behind the
best closed-loop controller.

The tier rule, from the issue's starting point (docs/hard.md says why it holds):

* *open*: no run of the instance is feasible; or no certified bound is known and
  nothing below makes it hard;
* *hard*: the loiter plan (open loop, or replayed in the disturbed world) is
  infeasible or below :data:`HARD_LOITER` of the best known feasible EE, or the best
  certified run is below :data:`HARD_BOUND` of the certified bound;
* *easy*: everything else.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..pool import LOOP_EXPERIMENTS, STATIC_EXPERIMENT
from ..store import Record, problem_key
from .tables import best_certified, bound_of, certified_share, ok_records, world_bounds

HARD_LOITER = 0.95
"""Loiter below this share of the best known feasible EE makes an instance hard."""
HARD_BOUND = 0.97
"""The best certified run below this share of the bound makes an instance hard."""
FEEDBACK_GAP = 0.01
"""A dynamic family where the replayed plan stays within this of the best controller
(and is as often feasible) needs no feedback."""
LOITER_LABELS = ("loiter", "loiter-replay")


def in_pool(record: Record) -> bool:
    """Whether the record is of one of the pool's experiments (open or closed loop)."""
    return record.experiment == STATIC_EXPERIMENT or record.experiment in LOOP_EXPERIMENTS


def pool_records(records: list[Record]) -> list[Record]:
    """The records of the pool's experiments."""
    return [r for r in records if in_pool(r)]


def tier_and_reason(
    loiter: Record | None, best_ee: float | None, best_cert: float | None, bound
) -> tuple[str, str]:
    """The tier of one instance (module doc) and which clause of the rule set it."""
    if best_ee is None:
        return "open", "no feasible run"
    if loiter is None or not loiter.feasible:
        return "hard", "loiter infeasible"
    if loiter.ee_bit_per_j < HARD_LOITER * best_ee:
        return "hard", "loiter below the best"
    if bound is None:
        return "open", "no bound"
    if best_cert is None or best_cert < HARD_BOUND * bound:
        return "hard", "best below the bound"
    return "easy", ""


def tier(loiter: Record | None, best_ee: float | None, best_cert: float | None, bound) -> str:
    """The tier of one instance (module doc)."""
    return tier_and_reason(loiter, best_ee, best_cert, bound)[0]


def spread(group: list[Record]) -> float | None:
    """(best - worst) / best EE over an instance's methods, an infeasible run counting 0
    (as the report's IQM does); None when no run is feasible."""
    ees = [r.ee_bit_per_j if r.feasible else 0.0 for r in group]
    return None if max(ees) <= 0 else (max(ees) - min(ees)) / max(ees)


def instance_rows(records: list[Record], references: dict[str, dict]) -> list[dict]:
    """One row per pool instance (module doc), in instance order."""
    recs = ok_records(pool_records(records))
    by_instance: dict[str, list[Record]] = defaultdict(list)
    for r in recs:
        by_instance[r.scenario_label].append(r)
    certified = best_certified(recs, references)
    rows = []
    for name in sorted(by_instance):
        group = by_instance[name]
        key = problem_key(group[0].job)
        bound = bound_of(references.get(key))
        feasible = [r for r in group if r.feasible]
        best = max(feasible, key=lambda r: r.ee_bit_per_j) if feasible else None
        loiter = next((r for r in group if r.label in LOITER_LABELS), None)
        cert = certified.get(key, (None, "-"))[0]
        value = None if bound is None else bound["value"]
        share = None if cert is None or value is None else cert / value
        best_ee = best and best.ee_bit_per_j
        level, why = tier_and_reason(loiter, best_ee, cert, value)
        worlds = world_bounds(group, references)
        if worlds:  # a world per seed, each with its own bound: the mean over the worlds
            value = float(np.mean([v for _, v in worlds.values()]))
            share = certified_share(worlds, certified)
            level, why = tier_and_reason(loiter, best_ee, share, 1.0)
        of_bound = "-" if share is None else f"{100 * share:.1f}"
        gap = spread(group)
        rows.append(
            {
                "instance": name,
                **_knobs(group[0].job["scenario"]),
                "tier": level,
                "why": why,
                "bound (Mbit/J)": "-" if value is None else f"{value / 1e6:.3f}",
                "best known (Mbit/J)": "-" if best is None else f"{best.ee_bit_per_j / 1e6:.3f}",
                "found by": "-" if best is None else best.label,
                "loiter/best (%)": _share(loiter, best),
                "best/bound (%)": of_bound,
                "spread (%)": "-" if gap is None else f"{100 * gap:.2f}",
            }
        )
    return rows


def _share(loiter: Record | None, best: Record | None) -> str:
    if loiter is None or best is None:
        return "-"
    if not loiter.feasible:
        return "infeasible"
    return f"{100 * loiter.ee_bit_per_j / best.ee_bit_per_j:.1f}"


def _knobs(path: str) -> dict:
    """The knobs a table row shows, from the instance file's ``generator:`` block."""
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        g, k = raw["generator"], raw["generator"]["knobs"]
        m = raw["uavs"]["count"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {"family": "?", "K": "?", "M (fleet)": "?", "R_min tightness": "?", "threats": "?"}
    return {
        "family": g["family"],
        "K": k["users"],
        "M (fleet)": f"{m} ({k['fleet']:+d})",
        "R_min tightness": f"{k['rate_tightness']:.2f}",
        "threats": f"{k['threats']} {k['threat_place']}" if k["threats"] else "0",
    }


def pool_table(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows)


def tier_table(rows: list[dict]) -> pd.DataFrame:
    """Per family, and in all: instances per tier, the hard ones by the clause that made
    them hard, the open ones without a feasible run, the spread between the methods
    (median over the instances with a feasible run, and how many spread more than 5 %)
    and who found the best run how often."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        groups[row["family"]].append(row)
        groups["all"].append(row)
    out = []
    for family in sorted(f for f in groups if f != "all") + ["all"]:
        group = groups[family]
        why = Counter(r["why"] for r in group if r["tier"] != "easy")
        spreads = [float(r["spread (%)"]) for r in group if r["spread (%)"] != "-"]
        found = Counter(r["found by"] for r in group if r["found by"] != "-")
        out.append(
            {
                "family": family,
                **{t: sum(r["tier"] == t for r in group) for t in ("easy", "hard", "open")},
                "instances": len(group),
                "hard: loiter": why["loiter infeasible"] + why["loiter below the best"],
                "hard: bound only": why["best below the bound"],
                "open: none feasible": why["no feasible run"],
                "median spread (%)": f"{np.median(spreads):.2f}" if spreads else "-",
                "spread > 5 %": sum(x > 5.0 for x in spreads),
                "best found by": ", ".join(f"{k} {n}" for k, n in found.most_common()),
            }
        )
    return pd.DataFrame(out)


def feature_table(rows: list[dict], records: list[Record]) -> pd.DataFrame:
    """Per dynamic family: how often the replayed loiter plan and the best controller are
    feasible, and the mean shortfall of the replay behind the best controller where both
    are (FEEDBACK_GAP decides the verdict)."""
    family = {row["instance"]: row["family"] for row in rows}
    by_instance: dict[str, list[Record]] = defaultdict(list)
    for r in ok_records(pool_records(records)):
        if r.experiment in LOOP_EXPERIMENTS:
            by_instance[r.scenario_label].append(r)
    stats: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for name, group in by_instance.items():
        replay = next((r for r in group if r.label in LOITER_LABELS), None)
        others = [r for r in group if r is not replay and r.feasible]
        if replay is None:
            continue
        s = stats[family.get(name, "?")]
        s["replay feasible"].append(replay.feasible)
        s["controller feasible"].append(bool(others))
        if replay.feasible and others:
            best = max(r.ee_bit_per_j for r in others)
            s["gap"].append(max(0.0, 1.0 - replay.ee_bit_per_j / best))
    out = []
    for fam in sorted(stats):
        s = stats[fam]
        gap = float(np.mean(s["gap"])) if s["gap"] else math.nan
        needs = sum(s["controller feasible"]) > sum(s["replay feasible"]) or gap > FEEDBACK_GAP
        out.append(
            {
                "family": fam,
                "instances": len(s["replay feasible"]),
                "replay feasible": sum(s["replay feasible"]),
                "a controller feasible": sum(s["controller feasible"]),
                "replay shortfall (%)": "-" if math.isnan(gap) else f"{100 * gap:.2f}",
                "verdict": "feedback pays" if needs else "within 1 %: no feedback needed",
            }
        )
    return pd.DataFrame(out)
