"""The report's opening section, "Findings": what the store's numbers say, in sentences.

Every number is read from the records, the stored bounds and the normalised scores of
:mod:`uavbench.report.comparisons`; nothing is hard-coded. The section has, in order:

* per open-loop experiment and scenario, the best feasible method with its 95 % interval,
  the margin to the runner-up, the distance to the certified reachable bound (where one
  is stored), where the heuristic and the best learner stand, and the methods ranked on
  part of their seeds or not at all. Methods are ranked as the EE table ranks them (SPEC
  10; :func:`uavbench.report.tables.feasibility_ranks`): every seed feasible first, by
  mean EE, then some seeds feasible, by the mean EE of those seeds; an infeasible run
  never ranks above a feasible one. Two methods of one tier are *tied* when their 95 %
  bootstrap intervals overlap or their means differ by less than :data:`LEVEL`; with one
  seed there is no interval and the order is said to be untested;
* per experiment, learners against the other method families: the probability of
  improvement P(MARL > family) of the family table, with a verdict from its interval;
* per closed-loop disturbance, at its strongest level: the leading controller, the EE
  kept by the replayed plans, the best learner and the methods not feasible in every run;
* the solver warnings the records carry (``Record.warnings``, where present);
* one line per method of the store on what it is (the spec's ``description``, with a composed
  line for a variant of a described method and a generic one for an unknown method).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass

import numpy as np

from ..store import references_of
from ..tuned import is_tuned
from . import robustness
from .comparisons import family, spec_of
from .rlstats import probability_of_improvement
from .tables import bound_of, fmt, mean_ci, ok_records

LEVEL = 1e-4
"""Relative EE difference under which two methods are called level (0.01 %)."""

MANY_SCENARIOS = 3
"""An experiment with more scenarios than this opens with a one-line summary."""

LABEL_DESCRIPTIONS: dict[str, str] = {
    "sca-mpc": (
        "the SCA as a closed-loop controller: re-solves a receding horizon from the "
        "measured positions every few slots and when a threat appears"
    ),
    "nlp-mpc": (
        "the NLP as a closed-loop controller: re-solves a receding horizon from the "
        "measured positions every few slots and when a threat appears"
    ),
    "matd3": (
        "the paper's MATD3 (Alg. 3): decentralised actors on each UAV's own position, "
        "twin centralised critics, direct speed / heading / power actions"
    ),
    "maddpg": "MADDPG: MATD3 without twin critics, policy delay and target smoothing",
    "matd3-strong": (
        "MATD3 as a practitioner builds it: a residual policy around the loiter heuristic "
        "(a zero-initialised actor flies the loiter circle exactly and learns a small "
        "correction), a safety shield that shortens any move into a keep-out zone or out "
        "of the area, a local observation, one actor shared by the UAVs, several training "
        "user layouts"
    ),
    "loiter-replay": "the loiter plan flown open loop in the disturbed world (replay)",
    "loiter-track": (
        "the loiter plan's waypoints tracked with feedback on the measured (GPS) position"
    ),
}
"""What each shipped label that is more than its method is, in one line; a method's own
line is its spec's ``description``."""

INITS = {
    "takm": "starts from the TAKM deployment",
    "ckm": "starts from the CKM (threat-blind k-means) deployment",
    "preplace": "starts from a user-blind grid pre-placement",
    "random": "starts from a fresh random safe position every episode",
}
CONTROLLERS = {
    "replay": "in the closed loop its offline plan is flown open loop",
    "track": "in the closed loop its plan's waypoints are tracked on the measured position",
    "replan": "in the closed loop it re-plans in flight (its feedback form)",
}


