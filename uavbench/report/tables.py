"""Report tables from store records: EE, violations, operation counts, paper vs suite.

Every metric in these tables is a field the shared evaluator wrote into a
record (``record["metrics"]``); nothing here computes EE, coverage or a
violation. Each table is a pandas DataFrame of display strings, rendered to
Markdown by :func:`to_markdown` and to booktabs LaTeX by :func:`to_latex` and
:func:`latex_tables` (:mod:`uavbench.report.latex`, re-exported here).
"""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict
from importlib import resources

import numpy as np
import pandas as pd
from scipy import stats as sstats
from scipy.optimize import linear_sum_assignment

from ..bounds import covers_facts
from ..references import main_bound
from ..store import Record, problem_key, reference_key, references_of, world_seed_of
from .latex import LATEX_PREAMBLE, latex_tables, numeric_column, to_latex  # noqa: F401

GROUP = ("experiment", "label", "scenario_label")


def paper_reference() -> dict:
    """The paper's published numbers (``uavbench/data/paper_reference.json``)."""
    text = resources.files("uavbench").joinpath("data/paper_reference.json").read_text()
    return json.loads(text)


def ok_records(records: list[Record]) -> list[Record]:
    """The finished, successful records."""
    return [r for r in records if r.ok]


def group_records(records: list[Record]) -> dict[tuple, list[Record]]:
    """Records grouped by (experiment, method label, scenario label), in first-seen order."""
    groups: dict[tuple, list[Record]] = defaultdict(list)
    for r in records:
        groups[tuple(r.job[k] for k in GROUP)].append(r)
    return dict(groups)


def mean_ci(values: list[float]) -> tuple[float, float, float]:
    """Mean and 95 % bootstrap CI (percentile, 2000 resamples, fixed seed) over seeds."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if len(x) < 2:
        return mean, math.nan, math.nan
    if np.ptp(x) == 0:
        return mean, mean, mean
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sstats.bootstrap(
            (x,),
            np.mean,
            confidence_level=0.95,
            n_resamples=2000,
            method="percentile",
            random_state=np.random.default_rng(0),
        )
    return mean, float(res.confidence_interval.low), float(res.confidence_interval.high)


def fmt(value: float, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}g}"


def _ee_cell(values) -> str:
    mean, lo, hi = mean_ci(values)
    if math.isnan(lo):
        return f"{mean / 1e6:.3f} (n={len(values)})"
    return f"{mean / 1e6:.3f} [{lo / 1e6:.3f}, {hi / 1e6:.3f}] (n={len(values)})"


def best_known(records: list[Record]) -> dict[str, tuple[float, str]]:
    """Per problem: the highest EE of any feasible run in the store, and its method label."""
    best: dict[str, tuple[float, str]] = {}
    for r in ok_records(records):
        if r.feasible:
            key, ee = problem_key(r.job), r.ee_bit_per_j
            if key not in best or ee > best[key][0]:
                best[key] = (ee, r.label)
    return best


def feasibility_ranks(groups: dict[tuple, list[Record]]) -> dict[tuple, str]:
    """Rank of each (experiment, label, scenario) cell among the cells of its experiment and
    scenario. Cells whose every run is feasible come first, by mean EE; then cells with
    some feasible runs, by the mean EE of those runs, marked ``*``; cells without a
    feasible run are not ranked ("infeasible"). An infeasible run never lifts a cell, and
    cells of equal tier and mean share a rank."""
    tiers: dict[tuple, list] = defaultdict(list)
    for cell, recs in groups.items():
        ees = [r.ee_bit_per_j for r in recs if r.feasible]
        if ees:
            tier = 0 if len(ees) == len(recs) else 1
            tiers[(cell[0], cell[2])].append((tier, -float(np.mean(ees)), cell))
    out = {cell: "infeasible" for cell in groups}
    for entries in tiers.values():
        for tier, neg_mean, cell in entries:  # ties share a rank ("1, 2, 2, 4")
            rank = 1 + sum((t, m) < (tier, neg_mean) for t, m, _ in entries)
            out[cell] = f"{rank}{'*' if tier else ''}"
    return out


def bound_of(refs: dict | None, kind: str | None = None) -> dict | None:
    """The stored bound of ``kind`` (default: the one runs are compared with, the
    reachable or the realised-world bound, :func:`~uavbench.references.main_bound`), or
    None when there is none or it is no reference: a value of -inf certifies that no
    plan of the bound's class is feasible."""
    if refs is None:
        return None
    bound = main_bound(refs) if kind is None else refs["bounds"].get(kind)
    return bound if bound is not None and math.isfinite(bound["value"]) else None


