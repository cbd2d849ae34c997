"""The hard set's section (docs/hard.md): which method wins per tier and per generator
family, by how much, with IQM and probability-of-improvement intervals.

The records are those of the ``hard`` profile's experiments (names starting ``hard-``):
open loop on the static instances, closed loop on the dynamic ones. A method is compared
under its registered name (``loiter`` and ``loiter-replay`` are one method), so that every
method has a run on every instance. A run scores its EE over the instance's certified
bound (the reachable or the realised-world bound; of a world that depends on the seed,
the realised bound of the run's own world seed, where every run's world has one), or
over the best known feasible EE where the instance has no bound; an infeasible run
scores 0, as the report's IQM does (:mod:`uavbench.report.comparisons`). An instance's
tier is the pool's rule (:mod:`uavbench.report.pool`) applied to this run's records and
bounds (per world seed: the mean over the worlds of best certified / bound against 1).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..scenario import SCENARIO_DIR
from ..store import Record, problem_key, world_seed_of
from .comparisons import family
from .pool import LOITER_LABELS, tier_and_reason
from .rlstats import iqm_ci, probability_of_improvement
from .tables import (
    best_certified,
    best_known,
    bound_of,
    certified_share,
    covered_by,
    ok_records,
    run_bound,
    to_markdown,
    world_bounds,
)

PREFIX = "hard-"


def hard_records(records: list[Record]) -> list[Record]:
    """The finished runs of the hard profile's experiments."""
    return [r for r in ok_records(records) if r.experiment.startswith(PREFIX)]


def _generator_family(scenario: str) -> str:
    """The ``generator:`` family of a record's scenario (a path or a shipped name)."""
    path = Path(scenario)
    if not path.is_file():
        path = SCENARIO_DIR / f"{scenario}.yaml"
    try:
        return str(yaml.safe_load(path.read_text(encoding="utf-8"))["generator"]["family"])
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return "?"


def instance_facts(records: list[Record], references: dict[str, dict]) -> dict[str, dict]:
    """Per instance: its generator family, tier and why, and the reference its runs are
    divided by (``reference``, ``how``; ``per_world``: world seed -> the bound of that
    world, where every run's world has one of its own)."""
    by_instance: dict[str, list[Record]] = defaultdict(list)
    for r in records:
        by_instance[r.scenario_label].append(r)
    certified = best_certified(records, references)
    known = best_known(records)
    out = {}
    for name, group in sorted(by_instance.items()):
        key = problem_key(group[0].job)
        feasible = [r.ee_bit_per_j for r in group if r.feasible]
        loiters = [r for r in group if r.label in LOITER_LABELS]
        loiter = loiters[0] if loiters else None
        best_ee = max(feasible) if feasible else None
        worlds = world_bounds(group, references)
        if worlds:  # each run over its own world's bound
            level, why = tier_and_reason(loiter, best_ee, certified_share(worlds, certified), 1.0)
            ref, how = None, PER_WORLD
        else:
            bound = bound_of(references.get(key))
            value = None if bound is None else bound["value"]
            level, why = tier_and_reason(loiter, best_ee, certified.get(key, (None,))[0], value)
            ref = value if value is not None else known.get(key, (None,))[0]
            how = "bound" if value is not None else "best known"
        out[name] = {
            "family": _generator_family(group[0].job["scenario"]),
            "tier": level,
            "why": why,
            "reference": ref,
            "how": how,
            "per_world": {seed: value for seed, (_, value) in worlds.items()} or None,
        }
    return out


def is_reference(record: Record) -> bool:
    """A run of the ``clairvoyant`` reference (it is given the realised world): a best
    known, never ranked among the methods."""
    return record.job.get("controller") == "clairvoyant"


def method_scores(records: list[Record], facts: dict[str, dict], references_only=False) -> dict:
    """method -> instance -> (runs,) EE / reference, an infeasible run 0; the methods'
    runs, or (``references_only``) the clairvoyant's, under its label."""
    runs: dict = defaultdict(lambda: defaultdict(list))
    for r in records:
        if is_reference(r) != references_only:
            continue
        f = facts[r.scenario_label]
        ref = f["per_world"][world_seed_of(r.job)] if f.get("per_world") else f["reference"]
        if ref:
            name = r.label if references_only else r.method
            runs[name][r.scenario_label].append(r.ee_bit_per_j / ref if r.feasible else 0.0)
    return {m: {t: np.asarray(v) for t, v in ts.items()} for m, ts in runs.items()}