def describe(label: str, job: dict | None = None) -> str:
    """One line on what the method labelled ``label`` is: :data:`LABEL_DESCRIPTIONS` by
    label, else its method's spec's ``description`` with the variant's settings, else (a
    method this installation does not have) a generic line."""
    if label in LABEL_DESCRIPTIONS:
        return LABEL_DESCRIPTIONS[label]
    job = job or {}
    method = job.get("method", label)
    config = job.get("config") or {}
    extras = []
    if config.get("init") in INITS:
        extras.append(INITS[config["init"]])
    if config.get("train_disturbances"):
        extras.append("trained under randomised disturbances")
    if job.get("controller") in CONTROLLERS:
        extras.append(CONTROLLERS[job["controller"]])
    if is_tuned(job.get("budget")):
        extras.append("with the settings `tune` found (equal tuning budgets)")
    spec = spec_of(method)
    if spec is not None:
        return "; ".join([spec.description, *extras])
    return "; ".join([f"a method without a description here (registered as `{method}`)", *extras])


# --------------------------------------------------------------------------- formatting


def _ee(value: float) -> str:
    return f"{value / 1e6:.3f} Mbit/J"


def _ci(cell: Cell) -> str:
    if math.isnan(cell.low):
        return "(one seed, no interval)"
    return f"[95 % CI {cell.low / 1e6:.3f}, {cell.high / 1e6:.3f}]"


def _pct(fraction: float) -> str:
    """A share as a percentage: two significant digits below 1 %, one decimal above."""
    value = 100 * fraction
    return f"{value:.2g}" if abs(value) < 1 else f"{value:.1f}"


def _n(count: int, noun: str) -> str:
    """ "1 scenario", "2 scenarios"."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _names(cells) -> str:
    return ", ".join(f"`{c.label}`" for c in cells)


# --------------------------------------------------------------------------- open loop


@dataclass
class Cell:
    """One method on one scenario of one experiment: the facts the sentences use. ``ee``,
    ``low`` and ``high`` are the mean and 95 % interval over its feasible seeds (NaN
    without one), as the EE table ranks."""

    label: str
    family: str
    n: int
    n_feasible: int
    ee: float
    low: float
    high: float

    @property
    def tier(self) -> int | None:
        """0: every seed feasible; 1: some; None: none (not ranked)."""
        if not self.n_feasible:
            return None
        return 0 if self.n_feasible == self.n else 1

    @property
    def seeds(self) -> str:
        return f"{self.n_feasible}/{self.n} seeds feasible"


def cells_of(records) -> list[Cell]:
    """One :class:`Cell` per method label of ``records`` (one experiment and scenario)."""
    by_label = defaultdict(list)
    for r in records:
        by_label[r.label].append(r)
    out = []
    for label, recs in by_label.items():
        ees = [r.ee_bit_per_j for r in recs if r.feasible]
        mean, low, high = mean_ci(ees) if ees else (math.nan, math.nan, math.nan)
        fam = family(recs[0].job.get("method", label))
        out.append(Cell(label, fam, len(recs), len(ees), mean, low, high))
    return out


def ranked(cells: list[Cell]) -> list[Cell]:
    """The cells with a feasible seed, best first (tier, then mean EE of feasible seeds)."""
    return sorted((c for c in cells if c.tier is not None), key=lambda c: (c.tier, -c.ee))


def tied(a: Cell, b: Cell) -> bool | None:
    """True when ``a`` and ``b`` are statistically tied (overlapping 95 % intervals, or
    means within :data:`LEVEL`), False when they are not, None when untested (a side
    with one feasible seed has no interval)."""
    if abs(a.ee - b.ee) <= LEVEL * max(abs(a.ee), abs(b.ee)):
        return True
    if math.isnan(a.low) or math.isnan(b.low):
        return None
    return a.low <= b.high and b.low <= a.high


def _below(cell: Cell, best: Cell) -> str:
    """ "0.15 % below it (5.492 Mbit/J)", "level with it", with "statistically tied" or
    "not tested" where the intervals say so."""
    value = _ee(cell.ee) + (
        ""
        if cell.tier == 0
        else f", mean of its {cell.n_feasible} of {cell.n} seeds that are feasible"
    )
    if abs(best.ee - cell.ee) <= LEVEL * abs(best.ee):
        return f"level with it ({value})"
    text = f"{_pct(1 - cell.ee / best.ee)} % below it ({value}"
    relation = tied(best, cell)
    if relation is True:
        return text + "; statistically tied: the intervals overlap)"
    if relation is None:
        return text + "; one seed: not tested)"
    return text + ")"


def _bound_clause(best: Cell, bound: float | None) -> str:
    if not bound:
        return ""
    gap = 1 - best.ee / bound
    if gap >= 0:
        return f"{_pct(gap)} % below the certified reachable bound ({_ee(bound)})"
    return (
        f"{_pct(-gap)} % above the reachable bound ({_ee(bound)}), which therefore does "
        "not cover its runs (another start, or a power below the bound's floor)"
    )


def _head(scen: str, best: Cell, peers: list[Cell]) -> str:
    """The winner (or the statistically tied leaders) of a scenario, with intervals."""
    partial = (
        ""
        if best.tier == 0
        else " (no method has every seed feasible: means of the feasible seeds)"
    )
    if peers:
        who = ", ".join(f"`{c.label}` {_ee(c.ee)} {_ci(c)} ({c.seeds})" for c in [best, *peers])
        return f"On `{scen}` no single method is best: {who} are statistically tied{partial}"
    return (
        f"On `{scen}` the best feasible method is `{best.label}`{_kind(best)} at "
        f"{_ee(best.ee)} {_ci(best)}, {best.seeds}{partial}"
    )


def _kind(cell: Cell) -> str:
    """A leader's family, where it is a heuristic or a learner."""
    return {"heuristic": " (a heuristic, no optimisation)", "MARL": " (a learner)"}.get(
        cell.family, ""
    )