def run_bound(references: dict, record: Record) -> dict | None:
    """The bound a run is compared with (:func:`bound_of`): its own world's where its world
    depends on the seed (:func:`~uavbench.store.references_of`), else its problem's."""
    return bound_of(references_of(references, record.job))


def covered_by(bound: dict | None, r: Record) -> bool:
    """Whether ``bound`` provably covers run ``r`` (:func:`~uavbench.bounds.covers_facts`)."""
    return (
        bound is not None
        and bool(r.plan_facts)
        and covers_facts(bound, r.plan_facts["start_m"], r.plan_facts["min_tx_power_w"], r.feasible)
    )


def _covered(bounds: list[dict | None], recs: list[Record]) -> str:
    if all(b is None for b in bounds):
        return "-"
    n = sum(covered_by(b, r) for b, r in zip(bounds, recs, strict=True))
    return f"{n}/{len(recs)}"


def _bound_cells(bounds: list[dict | None], recs: list[Record]) -> tuple[str, str]:
    """The EE table's bound and EE/bound cells of one cell's runs: of the one bound they
    share, as before; of runs in worlds of their own (a world that depends on the seed),
    the mean of the worlds' bounds and the mean of each run's EE over its own world's
    bound, or "-" unless every run has its bound."""
    first = bounds[0]
    if all(b is first for b in bounds):
        mean_ee = float(np.mean([r.metrics["ee"] for r in recs]))
        cell = "-" if first is None else f"{first['value'] / 1e6:.3f}"
        return cell, _pct_of(mean_ee, first and first["value"])
    if any(b is None for b in bounds):
        return "-", "-"
    values = [b["value"] for b in bounds]
    share = np.mean([r.metrics["ee"] / v for r, v in zip(recs, values, strict=True)])
    n_worlds = len({id(b) for b in bounds})
    return f"{np.mean(values) / 1e6:.3f} (mean of {n_worlds})", f"{100 * share:.1f}"


def _pct_of(value: float, ref: float | None) -> str:
    return "-" if not ref else f"{100 * value / ref:.1f}"


def ee_table(records: list[Record], references: dict[str, dict] | None = None) -> pd.DataFrame:
    """Method x scenario: EE mean and 95 % CI over seeds (n), feasibility and rank, EE over
    the certified reachable bound and over the best known feasible EE, coverage,
    violations, validity, time. ``references``: problem key -> stored references."""
    references = references or {}
    groups = group_records(ok_records(records))
    ranks = feasibility_ranks(groups)
    best = best_known(records)
    rows = []
    for (exp, label, scen), recs in groups.items():
        m = [r.metrics for r in recs]
        st = [r.stats for r in recs]
        key = problem_key(recs[0].job)
        bounds = [run_bound(references, r) for r in recs]
        bound_cell, of_bound = _bound_cells(bounds, recs)
        mean_ee = float(np.mean([x["ee"] for x in m]))
        rows.append(
            {
                "experiment": exp,
                "method": label,
                "scenario": scen,
                "EE (Mbit/J) [95% CI] (n)": _ee_cell([x["ee"] for x in m]),
                "feasible": f"{sum(bool(x.get('feasible')) for x in m)}/{len(m)}",
                "rank": ranks[(exp, label, scen)],
                "bound (Mbit/J)": bound_cell,
                "EE/bound (%)": of_bound,
                "certified": _covered(bounds, recs),
                "EE/best (%)": _pct_of(mean_ee, best.get(key, (None,))[0]),
                "coverage (%)": fmt(100 * np.mean([x["coverage"] for x in m]), 4),
                "unsafe slots (%)": fmt(np.mean([x["safety_violation_pct"] for x in m])),
                "rate viol. (%)": fmt(np.mean([x["rate_violation_pct"] for x in m])),
                "valid": f"{sum(bool(x['valid']) for x in m)}/{len(m)}",
                "offline (s)": fmt(np.mean([offline_s(s) for s in st])),
                "online (s)": fmt(np.mean([s["wall_online_s"] for s in st])),
            }
        )
    return pd.DataFrame(rows)


