"""``python -m uavbench report DIR``: REPORT.md, tables.tex, index.html and figures from a
results store.

Reads only the store: metrics come from the records the shared evaluator
wrote, deployments from the records, plans from the stored ``.npz`` files.
Scenarios are re-loaded from the job specification (they are deterministic)
for the user positions on maps and trajectories, and their content hash is
checked against the one recorded at run time.
"""

from __future__ import annotations

import datetime as dt
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from .. import store
from ..atomic import commit_texts
from ..freshness import stale_record
from ..plan import Plan
from ..scenario import load_scenario
from ..tuned import is_tuned, read_all_tuned
from . import anytime as anytime_report
from . import comparisons, figures, findings, robustness, tables
from . import hard as hard_report
from . import html as html_page
from . import pool as pool_report
from . import prediction as prediction_report
from . import tuning as tuning_report

ROBUSTNESS_MARK = "<!-- robustness -->"
TUNING_MARK = "<!-- tuning -->"
ANYTIME_MARK = "<!-- anytime -->"

COLUMNS = """\
Columns: **EE** is the plan's energy efficiency, the mean over slots of sum-rate / fleet
power (paper eq. 16), in Mbit/J, mean over seeds with a 95 % percentile-bootstrap
confidence interval (2000 resamples; none for one seed) and the number of seeds n;
**feasible** counts the runs with every user at R_min in every slot and no safety or
dynamics violation (SPEC 10); **rank** orders the methods of one experiment and
scenario: methods whose every run is feasible by mean EE, then methods with some
feasible runs by the mean EE of those runs (marked *; the EE column is the mean of all
runs, so a * cell can rank above one with a higher EE); methods without a feasible run
are not ranked, and equal means share a rank; the EE interval is a percentile bootstrap
of the mean, which undercovers at few seeds (at n = 2 it spans the two runs); **bound**
is the problem's certified reachable EE upper bound (see "Optimality gap"), **EE/bound**
the mean EE over it, and **certified** the runs the bound provably covers (feasible,
from the TAKM start, every power at or above the bound's power floor; for the other
runs EE/bound compares, it does not certify, and may exceed 100 %); **EE/best** is
the mean EE over the best feasible EE any run in this store reached on the same problem;
**coverage** is the mean share of users with R_k >= R_min; **unsafe slots** the share of
slots with any collision, threat or bounds violation; **rate viol.** the share of
user-slots below R_min; **valid** counts seeds whose plan respects the speed, power and
acceleration limits; **offline** is training or compilation time (a learner's policy:
its training wall time from the checkpoint, also where the job loaded a policy another
job or session trained) and **online** the time to decide the episode's plan, in
seconds, on the machine that ran the job.
"""


def build_report(root: str | Path, pdf: bool = False) -> dict:
    """Write REPORT.md, tables.tex, tables/*.tex and figures/*.png under ``root``."""
    root = Path(root)
    every, tuned, superseded = _gather_records(root)
    records = [r for r in every if not r.controller]  # the static benchmark
    loop = [r for r in every if r.controller]  # the closed-loop track
    fig_dir = root / "figures"
    tex_dir = root / "tables"
    tex_dir.mkdir(parents=True, exist_ok=True)
    facts = _deployment_facts(root)
    references, labels = problem_references(root)
    scores = comparisons.normalised_scores(records, references)
    runs = anytime_report.anytime_runs(records + loop, references)
    named = _named_tables(records, loop, tuned, facts, references, labels, scores, runs)
    texts = _latex_texts(named, tex_dir)
    figs, captions = _figures(records, facts, fig_dir, pdf)
    figs += _power_sweep_figure(references, labels, fig_dir, pdf, captions)
    figs += _profile_figures(scores, fig_dir, pdf, captions)
    figs += _robustness_figure(loop, fig_dir, pdf, captions)
    findings_md = findings.markdown(records, loop, references, scores)
    figs += anytime_report.anytime_figures(runs, fig_dir, pdf, captions)
    parts = (root, every, named, figs, _paper_sweep(references), scores, captions, superseded)
    md = _markdown(*parts, findings_md=findings_md)
    md = md.replace(ROBUSTNESS_MARK, _robustness_markdown(named, robustness.sentences(loop)))
    anytime_md = anytime_report.anytime_lines(named, anytime_report.leader_sentences(runs))
    md = md.replace(ANYTIME_MARK + "\n", "".join(f"{line}\n" for line in anytime_md))
    md = md.replace(TUNING_MARK, tuning_report.markdown(records, tuned))
    page = html_page.render(
        f"uavbench report: {root.name}",
        _provenance_line(root, every, superseded),
        named,
        figs,
        captions,
        findings_md=findings_md,
    )
    return _commit_report(root, texts, page, md, figs)