def _winner_row(group: str, tasks: set, scores: dict[str, dict]) -> dict:
    """IQM per method over the group's instances, the winner, its margin over the
    runner-up and P(winner > runner-up)."""
    iqms = {}
    for method, per_task in scores.items():
        mine = {t: x for t, x in per_task.items() if t in tasks}
        if mine:
            iqms[method] = (iqm_ci(mine), mine)
    ranked = sorted(iqms, key=lambda m: -iqms[m][0][0])
    row = {"group": group, "instances": len(tasks)}
    for m in sorted(iqms):
        point, low, high = iqms[m][0]
        row[m] = f"{point:.3f} [{low:.3f}, {high:.3f}]"
    if len(ranked) >= 2:
        best, second = ranked[0], ranked[1]
        p, low, high = probability_of_improvement(iqms[best][1], iqms[second][1])
        row["winner (family)"] = f"{best} ({family(best)})"
        row["margin (IQM)"] = f"{iqms[best][0][0] - iqms[second][0][0]:.3f} over {second}"
        row["P(winner > runner-up)"] = f"{p:.2f} [{low:.2f}, {high:.2f}]"
    return row


def group_table(scores: dict[str, dict], facts: dict[str, dict], key: str) -> pd.DataFrame:
    """One :func:`_winner_row` per value of ``key`` (tier or family), then one for all."""
    groups: dict[str, set] = defaultdict(set)
    for name, f in facts.items():
        groups[f[key]].add(name)
    rows = [_winner_row(g, groups[g], scores) for g in sorted(groups)]
    rows.append(_winner_row("all", set(facts), scores))
    return pd.DataFrame(rows)


def spread_table(scores: dict[str, dict]) -> pd.DataFrame:
    """Per method the mean EE / reference over every run of the set (an infeasible run
    0), its feasible share, and the spread (best - worst) / best of those means."""
    runs = {m: np.concatenate(list(ts.values())) for m, ts in scores.items()}
    means = {m: float(x.mean()) for m, x in runs.items()}
    feasible = {m: float((x > 0).mean()) for m, x in runs.items()}
    top, low = max(means.values()), min(means.values())
    rows = [
        {
            "method": m,
            "family": family(m),
            "mean EE / reference": f"{means[m]:.4f}",
            "feasible runs (%)": f"{100 * feasible[m]:.0f}",
        }
        for m in sorted(means, key=lambda m: -means[m])
    ]
    rows.append(
        {
            "method": "spread (best - worst) / best",
            "family": "",
            "mean EE / reference": f"{100 * (top - low) / top:.1f} %",
            "feasible runs (%)": "",
        }
    )
    return pd.DataFrame(rows)


def clairvoyant_table(scores: dict[str, dict], clairvoyant: dict[str, dict]) -> pd.DataFrame:
    """Per instance with clairvoyant runs: its mean EE / reference, the best method's (by
    mean) and the gap between them, what knowing the future is worth there."""
    rows = []
    for label, per_task in sorted(clairvoyant.items()):
        for task, mine in sorted(per_task.items()):
            means = {m: float(ts[task].mean()) for m, ts in scores.items() if task in ts}
            if not means:
                continue
            best = max(means, key=lambda m: (means[m], m))
            ref = float(mine.mean())
            rows.append(
                {
                    "instance": task,
                    f"{label} (sees the future)": f"{ref:.4f}",
                    "best method": f"{best} ({means[best]:.4f})",
                    "gap (%)": f"{100 * (ref - means[best]) / ref:.2f}" if ref else "-",
                }
            )
    return pd.DataFrame(rows)


def bound_check(records: list[Record], references: dict[str, dict]) -> tuple[int, int]:
    """(covered runs, covered runs above their bound): the certified bounds, realised
    ones included, must lie above every run they cover (the second count is 0)."""
    covered = above = 0
    for r in records:
        bound = run_bound(references, r)  # its own world's where the world has one
        if covered_by(bound, r):
            covered += 1
            above += r.ee_bit_per_j > bound["value"]
    return covered, above