def offline_s(stats: dict) -> float:
    """A run's offline time, s: the job's ``wall_offline_s`` plus, for a learner, the
    training its policy had before the job (``train_wall_s_earlier``: another job or
    session trained it, and the checkpoint kept its wall time), so a job that loaded a
    cached policy shows what the training cost, not the load. Records older than that
    field: a loaded policy (``policy_source`` cache) adds its whole ``train_wall_s``, a
    resumed one what the job's offline time does not already cover."""
    own = float(stats["wall_offline_s"])
    if "train_wall_s" not in stats:
        return own
    earlier = stats.get("train_wall_s_earlier")
    if earlier is None:
        source, total = stats.get("policy_source"), float(stats["train_wall_s"])
        earlier = {"cache": total, "resumed": max(0.0, total - own)}.get(source, 0.0)
    return own + float(earlier)


def violation_table(records: list[Record]) -> pd.DataFrame:
    """Violations by kind, mean over seeds: % of slots (collision, threat, bounds), % user-slots."""
    rows = []
    for (exp, label, scen), recs in group_records(ok_records(records)).items():
        m = [r.metrics for r in recs]
        t = [r.dims["n_slots"] for r in recs]

        def pct(name, m=m, t=t):
            return fmt(np.mean([100 * x[name] / n for x, n in zip(m, t, strict=True)]))

        rows.append(
            {
                "experiment": exp,
                "method": label,
                "scenario": scen,
                "collision (% slots)": pct("collision_slots"),
                "threat (% slots)": pct("threat_slots"),
                "bounds (% slots)": pct("bounds_slots"),
                "any safety (% slots)": fmt(np.mean([x["safety_violation_pct"] for x in m])),
                "rate (% user-slots)": fmt(np.mean([x["rate_violation_pct"] for x in m])),
                "dynamics (UAV-slots)": fmt(np.mean([x["dynamics_violations"] for x in m])),
                "accel. (UAV-slots)": fmt(np.mean([x.get("accel_violations", 0) for x in m])),
                "max accel. (m/s^2)": fmt(_max(x.get("max_accel_mps2") for x in m)),
                "max turn (deg)": fmt(_max(x.get("max_heading_change_deg") for x in m)),
            }
        )
    return pd.DataFrame(rows)


def _max(values) -> float:
    """Largest of the known values (NaN when none is known)."""
    known = [float(v) for v in values if v is not None]
    return max(known) if known else math.nan


def best_certified(records: list[Record], references: dict[str, dict]):
    """Per problem with stored bounds (per world seed where its world depends on the seed,
    by :func:`~uavbench.store.reference_key`): the highest EE of a run its bound
    covers (feasible, from the bound's start, powers at or above its floor), its label."""
    best: dict[str, tuple[float, str]] = {}
    for r in ok_records(records):
        key = reference_key(references, r.job)
        if covered_by(bound_of(references.get(key)), r):
            ee = r.ee_bit_per_j
            if key not in best or ee > best[key][0]:
                best[key] = (ee, r.label)
    return best


def world_bounds(group: list[Record], references: dict[str, dict]) -> dict[int, tuple]:
    """World seed -> (world key, bound value) of the worlds an instance's runs flew, where
    every run's world has a bound of its own (a world that depends on the seed); else {}."""
    out = {}
    for r in group:
        key = reference_key(references, r.job)
        bound = bound_of(references.get(key))
        if key == problem_key(r.job) or bound is None:
            return {}
        out[world_seed_of(r.job)] = (key, bound["value"])
    return out


def certified_share(worlds: dict[int, tuple], certified: dict) -> float | None:
    """The mean over the worlds of their best certified EE over their bound (None when a
    world has no certified run): the tier rule's best certified / bound, per world."""
    shares = [certified[key][0] / value for key, value in worlds.values() if key in certified]
    return float(np.mean(shares)) if len(shares) == len(worlds) else None


def _bound_wall(refs: dict) -> str:
    """The bound's computation time, s; for a bound shipped with the package (copied into
    the store, not computed by this run) the time it took when it was computed, marked."""
    wall = fmt(main_bound(refs)["details"].get("wall_s"))
    return f"{wall} (shipped)" if refs.get("shipped") else wall


