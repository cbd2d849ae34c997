"""Equal compute (docs/usage.md, "Anytime curves"): every method on one time axis, from
the anytime curve each record carries (:mod:`uavbench.anytime`).

A run's score at time t is the best feasible EE it had by t over its reference: the
certified bound of its problem (or its world's, SPEC 11) where one is stored, else the
best feasible EE any run of the store found there. From those:

* **EE / reference against log time**, per scenario: the median over a method's runs
  (seeds) at each time of a log grid (one figure per scenario);
* **time-to-target ECDFs** (COCO): the share of a method's (scenario, seed) runs that
  had reached 0.90, 0.95, 0.98 and 0.99 of the reference by time t (one figure, a panel
  per target, and a table at 1, 10, 100 and 1000 s);
* **a Dolan-More profile** over the scenarios: a method's time to 0.95 of the reference
  (median over seeds) over the fastest method's, and the share of scenarios within a
  factor tau of the fastest;
* **a learner's break-even**: its training time over (the time the fastest non-learner
  needs to reach the learner's EE, less the learner's own time per instance); the
  number of instances a policy must serve before training it pays, infinite when no
  solver is slower per instance;
* **who leads when**: per scenario, the family whose best method has the highest median
  score at 1, 10, 100 and 1000 s (the NLP's and the SCA's ``replan`` controllers are
  the "receding-horizon solver" family, as in the closed-loop section).

Runs without a curve (records written before curves existed) are left out; the section
appears only when some run has a curve.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pandas as pd

from ..anytime import best_at, performance_ratios, time_to
from ..store import Record, problem_key, references_of
from . import figures
from .comparisons import family
from .robustness import loop_family
from .tables import best_known, bound_of, offline_s, ok_records, to_markdown

TARGETS = (0.90, 0.95, 0.98, 0.99)
"""Targets of the time-to-target ECDFs, as fractions of the reference."""
CHECKPOINTS_S = (1.0, 10.0, 100.0, 1000.0)
"""The times the tables and the sentences report, s."""
PROFILE_TARGET = 0.95
"""The target of the Dolan-More profile."""


def anytime_runs(records: list[Record], references: dict[str, dict]) -> list[dict]:
    """One entry per finished run with a curve: label, method, scenario, curve, the
    reference and what it is (``bound`` or ``best known``)."""
    known = best_known(records)
    out = []
    for r in ok_records(records):
        curve = r.stats.get("anytime")
        if not curve:
            continue
        bound = bound_of(references_of(references, r.job))
        ref = bound["value"] if bound is not None else known.get(problem_key(r.job), (None,))[0]
        if not ref or not math.isfinite(ref) or ref <= 0:
            continue
        out.append(
            {
                "label": r.label,
                "method": r.method,
                "scenario": r.scenario_label,
                "curve": curve,
                "reference": ref,
                "how": "bound" if bound is not None else "best known",
                "record": r,
            }
        )
    return out


def score_at(run: dict, wall_s: float) -> float:
    """The run's best feasible EE by ``wall_s`` over its reference (0 before it had one)."""
    best = best_at(run["curve"], wall_s)
    return 0.0 if best is None else best / run["reference"]


def time_grid(runs: list[dict], points: int = 60) -> np.ndarray:
    """A log grid from the first point of any run to the last, s."""
    times = [p[0] for run in runs for p in run["curve"]["points"] if p[0] > 0]
    lo, hi = (min(times), max(times)) if times else (1e-3, 1.0)
    return np.geomspace(max(lo, 1e-4), max(hi, lo * 10), points)


def median_scores(runs: list[dict], grid: np.ndarray) -> dict[str, np.ndarray]:
    """label -> (G,) median over its runs of the score at each grid time."""
    by_label: dict[str, list] = defaultdict(list)
    for run in runs:
        by_label[run["label"]].append([score_at(run, t) for t in grid])
    return {label: np.median(np.asarray(rows), axis=0) for label, rows in by_label.items()}


def ecdf(runs: list[dict], target: float, grid: np.ndarray) -> dict[str, np.ndarray]:
    """label -> (G,) share of its runs that reached ``target`` x reference by each time."""
    by_label: dict[str, list] = defaultdict(list)
    for run in runs:
        by_label[run["label"]].append(time_to(run["curve"], target * run["reference"]))
    return {
        label: (np.asarray(t)[:, None] <= grid[None, :]).mean(axis=0)
        for label, t in by_label.items()
    }