def hard_tables(records: list[Record], references: dict[str, dict]) -> dict:
    """The section's named tables (empty without hard-set records)."""
    recs = hard_records(records)
    if not recs:
        return {}
    facts = instance_facts(recs, references)
    scores = method_scores(recs, facts)
    instances = pd.DataFrame(
        [
            {"instance": n, **{k: f[k] for k in ("family", "tier", "why", "how")}}
            for n, f in facts.items()
        ]
    )
    clairvoyant = clairvoyant_table(scores, method_scores(recs, facts, references_only=True))
    covered, above = bound_check(recs, references)
    check = pd.DataFrame([{"runs": len(recs), "covered by a bound": covered, "above it": above}])
    return {
        "hard-methods": (spread_table(scores), "The hard set: mean EE / reference per method"),
        "hard-bound-check": (
            check,
            "The hard set: runs above the certified bound that covers them",
        ),
        "hard-tiers": (group_table(scores, facts, "tier"), "The hard set per tier: IQM, winner"),
        "hard-families": (
            group_table(scores, facts, "family"),
            "The hard set per generator family: IQM, winner",
        ),
        "hard-instances": (instances, "The hard set's instances: family, tier, reference"),
        **(
            {"hard-clairvoyant": (clairvoyant, "The hard set: the clairvoyant reference's gap")}
            if len(clairvoyant)
            else {}
        ),
    }


HARD_TEXT = (
    "The `hard` profile on the hard set (`scenarios/hard/`, its cards in "
    "`scenarios/hard/cards.md`): open loop on the static instances, closed loop on the "
    "dynamic ones, a method compared under its registered name. Each run scores its EE over "
    "the instance's certified bound (reachable, or realised-world for a world that changes "
    "and is one for every seed) or, without one, over the best known feasible EE; an "
    "infeasible run scores 0. Tiers follow the pool's rule on this run's own records and "
    "bounds. Per group: the IQM of each method with its 95 % stratified-bootstrap interval, "
    "the winner and its family, its margin over the runner-up, and P(winner > runner-up). "
    "The winner is the highest IQM (a mean over the middle half of the group's runs); "
    "P(winner > runner-up) is the chance that a run of the winner beats one of the runner-up "
    "on the same instance, averaged over the instances, so below 0.5 the runner-up wins "
    "most instances and the winner's lead comes from a few where it wins by more."
)


CLAIRVOYANT_TEXT = (
    "The clairvoyant reference (`controller: clairvoyant`) is given the realised world "
    "before take-off and solves the whole horizon in it: its runs count as best known and "
    "are checked against the bounds, but they are not ranked among the methods. Its gap "
    "to the best method is what knowing the future is worth on that instance (negative: "
    "a method beat it)."
)

PER_WORLD = "bound per world seed"
PER_WORLD_TEXT = (
    " An instance whose world depends on the seed (wind, walking users, random activity) "
    "and whose every run's world has its realised-world bound (`bound per world seed`) "
    "scores each run over its own world seed's bound; its tier compares the mean over "
    "those worlds of best certified / bound with the pool's share."
)


def hard_lines(named: dict) -> list[str]:
    """The section's Markdown, when the store holds hard-set runs."""
    if "hard-methods" not in named:
        return []
    text = HARD_TEXT
    if (named["hard-instances"][0]["how"] == PER_WORLD).any():
        text += PER_WORLD_TEXT
    lines = ["## The hard set", "", text, ""]
    for name, title in (
        ("hard-methods", "Every method over the set"),
        ("hard-tiers", "Per tier"),
        ("hard-families", "Per generator family (dynamic feature)"),
        ("hard-bound-check", "The bounds lie above every run they cover"),
        ("hard-clairvoyant", "What knowing the future is worth"),
        ("hard-instances", "The instances"),
    ):
        if name in named:
            about = [CLAIRVOYANT_TEXT, ""] if name == "hard-clairvoyant" else []
            lines += [f"### {title}", "", *about, to_markdown(named[name][0]), ""]
    return lines
