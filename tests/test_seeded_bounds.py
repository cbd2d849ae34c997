"""Realised-world bounds of worlds that depend on the seed (SPEC 10-11) through the runner,
the store, the merge and the report: a closed-loop job flies the world of its own seed, so
such a world gets one bound per (problem, world seed), each under its own key, and every
reader compares a run with its own world's bound; a world that is one for every seed
keeps its one bound and key; an open-loop job on a seeded world is refused up front.

The store is tiny (`tiny` cut to 4 slots, hover and loiter replayed, 2 seeds, coarse
bounds): one run of every job and bound, about 10 s, shared by the module."""

from __future__ import annotations

import shutil
from dataclasses import asdict

import pytest

from uavbench import runner, store
from uavbench.bounds import Bound, BoundSettings, covers
from uavbench.deploy import DEPLOY_SEED, deploy
from uavbench.evaluator import evaluate
from uavbench.fields import ProfileError
from uavbench.jobs import Job, bound_experiments, expand_jobs, load_profile, load_spec
from uavbench.merge import merge_stores
from uavbench.methods import make_problem
from uavbench.plan import Plan
from uavbench.realised_bound import world_digest
from uavbench.references import bound_key, compute_references
from uavbench.report import hard, tables
from uavbench.report.build import build_report, problem_references
from uavbench.sim import make_world
from uavbench.store import reference_key, references_of

SETTINGS = {"power_points": 4, "max_boxes": 50}
SLOTS = "episode: {slots: 4}"
ACTIVITY = f"{{{SLOTS}, disturbances: {{activity: {{off_fraction: 0.3, mean_off_slots: 2}}}}}}"
POPUP = f"{{{SLOTS}, disturbances: {{popup_threat: {{center: [60, 60], radius_m: 10, slot: 3}}}}}}"
METHODS = "[{method: hover, controller: replay}, {method: loiter, controller: replay}]"
PROFILE = f"""name: seeded
seeds: [0, 1]
budget: quick
experiments:
  - {{name: hard-seeded, closed_loop: true, bounds: {SETTINGS}, methods: {METHODS},
     scenarios: [{{scenario: tiny, label: act, disturbance: activity, level: 0.3,
     overrides: {ACTIVITY}}}]}}
  - {{name: hard-dynamic, closed_loop: true, bounds: {SETTINGS}, methods: {METHODS},
     scenarios: [{{scenario: tiny, label: popup, disturbance: popup, level: 1,
     overrides: {POPUP}}}]}}
"""
"""Random on/off activity (a world per seed) and a pop-up threat (one world), in closed
loop with bounds; the names make them hard-set experiments, so its tables read them."""


def quiet_run(jobs, root, profile, lines=None):
    log = lines.append if lines is not None else lambda *_: None
    exps = bound_experiments(profile)
    return runner.run_jobs(jobs, root, n_workers=1, progress=False, log=log, bound_experiments=exps)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """(profile, jobs, store root, progress lines, counts) of one run of the profile."""
    base = tmp_path_factory.mktemp("seeded")
    path = base / "p.yaml"
    path.write_text(PROFILE)
    profile = load_profile(path)
    jobs, _ = expand_jobs(profile)
    lines: list[str] = []
    counts = quiet_run(jobs, base / "store", profile, lines)
    return profile, jobs, base / "store", lines, counts


def facts_of(root, label):
    (facts,) = [f for f in store.read_scenario_facts(root) if f["label"] == label]
    return facts


def seeded_records(root):
    return sorted(
        (r for r in store.load_records(root) if r.scenario_label == "act"),
        key=lambda r: (r.seed, r.label),
    )


def problem_of(job):
    sc = load_spec(store.problem_spec(job))
    return sc, make_problem(sc)


def test_a_seeded_world_gets_one_bound_per_world_seed_under_its_own_key(run):
    _, jobs, root, lines, counts = run
    assert counts == {"done": 8, "failed": 0, "skipped": 0, "bounds": 3, "bounds_shipped": 0}
    facts = facts_of(root, "act")
    assert "bound_key" not in facts and set(facts["bound_keys"]) == {"0", "1"}
    job = next(j for j in jobs if j.scenario_label == "act")
    sc = job.load_scenario()
    takm = deploy(sc, seed=DEPLOY_SEED, clustering="takm")
    st = BoundSettings(**SETTINGS)
    for seed, key in facts["bound_keys"].items():
        assert key == bound_key(sc, takm, st, int(seed))
    assert facts["bound_keys"]["0"] != facts["bound_keys"]["1"]
    refs = store.read_references(root)
    for seed, key in facts["bound_keys"].items():
        assert refs[key]["world_seed"] == int(seed)
        assert refs[key]["bounds"]["realised"]["details"]["world_seed"] == int(seed)
    values = {refs[k]["bounds"]["realised"]["value"] for k in facts["bound_keys"].values()}
    assert len(values) == 2  # two worlds, two bounds
    named = [line for line in lines if line.startswith("done   bounds/")]
    assert sorted(line.split(":")[0] for line in named) == [
        "done   bounds/act/world-seed-0",
        "done   bounds/act/world-seed-1",
        "done   bounds/popup",
    ]