def target_table(runs: list[dict]) -> pd.DataFrame:
    """Per method label and target: the share of runs at the target by 1, 10, 100, 1000 s."""
    grid = np.asarray(CHECKPOINTS_S)
    rows = []
    for target in TARGETS:
        for label, share in sorted(ecdf(runs, target, grid).items()):
            row = {"method": label, "target": f"{target:.2f}"}
            row |= {f"by {t:g} s": f"{100 * s:.0f} %" for t, s in zip(grid, share, strict=True)}
            rows.append(row)
    return pd.DataFrame(rows)


def profile_times(runs: list[dict], target: float = PROFILE_TARGET) -> dict[str, np.ndarray]:
    """label -> (S,) median time to ``target`` x reference on each scenario (inf: not
    reached, or the label has no run there), scenarios in one order."""
    scenarios = sorted({run["scenario"] for run in runs})
    cell: dict[tuple, list] = defaultdict(list)
    for run in runs:
        cell[(run["label"], run["scenario"])].append(
            time_to(run["curve"], target * run["reference"])
        )
    labels = sorted({run["label"] for run in runs})

    def median(cell_times: list) -> float:
        return float(np.median(cell_times)) if cell_times else math.inf

    return {label: np.asarray([median(cell[(label, s)]) for s in scenarios]) for label in labels}


def break_even_table(runs: list[dict]) -> pd.DataFrame:
    """Per learner run group (label, scenario): its training time, time per instance, EE
    (median over seeds), the fastest non-learner to that EE and the break-even number of
    instances (module doc)."""
    groups: dict[tuple, list] = defaultdict(list)
    for run in runs:
        groups[(run["label"], run["scenario"])].append(run)
    rows = []
    for (label, scenario), mine in sorted(groups.items()):
        stats = [run["record"].stats for run in mine]
        if family(mine[0]["method"]) != "MARL" or "train_wall_s" not in stats[0]:
            continue
        train_s = float(np.median([offline_s(s) for s in stats]))
        online_s = float(np.median([s.get("wall_online_s", 0.0) for s in stats]))
        ee = float(np.median([run["record"].ee_bit_per_j for run in mine]))
        solver, solver_s = _fastest_to(runs, scenario, ee)
        gain = solver_s - online_s
        n = train_s / gain if math.isfinite(solver_s) and gain > 0 else math.inf
        rows.append(
            {
                "learner": label,
                "scenario": scenario,
                "training (s)": f"{train_s:.1f}",
                "per instance (s)": f"{online_s:.3f}",
                "solver to its EE": "-" if solver is None else f"{solver} ({solver_s:.2f} s)",
                "break-even (instances)": "never" if math.isinf(n) else f"{math.ceil(n)}",
            }
        )
    return pd.DataFrame(rows)


def _fastest_to(runs: list[dict], scenario: str, ee: float) -> tuple[str | None, float]:
    """The non-learner label that reaches ``ee`` on ``scenario`` fastest (median over its
    runs) and that time; (None, inf) when none does."""
    times: dict[str, list] = defaultdict(list)
    for run in runs:
        if run["scenario"] == scenario and family(run["method"]) != "MARL":
            times[run["label"]].append(time_to(run["curve"], ee))
    medians = {label: float(np.median(t)) for label, t in times.items()}
    reached = {label: t for label, t in medians.items() if math.isfinite(t)}
    if not reached:
        return None, math.inf
    best = min(reached, key=lambda label: (reached[label], label))
    return best, reached[best]


def leader_sentences(runs: list[dict]) -> list[str]:
    """Per scenario, which family leads (highest median score) at 1, 10, 100, 1000 s."""
    by_scenario: dict[str, list] = defaultdict(list)
    for run in runs:
        by_scenario[run["scenario"]].append(run)
    families = {run["label"]: loop_family(run["record"]) for run in runs}  # MPCs apart
    out = []
    for scenario, mine in sorted(by_scenario.items()):
        medians = median_scores(mine, np.asarray(CHECKPOINTS_S))
        parts = []
        for i, t in enumerate(CHECKPOINTS_S):
            label = max(medians, key=lambda lab: (medians[lab][i], lab))
            score = medians[label][i]
            who = (
                "no method has a feasible plan"
                if score <= 0
                else f"{families[label]} ({label}, {score:.3f})"
            )
            parts.append(f"at {t:g} s {who}")
        out.append(f"- **{scenario}**: " + "; ".join(parts) + ".")
    return out


