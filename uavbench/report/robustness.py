"""The closed-loop track's report: one table per disturbance, the robustness figure and
one measured sentence per disturbance (SPEC 10; :mod:`uavbench.closedloop`).

Records of closed-loop experiments carry the scenario entry's ``disturbance`` and
``level``; the entry with ``disturbance: none`` is the undisturbed reference. *EE
retained* is the mean over seeds of EE(level) / EE(undisturbed) of the same method and
seed -- every method meets the same world for a seed, so the ratio is paired -- over the
seeds whose undisturbed run is feasible (a ratio to a plan that broke the constraints
says nothing); the table gives the number of pairs where it is below the runs. The
sentences cover every level of every disturbance, mildest first; a cell's EE in them is
the mean over its runs when every run is feasible, else over its feasible runs, as the
main table ranks; a job that failed (crashed) counts as a run that is not feasible there,
while the tables, like the main ones, leave it to the failed-jobs list. The
receding-horizon controllers of the NLP and the SCA (``replan``) are their own family
here, "receding-horizon solver".
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from .comparisons import family
from .tables import fmt, mean_ci, ok_records

UNITS = {
    "wind": "m/s",
    "gps": "m",
    "mobility": "m/s",
    "activity": "% off",
    "popup": "",
    "compute": "FLOP/s",
}
"""Units of the levels, by the disturbance names the shipped profiles use."""


def loop_records(records) -> list:
    """The finished closed-loop records that belong to a sweep (they carry a disturbance)."""
    return [r for r in ok_records(records) if r.controller and r.job.get("disturbance")]


def _by_cell(records) -> dict[tuple, list]:
    """(experiment, label, disturbance, level) -> records, seeds sorted."""
    cells = defaultdict(list)
    for r in records:
        j = r.job
        cells[(j["experiment"], j["label"], j["disturbance"], j.get("level"))].append(r)
    return {k: sorted(v, key=lambda r: r.seed) for k, v in cells.items()}


def _failed_cells(records) -> dict[tuple, list]:
    """The failed closed-loop jobs of a sweep, by cell as :func:`_by_cell`."""
    failed = [r for r in records if not r.ok and r.controller and r.job.get("disturbance")]
    return _by_cell(failed)


def _cells(records) -> tuple[dict[tuple, list], dict[tuple, list]]:
    """The sweep's cells and, per (experiment, label), its undisturbed reference runs."""
    cells = _by_cell(loop_records(records))
    calm = {(e, lab): recs for (e, lab, d, _), recs in cells.items() if d == "none"}
    return cells, calm


def cell_runs(records) -> dict[tuple, list]:
    """The closed-loop records per (experiment, label, disturbance, level) cell."""
    return _cells(records)[0]


WEAKER_AT_HIGHER_LEVEL = frozenset({"compute"})
"""Disturbances whose level grows as they weaken (a processor's FLOP/s): their strongest
level is the lowest."""


def _retained(recs, calm) -> tuple[float, int]:
    """Mean over the seeds with a feasible undisturbed run (of positive EE) of EE(level) /
    EE(calm), and the number of such pairs."""
    base = {r.seed: r.ee_bit_per_j for r in calm if r.feasible and r.ee_bit_per_j > 0}
    ratios = [r.ee_bit_per_j / base[r.seed] for r in recs if r.seed in base]
    return (float(np.mean(ratios)) if ratios else float("nan")), len(ratios)


def loop_family(record) -> str:
    """The method's family, with the NLP's and the SCA's ``replan`` controllers (receding
    horizon MPCs; the controller that flew, ``auto`` resolved) apart from their
    whole-horizon plans."""
    fam = family(record.method)
    flown = (record.stats or {}).get("controller") or record.controller
    if fam == "whole-horizon solver" and flown == "replan":
        return "receding-horizon solver"
    return fam