def gap_table(records: list[Record], references: dict[str, dict], labels: dict[str, str], loop=()):
    """Per problem with stored bounds (per world seed of a world that depends on the seed):
    the certified bounds, the best EE of a run the bounds cover (and who found it), and the
    optimality gap 1 - that EE / reachable (or realised) bound. ``labels``: problem (or
    world) key -> scenario label. The closed-loop runs ``loop`` count on the rows of their
    own world (a world that depends on the seed); a problem's row counts ``records``."""
    own = [r for r in loop if reference_key(references, r.job) != problem_key(r.job)]
    best = best_certified([*records, *own], references)
    realised = any("realised" in refs["bounds"] for refs in references.values())
    rows = []
    for key, refs in references.items():
        b = refs["bounds"]
        ee, who = best.get(key, (None, "-"))
        reach = main_bound(refs)["value"]
        row = {
            "scenario": labels.get(key, refs.get("label", "?")),
            "single-user (Mbit/J)": f"{b['single-user']['value'] / 1e6:.3f}",
            "static (Mbit/J)": _mbit(b.get("static"), 4),
            "reachable (Mbit/J)": _mbit(b.get("reachable"), 4),
        }
        if realised:  # a changing world's bound (SPEC 11), a column only when there is one
            row["realised (Mbit/J)"] = _mbit(b.get("realised"), 4)
        rows.append(
            {
                **row,
                "best certified (Mbit/J)": "-" if ee is None else f"{ee / 1e6:.4f}",
                "found by": who,
                "gap (%)": "-" if ee is None else f"{100 * (1 - ee / reach):.2f}",
                "bound wall (s)": _bound_wall(refs),
            }
        )
    return pd.DataFrame(rows)


def _mbit(bound: dict | None, digits: int) -> str:
    return "-" if bound is None else f"{bound['value'] / 1e6:.{digits}f}"


# --------------------------------------------------------------------------- operation counts

MEASURED_COLUMNS = (
    ("FLOPs per decision", ("actor_flops_per_decision",)),
    ("offline FLOPs", ("offline_flops_est",)),
    ("particle evals", ("particle_evals",)),
    ("link evals", ("link_evals",)),
    ("solver iterations", ("ipopt_iterations", "sca_iterations")),
    ("function evals", ("evals_f",)),
    ("convex solves", ("clarabel_solves",)),
)
"""The measured operation counts, one named numeric column each: (header, the op_counts
keys that fill it, first found)."""


def ops_table(records: list[Record]) -> pd.DataFrame:
    """Per method on its first scenario: the paper's formula evaluated for the run (by the
    method's spec, at run time) beside the paper's numbers and the measured counts."""
    ref = paper_reference()["operations"]
    rows, seen = [], set()
    for (_, label, scen), recs in group_records(ok_records(records)).items():
        if label in seen:
            continue
        seen.add(label)
        st = recs[0].stats
        formula, paper_key = st["formula_ops"], st["paper_ops_key"]
        counts = st["op_counts"]
        row = {
            "method": label,
            "scenario": scen,
            "formula offline (ops)": fmt(formula.get("offline")),
            "formula online (ops)": fmt(formula.get("online")),
            "paper offline (ops)": fmt(ref.get(f"{paper_key}_offline")) if paper_key else "-",
            "paper online (ops)": fmt(ref.get(f"{paper_key}_online")) if paper_key else "-",
        }
        for header, keys in MEASURED_COLUMNS:
            value = next((counts[k] for k in keys if _is_number(counts.get(k))), None)
            row[header] = "-" if value is None else fmt(value)
        row["online (s/slot)"] = fmt(st["online_per_slot_s"])
        rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- paper vs suite