def anytime_tables(runs: list[dict]) -> dict:
    """The section's named tables of :func:`anytime_runs`'s ``runs`` (empty when no run
    has a curve)."""
    if not runs:
        return {}
    ratios = performance_ratios(profile_times(runs))
    taus = (1.0, 2.0, 10.0, 100.0)
    profile = pd.DataFrame(
        [
            {"method": label, **{f"tau {t:g}": f"{100 * np.mean(r <= t):.0f} %" for t in taus}}
            for label, r in sorted(ratios.items())
        ]
    )
    named = {
        "anytime-targets": (target_table(runs), "Equal compute: runs at each target by time t"),
        "anytime-profile": (
            profile,
            f"Equal compute: Dolan-More profile (time to {PROFILE_TARGET} of the reference)",
        ),
    }
    breakeven = break_even_table(runs)
    if len(breakeven):
        named["anytime-breakeven"] = (breakeven, "Equal compute: the learners' break-even")
    return named


ANYTIME_TEXT = (
    "Every method on one time axis (`uavbench/report/anytime.py`): a run's score at time t "
    "is the best feasible EE it had by t over the certified bound (or, without one, the best "
    "known). The targets table is the time-to-target ECDF at 1, 10, 100 and 1000 s; the "
    "profile gives the share of scenarios on which a method reaches 0.95 of the reference "
    "within tau times the fastest method's time; a learner's break-even is the number of "
    "instances its training must be spread over before it beats, per instance, the fastest "
    "solver that reaches its EE. Times are one job on one thread (the timing protocol in "
    "each record)."
)


def anytime_lines(named: dict, runs_sentences: list[str]) -> list[str]:
    """The section's Markdown."""
    if "anytime-targets" not in named:
        return []
    lines = ["## Equal compute", "", ANYTIME_TEXT, "", "Who leads when:", "", *runs_sentences, ""]
    for name, title in (
        ("anytime-targets", "Time to target"),
        ("anytime-profile", "Dolan-More profile"),
        ("anytime-breakeven", "The learners' break-even"),
    ):
        if name in named:
            lines += [f"### {title}", "", to_markdown(named[name][0]), ""]
    return lines


def anytime_figures(runs: list[dict], fig_dir, pdf: bool, captions: dict) -> list:
    """EE / reference against log time per scenario, the time-to-target ECDFs and the
    Dolan-More profile; returns the written paths (``captions`` gets theirs)."""
    if not runs:
        return []
    plt = figures._plt()
    written = []
    grid = time_grid(runs)
    for scenario in sorted({run["scenario"] for run in runs}):
        fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
        mine = [run for run in runs if run["scenario"] == scenario]
        for label, med in sorted(median_scores(mine, grid).items()):
            ax.step(grid, med, where="post", label=label)
        ax.set(xscale="log", xlabel="wall time (s)", ylabel="EE / reference", title=scenario)
        ax.legend(fontsize=7)
        path = fig_dir / f"anytime__{scenario}.png"
        written += figures.save(fig, path, pdf)
        captions[path.name] = f"{scenario}: best feasible EE so far over the reference"
    fig, axes = plt.subplots(1, len(TARGETS), figsize=(12, 3.2), layout="constrained")
    for ax, target in zip(axes, TARGETS, strict=True):
        for label, share in sorted(ecdf(runs, target, grid).items()):
            ax.step(grid, share, where="post", label=label)
        ax.set(xscale="log", xlabel="wall time (s)", title=f"target {target:.2f}", ylim=(0, 1))
    axes[0].set_ylabel("runs at the target")
    axes[-1].legend(fontsize=7)
    path = fig_dir / "anytime_ecdf.png"
    written += figures.save(fig, path, pdf)
    captions[path.name] = "Time-to-target ECDFs over (scenario, seed) runs"
    ratios = performance_ratios(profile_times(runs))
    taus = np.geomspace(1.0, 1e4, 80)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    for label, r in sorted(ratios.items()):
        ax.step(taus, [(r <= t).mean() for t in taus], where="post", label=label)
    ax.set(xscale="log", xlabel="tau", ylabel="share of scenarios", ylim=(0, 1))
    ax.legend(fontsize=7)
    path = fig_dir / "anytime_profile.png"
    written += figures.save(fig, path, pdf)
    captions[path.name] = f"Dolan-More profile: time to {PROFILE_TARGET} of the reference"
    return written
