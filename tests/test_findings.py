"""The report's "Findings": sentences written from hand-made records whose winner, margins,
ties, infeasible methods and bounds are known, and their place at the top of REPORT.md."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavbench import store
from uavbench.jobs import expand_jobs, load_profile
from uavbench.report import comparisons, findings, tables
from uavbench.report.build import build_report
from uavbench.runner import run_jobs

METHODS = {"sca-mpc": "sca", "loiter-replay": "loiter", "loiter-track": "loiter"}


def rec(label, ees, feasible=True, scen="paper", exp="main", **job):
    """One record per EE of ``ees`` (seeds 0, 1, ...); ``feasible`` a bool or one per seed."""
    flags = feasible if isinstance(feasible, list) else [feasible] * len(ees)
    out = []
    for seed, (ee, ok) in enumerate(zip(ees, flags, strict=True)):
        spec = {
            "experiment": exp,
            "method": METHODS.get(label, label),
            "label": label,
            "config": {},
            "scenario": "paper",
            "scenario_label": scen,
            "user_seed": None,
            "overrides": None,
            "n_uavs": None,
            "seed": seed,
            "controller": None,
            **job,
        }
        out.append(
            store.Record(
                job=spec,
                key=f"{exp}/{label}/{scen}/seed{seed}",
                config_hash="h",
                status="ok",
                metrics={"ee": ee * 1e6, "feasible": ok, "safety_violation_pct": 0.0},
                stats={"controller": job.get("controller")},
            )
        )
    return out


def bound_of(value, scen_job=None):
    """References holding a reachable bound of ``value`` Mbit/J for the ``paper`` problem."""
    job = scen_job or {"scenario": "paper"}
    return {store.problem_key(job): {"bounds": {"reachable": {"value": value * 1e6}}}}


def sentence(records, references=None):
    cells = findings.cells_of(records)
    bound = findings._bound_value(references or {}, records[0].job)
    return findings.scenario_sentence(records[0].job["scenario_label"], cells, bound)


def test_the_winner_its_margins_and_the_bound_gap():
    records = [
        *rec("sca", [5.50, 5.50, 5.50]),
        *rec("loiter", [5.49, 5.49, 5.49]),
        *rec("gpso", [5.40, 5.43, 5.46]),
        *rec("matd3-strong", [5.40, 5.41, 5.42]),
        *rec("hover", [4.29, 4.29, 4.29]),
    ]
    text = sentence(records, bound_of(5.566))
    assert text.startswith(
        "On `paper` the best feasible method is `sca` at 5.500 Mbit/J "
        "[95 % CI 5.500, 5.500], 3/3 seeds feasible"
    )
    assert (
        "the runner-up `loiter` (a heuristic, no optimisation) is 0.18 % below it "
        "(5.490 Mbit/J)" in text
    )
    assert "1.2 % below the certified reachable bound (5.566 Mbit/J)" in text
    assert "the best learner, `matd3-strong`, is 1.6 % below it (5.410 Mbit/J)" in text
    assert "the heuristic `hover`" not in text  # the best heuristic only
    assert "not ranked" not in text
    # the winner is the EE table's rank 1
    ranks = tables.feasibility_ranks(tables.group_records(records))
    assert ranks[("main", "sca", "paper")] == "1"


def test_overlapping_intervals_are_a_tie_not_a_winner():
    records = [*rec("nlp", [5.00, 5.20, 5.10]), *rec("sca", [5.05, 5.15, 5.12])]
    text = sentence(records)
    assert text.startswith("On `paper` no single method is best: `sca` 5.107 Mbit/J")
    assert "`nlp` 5.100 Mbit/J" in text and "are statistically tied" in text
    assert "best feasible method is" not in text and "runner-up" not in text


def test_an_infeasible_run_never_ranks_above_a_feasible_one():
    records = [
        *rec("gpso", [5.9, 5.9, 5.9], feasible=[True, False, False]),
        *rec("opso", [6.0, 6.0, 6.0], feasible=False),
        *rec("loiter", [5.49, 5.49, 5.49]),
    ]
    text = sentence(records)
    assert "the best feasible method is `loiter` (a heuristic, no optimisation) at 5.490" in text
    assert (
        "ranked below every method with all seeds feasible, on their feasible seeds only: "
        "`gpso` (1/3)" in text
    )
    assert "no feasible seed, not ranked: `opso` (0/3)" in text
    assert "runner-up" not in text  # gpso is of a lower tier


def test_partly_feasible_only_scenario_says_so():
    records = [
        *rec("matd3", [4.9, 4.8, 4.7], feasible=[True, True, False]),
        *rec("maddpg", [5.0, 5.0], feasible=[False, True]),
    ]
    text = sentence(records)
    assert (
        "the best feasible method is `maddpg` (a learner) at 5.000 Mbit/J (one seed, no "
        "interval), 1/2 seeds feasible (no method has every seed feasible" in text
    )
    assert (
        "the runner-up `matd3` is 3.0 % below it (4.850 Mbit/J, mean of its 2 of 3 seeds that "
        "are feasible; one seed: not tested)" in text
    )
    assert "one seed: not tested" in text


def test_no_feasible_method_and_the_only_method():
    text = sentence(rec("matd3", [4.0, 4.1], feasible=False))
    assert text == "On `paper` no method has a feasible seed: `matd3` are not ranked."
    only = sentence(rec("loiter", [5.49]), bound_of(5.566))
    assert "`loiter` (a heuristic, no optimisation) at 5.490 Mbit/J (one seed" in only
    assert "(one seed, no interval), 1/1 seeds feasible" in only
    assert "1.4 % below the certified reachable bound" in only
    assert "it is the only method here" in only


def test_no_bound_no_learners_and_a_bound_below_the_best():
    records = [*rec("sca", [5.5, 5.5]), *rec("hover", [4.3, 4.3])]
    text = sentence(records)
    assert "bound" not in text and "learner" not in text
    lines = findings.experiment_lines("main", records, {})
    assert lines[0] == (
        "**main** (1 scenario, 2 methods, 2 seeds each; no certified bound stored):"
    )
    scores = comparisons.normalised_scores(records, {})
    assert findings.family_sentence("main", scores) is None  # no learner
    above = sentence(records, bound_of(5.4))
    assert "1.9 % above the reachable bound (5.400 Mbit/J), which therefore does not cover" in (
        above
    )


def test_learners_against_solvers_quote_the_family_table():
    records = [
        *rec("sca", [5.50, 5.50, 5.50]),
        *rec("loiter", [5.49, 5.49, 5.49]),
        *rec("matd3", [4.9, 5.0, 5.6], feasible=[True, True, True]),
        *rec("matd3", [4.0, 4.1, 4.2], scen="paper-accel"),
        *rec("sca", [5.4, 5.4, 5.4], scen="paper-accel"),
    ]
    scores = comparisons.normalised_scores(records, {})
    table = comparisons.family_improvement_table(scores).set_index(["X", "Y"])
    text = findings.family_sentence("main", scores)
    assert text.startswith("Learners against the other families (2 tasks")
    for other in ("heuristic", "whole-horizon solver"):
        cell = table.loc[("MARL", other), "P(X > Y) [95% CI]"]
        assert f"P(MARL > {other}) = {cell}" in text
    assert "is reliably beaten by" in text or "is not separable from" in text


def test_many_scenarios_open_with_a_summary():
    records = []
    for i in range(4):
        records += rec("sca", [5.5, 5.5], scen=f"u{i}") + rec("loiter", [5.4, 5.4], scen=f"u{i}")
    lines = findings.experiment_lines("unseen", records, {})
    assert lines[2] == (
        "- Best feasible method (or tied leaders) per scenario, of 4: "
        "`sca` on 4 (`u0`, `u1`, `u2`, `u3`)."
    )
    assert sum(line.startswith("  - On `u") for line in lines) == 4


def loop_rec(label, dist, level, ees, feasible=True, controller="replan"):
    return rec(
        label,
        ees,
        feasible,
        scen=f"{dist}-{level}",
        exp="robustness",
        controller=controller,
        disturbance=dist,
        level=level,
    )


def test_closed_loop_leader_replay_retention_and_learners():
    loop = [
        *loop_rec("sca-mpc", "none", 0, [5.50, 5.50]),
        *loop_rec("sca-mpc", "wind", 6, [5.45, 5.45]),
        *loop_rec("loiter-replay", "none", 0, [5.40, 5.40], controller="replay"),
        *loop_rec("loiter-replay", "wind", 6, [5.13, 5.13], controller="replay"),
        *loop_rec("matd3", "none", 0, [5.0, 5.0]),
        *loop_rec("matd3", "wind", 6, [4.9, 4.8], feasible=[True, False]),
    ]
    lines = findings.loop_lines(loop)
    assert lines[0] == "**robustness** (closed loop, 2 seeds per cell):"
    text = lines[2]
    assert text.startswith(
        "- **wind** at 6 m/s: `sca-mpc` (replan, receding-horizon solver) leads with every "
        "run feasible at 5.450 Mbit/J [95 % CI 5.450, 5.450], keeping 99.09 % of its "
        "undisturbed EE"
    )
    assert (
        "the replayed plan `loiter-replay` (2/2 runs feasible) reaches 5.130 Mbit/J, keeping 95 %"
        in text
    )
    assert "the best learner `matd3` (1/2 runs feasible) reaches 4.900 Mbit/J" in text
    assert "not feasible in every run: `matd3` (1/2)" in text


def test_solver_warnings_are_counted_per_method_or_said_to_be_none():
    records = rec("sca-mpc", [5.5, 5.5, 5.5], exp="robustness")
    message = {"category": "UserWarning", "message": "Solution may be inaccurate.", "count": 3}
    records[0].warnings = [message]
    records[1].warnings = [message, {"message": "Clarabel: max iterations"}]
    lines = findings.warning_lines(records)
    assert lines[2] == (
        '- 2 of 3 jobs of `sca-mpc` in `robustness`: "Solution may be inaccurate." '
        '(2 jobs); "Clarabel: max iterations" (1 job).'
    )
    quiet = rec("sca", [5.5])
    if hasattr(quiet[0], "warnings"):
        del quiet[0].warnings  # a record type without the field
    assert findings.warning_lines(quiet)[0] == (
        "**Solver warnings**: no job of this store recorded a solver warning."
    )


def test_every_method_is_described_and_unknown_ones_get_a_generic_line():
    from uavbench.registry import METHODS, get_method

    for name in METHODS:  # the report's line of a method is its spec's
        assert findings.describe(name) == get_method(name).description
        assert comparisons.family(name) == get_method(name).family
    assert "residual policy around the loiter heuristic" in findings.describe("matd3-strong")
    assert "safety shield" in findings.describe("matd3-strong")
    variant = findings.describe("matd3-ckm", {"method": "matd3", "config": {"init": "ckm"}})
    assert variant.startswith(get_method("matd3").description) and "CKM" in variant
    mine = findings.describe("mine", {"method": "mine", "controller": "track"})
    assert mine.startswith("a method without a description here (registered as `mine`)")
    assert "tracked" in mine
    records = [*rec("sca", [5.5]), *rec("my-method", [5.0])]
    table = findings.method_lines(records)
    assert table[2] == "| method | family | what it is |"
    assert table[4].startswith("| `my-method` | my-method | a method without a description")


def test_markdown_sections_in_order():
    records = [*rec("sca", [5.5, 5.5]), *rec("matd3", [5.0, 5.1])]
    loop = loop_rec("sca-mpc", "none", 0, [5.5]) + loop_rec("sca-mpc", "gps", 20, [5.4])
    scores = comparisons.normalised_scores(records, {})
    md = findings.markdown(records, loop, {}, scores)
    order = ["## Findings", "**main**", "Learners against", "**robustness**", "**gps**"]
    order += ["**Solver warnings**", "**Methods**"]
    positions = [md.index(key) for key in order]
    assert positions == sorted(positions)


def test_report_opens_with_the_findings(tmp_path):
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "name: f\nbudget: quick\nseeds: [0, 1]\nexperiments:\n"
        "  - name: main\n    methods: [hover, loiter]\n    scenarios: [tiny]\n"
    )
    jobs, _ = expand_jobs(load_profile(profile))
    root = tmp_path / "store"
    run_jobs(jobs, root, n_workers=1, progress=False, log=lambda *_: None)
    build_report(root)
    lines = (Path(root) / "REPORT.md").read_text().splitlines()
    assert lines[0] == "# uavbench report: store"
    assert lines[1:3] == ["", "## Findings"]
    md = "\n".join(lines)
    assert "On `tiny` the best feasible method is `loiter`" in md or "On `tiny` no single" in md
    assert md.index("## Findings") < md.index("## Energy efficiency")
    assert "best feasible method is" in (Path(root) / "index.html").read_text()  # the page too


@pytest.mark.parametrize("fraction, text", [(0.0018, "0.18"), (0.012, "1.2"), (0.25, "25.0")])
def test_percentages(fraction, text):
    assert findings._pct(fraction) == text


def test_closed_loop_without_a_feasible_method_or_with_tied_leaders():
    loop = [
        *loop_rec("gpso", "none", 0, [5.4, 5.4]),
        *loop_rec("gpso", "gps", 20, [5.3, 5.2], feasible=False),
        *loop_rec("sca-mpc", "none", 0, [5.5, 5.5]),
        *loop_rec("sca-mpc", "gps", 20, [5.0, 5.1], feasible=False),
    ]
    text = findings.loop_lines(loop)[2]
    assert text.startswith("- **gps** at 20 m: no method keeps every run feasible; ")
    assert "not feasible in every run: `gpso` (0/2), `sca-mpc` (0/2)" in text
    level = [
        *loop_rec("gpso", "wind", 3, [5.40, 5.46]),
        *loop_rec("gpso", "wind", 6, [5.40, 5.46]),
        *loop_rec("sca-mpc", "wind", 6, [5.42, 5.44]),
    ]
    text = findings.loop_lines(level)[2]
    assert text.startswith("- **wind** at 6 m/s (the strongest of 2 levels): ")
    assert "lead, statistically tied, with every run feasible" in text


def test_a_store_of_failed_jobs_says_so():
    failed = rec("sca", [5.5])
    failed[0].status = "failed"
    md = findings.markdown(failed, [], {}, comparisons.normalised_scores(failed, {}))
    assert 'No job of this store finished (see "Failed jobs").' in md
    assert "**main**" not in md


def test_the_verdict_reads_the_printed_interval():
    assert findings._verdict(0.11, 0.4999) == "is not separable from"  # printed 0.50
    assert findings._verdict(0.0, 0.49) == "is reliably beaten by"
    assert findings._verdict(0.51, 0.9) == "reliably beats"