PAPER_ROWS = [
    # (paper key, description, experiment, method, init, scenario label)
    ("matd3_takm", "MATD3 + TAKM (paper: best training episode)", "main", "matd3", "takm", "paper"),
    (
        "matd3_test_same_users",
        "MATD3 + TAKM test, same users (rng 1)",
        "main",
        "matd3",
        "takm",
        "paper",
    ),
    ("maddpg_takm", "MADDPG + TAKM", "main", "maddpg", "takm", "paper"),
    ("matd3_preplace", "MATD3 + pre-placement only", "main", "matd3", "preplace", "paper"),
    ("matd3_random", "MATD3 + random pre-placement", "main", "matd3", "random", "paper"),
    ("matd3_ckm", "MATD3 + CKM", "main", "matd3", "ckm", "paper"),
    ("opso", "OPSO", "main", "opso", None, "paper"),
    ("gpso", "GPSO", "main", "gpso", None, "paper"),
    ("matd3_threat_set2", "MATD3, threat set 2", "threats-2", "matd3", "takm", "threats-2"),
]
"""Rows of the paper-vs-suite table; a learner row matches jobs by method and ``init``."""

INCONSISTENCIES = [
    "Propulsion formula (14) lacks the inner square root of the induced term; the suite "
    "uses Zeng et al. (2019) (SPEC 4).",
    "The CKM-to-threat table gives 151.31 m for cluster 3, but its centroid (909.04, 1145) "
    "is 363 m from threat 1's centre (550, 1200); both put it inside the 500 m zone.",
    "The text says UAV 2 ends up serving 187 users; the table says 183.",
    "The learning-rate symbol clashes with the LoS loss gamma and the discount is called "
    "alpha; the suite uses lr and gamma.",
    "The paper's EE figures are the best training episode (std over its slots); the suite "
    "reports the noise-free rollout of the final policy, mean and CI over seeds.",
]


OPSO_FINDING = (
    "OPSO (power free) cannot beat GPSO (every power at P_max) by the paper's margin "
    "inside the paper's own model: on `paper`, lowering the transmit power below P_max "
    "lowers EE{measured}, so the best powers are P_max, GPSO's, and OPSO can at best tie "
    "GPSO there (its search space contains GPSO's answer: its swarm is seeded with the "
    "all-P_max particle); the paper's OPSO {opso:.2e} vs. GPSO {gpso:.2e} bit/J gap cannot "
    "be reproduced."
)


def inconsistencies(power_sweep: dict | None = None) -> list[str]:
    """The paper's known inconsistencies, with the OPSO-vs-GPSO finding measured on the
    stored power sweep of ``paper`` when there is one."""
    measured = ""
    if power_sweep:
        frac = [round(f, 6) for f in power_sweep["fractions"]]
        ee = dict(zip(frac, power_sweep["ee"], strict=True))
        cov = dict(zip(frac, power_sweep["coverage"], strict=True))
        if 1.0 in ee:
            parts = [
                f"{f:g} P_max gives {100 * (ee[f] / ee[1.0] - 1):+.1f} % EE "
                f"({100 * cov[f]:.1f} % coverage)"
                for f in (0.9, 0.5)
                if f in ee
            ]
            measured = f" (loiter plan on `paper`: {', '.join(parts)}; power-sweep figure)"
    ee_paper = paper_reference()["ee_bit_per_joule"]
    finding = OPSO_FINDING.format(measured=measured, opso=ee_paper["opso"], gpso=ee_paper["gpso"])
    return [*INCONSISTENCIES, finding]


REALISED_TEXT = (
    " A scenario whose world changes (SPEC 11) has, in place of static and reachable, the "
    "**realised**-world bound: the reachable bound slot by slot on the users, threats and "
    "fleet of the one world every run of it flies, closed loop included; its gap is to it."
)
"""Added to :data:`GAP_TEXT` when some problem has a realised-world bound."""
GAP_TEXT = (
    'Certified upper bounds on the EE of a class of plans (docs/model.md, "EE upper '
    'bounds"), computed once per problem and stored in `bounds/`: **single-user** holds '
    "for any plan; **static** and **reachable** for the feasible plans that start from the "
    "TAKM deployment with every transmit power at or above the bound's power floor (1/8 "
    "P_max by default). The bounds ignore an acceleration limit (a constraint only removes "
    "plans), so a problem with one shares the bound of the same problem without. "
    "**best certified** is the highest EE of a run in this store that the bounds cover "
    "(a run from another start, such as a learner's random or pre-placed initialisation, "
    "or with a power below the floor, is not compared with them); **gap** = 1 - best "
    "certified / reachable: no covered plan beats the best certified one by more than that. "
    "**bound wall** is the time the bound took to compute; *(shipped)* marks a bound that "
    "ships with the package (`uavbench/data/bounds`, keyed by everything the bound reads) "
    "and was copied into the store instead of computed: its time is that of the machine "
    "that computed it."
)