def disturbance_tables(records) -> dict[str, pd.DataFrame]:
    """One table per disturbance: method x level with EE, coverage, unsafe slots, rate
    violations, the pre-flight decision's FLOPs, the decision delay and EE retained
    against the same method undisturbed."""
    cells, calm = _cells(records)
    out: dict[str, list] = defaultdict(list)
    for (exp, label, dist, level), recs in sorted(cells.items(), key=_order):
        if dist == "none":
            continue
        reference = calm.get((exp, label), [])
        calm_level = "calm" if dist in WEAKER_AT_HIGHER_LEVEL else 0.0  # not 0 FLOP/s
        for lvl, group in ([(calm_level, reference)] if reference else []) + [(level, recs)]:
            out[dist].append(_row(label, lvl, group, reference))
    tables = {}
    for dist, rows in out.items():
        df = pd.DataFrame(rows).drop_duplicates(subset=["method", "level"])
        tables[dist] = df.reset_index(drop=True)
    return tables


def _order(item):
    """By disturbance, method, then level from mild to strong (FLOP/s: high to low)."""
    (exp, label, dist, level), _ = item
    lvl = -1.0 if level is None else level
    return (dist, label, -lvl if dist in WEAKER_AT_HIGHER_LEVEL else lvl, exp)


def _row(label: str, level, recs, reference) -> dict:
    ee = [r.ee_bit_per_j for r in recs]
    mean, low, high = mean_ci(ee)
    ci = "" if np.isnan(low) else f" [{fmt(low / 1e6, 4)}, {fmt(high / 1e6, 4)}]"
    retained, pairs = _retained(recs, reference) if reference else (float("nan"), 0)
    delays = sorted({int(r.stats.get("delay_slots", 1)) for r in recs})
    return {
        "method": label,
        "controller": recs[0].stats.get("controller", ""),
        "level": level if isinstance(level, str) else ("" if level is None else fmt(level, 4)),
        "EE (Mbit/J)": f"{fmt(mean / 1e6, 4)}{ci} (n={len(ee)})",
        "coverage (%)": fmt(100 * np.mean([r.metrics["coverage"] for r in recs]), 4),
        "unsafe slots (%)": fmt(np.mean([r.safety_violation_pct for r in recs]), 3),
        "rate viol. (%)": fmt(np.mean([r.metrics["rate_violation_pct"] for r in recs]), 3),
        "feasible": f"{sum(r.feasible for r in recs)}/{len(recs)}",
        "FLOP per decision": fmt(
            float(np.mean([r.stats.get("decision_flops", 0.0) for r in recs])), 3
        ),
        "delay (slots)": "/".join(map(str, delays)),
        "EE retained (%)": ""
        if pairs == 0
        else fmt(100 * retained, 4) + (f" ({pairs} pairs)" if pairs < len(recs) else ""),
    }


def curves(records) -> dict[str, dict[str, list[tuple]]]:
    """disturbance -> label -> [(level, EE mean, low, high, unsafe mean, low, high, every
    run feasible)], the undisturbed reference as level 0."""
    cells, calm = _cells(records)
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for (exp, label, dist, level), recs in sorted(cells.items(), key=_order):
        if dist == "none" or level is None:
            continue
        points = out[dist][label]
        if not points and (exp, label) in calm:
            points.append(_point(0.0, calm[(exp, label)]))
        points.append(_point(level, recs))
    return {d: dict(v) for d, v in out.items()}


def _point(level: float, recs) -> tuple:
    ee = mean_ci([r.ee_bit_per_j for r in recs])
    unsafe = mean_ci([float(r.safety_violation_pct) for r in recs])
    return (float(level), *ee, *unsafe, all(r.feasible for r in recs))