def _role(cell: Cell, order: list[Cell]) -> str:
    """What a named method is, when it is a heuristic or the best learner."""
    if cell.family == "heuristic":
        return " (a heuristic, no optimisation)"
    if cell is next((c for c in order if c.family == "MARL"), None):
        return " (the best learner)"
    return ""


def _runner_up(order: list[Cell], leaders: list[Cell]) -> tuple[str, list[Cell]]:
    """The runner-up clause (the best method of the leaders' tier after them, with those
    level with it) and the cells it names."""
    best = leaders[0]
    rest = [c for c in order if c not in leaders and c.tier == best.tier]
    if not rest:
        return "", []
    first = rest[0]
    level = [c for c in rest[1:] if abs(first.ee - c.ee) <= LEVEL * abs(first.ee)]
    group = [first, *level]
    who = " and ".join(f"`{c.label}`{_role(c, order)}" for c in group)
    if len(group) == 1:
        return f"the runner-up {who} is {_below(first, best)}", group
    return f"the runners-up {who}, level with each other, are {_below(first, best)}", group


def scenario_sentence(scen: str, cells: list[Cell], bound: float | None) -> str:
    """What one scenario of one experiment shows (module docstring), as one sentence."""
    order = ranked(cells)
    if not order:
        return f"On `{scen}` no method has a feasible seed: {_names(cells)} are not ranked."
    best = order[0]
    peers = [c for c in order[1:] if c.tier == best.tier and tied(best, c) is True]
    leaders = [best, *peers]
    runner_text, runners = _runner_up(order, leaders)
    bound_text = _bound_clause(best, bound)
    parts = [_head(scen, best, peers) + (f", {bound_text}" if bound_text else ""), runner_text]
    named = [*leaders, *runners]
    heuristic = next((c for c in order if c.family == "heuristic"), None)
    if heuristic is not None and heuristic not in named:
        parts.append(f"the heuristic `{heuristic.label}` is {_below(heuristic, best)}")
    parts.append(_learner_clause(cells, order, named))
    partial = [c for c in order if c.tier == 1 and best.tier == 0]
    if partial:
        parts.append(
            "ranked below every method with all seeds feasible, on their feasible seeds only: "
            + ", ".join(f"`{c.label}` ({c.n_feasible}/{c.n})" for c in partial)
        )
    never = [c for c in cells if c.tier is None]
    if never:
        parts.append(
            "no feasible seed, not ranked: " + ", ".join(f"`{c.label}` (0/{c.n})" for c in never)
        )
    if len(cells) == 1:
        parts.append("it is the only method here")
    return "; ".join(p for p in parts if p) + "."