def _gather_records(root: Path) -> tuple[list, list[dict], int]:
    """(the store's records less a superseded tuning's, the tuned files, how many of the
    records were left out as superseded)."""
    every = store.load_records(root)
    if not every:
        raise store.StoreError(f"{root}: the store holds no finished jobs")
    tuned = read_all_tuned(root)
    every, superseded = _current_tunings(every, tuned)
    return every, tuned, superseded


def _named_tables(records, loop, tuned, facts, references, labels, scores, runs) -> dict:
    """Table name -> (its data frame, its caption), in the report's order (``runs``: the
    anytime runs, :func:`~uavbench.report.anytime.anytime_runs`)."""
    named = {
        "ee": (tables.ee_table(records, references), "Energy efficiency by method and scenario"),
        "gap": (
            tables.gap_table(records, references, labels, loop),
            "Certified EE upper bounds and the optimality gap of the best certified plan",
        ),
        "iqm": (
            comparisons.iqm_table(scores),
            "Interquartile mean of the normalised EE per experiment (stratified bootstrap 95 % CI)",
        ),
        "improvement-learners": (
            comparisons.learner_improvement_table(scores),
            "The learner comparison: probability of improvement P(X > Y) per experiment",
        ),
        "improvement-families": (
            comparisons.family_improvement_table(scores),
            "Learners against solvers: probability of improvement P(X > Y) between method "
            "families per experiment",
        ),
        "violations": (tables.violation_table(records), "Constraint violations by kind"),
        "operations": (tables.ops_table(records), "Operation counts: paper formulas and measured"),
        "paper": (tables.paper_table(records, facts), "The paper's numbers beside the suite's"),
    }
    for dist, df in robustness.disturbance_tables(loop).items():
        named[f"robustness-{dist}"] = (df, f"Closed loop under {dist}: the method at each level")
    named |= _pool_tables(records + loop, references)
    named |= hard_report.hard_tables(records + loop, references)
    named |= anytime_report.anytime_tables(runs)
    if tuned:
        named["tuning"] = (
            tuning_report.tuning_table(records, tuned),
            "Equal tuning budgets: default and tuned budgets on held-out layouts and seeds",
        )
    return named


def _pool_tables(records, references) -> dict:
    """The pool's tables (uavbench.report.pool), when the store holds a pool."""
    rows = pool_report.instance_rows(records, references)
    if not rows:
        return {}
    out = {
        "pool-tiers": (pool_report.tier_table(rows), "Generated instances per family and tier"),
        "pool": (
            pool_report.pool_table(rows),
            "Every generated instance: knobs, tier, bound, best",
        ),
    }
    features = pool_report.feature_table(rows, records)
    if len(features):
        out["pool-features"] = (
            features,
            "Dynamic families: the replayed offline plan against the best closed-loop controller",
        )
    return out


def _latex_texts(named: dict, tex_dir: Path) -> list[tuple[Path, str]]:
    """(tables/<name>.tex, its LaTeX) per named table; a table too wide for a two-column
    page is split into parts (latex.SPLITS)."""
    return [
        (tex_dir / f"{name}.tex", tables.latex_tables(name, df, caption))
        for name, (df, caption) in named.items()
    ]


def _power_sweep_figure(references, labels, fig_dir: Path, pdf: bool, captions: dict) -> list:
    """The loiter plan's power sweep per problem with stored bounds; adds its caption."""
    names = defaultdict(list)  # problems sharing a bound file share one sweep line
    for key, refs in references.items():
        names[refs["key"]].append(labels.get(key, key))
    sweeps = {" = ".join(names[r["key"]]): r["power_sweep"] for r in references.values()}
    if not sweeps:
        return []
    written = figures.power_sweep(sweeps, fig_dir / "power_sweep.png", pdf)
    captions["power_sweep"] = (
        "EE of the loiter plan against its transmit power, per problem with stored "
        "bounds (one deterministic plan each)."
    )
    return written