def sentences(records) -> list[str]:
    """Per disturbance and level, mildest first (for compute: from the fastest processor
    to the slowest): the method (and family) with the highest EE among methods with every
    run feasible, the one that keeps the most of its undisturbed EE (every one of them
    when tied), the best MARL method, and the infeasible ones -- only what the table
    shows."""
    cells, calm = _cells(records)
    failed = _failed_cells(records)
    levels: dict[str, set] = defaultdict(set)
    for _, _, dist, level in [*cells, *failed]:
        if dist != "none" and level is not None:
            levels[dist].add(level)
    out = []
    for dist in sorted(levels):
        for level in sorted(levels[dist], reverse=dist in WEAKER_AT_HIGHER_LEVEL):
            keys = sorted({k for k in [*cells, *failed] if k[2] == dist and k[3] == level})
            rows = [
                _sentence_row(
                    key[1], cells.get(key, []), calm.get(key[:2], []), failed.get(key, [])
                )
                for key in keys
            ]
            out.append(_sentence(dist, level, rows))
    return out


def _sentence_row(label: str, recs, calm, failed=()) -> dict:
    """A cell's facts for the sentences: finished runs ``recs`` and failed jobs ``failed``
    (a crashed run is not feasible; EE and unsafe slots are those of the finished runs)."""
    feasible = [r for r in recs if r.feasible]
    shown = feasible if feasible else recs  # the feasible runs' mean, as the main table ranks
    retained, pairs = _retained(recs, calm)
    nan = float("nan")
    return {
        "label": label,
        "family": loop_family((recs or failed)[0]),
        "ee": float(np.mean([r.ee_bit_per_j for r in shown])) if shown else nan,
        "retained": retained,
        "pairs": pairs,
        "feasible": bool(recs) and len(feasible) == len(recs) and not failed,
        "n_feasible": len(feasible),
        "n": len(recs) + len(failed),
        "n_finished": len(recs),
        "crashed": len(failed),
        "unsafe": float(np.mean([r.safety_violation_pct for r in recs])) if recs else nan,
    }


def _best(rows: list[dict], key: str, sign: float = 1.0) -> list[dict]:
    """The rows sharing the highest ``sign * key`` (a tie names every one of them)."""
    top = max(sign * r[key] for r in rows)
    return sorted((r for r in rows if sign * r[key] == top), key=lambda r: r["label"])


def _names(rows: list[dict]) -> str:
    return " = ".join(f"{r['label']} ({r['family']})" for r in rows)


def _sentence(dist: str, level: float, rows: list[dict]) -> str:
    unit = UNITS.get(dist, "")
    text = f"**{dist}** at {fmt(level, 4)} {unit}".rstrip() + ": "
    ok = [r for r in rows if r["feasible"]]
    if ok:
        top = _best(ok, "ee")
        text += (
            f"highest EE with every run feasible: {_names(top)}, "
            f"{fmt(top[0]['ee'] / 1e6, 4)} Mbit/J"
        )
        kept = [r for r in ok if r["pairs"] == r["n"]]  # every run against a feasible calm one
        if kept:
            most = _best(kept, "retained")
            text += f"; most EE retained: {_names(most)}, {fmt(100 * most[0]['retained'], 4)} %"
    elif any(r["n_finished"] for r in rows):
        safest = _best([r for r in rows if r["n_finished"]], "unsafe", sign=-1.0)  # the fewest
        names = " = ".join(r["label"] for r in safest)
        text += (
            f"no method keeps every run feasible; fewest unsafe slots: {names} "
            f"({fmt(safest[0]['unsafe'], 3)} %)"
        )
    else:
        text += "no run finished"
    marl = [r for r in rows if r["family"] == "MARL" and r["n_finished"]]
    if marl:
        best = max(marl, key=lambda r: (r["n_feasible"], r["ee"]))
        runs = "" if best["feasible"] or not best["n_feasible"] else " of its feasible runs"
        state = f"{best['n_feasible']}/{best['n']} runs feasible, {fmt(best['unsafe'], 3)} % unsafe"
        text += f"; best MARL: {best['label']}, {fmt(best['ee'] / 1e6, 4)} Mbit/J{runs} ({state})"
    infeasible = sorted(
        r["label"] + (f" ({r['crashed']} crashed)" if r["crashed"] else "")
        for r in rows
        if not r["feasible"]
    )
    if infeasible:
        text += f"; not feasible in every run: {', '.join(infeasible)}"
    return text + "."