def _find(records, exp, method, init, scen):
    """OK records of ``method`` (with ``init`` in its settings) on scenario label ``scen``,
    from experiment ``exp`` when it has any, else from any experiment."""
    hits = [
        r
        for r in records
        if r.method == method
        and r.scenario_label == scen
        and (init is None or r.stats["settings"].get("init") == init)
    ]
    preferred = [r for r in hits if r.experiment == exp]
    return preferred or hits


def paper_table(records: list[Record], deployment_facts: dict | None = None) -> pd.DataFrame:
    """The paper's published numbers beside the suite's, with the ratio suite / paper."""
    ref = paper_reference()
    ee_ref = ref["ee_bit_per_joule"]
    ok = ok_records(records)
    rows = []
    for key, text, exp, method, init, scen in PAPER_ROWS:
        rows.append(
            _paper_row(text, ee_ref[key], _find(ok, exp, method, init, scen), "EE (Mbit/J)")
        )
    for seed, value in ee_ref["matd3_test_unseen_users"].items():
        recs = _find(ok, "unseen-users", "matd3", "takm", f"paper-u{seed}")
        rows.append(
            _paper_row(f"MATD3 test, unseen users (rng {seed})", value, recs, "EE (Mbit/J)")
        )
    if deployment_facts:
        clus = ref["clustering"]
        rows.append(
            {
                "quantity": "Algorithm 2 fleet size M (K = 400)",
                "paper": "4",
                "suite": str(deployment_facts["n_uavs"]),
                "ratio": "-",
            }
        )
        sizes = in_paper_order(
            deployment_facts["takm"]["centroids_m"],
            deployment_facts["takm_sizes"],
            clus["takm_centroids"],
        )
        rows.append(
            {
                "quantity": "TAKM users per cluster (in the paper's cluster order)",
                "paper": "/".join(map(str, clus["takm_users"])),
                "suite": "/".join(map(str, sizes)),
                "ratio": "-",
            }
        )
        rows.append(
            {
                "quantity": "CKM cluster 3 to threat 1 (m)",
                "paper": "151.31 (363 from its centroid)",
                "suite": fmt(deployment_facts["ckm_threat1_m"], 4),
                "ratio": "-",
            }
        )
        rows.append(
            {
                "quantity": "TAKM cluster 3 to threat 1 (m)",
                "paper": "510",
                "suite": fmt(deployment_facts["takm_threat1_m"], 4),
                "ratio": "-",
            }
        )
    return pd.DataFrame(rows)


def in_paper_order(centroids_m, sizes, paper_centroids_m) -> list[int]:
    """``sizes`` of the suite's clusters listed in the order of the paper's clusters: each
    paper centroid matched to one suite centroid by least total distance (the suite's UAV
    order is the Hungarian launch matching's, which with one launch point is arbitrary)."""
    ours, theirs = np.asarray(centroids_m, float), np.asarray(paper_centroids_m, float)
    if ours.shape != theirs.shape:
        return list(sizes)
    cost = np.linalg.norm(theirs[:, None, :] - ours[None, :, :], axis=-1)
    paper_idx, suite_idx = linear_sum_assignment(cost)
    return [int(sizes[j]) for _, j in sorted(zip(paper_idx, suite_idx, strict=True))]


def _paper_row(text, paper_value, recs, unit):
    if not recs:
        return {
            "quantity": f"{text}: {unit}",
            "paper": f"{paper_value / 1e6:.3f}",
            "suite": "not run",
            "ratio": "-",
        }
    mean = float(np.mean([r.ee_bit_per_j for r in recs]))
    return {
        "quantity": f"{text}: {unit}",
        "paper": f"{paper_value / 1e6:.3f}",
        "suite": f"{mean / 1e6:.3f}",
        "ratio": f"{mean / paper_value:.2f}",
    }


# --------------------------------------------------------------------------- rendering


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (pipes in cells escaped)."""
    if df.empty:
        return "_(no rows)_\n"
    cols = [str(c) for c in df.columns]

    def cell(v):
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
