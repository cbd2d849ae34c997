"""The hard set's report section (uavbench/report/hard.py) on hand-made records."""

from __future__ import annotations

import numpy as np

from uavbench import store
from uavbench.report import hard


def _rec(method, label, scenario, ee, feasible, seed=0, experiment="hard-static"):
    job = {
        "experiment": experiment,
        "label": label,
        "method": method,
        "scenario": f"/nonexistent/{scenario}.yaml",
        "scenario_label": scenario,
        "seed": seed,
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
    }
    metrics = {"ee": ee, "feasible": feasible}
    return store.Record(
        job=job, key=f"{label}-{scenario}-{seed}", config_hash="", status="ok", metrics=metrics
    )


def _records():
    out = []
    for seed in range(3):
        out += [
            _rec("loiter", "loiter", "a", 5.0, True, seed),
            _rec("gpso", "gpso", "a", 6.0, True, seed),
            _rec("sca", "sca", "a", 5.5, True, seed),
            # a closed-loop instance: labels differ, the methods are the same
            _rec("loiter", "loiter-replay", "b", 4.0, False, seed, "hard-dynamic"),
            _rec("gpso", "gpso-replan", "b", 3.0 + seed, True, seed, "hard-dynamic"),
            _rec("sca", "sca-mpc", "b", 5.0, True, seed, "hard-dynamic"),
        ]
    out.append(_rec("gpso", "gpso", "other", 9.0, True, 0, "main"))  # not the hard set's
    return out


def test_scores_merge_labels_into_methods_and_score_infeasible_runs_zero():
    recs = hard.hard_records(_records())
    assert len(recs) == 18
    facts = hard.instance_facts(recs, {})
    assert facts["a"]["tier"] == "hard" and facts["a"]["why"] == "loiter below the best"
    assert facts["b"]["why"] == "loiter infeasible" and facts["b"]["how"] == "best known"
    assert facts["a"]["reference"] == 6.0 and facts["b"]["reference"] == 5.0
    scores = hard.method_scores(recs, facts)
    assert set(scores) == {"loiter", "gpso", "sca"}
    np.testing.assert_allclose(scores["loiter"]["b"], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(scores["gpso"]["b"], [0.6, 0.8, 1.0])


def test_the_spread_and_the_winner_per_group():
    recs = hard.hard_records(_records())
    facts = hard.instance_facts(recs, {})
    scores = hard.method_scores(recs, facts)
    spread = hard.spread_table(scores).set_index("method")
    # means: sca (5.5/6 + 1) / 2 = 0.958, gpso (1 + 0.8) / 2 = 0.9, loiter 5/6 / 2 = 0.417
    assert spread.loc["sca", "mean EE / reference"] == "0.9583"
    assert spread.loc["loiter", "mean EE / reference"] == "0.4167"
    assert spread.loc["spread (best - worst) / best", "mean EE / reference"] == "56.5 %"
    table = hard.group_table(scores, facts, "tier").set_index("group")
    assert table.loc["all", "instances"] == 2
    assert table.loc["all", "winner (family)"].startswith("sca")
    lines = hard.hard_lines(hard.hard_tables(_records(), {}))
    assert lines[0] == "## The hard set" and any("Per tier" in line for line in lines)
    assert hard.hard_tables([_records()[-1]], {}) == {}  # no hard-set run: no section


def test_the_bound_check_counts_covered_runs_above_the_bound():
    rec = _rec("gpso", "gpso", "a", 6.0, True)
    rec.plan_facts = {"start_m": np.zeros((1, 2)), "min_tx_power_w": 1.0}
    key = store.problem_key(rec.job)
    bound = {"value": 5.0, "kind": "realised", "details": {"power_floor_w": 0.1}}
    bound["details"]["start_m"] = [[0.0, 0.0]]
    refs = {key: {"bounds": {"single-user": {"value": 10.0}, "realised": bound}}}
    assert hard.bound_check([rec], refs) == (1, 1)  # a planted violation is caught
    bound["value"] = 7.0
    assert hard.bound_check([rec], refs) == (1, 0)


def test_the_clairvoyant_is_a_best_known_and_never_ranked():
    """A clairvoyant run (method sca, controller clairvoyant) raises the best known of its
    instance but is not merged into ``sca``; its gap to the best method is 1 - 5 / 6."""
    recs = _records()
    for seed in range(3):
        clair = _rec("sca", "sca-clairvoyant", "b", 6.0, True, seed, "hard-dynamic")
        clair.job["controller"] = "clairvoyant"
        recs.append(clair)
    recs = hard.hard_records(recs)
    facts = hard.instance_facts(recs, {})
    assert facts["b"]["reference"] == 6.0  # the clairvoyant's EE is the best known
    scores = hard.method_scores(recs, facts)
    assert set(scores) == {"loiter", "gpso", "sca"}
    np.testing.assert_allclose(scores["sca"]["b"], [5 / 6] * 3)  # sca-mpc only
    table = hard.hard_tables(recs, {})["hard-clairvoyant"][0]
    (row,) = table.to_dict("records")
    assert row["instance"] == "b" and row["best method"] == "sca (0.8333)"
    assert row["sca-clairvoyant (sees the future)"] == "1.0000"
    assert row["gap (%)"] == "16.67"
    assert "hard-clairvoyant" not in hard.hard_tables(_records(), {})