def _learner_clause(cells: list[Cell], order: list[Cell], named: list) -> str:
    """Where the best learner (MARL family) stands against the best method, unless it is
    ``named`` already (a leader or a runner-up)."""
    learners = [c for c in cells if c.family == "MARL"]
    if not learners:
        return ""
    best = next((c for c in order if c.family == "MARL"), None)
    if best is None:
        return f"no learner has a feasible seed ({_names(learners)})"
    if best in named:
        return ""
    return f"the best learner, `{best.label}`, is {_below(best, order[0])}"


def _bound_value(references: dict, job: dict) -> float | None:
    bound = bound_of(references_of(references, job))
    return None if bound is None else float(bound["value"])


def experiment_lines(exp: str, records, references: dict, scores=None) -> list[str]:
    """The bullets of one open-loop experiment: one per scenario (after a summary line when
    there are many), then the learners against the other families."""
    by_scen = defaultdict(list)
    for r in records:
        by_scen[r.scenario_label].append(r)
    seeds = sorted({len(c) for c in _seed_counts(records).values()})
    n_seeds = str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]} to {seeds[-1]}"
    methods = sorted({r.label for r in records})
    bounds = [_bound_value(references, recs[0].job) for recs in by_scen.values()]
    stored = sum(b is not None for b in bounds)
    bound_note = (
        "no certified bound stored"
        if not stored
        else f"certified bounds stored for {stored} of {len(bounds)}"
    )
    head = (
        f"**{exp}** ({_n(len(by_scen), 'scenario')}, {_n(len(methods), 'method')}, "
        f"{n_seeds} seed{'' if n_seeds == '1' else 's'} each; {bound_note}):"
    )
    sentences = [
        scenario_sentence(scen, cells_of(recs), _bound_value(references, recs[0].job))
        for scen, recs in by_scen.items()
    ]
    lines = [head, ""]
    if len(by_scen) > MANY_SCENARIOS:
        lines.append(f"- {_summary(by_scen)}")
        lines += [f"  - {s}" for s in sentences]
    else:
        lines += [f"- {s}" for s in sentences]
    family_text = family_sentence(exp, scores) if scores is not None else None
    if family_text:
        lines.append(f"- {family_text}")
    return lines + [""]


def _seed_counts(records) -> dict[tuple, list]:
    cells = defaultdict(list)
    for r in records:
        cells[(r.label, r.scenario_label)].append(r)
    return cells


def _summary(by_scen: dict) -> str:
    """Who is best on how many of an experiment's scenarios."""
    wins: dict[str, list[str]] = defaultdict(list)
    for scen, recs in by_scen.items():
        order = ranked(cells_of(recs))
        if not order:
            wins["(no feasible method)"].append(scen)
            continue
        best = order[0]
        leaders = [best] + [c for c in order[1:] if c.tier == best.tier and tied(best, c)]
        key = " = ".join(f"`{c.label}`" for c in leaders)
        wins[key].append(scen)
    parts = [
        f"{who} on {len(scens)} ({', '.join(f'`{s}`' for s in scens)})"
        for who, scens in sorted(wins.items(), key=lambda kv: -len(kv[1]))
    ]
    return f"Best feasible method (or tied leaders) per scenario, of {len(by_scen)}: " + (
        "; ".join(parts) + "."
    )


