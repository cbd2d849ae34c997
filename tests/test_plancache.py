"""The plan cache (uavbench/plancache.py): one offline solve per key, reused exactly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import uavbench as ub
from uavbench.closedloop import run_closed_loop
from uavbench.jobs import Job
from uavbench.methods import make_problem
from uavbench.plancache import PLANS, cache_key, entry_paths, solve_once
from uavbench.registry import get_method
from uavbench.runner import run_job
from uavbench.scenario import with_disturbances, without_disturbances
from uavbench.store import file_sha256, load_records

WIND = {"wind": {"mean_mps": [3, 0], "gust_sigma_mps": 1}}


def windy(sc):
    return with_disturbances(sc, WIND)


def entries(work_dir):
    return sorted(p.name for p in (work_dir / PLANS).glob("*.json"))


def test_a_sweep_solves_once_and_flies_the_same_plan(tiny, tmp_path):
    """The second disturbance level loads the first level's solve; its result is the
    one an uncached run gives, and it reports the solve's offline time, not the load's."""
    first = run_closed_loop("gpso", tiny, seed=3, controller="replay", work_dir=tmp_path)
    second = run_closed_loop("gpso", windy(tiny), seed=3, controller="replay", work_dir=tmp_path)
    fresh = run_closed_loop("gpso", windy(tiny), seed=3, controller="replay")
    assert first.stats["plan_cache"] == "solved" and second.stats["plan_cache"] == "loaded"
    assert "plan_cache" not in fresh.stats
    assert len(entries(tmp_path)) == 1
    np.testing.assert_array_equal(second.plan.positions, fresh.plan.positions)
    np.testing.assert_array_equal(second.plan.tx_power_w, fresh.plan.tx_power_w)
    assert second.metrics.ee == fresh.metrics.ee
    for name in ("objective_evals", "time_in_objective_s", "iterations"):
        assert second.stats[name] == first.stats[name], name  # the solve's own stats
    # offline = the solve's wall time (not the load's milliseconds) + the controller set-up
    assert second.stats["wall_offline_s"] >= first.stats["wall_offline_s"] * 0.5


def test_open_loop_and_replay_share_the_solve(tiny, tmp_path):
    opened = ub.run_method("sca", tiny, seed=0, work_dir=tmp_path)
    replayed = run_closed_loop("sca", tiny, seed=0, controller="replay", work_dir=tmp_path)
    assert opened.stats["plan_cache"] == "solved" and replayed.stats["plan_cache"] == "loaded"
    np.testing.assert_array_equal(opened.plan.positions, replayed.plan.positions)
    assert replayed.metrics.ee == opened.metrics.ee
    again = ub.run_method("sca", tiny, seed=0, work_dir=tmp_path)
    assert again.stats["plan_cache"] == "loaded"
    assert again.stats["wall_total_s"] == opened.stats["wall_total_s"]
    assert again.stats["wall_online_s"] == opened.stats["wall_online_s"]
    assert again.stats["op_counts"] == json.loads(json.dumps(opened.stats["op_counts"]))
    assert again.metrics.summary() == opened.metrics.summary()


def test_every_field_of_the_key_makes_its_own_entry(tiny, tmp_path):
    ub.run_method("hover", tiny, seed=0, work_dir=tmp_path)
    ub.run_method("hover", tiny, seed=0, work_dir=tmp_path)  # the same key
    ub.run_method("hover", tiny, seed=1, work_dir=tmp_path)  # seed
    ub.run_method("loiter", tiny, seed=0, work_dir=tmp_path)  # method
    ub.run_method("gpso", tiny, seed=0, work_dir=tmp_path)  # settings ...
    ub.run_method("gpso", tiny, seed=0, budget={"iterations": 3}, work_dir=tmp_path)
    ub.run_method("hover", tiny, seed=0, n_uavs=3, work_dir=tmp_path)  # deployment
    other_users = ub.load_scenario("tiny", user_seed=5)  # scenario content
    ub.run_method("hover", other_users, seed=0, work_dir=tmp_path)
    assert len(entries(tmp_path)) == 7


def test_key_names_the_problem(tiny):
    spec = get_method("gpso")
    problem = make_problem(tiny)
    settings = spec.resolve_budget("quick", None)
    key = cache_key(spec, problem, settings, 4)
    assert key["method"] == "gpso" and key["seed"] == 4
    assert key["scenario_hash"] == tiny.hash and key["deployment"]["n_uavs"] == problem.n_uavs
    assert key["settings"]["n_particles"] == settings.n_particles
    calm = without_disturbances(windy(tiny))  # what replay and track solve on
    assert cache_key(spec, make_problem(calm), settings, 4) == key
    assert cache_key(spec, make_problem(windy(tiny)), settings, 4) != key


@pytest.mark.parametrize("method", ["sca", "nlp"])
def test_a_seed_free_solve_is_shared_by_every_seed(tiny, tmp_path, method):
    """The SCA and the one-start NLP do not use the seed: seed 3 loads seed 0's solve,
    and that plan is the one seed 3 solves for itself."""
    first = ub.run_method(method, tiny, seed=0, work_dir=tmp_path)
    second = ub.run_method(method, tiny, seed=3, work_dir=tmp_path)
    fresh = ub.run_method(method, tiny, seed=3)
    assert first.stats["plan_cache"] == "solved" and second.stats["plan_cache"] == "loaded"
    assert len(entries(tmp_path)) == 1 and "-sany-" in entries(tmp_path)[0]
    np.testing.assert_array_equal(second.plan.positions, fresh.plan.positions)
    np.testing.assert_array_equal(second.plan.tx_power_w, fresh.plan.tx_power_w)
    assert second.metrics.ee == fresh.metrics.ee


@pytest.mark.parametrize(
    ("method", "budget", "seeded"),
    [
        ("gpso", "quick", True),
        ("matd3", "quick", True),
        ("hover", "quick", True),  # says nothing: keyed by seed
        ("nlp", "quick", False),
        ("nlp", {"n_starts": 2}, True),  # the perturbed starts are drawn from the seed
        ("sca", "quick", False),
    ],
)
def test_the_key_holds_the_seed_only_where_the_plan_depends_on_it(tiny, method, budget, seeded):
    spec = get_method(method)
    key = cache_key(spec, make_problem(tiny), spec.resolve_budget(budget, None), 4)
    assert key["seed"] == (4 if seeded else None)


@pytest.mark.parametrize("damage", ["plan bytes", "plan missing", "json", "key"])
def test_a_damaged_entry_is_solved_again(tiny, tmp_path, damage):
    spec = get_method("loiter")
    problem = make_problem(tiny, work_dir=tmp_path)
    settings = spec.resolve_budget("quick", None)
    solved, _ = solve_once(spec, problem, settings, 0)
    plan_path, meta_path = entry_paths(tmp_path, cache_key(spec, problem, settings, 0))
    if damage == "plan bytes":
        plan_path.write_bytes(plan_path.read_bytes()[:-7] + b"garbage")
    elif damage == "plan missing":
        plan_path.unlink()
    elif damage == "json":
        meta_path.write_text("{not json")
    else:
        meta = json.loads(meta_path.read_text())
        meta["key"]["seed"] = 99
        meta_path.write_text(json.dumps(meta))
    again, _ = solve_once(spec, problem, settings, 0)
    assert again.stats["plan_cache"] == "solved"
    np.testing.assert_array_equal(again.plan.positions, solved.plan.positions)
    assert solve_once(spec, problem, settings, 0)[0].stats["plan_cache"] == "loaded"


def test_an_entry_for_other_users_is_not_trusted(tiny, tmp_path):
    """A plan file swapped in from another scenario fails its identity check."""
    spec = get_method("hover")
    settings = spec.resolve_budget("quick", None)
    here = make_problem(tiny, work_dir=tmp_path)
    there = make_problem(ub.load_scenario("tiny", user_seed=5), work_dir=tmp_path)
    solve_once(spec, here, settings, 0)
    solve_once(spec, there, settings, 0)
    here_plan, here_meta = entry_paths(tmp_path, cache_key(spec, here, settings, 0))
    there_plan, _ = entry_paths(tmp_path, cache_key(spec, there, settings, 0))
    here_plan.write_bytes(there_plan.read_bytes())
    meta = json.loads(here_meta.read_text())
    meta["plan_sha256"] = file_sha256(here_plan)
    here_meta.write_text(json.dumps(meta))
    assert solve_once(spec, here, settings, 0)[0].stats["plan_cache"] == "solved"


def test_no_work_dir_or_a_warm_start_is_never_cached(tiny, tmp_path):
    spec = get_method("hover")
    settings = spec.resolve_budget("quick", None)
    plain = solve_once(spec, make_problem(tiny), settings, 0)[0]
    assert "plan_cache" not in plain.stats
    warm = dataclasses.replace(make_problem(tiny, work_dir=tmp_path), warm_start=plain.plan)
    assert "plan_cache" not in solve_once(spec, warm, settings, 0)[0].stats
    assert not (tmp_path / PLANS).exists()


def test_runner_jobs_of_a_sweep_share_one_solve(tmp_path):
    job = Job(
        experiment="robustness",
        method="gpso",
        label="gpso-replay",
        scenario="tiny",
        scenario_label="calm",
        controller="replay",
        disturbance="none",
        level=0,
    )
    wind = dataclasses.replace(
        job, scenario_label="wind-3", disturbance="wind", level=3, overrides={"disturbances": WIND}
    )
    assert run_job(job, tmp_path)["status"] == "ok"
    assert run_job(wind, tmp_path)["status"] == "ok"
    records = {r.job["scenario_label"]: r for r in load_records(tmp_path)}
    assert records["calm"].stats["plan_cache"] == "solved"
    assert records["wind-3"].stats["plan_cache"] == "loaded"
    assert len(entries(tmp_path / "policies")) == 1


def test_entry_names_stay_inside_the_cache_folder(tiny, tmp_path):
    spec = get_method("hover")
    key = cache_key(spec, make_problem(tiny), spec.resolve_budget("quick", None), 0)
    key["scenario"] = "../../etc/my scenario"
    plan_path, meta_path = entry_paths(tmp_path, key)
    assert plan_path.parent == meta_path.parent == tmp_path / PLANS
    assert "/" not in plan_path.name and " " not in plan_path.name