def _profile_figures(scores, fig_dir: Path, pdf: bool, captions: dict) -> list:
    """One performance-profile figure per compared experiment; adds their captions."""
    written = []
    for exp, by_method in scores.compared().items():
        tau = comparisons.profile_grid(by_method)
        curves = comparisons.profile_curves(by_method, tau)
        path = fig_dir / f"performance_profiles__{exp}.png"
        written += figures.performance_profiles(curves, tau, path, pdf, title=exp)
        captions[path.stem] = (
            f"Performance profiles of `{exp}`: the share of runs whose normalised EE exceeds "
            "each threshold, with 95 % stratified-bootstrap bands (runs and tasks in the legend)."
        )
    return written


def _robustness_figure(loop, fig_dir: Path, pdf: bool, captions: dict) -> list:
    """The closed loop's EE and unsafe slots per disturbance level; adds its caption."""
    loop_curves = robustness.curves(loop)
    if not loop_curves:
        return []
    written = figures.robustness(
        loop_curves, fig_dir / "robustness.png", pdf, units=robustness.UNITS
    )
    n = sorted({len(r) for r in robustness.cell_runs(loop).values()})
    captions["robustness"] = (
        "Closed loop: EE and unsafe slots against each disturbance's level, the mean "
        f"over {_span(n)} run(s) per point with its 95 % bootstrap band; level 0 is "
        "the method undisturbed (`calm` on the compute axis, whose processors go from "
        "the fastest to the slowest), and a hollow marker a level where not every run "
        "is feasible."
    )
    return written


def _commit_report(root: Path, texts: list, page: str, md: str, figs: list) -> dict:
    """Move the tables, the page and the report into place together, REPORT.md last."""
    texts = texts + [
        (root / "tables.tex", "\n".join(t for _, t in texts)),
        (root / "index.html", page),
        (root / "REPORT.md", md),
    ]
    commit_texts(texts)
    return {
        "report": root / "REPORT.md",
        "tables": root / "tables.tex",
        "html": root / "index.html",
        "figures": figs,
    }


PAPER_SPEC = {"scenario": "paper", "user_seed": None, "overrides": None, "n_uavs": None}
"""The unmodified ``paper`` problem, whose clustering facts the paper table compares."""


def _deployment_facts(root: Path) -> dict | None:
    """Clustering facts of the paper scenario, from the deployments the runner stored."""
    facts = next((f for f in store.read_scenario_facts(root) if f["spec"] == PAPER_SPEC), None)
    if facts is None:
        return None
    sc = load_scenario("paper")
    if sc.hash != facts["scenario_hash"]:
        raise store.StoreError(
            f"{root}: scenario 'paper' changed since the run (hash "
            f"{facts['scenario_hash']} -> {sc.hash}); re-run the jobs"
        )
    takm, ckm = facts["takm"], facts["ckm"]

    def nearest_threat1(dep):
        return float(min(row[0] for row in dep["threat_distance_m"]))

    return {
        "n_uavs": takm["n_uavs"],
        "takm_sizes": takm["cluster_sizes"],
        "takm_threat1_m": nearest_threat1(takm),
        "ckm_threat1_m": nearest_threat1(ckm),
        "scenario": sc,
        "takm": takm,
        "ckm": ckm,
    }


def problem_references(root: Path) -> tuple[dict[str, dict], dict[str, str]]:
    """(problem key -> its stored references, problem key -> scenario label), from the
    scenario facts' bound keys; problems without a stored bound file are left out. A world
    that depends on the seed has them per world seed, under :func:`store.world_key`."""
    refs = store.read_references(root)
    found, labels = {}, {}
    for f in store.read_scenario_facts(root):
        for key, (label, bkey) in store.facts_bound_keys(f).items():
            labels[key] = label
            if bkey in refs:
                found[key] = refs[bkey]
    return found, labels


def _paper_sweep(references: dict[str, dict]) -> dict | None:
    """The power sweep of the unmodified ``paper`` problem, if stored."""
    refs = references.get(store.problem_key(PAPER_SPEC))
    return None if refs is None else refs["power_sweep"]