def _family_groups(labels: dict, scores) -> dict[str, dict[str, np.ndarray]]:
    """A family's runs per task: those of all its methods, pooled as the family table
    pools them (:func:`uavbench.report.comparisons.family_improvement_table`)."""
    pooled: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for label, tasks in labels.items():
        for task, x in tasks.items():
            pooled[scores.family_of(label)][task].extend(np.asarray(x).tolist())
    return {f: {t: np.asarray(v) for t, v in ts.items()} for f, ts in pooled.items()}


def _p_marl_over(groups: dict, other: str) -> tuple[float, float, float]:
    """P(MARL > other) with its interval, computed in the family table's order (names
    sorted) so the numbers are the table's; the reverse order is 1 - P."""
    if "MARL" < other:
        return probability_of_improvement(groups["MARL"], groups[other])
    p, low, high = probability_of_improvement(groups[other], groups["MARL"])
    return 1 - p, 1 - high, 1 - low


def family_sentence(exp: str, scores) -> str | None:
    """Learners against the other families of one experiment, from the P(improvement) of
    the normalised scores; None where the experiment has no learner or only learners."""
    labels = scores.compared().get(exp)
    if not labels:
        return None
    groups = _family_groups(labels, scores)
    others = sorted(f for f in groups if f != "MARL")
    if "MARL" not in groups or not others:
        return None
    verdicts: dict[str, list[str]] = defaultdict(list)
    parts = []
    for other in others:
        p, low, high = _p_marl_over(groups, other)
        if np.isnan(p):
            continue
        parts.append(f"P(MARL > {other}) = {p:.2f} [{low:.2f}, {high:.2f}]")
        verdicts[_verdict(low, high)].append(other)
    if not parts:
        return None
    tasks = len({t for tasks in labels.values() for t in tasks})
    said = " and ".join(
        f"{v} {' and '.join(f'{f} runs' for f in fs)}" for v, fs in verdicts.items()
    )
    return (
        f"Learners against the other families ({_n(tasks, 'task')}; normalised EE, an "
        f"infeasible run scores 0; 95 % CI): {', '.join(parts)}: a MARL run {said}."
    )


def _verdict(low: float, high: float) -> str:
    """What a P(MARL > Y) interval says, as printed (two decimals): below 0.5, above it,
    or across it."""
    low, high = round(low, 2), round(high, 2)
    if high < 0.5:
        return "is reliably beaten by"
    if low > 0.5:
        return "reliably beats"
    return "is not separable from"


# --------------------------------------------------------------------------- closed loop


@dataclass
class LoopCell:
    """One closed-loop method at one disturbance level: EE over its feasible runs (all
    runs when none is feasible), EE retained against its undisturbed runs."""

    label: str
    controller: str
    family: str
    n: int
    n_feasible: int
    ee: float
    low: float
    high: float
    retained: float
    pairs: int
    unsafe: float
    """Mean share of slots with a safety violation, %, over the finished runs."""

    @property
    def feasible(self) -> bool:
        return self.n > 0 and self.n_feasible == self.n


def _loop_cell(label: str, recs, calm, crashed: int) -> LoopCell:
    feasible = [r for r in recs if r.feasible]
    shown = feasible or recs
    mean, low, high = mean_ci([r.ee_bit_per_j for r in shown])
    retained, pairs = robustness._retained(recs, calm)
    first = recs[0]
    controller = (first.stats or {}).get("controller") or first.controller or ""
    return LoopCell(
        label,
        controller,
        robustness.loop_family(first),
        len(recs) + crashed,
        len(feasible),
        mean,
        low,
        high,
        retained,
        pairs,
        float(np.mean([r.safety_violation_pct for r in recs])),
    )


