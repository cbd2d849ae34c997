"""The pool of generated instances (uavbench.pool) and its tiers (uavbench.report.pool):
a deterministic, stratified design; a profile that expands; bound settings a profile may
coarsen; the tier rule on hand-made records."""

from __future__ import annotations

import pytest

from uavbench import pool, store
from uavbench.jobs import ProfileError, bound_experiments, expand_jobs, load_profile
from uavbench.report import pool as pool_report
from uavbench.runner import record_scenarios


def test_the_design_is_deterministic_and_a_prefix_of_a_larger_pool():
    small, large = pool.design(10, seed=3), pool.design(30, seed=3)
    assert small == large[:10] == pool.design(10, seed=3)
    assert small != pool.design(10, seed=4)
    families = [family for family, _, _ in large[: len(pool.FAMILY_CYCLE)]]
    assert families == list(pool.FAMILY_CYCLE)
    for _, _, knobs in large:
        for name, spec in pool.POOL_RANGES.items():
            if isinstance(spec[0], str):
                assert knobs[name] in spec
            else:
                assert spec[0] <= knobs[name] <= spec[1], (name, knobs[name])


def test_a_written_pool_is_a_profile_that_expands(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    counts = pool.write_pool("p", 9, seed=1, log=lambda *_: None)
    assert counts["static"] + counts["dynamic"] + counts["refused"] == 9
    profile = load_profile("p/profile.yaml")
    jobs, notes = expand_jobs(profile)
    assert not notes
    n_static = len(pool.STATIC_METHODS) * counts["static"]
    assert len(jobs) == n_static + len(pool.LOOP_METHODS) * counts["dynamic"]
    wanted = {pool.STATIC_EXPERIMENT: pool.POOL_BOUNDS}
    if any(j.experiment == pool.DYNAMIC_EXPERIMENT for j in jobs):
        wanted[pool.DYNAMIC_EXPERIMENT] = pool.REALISED_BOUNDS  # worlds one for every seed
    if any(j.experiment == pool.SEEDED_EXPERIMENT for j in jobs):
        wanted[pool.SEEDED_EXPERIMENT] = pool.REALISED_BOUNDS  # a bound per world seed
    assert bound_experiments(profile) == wanted
    seeded = {j.scenario_label for j in jobs if j.experiment == pool.SEEDED_EXPERIMENT}
    for j in jobs:  # the seeded ones are the windy, walking and storm instances
        assert (j.scenario_label in seeded) == j.scenario_label.endswith(
            ("-windy", "-walking", "-storm")
        )
    assert all(j.controller for j in jobs if j.experiment in pool.LOOP_EXPERIMENTS)
    from uavbench.cli import main

    assert main(["pool", "--size", "2", "--out", "p"]) == 2  # refused: p holds a pool


def _tiny_profile(bounds) -> dict:
    return {
        "name": "t",
        "experiments": [
            {"name": "e", "methods": ["loiter"], "scenarios": ["tiny"], "bounds": bounds}
        ],
    }


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ({"slot_groop": 3}, "unknown bound setting"),
        ({"slot_group": 0}, "slot_group must be an integer >= 1"),
        ("yes", "must be true, false or a mapping"),
    ],
)
def test_bad_bound_settings_in_a_profile_are_refused(tmp_path, bounds, message):
    import yaml

    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(_tiny_profile(bounds)))
    with pytest.raises(ProfileError, match=message):
        load_profile(path)


def test_coarser_bound_settings_key_their_own_bound(tmp_path):
    """The same problem bounded at other settings gets another bound key, and the facts
    say which settings; asking again with the defaults re-keys it."""
    jobs, _ = expand_jobs(_tiny_profile(True))
    (default,) = record_scenarios(jobs, tmp_path, {"e": {}})
    coarse_root = tmp_path / "coarse"
    (coarse,) = record_scenarios(jobs, coarse_root, {"e": {"slot_group": 20}})
    assert coarse.key != default.key and coarse.settings == {"slot_group": 20}
    (facts,) = store.read_scenario_facts(coarse_root)
    assert facts["bound_settings"] == {"slot_group": 20} and facts["bound_key"] == coarse.key
    (again,) = record_scenarios(jobs, coarse_root, {"e": {}})
    assert again.key == default.key


def _rec(label, ee, feasible, experiment=pool.STATIC_EXPERIMENT, scenario="inst-1"):
    job = {
        "experiment": experiment,
        "label": label,
        "method": label.split("-")[0],
        "scenario": f"/nonexistent/{scenario}.yaml",
        "scenario_label": scenario,
        "seed": 0,
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
    }
    metrics = {"ee": ee, "feasible": feasible}
    return store.Record(job=job, key=label, config_hash="", status="ok", metrics=metrics)


@pytest.mark.parametrize(
    ("loiter", "best", "cert", "bound", "expected"),
    [
        (None, None, None, None, "open"),  # nothing feasible
        ((5.0, False), 6.0, 6.0, 6.1, "hard"),  # loiter infeasible
        ((5.6, True), 6.0, 6.0, 6.1, "hard"),  # loiter below 95 % of the best
        ((5.9, True), 6.0, 6.0, None, "open"),  # no bound
        ((5.9, True), 6.0, 5.9, 6.2, "hard"),  # the best certified below 97 % of the bound
        ((5.9, True), 6.0, 6.0, 6.1, "easy"),
    ],
)
def test_the_tier_rule(loiter, best, cert, bound, expected):
    rec = None if loiter is None else _rec("loiter", loiter[0], loiter[1])
    assert pool_report.tier(rec, best, cert, bound) == expected


def test_the_feature_table_says_when_feedback_pays():
    dyn = pool.DYNAMIC_EXPERIMENT
    records = [
        _rec("loiter-replay", 5.0, False, dyn, "a"),
        _rec("sca-mpc", 5.5, True, dyn, "a"),
        _rec("loiter-replay", 5.99, True, dyn, "b"),
        _rec("sca-mpc", 6.0, True, dyn, "b"),
    ]
    rows = [{"instance": "a", "family": "popup"}, {"instance": "b", "family": "walking"}]
    table = pool_report.feature_table(rows, records).set_index("family")
    assert table.loc["popup", "verdict"] == "feedback pays"
    assert table.loc["walking", "replay shortfall (%)"] == "0.17"
    assert table.loc["walking", "verdict"] == "within 1 %: no feedback needed"


def test_the_tier_table_counts_reasons_spreads_and_winners():
    records = [
        _rec("loiter", 5.0, True, scenario="a"),
        _rec("sca", 6.0, True, scenario="a"),  # loiter below 95 % of the best: hard
        _rec("loiter", 6.0, True, scenario="b"),
        _rec("sca", 6.06, False, scenario="b"),  # an infeasible run counts 0: spread 100 %
        _rec("loiter", 5.0, False, scenario="c"),  # nothing feasible: open
    ]
    rows = pool_report.instance_rows(records, {})
    assert [(r["tier"], r["why"], r["spread (%)"]) for r in rows] == [
        ("hard", "loiter below the best", "16.67"),
        ("open", "no bound", "100.00"),
        ("open", "no feasible run", "-"),
    ]
    (table,) = pool_report.tier_table(rows).to_dict("records")[-1:]
    assert table["hard: loiter"] == 1 and table["open: none feasible"] == 1
    assert (
        table["median spread (%)"] == "58.34"
    )  # of the shown 16.67 and 100.00 and table["spread > 5 %"] == 2
    assert table["best found by"] == "sca 1, loiter 1"