def test_a_seed_independent_world_keeps_its_one_bound_and_key(run):
    _, jobs, root, _, _ = run
    facts = facts_of(root, "popup")
    assert "bound_keys" not in facts
    job = next(j for j in jobs if j.scenario_label == "popup")
    sc = job.load_scenario()
    takm = deploy(sc, seed=DEPLOY_SEED, clustering="takm")
    assert facts["bound_key"] == bound_key(sc, takm, BoundSettings(**SETTINGS))  # no seed
    refs = store.read_references(root)[facts["bound_key"]]
    assert "world_seed" not in refs
    found, _ = problem_references(root)
    popup = [r for r in store.load_records(root) if r.scenario_label == "popup"]
    own = found[store.problem_key(asdict(job))]
    assert popup and all(references_of(found, r.job) is own for r in popup)
    assert len(store.read_references(root)) == 3  # act x 2 seeds, popup x 1


def test_each_run_is_compared_with_its_own_worlds_bound(run):
    """By hand: seed 1's realised bound from compute_references; the report's lookup, the
    gap table's row and the hard set's score of each run use its own seed's bound."""
    _, _, root, _, _ = run
    found, labels = problem_references(root)
    recs = seeded_records(root)
    sc, problem = problem_of(recs[0].job)
    by_hand = compute_references(sc, problem, BoundSettings(**SETTINGS), world_seed=1)
    want = by_hand["bounds"]["realised"]["value"]
    for r in recs:
        assert references_of(found, r.job)["world_seed"] == r.seed
        assert reference_key(found, r.job) == store.world_key(r.job, r.seed)
    seed1 = [r for r in recs if r.seed == 1]
    assert all(tables.run_bound(found, r)["value"] == want for r in seed1)
    other = {tables.run_bound(found, r)["value"] for r in recs if r.seed == 0}
    assert other and want not in other
    gap = tables.gap_table([], found, labels, store.load_records(root))
    row = gap.set_index("scenario").loc["act (world seed 1)"]
    assert row["realised (Mbit/J)"] == f"{want / 1e6:.4f}"
    best = max(r.ee_bit_per_j for r in seed1 if r.feasible)
    assert row["best certified (Mbit/J)"] == f"{best / 1e6:.4f}"
    assert row["gap (%)"] == f"{100 * (1 - best / want):.2f}"
    ee = tables.ee_table(recs, found).set_index("method").loc["loiter"]
    loiters = [r for r in recs if r.method == "loiter"]
    own = [tables.run_bound(found, r)["value"] for r in loiters]
    assert ee["bound (Mbit/J)"] == f"{sum(own) / 2 / 1e6:.3f} (mean of 2)"
    share = sum(r.ee_bit_per_j / b for r, b in zip(loiters, own, strict=True)) / 2
    assert ee["EE/bound (%)"] == f"{100 * share:.1f}" and ee["certified"] == "2/2"
    facts = hard.instance_facts(recs, found)
    assert facts["act"]["how"] == hard.PER_WORLD
    scores = hard.method_scores(recs, facts)
    loiter1 = next(r for r in seed1 if r.method == "loiter")
    assert scores["loiter"]["act"][1] == pytest.approx(loiter1.ee_bit_per_j / want, rel=1e-12)


def test_every_bound_lies_above_every_run_of_its_world(run):
    """covers() on the plan re-scored in the world its seed draws (the bound's own world,
    by digest), and the EE below the bound; the hard set's check agrees."""
    _, _, root, _, _ = run
    found, _ = problem_references(root)
    recs = seeded_records(root)
    sc, problem = problem_of(recs[0].job)
    for r in recs:
        stored = references_of(found, r.job)["bounds"]["realised"]
        plan = Plan.load(r.path / store.PLAN)
        world = make_world(sc, plan.n_uavs, r.seed)
        assert plan.world_seed == r.seed
        assert world_digest(world) == stored["details"]["world_digest"]
        metrics = evaluate(sc, plan, world)
        assert covers(Bound(**stored), plan, metrics, world)
        assert metrics.ee <= stored["value"]
    assert hard.bound_check(recs, found) == (len(recs), 0)