def loop_lines(loop) -> list[str]:
    """Per closed-loop experiment and disturbance, one bullet at its strongest level."""
    cells = robustness.cell_runs(loop)
    failed = Counter(
        (r.experiment, r.label, r.job.get("disturbance"), r.job.get("level"))
        for r in loop
        if not r.ok and r.job.get("disturbance")
    )
    calm = {(e, lab): recs for (e, lab, d, _), recs in cells.items() if d == "none"}
    levels: dict[tuple, set] = defaultdict(set)
    for exp, _, dist, level in cells:
        if dist != "none" and level is not None:
            levels[(exp, dist)].add(level)
    lines = []
    for exp in sorted({e for e, _ in levels}):
        seeds = sorted({len(v) for k, v in cells.items() if k[0] == exp})
        many = "" if seeds == [1] else "s"
        lines += [f"**{exp}** (closed loop, {_span(seeds)} seed{many} per cell):", ""]
        for (e, dist), values in sorted(levels.items()):
            if e != exp:
                continue
            strongest = min(values) if dist in robustness.WEAKER_AT_HIGHER_LEVEL else max(values)
            rows = [
                _loop_cell(k[1], recs, calm.get(k[:2], []), failed.get(k, 0))
                for k, recs in sorted(cells.items())
                if k[0] == exp and k[2] == dist and k[3] == strongest
            ]
            lines.append(f"- {loop_sentence(dist, strongest, len(values), rows)}")
        lines.append("")
    return lines


def _span(counts: list[int]) -> str:
    return str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"


def _kept(row: LoopCell, full: bool = False) -> str:
    """ "keeping 99.1 %" (``full``: "... of its undisturbed EE"), over the seeds paired with a
    feasible undisturbed run."""
    if not row.pairs:
        return "no feasible undisturbed run to compare with"
    over = "" if row.pairs == row.n else f" (over {row.pairs} of {row.n} seeds)"
    what = " of its undisturbed EE" if full else ""
    return f"keeping {fmt(100 * row.retained, 4)} %{what}{over}"


def _state(row: LoopCell) -> str:
    """ "3/3 runs feasible" or "0/3 runs feasible, 39 % unsafe slots"."""
    text = f"{row.n_feasible}/{row.n} runs feasible"
    return text if row.unsafe == 0 else f"{text}, {fmt(row.unsafe, 3)} % unsafe slots"


def _who(row: LoopCell) -> str:
    kind = ", ".join(x for x in (row.controller, row.family) if x)
    return f"`{row.label}` ({kind})" if kind else f"`{row.label}`"


def loop_sentence(dist: str, level: float, n_levels: int, rows: list[LoopCell]) -> str:
    """One disturbance at one level: the leader among the methods with every run feasible
    (or the statistically tied leaders), what the replayed plans keep, the best learner and
    the methods not feasible in every run."""
    unit = robustness.UNITS.get(dist, "")
    text = f"**{dist}** at {fmt(level, 4)} {unit}".rstrip()
    text += f" (the strongest of {n_levels} levels): " if n_levels > 1 else ": "
    ok = sorted((r for r in rows if r.feasible), key=lambda r: -r.ee)
    parts, leaders = [], ok[:1]
    if ok:
        leaders += [r for r in ok[1:] if tied(ok[0], r) is True]
        if len(leaders) > 1:
            who = ", ".join(f"{_who(r)} {_ee(r.ee)} ({_kept(r)})" for r in leaders)
            parts.append(f"{who} lead, statistically tied, with every run feasible")
        else:
            top = ok[0]
            parts.append(
                f"{_who(top)} leads with every run feasible at {_ee(top.ee)} {_ci(top)}, "
                f"{_kept(top, full=True)}"
            )
    elif rows:
        parts.append("no method keeps every run feasible")
    for row in (r for r in rows if r.controller == "replay" and r not in leaders):
        parts.append(
            f"the replayed plan `{row.label}` ({_state(row)}) reaches {_ee(row.ee)}, "
            f"{_kept(row, full=not ok)}"
        )
    marl = [r for r in rows if r.family == "MARL"]
    if marl:
        best = max(marl, key=lambda r: (r.n_feasible, r.ee))
        if best not in leaders:
            parts.append(
                f"the best learner `{best.label}` ({_state(best)}) reaches {_ee(best.ee)}, "
                f"{_kept(best)}"
            )
    bad = [r for r in rows if not r.feasible]
    if bad:
        parts.append(
            "not feasible in every run: "
            + ", ".join(f"`{r.label}` ({r.n_feasible}/{r.n})" for r in bad)
        )
    return text + "; ".join(parts) + "."