def _scenario_of(record):
    job = record.job
    sc = load_scenario(
        job["scenario"], user_seed=job.get("user_seed"), overrides=job.get("overrides")
    )
    recorded = record.provenance.get("scenario_hash")
    if recorded and recorded != sc.hash:
        raise store.StoreError(
            f"{record.key}: scenario {job['scenario']!r} changed since the run "
            f"(hash {recorded} -> {sc.hash}); re-run the job"
        )
    return sc


def _figures(records, facts: dict | None, fig_dir: Path, pdf: bool) -> tuple[list, dict]:
    """The figures and, per figure stem, a caption saying what it shows and how many runs
    it rests on."""
    ok = tables.ok_records(records)
    written: list[Path] = []
    captions: dict[str, str] = {}
    if facts:
        written += figures.deployment_map(
            facts["scenario"],
            facts["takm"]["centroids_m"],
            facts["ckm"]["centroids_m"],
            fig_dir / "deployment.png",
            pdf,
        )
        captions["deployment"] = "Users, threat zones with their margins, CKM and TAKM centroids."
    by_scen = defaultdict(list)
    for r in ok:  # a pool's hundreds of instances get its tables, not three maps each
        if not pool_report.in_pool(r):
            by_scen[(r.experiment, r.scenario_label)].append(r)
    for (exp, scen), recs in by_scen.items():
        stem = f"{exp}__{scen}"
        first = {}
        for r in sorted(recs, key=lambda r: r.seed):
            first.setdefault(r.label, r)
        seeds = _per_method({lab: r.seed for lab, r in first.items()})
        where = f"`{exp}` on `{scen}`"
        captions[f"trajectories__{stem}"] = f"Trajectories, {where}: one run, {seeds}."
        captions[f"rates__{stem}"] = f"Final user rates against R_min, {where}: one run, {seeds}."
        plans = {lab: Plan.load(r.path / store.PLAN) for lab, r in first.items()}
        written += figures.trajectories(
            _scenario_of(next(iter(first.values()))),
            plans,
            fig_dir / f"trajectories__{stem}.png",
            pdf,
        )
        rates = {lab: np.asarray(r.final_rates_bps) for lab, r in first.items()}
        r_min = next(iter(first.values())).r_min_bps
        written += figures.rate_distribution(rates, r_min, fig_dir / f"rates__{stem}.png", pdf)
        series = defaultdict(list)
        for r in recs:
            series[r.label].append(r.per_slot["ee"])
        mean_series = {lab: np.mean(v, axis=0) for lab, v in series.items()}
        written += figures.ee_per_slot(mean_series, fig_dir / f"ee_per_slot__{stem}.png", pdf)
        counts = _per_method({lab: len(v) for lab, v in series.items()}, "runs")
        captions[f"ee_per_slot__{stem}"] = f"EE per slot, {where}: the mean over {counts}."
    learning, iterative = curve_sets([r for r in ok if not pool_report.in_pool(r)])
    if learning:
        written += figures.learning_curves(learning, fig_dir / "learning_curves.png", pdf)
        captions["learning_curves"] = (
            f"Training curves: {len(learning)} training run(s), each drawn once."
        )
    if iterative:
        main = {k: v for k, v in iterative.items() if k.split("/")[1] in ("paper", "tiny")}
        written += figures.convergence(main or iterative, fig_dir / "convergence.png", pdf)
        captions["convergence"] = (
            f"Convergence of the iterative solvers: {len(main or iterative)} run(s), the EE "
            "(Mbit/J) of each iteration; a step's predicted gain, where logged, on the "
            "right axis."
        )
    for exp, xlabel in (
        ("user-sweep", "scenario (users, fleet)"),
        ("altitude-sweep", "altitude scenario"),
        ("reward-ablation", "reward weights"),
    ):
        pts = defaultdict(list)
        groups = tables.group_records([r for r in ok if r.experiment == exp])
        for (_, label, scen), recs in groups.items():
            pts[label].append((scen, float(np.mean([r.ee_bit_per_j for r in recs]))))
        if pts:
            written += figures.sweep(pts, xlabel, fig_dir / f"sweep__{exp}.png", pdf)
            n = sorted({len(recs) for recs in groups.values()})
            captions[f"sweep__{exp}"] = (
                f"`{exp}`: mean EE of each method per scenario, over {_span(n)} run(s) each."
            )
    return written, captions