def test_the_report_names_each_world(run, tmp_path):
    _, _, root, _, _ = run
    copy = tmp_path / "store"
    shutil.copytree(root, copy)
    text = build_report(copy)["report"].read_text()
    assert "| act (world seed 0) |" in text and "| act (world seed 1) |" in text
    assert "bound per world seed" in text


def test_a_stopped_run_computes_only_the_missing_seeds(run, tmp_path):
    profile, jobs, root, _, _ = run
    copy = tmp_path / "store"
    shutil.copytree(root, copy)
    seed1 = facts_of(copy, "act")["bound_keys"]["1"]
    (copy / store.BOUNDS / f"{seed1}.json").unlink()  # stopped before seed 1's bound
    lines: list[str] = []
    counts = quiet_run(jobs, copy, profile, lines)
    assert counts["bounds"] == 1 and counts["skipped"] == len(jobs) and counts["done"] == 0
    assert [line.split(":")[0] for line in lines if "bounds/" in line] == [
        "done   bounds/act/world-seed-1"
    ]
    assert seed1 in store.read_references(copy)


def test_runs_of_other_seeds_add_their_worlds(tmp_path, run):
    """A run of seed 0, then one of seed 1: the facts key both worlds, the second run asks
    for seed 1's bound only (record_scenarios computes nothing)."""
    profile, jobs, _, _, _ = run
    exps = bound_experiments(profile)
    act = [j for j in jobs if j.scenario_label == "act"]
    first = runner.record_scenarios([j for j in act if j.seed == 0], tmp_path, exps)
    assert [t.world_seed for t in first] == [0] and first[0].name == "bounds/act/world-seed-0"
    store.write_references(tmp_path, {"key": first[0].key, "bounds": {}})  # as if computed
    second = runner.record_scenarios([j for j in act if j.seed == 1], tmp_path, exps)
    assert [t.world_seed for t in second] == [1]
    assert set(facts_of(tmp_path, "act")["bound_keys"]) == {"0", "1"}


def test_a_merge_finds_each_stores_world_seeds(run, tmp_path):
    """Two stores, one seed's bound each: the merged store's facts key both worlds."""
    _, _, root, _, _ = run
    dest = tmp_path / "dest"
    shutil.copytree(root, dest)
    facts_path = next((dest / store.SCENARIOS).glob("act-*.json"))
    facts = store.read_scenario_facts_file(facts_path)
    seed1 = facts["bound_keys"].pop("1")
    store.write_scenario_facts(dest, facts_path.stem, facts)
    (dest / store.BOUNDS / f"{seed1}.json").unlink()
    assert len(problem_references(dest)[0]) == 2
    counts = merge_stores(dest, [root])
    assert counts.bounds == 1 and counts.scenarios == 1
    assert facts_of(dest, "act")["bound_keys"] == facts_of(root, "act")["bound_keys"]
    assert len(problem_references(dest)[0]) == 3


def test_an_open_loop_job_on_a_seeded_world_is_refused_up_front(tmp_path):
    """Its world has no seed to key a bound by: a one-line error, before anything runs."""
    over = {"episode": {"slots": 4}, "disturbances": {"wind": {"mean_mps": [2, 0]}}}
    job = Job(experiment="e", method="hover", label="hover", scenario="tiny", overrides=over)
    with pytest.raises(ProfileError, match="depends on the seed") as err:
        runner.run_jobs([job], tmp_path, progress=False, bound_experiments={"e": {}})
    assert "\n" not in str(err.value) and "wind" in str(err.value)
    assert not list((tmp_path / "runs").iterdir())
    calm = Job(experiment="e", method="hover", label="hover", scenario="tiny")
    assert runner.wanted_bounds([calm], {"e": {}}).world_seeds == {}


def test_a_run_that_flew_another_world_fails():
    """The guard that keeps a run's bound its own: a realised plan whose world seed is not
    its job's seed is refused."""
    job = Job(experiment="e", method="hover", label="hover", seed=1, controller="replay")
    plan = Plan(positions=[[[0.0, 0.0]], [[1.0, 0.0]]], tx_power_w=[[0.1]], world_seed=2)
    with pytest.raises(ValueError, match="world of seed 2"):
        runner._check_world_seed(job, plan)
    runner._check_world_seed(job, Plan(plan.positions, plan.tx_power_w, world_seed=1))