# --------------------------------------------------------------------------- warnings, methods


def _message(warning) -> str:
    """A recorded warning as one line: its message (a record's warnings are dicts with
    ``category``, ``message``, ``where`` and ``count``; a plain string is its message)."""
    if isinstance(warning, dict):
        text = warning.get("message") or warning.get("category") or "?"
    else:
        text = warning
    return " ".join(str(text).split())[:160].replace("|", "/")


def warning_lines(records) -> list[str]:
    """The warnings the records carry (``Record.warnings``, where the records have the
    field; raised by a job's solver or libraries), counted per experiment and label."""
    jobs: dict[tuple, list] = defaultdict(list)
    totals = Counter((r.experiment, r.label) for r in records)
    for r in records:
        found = getattr(r, "warnings", None) or []
        if found:
            jobs[(r.experiment, r.label)].append(found)
    if not jobs:
        return ["**Solver warnings**: no job of this store recorded a solver warning.", ""]
    lines = ["**Solver warnings** (raised by a job's solver; the job still finished):", ""]
    for (exp, label), found in sorted(jobs.items()):
        messages = Counter(m for ws in found for m in {_message(w) for w in ws})
        shown = "; ".join(f'"{m}" ({_n(n, "job")})' for m, n in messages.most_common(3))
        more = len(messages) - 3
        lines.append(
            f"- {len(found)} of {_n(totals[(exp, label)], 'job')} of `{label}` in `{exp}`: "
            + shown
            + (f"; and {_n(more, 'other message')}" if more > 0 else "")
            + "."
        )
    return lines + [""]


def method_lines(records) -> list[str]:
    """A table: each method label of the store, its family and what it is."""
    first: dict[str, object] = {}
    for r in records:
        first.setdefault(r.label, r)
    if not first:
        return []
    lines = ["**Methods**:", "", "| method | family | what it is |", "|---|---|---|"]
    for label, r in sorted(first.items()):
        fam = robustness.loop_family(r) if r.controller else family(r.method)
        lines.append(f"| `{label}` | {fam} | {describe(label, r.job)} |")
    return lines + [""]


INTRO = (
    "Written from the records, the stored bounds and the normalised scores below. Methods "
    "are ranked as the EE table ranks them: every seed feasible first, then some seeds "
    "feasible (by the mean EE of those seeds), so an infeasible run never ranks above a "
    "feasible one. Intervals are 95 % bootstrap intervals over seeds; two methods are "
    "called statistically tied when their intervals overlap or their means differ by less "
    f"than {100 * LEVEL:g} %."
)


def markdown(records, loop, references: dict, scores=None) -> str:
    """The "## Findings" section: ``records`` the open-loop records (failed ones too),
    ``loop`` the closed-loop ones, ``references`` problem key -> stored references,
    ``scores`` the :class:`~uavbench.report.comparisons.Scores` of ``records``."""
    ok = ok_records(records)
    lines = ["## Findings", "", INTRO, ""]
    by_exp = defaultdict(list)
    for r in ok:
        by_exp[r.experiment].append(r)
    for exp in sorted(by_exp, key=lambda e: (e != "main", e)):
        lines += experiment_lines(exp, by_exp[exp], references, scores)
    if not ok and not ok_records(loop):
        lines += ['No job of this store finished (see "Failed jobs").', ""]
    lines += loop_lines(loop)
    lines += warning_lines([*records, *loop])
    lines += method_lines([*ok, *ok_records(loop)])
    return "\n".join(lines).rstrip()