def _dropped_text(dropped: list[str]) -> str:
    if not dropped:
        return ""
    return (
        " Left out for want of a reference (no bound stored and no feasible run): "
        + ", ".join(f"`{t}`" for t in dropped)
        + "."
    )


def _per_method(values: dict[str, int], noun: str = "seed") -> str:
    """ "seed 0 of each method" when all agree, else "seed 0 (gpso), 1 (nlp)"; with
    noun "runs": "5 runs of each method" or "5 (gpso), 1 (nlp) runs"."""
    distinct = set(values.values())
    if noun == "runs":
        if len(distinct) == 1:
            return f"{distinct.pop()} runs of each method"
        return ", ".join(f"{v} ({lab})" for lab, v in values.items()) + " runs"
    if len(distinct) == 1:
        return f"{noun} {distinct.pop()} of each method"
    return f"{noun} " + ", ".join(f"{v} ({lab})" for lab, v in values.items())


def _span(counts: list[int]) -> str:
    """``[5]`` -> "5", ``[3, 4, 5]`` -> "3 to 5"."""
    return str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"


def curve_sets(records) -> tuple[dict, dict]:
    """(learning curves, iteration curves) of the records, each training drawn once: a
    policy rolled out on another scenario carries its training run's curves (the same
    file content), which are kept once and named by the training scenario."""
    learning, iterative, drawn = {}, {}, set()
    for r in records:
        path = r.path / store.CURVES
        digest = r.integrity.get("curves_sha256")
        if not path.is_file() or digest in drawn:
            continue
        drawn.add(digest)
        c = store.read_curves(path)
        trained_on = r.stats.get("settings", {}).get("train_scenario") or r.scenario_label
        name = f"{r.job['label']}/{trained_on}/s{r.job['seed']}"
        (learning if "episode" in c else iterative)[name] = c
    return learning, iterative


def _current_tunings(records, tuned: list[dict]) -> tuple[list, int]:
    """The records without those of a superseded tuning: a ``budget: tuned`` run whose
    settings are not the store's tuned file's (a re-tune runs its jobs under a new hash;
    the old runs stay in ``runs/``). Returns (kept, how many were left out)."""
    files = {t["method"]: t for t in tuned}
    kept = [
        r
        for r in records
        if not (r.ok and is_tuned(r.job.get("budget")) and r.method in files)
        or tuning_report.is_current(r, "tuned", files[r.method])
    ]
    return kept, len(records) - len(kept)


def _provenance_line(root: Path, records, superseded: int = 0) -> str:
    """When, by which command, from how many records and with which code."""
    ok = tables.ok_records(records)
    prov = next((r.provenance for r in ok), {})
    wall = sum(r.wall_s or 0 for r in records)
    return (
        f"Generated {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC by "
        f"`python -m uavbench report {root}` from {len(records)} job record(s): "
        f"{len(ok)} ok, {len(records) - len(ok)} failed; summed job wall time {wall:.0f} s. "
        f"uavbench {prov.get('uavbench', '?')}, {_commits(ok)}.{_stale_note(ok)}"
        + (
            f" {superseded} record(s) of an earlier tuning (settings other than the store's "
            "tuned file) are left out."
            if superseded
            else ""
        )
    )


def _stale_note(records) -> str:
    """Records that ran with settings their job no longer resolves to in this code (a
    budget changed since; ``run-all`` redoes them): counted and one named, or nothing."""
    stale = [(r.key, why) for r in records if (why := stale_record(r)) is not None]
    if not stale:
        return ""
    key, why = stale[0]
    return (
        f" {len(stale)} record(s) ran with settings this code resolves differently, so "
        f"`run-all` would redo them; e.g. `{key}`: {why}."
    )


