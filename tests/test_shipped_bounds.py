"""The certified bounds that ship with the package (``uavbench/data/bounds``, written by
``scripts/ship_bounds.py``): current for the quick profile's problems, equal to a fresh
computation, and taken by run-all instead of computed."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from uavbench import store
from uavbench.bounds import BOUND_VERSION, BoundSettings, _geometry, group_regions, slot_bound
from uavbench.deploy import DEPLOY_SEED, deploy
from uavbench.jobs import Job, bound_experiments, expand_jobs, load_profile
from uavbench.references import bound_key, power_sweep, shipped_references
from uavbench.runner import record_scenarios, run_jobs

RERUN = "run `python scripts/ship_bounds.py` to ship the bounds of the current code"


def _quick_bound_problems() -> dict[str, Job]:
    """The quick profile's problems with `bounds: true`, by bound key (one job each)."""
    profile = load_profile("quick")
    jobs, _ = expand_jobs(profile)
    wanted = bound_experiments(profile)
    out = {}
    for job in jobs:
        if job.experiment in wanted:
            sc = job.load_scenario()
            dep = deploy(sc, seed=DEPLOY_SEED, clustering="takm", n_uavs=job.n_uavs)
            out.setdefault(bound_key(sc, dep, BoundSettings()), job)
    return out


@pytest.fixture(scope="module")
def problems():
    return _quick_bound_problems()


def test_every_quick_bound_ships_under_its_current_key(problems):
    shipped = shipped_references()
    missing = sorted({j.scenario_label for k, j in problems.items() if k not in shipped})
    assert not missing, f"no shipped bound for {missing}: {RERUN}"
    for key in problems:
        assert shipped[key]["key"] == key
        settings = shipped[key]["bounds"]["reachable"]["details"]["settings"]
        assert settings == json.loads(json.dumps(asdict(BoundSettings()))), RERUN


def test_a_shipped_bound_equals_a_fresh_computation(problems):
    """One slot group of the reachable bound (the first: the smallest discs, seconds) and
    the power sweep, computed now, equal the shipped file's to the last bit; the three
    bounds are ordered and above the loiter plan's EE."""
    from uavbench.methods import make_problem

    key, job = next(iter(problems.items()))
    refs = shipped_references()[key]
    sc = job.load_scenario()
    problem = make_problem(sc, n_uavs=job.n_uavs)
    st = BoundSettings()
    value, _ = slot_bound(_geometry(sc, st), group_regions(sc, problem.deployment, st)[0], st)
    group = refs["bounds"]["reachable"]["details"]["groups"][0]
    assert value == group["bound"], (value, group["bound"], RERUN)
    assert power_sweep(sc, problem) == refs["power_sweep"], RERUN
    b = {kind: refs["bounds"][kind]["value"] for kind in ("single-user", "static", "reachable")}
    assert b["reachable"] <= b["static"] <= b["single-user"], b
    assert refs["power_sweep"]["ee"][-1] <= b["reachable"], (refs["power_sweep"], b)


@pytest.mark.slow
def test_every_shipped_bound_equals_a_fresh_computation(problems):
    """The whole computation (minutes per problem on 2 cores)."""
    from uavbench.methods import make_problem
    from uavbench.references import compute_references

    for key, job in problems.items():
        sc = job.load_scenario()
        fresh = compute_references(sc, make_problem(sc, n_uavs=job.n_uavs), n_workers=2)
        shipped = shipped_references()[key]
        assert fresh["bounds"]["reachable"]["value"] == shipped["bounds"]["reachable"]["value"]
        assert fresh["bounds"]["static"]["value"] == shipped["bounds"]["static"]["value"]
        assert fresh["power_sweep"] == shipped["power_sweep"]


def test_run_all_takes_the_shipped_bound_instead_of_computing_it(tmp_path, problems):
    """The problems of the quick profile's bound experiments need no bound task: their
    files are copied into the store, equal to the shipped ones but for the mark that says
    so, which the report's gap table shows beside the bound's wall time."""
    profile = load_profile("quick")
    jobs, _ = expand_jobs(profile, experiments=["main"], methods=["hover"], seeds=[0])
    tasks = record_scenarios(jobs, tmp_path, bound_experiments(profile))
    assert tasks == []
    stored = store.read_references(tmp_path)
    shipped = shipped_references()
    assert stored and all(stored[k] == {**shipped[k], "shipped": True} for k in stored)
    assert record_scenarios(jobs, tmp_path / "b", bound_experiments(profile), use_shipped=False)
    lines = []
    counts = run_jobs(
        jobs,
        tmp_path / "c",
        n_workers=1,
        progress=False,
        log=lines.append,
        bound_experiments=bound_experiments(profile),
    )
    assert counts["bounds"] == 0 and counts["bounds_shipped"] == 1, counts
    assert any("taken from the package's shipped files" in line for line in lines), lines
    from uavbench.report.tables import _bound_wall

    assert all(_bound_wall(refs).endswith(" (shipped)") for refs in stored.values())
    facts = store.read_scenario_facts(tmp_path)
    assert all(f.get("bound_version") == BOUND_VERSION for f in facts if "bound_key" in f)
