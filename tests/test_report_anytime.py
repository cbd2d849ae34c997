"""The report's equal-compute section (uavbench/report/anytime.py) on hand-made records."""

from __future__ import annotations

import math

import numpy as np

from uavbench import store
from uavbench.report import anytime as section


def _rec(method, label, points, seed=0, scenario="s", stats=None, ee=None):
    job = {
        "experiment": "main",
        "label": label,
        "method": method,
        "scenario": "tiny",
        "scenario_label": scenario,
        "seed": seed,
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
    }
    curve = {"fields": ["wall_s", "cpu_s", "evals", "best_ee_bit_per_j"], "points": points}
    final = ee if ee is not None else points[-1][3]
    metrics = {"ee": final or 0.0, "feasible": final is not None}
    return store.Record(
        job=job,
        key=f"{label}-{scenario}-{seed}",
        config_hash="",
        status="ok",
        metrics=metrics,
        stats={"anytime": curve, **(stats or {})},
    )


def _records():
    """A solver that reaches 8 at 2 s and 10 (the best known) at 20 s; a learner at 9
    after 100 s of training, 0.01 s per instance."""
    learner = {"train_wall_s": 100.0, "wall_offline_s": 100.0, "wall_online_s": 0.01}
    return [
        _rec("sca", "sca", [[0.5, 0.5, 1, None], [2.0, 2.0, 2, 8.0], [20.0, 20.0, 3, 10.0]]),
        _rec("matd3", "matd3", [[100.0, 100.0, 0, 9.0]], stats=learner),
        _rec("loiter", "loiter", [[0.01, 0.01, 0, 5.0]]),
    ]


def test_scores_targets_and_the_profile_by_hand():
    runs = section.anytime_runs(_records(), {})
    assert {r["reference"] for r in runs} == {10.0}  # the best known, no bound
    sca = next(r for r in runs if r["label"] == "sca")
    assert section.score_at(sca, 1.0) == 0.0 and section.score_at(sca, 2.0) == 0.8
    table = section.target_table(runs)
    row = table[(table.method == "sca") & (table.target == "0.95")].iloc[0]
    assert (row["by 1 s"], row["by 10 s"], row["by 100 s"]) == ("0 %", "0 %", "100 %")
    times = section.profile_times(runs)
    assert times["sca"][0] == 20.0 and math.isinf(times["loiter"][0])
    named = section.anytime_tables(section.anytime_runs(_records(), {}))
    prof = named["anytime-profile"][0].set_index("method")
    assert prof.loc["sca", "tau 1"] == "100 %" and prof.loc["loiter", "tau 100"] == "0 %"


def test_the_learners_break_even_by_hand():
    """The SCA needs 20 s to reach the learner's EE of 9 and the learner 0.01 s a run:
    100 s of training pays after ceil(100 / 19.99) = 6 instances."""
    table = section.break_even_table(section.anytime_runs(_records(), {}))
    (row,) = table.to_dict("records")
    assert row["learner"] == "matd3" and row["solver to its EE"] == "sca (20.00 s)"
    assert row["break-even (instances)"] == "6"


def test_who_leads_when():
    (line,) = section.leader_sentences(section.anytime_runs(_records(), {}))
    assert "at 1 s heuristic (loiter, 0.500)" in line
    assert "at 10 s whole-horizon solver (sca, 0.800)" in line
    assert "at 100 s whole-horizon solver (sca, 1.000)" in line


def test_a_receding_horizon_controller_leads_as_its_own_family():
    """The SCA flown as an MPC (controller ``replan``) is a receding-horizon solver in the
    sentences, as in the closed-loop section, not the whole-horizon plan it re-solves."""
    mpc = _rec("sca", "sca-mpc", [[3.0, 3.0, 1, 9.0]], stats={"controller": "replan"})
    (line,) = section.leader_sentences(section.anytime_runs([mpc], {}))
    assert "at 10 s receding-horizon solver (sca-mpc, 1.000)" in line


def test_no_curve_no_section():
    old = _rec("sca", "sca", [[1.0, 1.0, 0, 5.0]])
    old.stats = {}
    assert section.anytime_tables(section.anytime_runs([old], {})) == {}
    assert section.anytime_lines({}, []) == []


def test_the_figures_are_written(tmp_path):
    captions: dict = {}
    runs = section.anytime_runs(_records(), {})
    paths = section.anytime_figures(runs, tmp_path, False, captions)
    names = sorted(p.name for p in paths)
    assert names == ["anytime__s.png", "anytime_ecdf.png", "anytime_profile.png"]
    assert all(p.stat().st_size > 0 for p in paths) and set(captions) == set(names)
    assert np.isfinite(section.time_grid(runs)).all()


def test_a_new_store_gets_the_section(tmp_path):
    from uavbench.cli import main

    profile = tmp_path / "p.yaml"
    profile.write_text(
        "name: p\nbudget: quick\nseeds: [0]\n"
        "experiments: [{name: main, bounds: true, methods: [loiter, sca], scenarios: [tiny]}]\n"
    )
    out = tmp_path / "store"
    args = ["run-all", "--profile", str(profile), "--out", str(out), "--no-progress"]
    assert main([*args, "--jobs", "1"]) == 0
    text = (out / "REPORT.md").read_text()
    assert "## Equal compute" in text and "- **tiny**: at 1 s" in text
    assert "<!-- anytime -->" not in text
    assert (out / "figures" / "anytime_ecdf.png").is_file()
    for rec in store.load_records(out):
        assert rec.stats["anytime"]["points"] and rec.stats["timing_protocol"]["machine"]