def _commits(records) -> str:
    """The code the records ran with: one commit, or (a store filled over several
    sessions) every commit with its record count, most records first."""
    counts = Counter((r.provenance or {}).get("git_commit", "?") for r in records)
    moved = sum(1 for r in records if "git_commit_at_record" in (r.provenance or {}))
    note = (
        f"; {moved} record(s) ran while the checkout changed under their worker "
        "(`git_commit_at_record`)"
        if moved
        else ""
    )
    if len(counts) <= 1:
        return f"commit `{next(iter(counts), '?')}`{note}"
    parts = [f"`{_short(c)}` ({n})" for c, n in sorted(counts.items(), key=lambda x: -x[1])]
    return f"{len(counts)} commits (records per commit): " + ", ".join(parts) + note


def _short(commit: str) -> str:
    """``abcdef1234...-dirty`` -> ``abcdef1-dirty``."""
    head, dirty, _ = commit.partition("-dirty")
    return head[:7] + dirty


ROBUSTNESS_TEXT = (
    "Closed-loop track (SPEC 10): each method flies through the scenario's disturbed world "
    "(for a seed every method meets the same wind, GPS errors and users), as its controller "
    "(**replay**: the offline plan open loop; **track**: waypoint tracking; **replan**: "
    "the method's own feedback -- PSO re-optimises every slot, NLP / SCA re-solve a "
    "receding horizon, learners act on their observation). **level 0** is the method "
    "undisturbed; **EE retained** the mean over seeds of EE / undisturbed EE of the same "
    "method and seed; **FLOP per decision** the counted FLOPs of the pre-flight decision and "
    "**delay** the decision delay in slots they give at the onboard rate (1 without one)."
)


def _robustness_markdown(named: dict, sentences: list[str]) -> str:
    """The closed-loop section: the measured sentences, then one table per disturbance."""
    parts = [name for name in named if name.startswith("robustness-")]
    if not parts:
        return ""
    lines = ["## Closed loop: disturbances and onboard latency", "", ROBUSTNESS_TEXT, ""]
    lines += [f"- {s}" for s in sentences] + [""]
    for name in parts:
        lines += [f"### {name.split('-', 1)[1]}", "", tables.to_markdown(named[name][0])]
    return "\n".join(lines)


def _markdown(
    root: Path,
    records,
    named,
    figs,
    paper_sweep,
    scores,
    captions: dict,
    superseded: int = 0,
    findings_md: str = "",
) -> str:
    """REPORT.md: the title, the findings (:mod:`uavbench.report.findings`), then the
    provenance line, the tables and the figures."""
    lines = [
        *_head_lines(root, records, superseded, findings_md),
        *hard_report.hard_lines(named),
        *prediction_report.prediction_lines(records),
        ANYTIME_MARK,
        *_pool_lines(named),
        *_efficiency_lines(named),
        *_statistics_lines(named, scores),
        *_violation_lines(named),
        *_paper_lines(named, paper_sweep),
        TUNING_MARK,
        ROBUSTNESS_MARK,
        *_figure_lines(figs, captions),
        *_failed_lines(records),
    ]
    return "\n".join(lines)


def _head_lines(root: Path, records, superseded: int, findings_md: str) -> list[str]:
    """The title, the findings if any, and the provenance line."""
    return [
        f"# uavbench report: {root.name}",
        "",
        *([findings_md, ""] if findings_md else []),
        _provenance_line(root, records, superseded),
        "",
    ]


POOL_TEXT = (
    "Each instance is a generated scenario (`python -m uavbench generate`, its knobs in the "
    "file). **open**: no feasible run, or no certified bound and nothing that makes it "
    "hard; **hard**: the loiter plan (replayed, in a disturbed world) is infeasible or "
    f"below {pool_report.HARD_LOITER:.0%} of the best known feasible EE, or the best "
    f"certified run is below {pool_report.HARD_BOUND:.0%} of the certified bound; **easy**: "
    "the rest. The bounds are certified at the pool's coarser settings; a dynamic instance "
    "whose world is one for every seed has a realised-world bound, one whose world depends "
    "on the seed (wind, walking users) has none yet, so it is hard or open."
)


def _pool_lines(named) -> list[str]:
    """The pool's section (uavbench.report.pool), when the store holds one."""
    if "pool-tiers" not in named:
        return []
    lines = ["## Generated instances: tiers", "", POOL_TEXT, ""]
    lines += [tables.to_markdown(named["pool-tiers"][0]), ""]
    if "pool-features" in named:
        lines += ["### Dynamic families: does feedback pay?", ""]
        lines += [tables.to_markdown(named["pool-features"][0]), ""]
    lines += ["### Every instance", "", tables.to_markdown(named["pool"][0]), ""]
    return lines


def _efficiency_lines(named) -> list[str]:
    """The energy-efficiency table with its column key, then the optimality gap."""
    return [
        "## Energy efficiency",
        "",
        tables.to_markdown(named["ee"][0]),
        COLUMNS,
        "## Optimality gap",
        "",
        tables.GAP_TEXT + (tables.REALISED_TEXT if _realised(named) else ""),
        "",
        tables.to_markdown(named["gap"][0]),
    ]


def _realised(named) -> bool:
    return "realised (Mbit/J)" in named["gap"][0].columns


def _statistics_lines(named, scores) -> list[str]:
    """The RL-standard statistics: IQM and the probabilities of improvement."""
    return [
        "## RL-standard statistics",
        "",
        "The protocol of Agarwal et al. (NeurIPS 2021) on the normalised EE: each run's EE "
        "over its problem's certified reachable bound, or over the best known feasible EE "
        "where no bound is stored; an infeasible run scores 0 ("
        + (", ".join(f"{t}: {h}" for t, h in sorted(scores.how.items())) or "none")
        + "). Each experiment with two or more methods is one comparison: its tasks are its "
        "scenarios, a task's runs the seeds, so every method rests on the same tasks and no "
        "run counts twice. Intervals are 95 % percentile intervals of a stratified "
        "bootstrap (2000 resamples, runs drawn per task). The **runs** and **tasks** "
        "columns say how much each row rests on; the performance profiles are in the "
        "figures (`performance_profiles__<experiment>.png`)." + _dropped_text(scores.dropped),
        "",
        tables.to_markdown(named["iqm"][0]),
        "Probability of improvement P(X > Y): the chance that a run of X beats a run of Y on "
        "a task (a tie counts one half), averaged over their shared tasks. The learner "
        "comparison sets every pair of MARL methods of an experiment against each other:",
        "",
        tables.to_markdown(named["improvement-learners"][0]),
        "Learners against solvers: the same between method families (heuristic, PSO, "
        "whole-horizon solver, MARL), a family's runs on a task being those of all its "
        "methods:",
        "",
        tables.to_markdown(named["improvement-families"][0]),
    ]


def _violation_lines(named) -> list[str]:
    """The violations by kind and the operation counts."""
    return [
        "## Violations by kind",
        "",
        "Safety kinds are % of slots; rate is % of user-slots; dynamics counts UAV-slots "
        "over the speed, power or acceleration limit (a valid plan has 0), and accel. the "
        "acceleration part of it; max accel. and max turn are the largest velocity change "
        "per slot over the slot time and the largest turn between two moves of one UAV, over "
        "all seeds.",
        "",
        tables.to_markdown(named["violations"][0]),
        "## Operation counts",
        "",
        "The paper's complexity formulas evaluated with each run's configuration, beside the "
        "paper's numbers and the counts measured during the run.",
        "",
        tables.to_markdown(named["operations"][0]),
    ]


def _paper_lines(named, paper_sweep) -> list[str]:
    """The paper against the suite, and the paper's known inconsistencies."""
    return [
        "## Paper vs. suite",
        "",
        "The paper's user positions are not published; only the calibrated `paper` scenario "
        "is comparable, and differences are reported, not tuned away.",
        "",
        tables.to_markdown(named["paper"][0]),
        "Known inconsistencies in the paper:",
        "",
        *[f"- {item}" for item in tables.inconsistencies(paper_sweep)],
        "",
    ]


def _figure_lines(figs, captions: dict) -> list[str]:
    """Each PNG figure with its caption."""
    return [
        "## Figures",
        "",
        *[
            line
            for p in figs
            if p.suffix == ".png"
            for line in (f"![{p.stem}](figures/{p.name})", "", captions.get(p.stem, p.stem), "")
        ],
    ]


def _failed_lines(records) -> list[str]:
    """The failed jobs with their errors, or nothing."""
    failed = [r for r in records if not r.ok]
    if not failed:
        return []
    return ["## Failed jobs", "", *[f"- `{r.key}`: {r.error}" for r in failed], ""]
