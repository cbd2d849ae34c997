"""Profiles, jobs, the store, resume after a kill, and local vs Ray executors."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uavbench as ub
from uavbench import store
from uavbench.bounds import covers_facts
from uavbench.costs import QUICK_JOB_S
from uavbench.jobs import (
    Job,
    ProfileError,
    bound_experiments,
    expand_jobs,
    load_profile,
    seed_rounds,
)
from uavbench.runner import plan_digest, progress_rows, record_fingerprint, run_job, run_jobs

DATA = Path(__file__).parent / "data"
TINY_PROFILE = DATA / "tiny-profile.yaml"


def test_shipped_profiles_are_valid():
    for name in ("quick", "paper", "city"):
        profile = load_profile(name)
        jobs, _ = expand_jobs(profile)
        assert jobs, name
        assert len({j.key for j in jobs}) == len(jobs)


def test_quick_profile_covers_every_installed_method():
    jobs, _ = expand_jobs(load_profile("quick"))
    assert {j.method for j in jobs} == set(ub.methods())
    static = {j.scenario_label for j in jobs if j.controller is None}
    assert static == {"paper", "paper-accel", "paper-u4"}
    loop = {j.scenario_label for j in jobs if j.controller is not None}
    assert loop == {"calm", "wind-6", "gps-20", "users-1.5", "onoff-20", "popup", "stm32h7"}
    assert {j.seed for j in jobs} == {0, 1, 2, 3, 4}


def test_filters_narrow_a_profile():
    profile = load_profile(TINY_PROFILE)
    jobs, _ = expand_jobs(profile, methods=["loiter"], scenarios=["tiny-u5"], seeds=[1])
    assert [j.key for j in jobs] == ["main/loiter/tiny-u5/seed1"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("name: x\nexperiments: []\n", "non-empty list"),
        ("name: x\nexperiments: [{name: a, methods: all}]\n", r"missing key\(s\) \['scenarios'\]"),
        (
            "name: x\nseeds: [-1]\nexperiments: [{name: a, methods: all, scenarios: [tiny]}]\n",
            "non-negative",
        ),
        (
            "name: x\nexperiments: [{name: a, methods: all, scenarios: [tiny], colour: 1}]\n",
            "unknown key",
        ),
        (
            "name: x\nexperiments: [{name: a, methods: [{method: hover, config: 3}], "
            "scenarios: [tiny]}]\n",
            r"methods\[0\].config must be a mapping",
        ),
        (
            "name: x\nexperiments: [{name: a, methods: all, "
            "scenarios: [{scenario: tiny, user_seed: -2}]}]\n",
            r"scenarios\[0\].user_seed must be a non-negative integer",
        ),
        (
            "name: x\nexperiments: [{name: a, methods: all, scenarios: [3]}]\n",
            r"scenarios\[0\] must be a name or a mapping",
        ),
    ],
)
def test_bad_profiles(tmp_path, text, message):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ProfileError, match=message):
        load_profile(path)


def test_a_method_entry_may_run_fewer_seeds(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(
        "name: x\nseeds: [0, 1, 2]\nexperiments: [{name: a, scenarios: [tiny], methods: "
        "[hover, {method: loiter, seeds: [0]}]}]\n"
    )
    jobs, _ = expand_jobs(load_profile(path))
    assert sorted((j.method, j.seed) for j in jobs) == [
        ("hover", 0),
        ("hover", 1),
        ("hover", 2),
        ("loiter", 0),
    ]
    path.write_text(
        "name: x\nexperiments: [{name: a, scenarios: [tiny], methods: "
        "[{method: loiter, seeds: [-1]}]}]\n"
    )
    with pytest.raises(ProfileError, match=r"methods\[0\].seeds"):
        load_profile(path)


def test_unknown_method_in_profile(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("name: x\nexperiments: [{name: a, methods: [nope], scenarios: [tiny]}]\n")
    with pytest.raises(ProfileError, match="unknown method 'nope'"):
        expand_jobs(load_profile(path))


def test_failed_job_is_recorded_not_raised(tmp_path):
    job = Job(
        experiment="e",
        method="hover",
        label="hover",
        scenario="tiny",
        scenario_label="tiny",
        overrides={"uavs": {"count": 99}},
    )
    summary = run_job(job, tmp_path)
    assert summary["status"] == "failed" and "larger than the K = 40" in summary["error"]
    rec = store.read_record(tmp_path / "runs" / job.dirname)
    assert rec.status == "failed" and "ScenarioError" in rec.error


def test_records_carry_provenance_and_plan(tmp_path):
    job = Job(
        experiment="e", method="loiter", label="loiter", scenario="tiny", scenario_label="tiny"
    )
    run_job(job, tmp_path)
    rec = store.read_record(tmp_path / "runs" / job.dirname)
    prov = rec.provenance
    assert prov["scenario_hash"] == ub.load_scenario("tiny").hash
    assert prov["uavbench"] == ub.__version__ and "numpy" in prov["libraries"]
    plan = ub.Plan.load(tmp_path / "runs" / job.dirname / store.PLAN)
    again = ub.evaluate(ub.load_scenario("tiny"), plan)
    assert rec.metrics["ee"] == again.ee


def test_a_record_names_the_code_its_process_started_with(tmp_path, monkeypatch):
    """The checkout moves on (a commit) under a running process: its records keep the
    commit it started with and carry the new one as git_commit_at_record."""
    commits = iter(["a" * 40, "b" * 40])
    monkeypatch.setattr(store, "_git_commit", lambda: next(commits, "b" * 40))
    store.code_commit.cache_clear()
    try:
        store.code_commit()  # the worker starts at commit a
        job = Job(
            experiment="e", method="hover", label="hover", scenario="tiny", scenario_label="tiny"
        )
        run_job(job, tmp_path)  # and finishes after the checkout moved to b
        prov = store.read_record(tmp_path / "runs" / job.dirname).provenance
        assert prov["git_commit"] == "a" * 40 and prov["git_commit_at_record"] == "b" * 40
        monkeypatch.setattr(store, "_git_commit", lambda: "a" * 40)
        run_job(job, tmp_path / "still")  # no change: no second field
        prov = store.read_record(tmp_path / "still" / "runs" / job.dirname).provenance
        assert prov["git_commit"] == "a" * 40 and "git_commit_at_record" not in prov
        during = iter(["a" * 40, "c" * 40])  # at the job's start, at its end
        monkeypatch.setattr(store, "_git_commit", lambda: next(during, "c" * 40))
        run_job(job, tmp_path / "during")  # a commit while the job ran counts too
        prov = store.read_record(tmp_path / "during" / "runs" / job.dirname).provenance
        assert prov["git_commit_at_record"] == "c" * 40
    finally:
        store.code_commit.cache_clear()


def test_rerun_skips_finished_jobs(tmp_path):
    jobs, _ = expand_jobs(load_profile(TINY_PROFILE))
    first = run_jobs(jobs, tmp_path, n_workers=1, progress=False, log=lambda *_: None)
    assert first == {"done": len(jobs), "failed": 0, "skipped": 0, "bounds": 0, "bounds_shipped": 0}
    second = run_jobs(jobs, tmp_path, n_workers=1, progress=False, log=lambda *_: None)
    assert second == {
        "done": 0,
        "failed": 0,
        "skipped": len(jobs),
        "bounds": 0,
        "bounds_shipped": 0,
    }


def test_bounds_are_computed_once_per_problem_and_cached(tmp_path):
    """Two problems ask for a bound; a problem that differs only in a parameter the bound
    ignores (the reward weight zeta_c) shares its bound file; a rerun computes none."""
    profile = load_profile(TINY_PROFILE)
    profile["experiments"][1]["bounds"] = True  # reward-ablation: zeta_saf-10, zeta_c-0
    jobs, _ = expand_jobs(profile)
    quiet = {"n_workers": 2, "progress": False, "log": lambda *_: None}
    first = run_jobs(jobs, tmp_path, bound_experiments=bound_experiments(profile), **quiet)
    assert first["bounds"] == 2 and first["failed"] == 0  # tiny and tiny-u5
    facts = {f["label"]: f for f in store.read_scenario_facts(tmp_path)}
    assert facts["tiny"]["bound_key"] == facts["zeta_c-0"]["bound_key"]
    assert facts["tiny"]["bound_key"] != facts["tiny-u5"]["bound_key"]
    refs = store.read_references(tmp_path)
    assert set(refs) == {f["bound_key"] for f in facts.values()}
    again = run_jobs(jobs, tmp_path, bound_experiments=bound_experiments(profile), **quiet)
    assert again["bounds"] == 0 and again["skipped"] == len(jobs)


def test_a_failing_bound_is_reported_and_the_jobs_go_on(tmp_path, monkeypatch):
    from uavbench import runner

    task = runner.BoundTask(
        spec={"scenario": "no-such", "user_seed": None, "overrides": None, "n_uavs": None},
        label="x",
        key="k",
    )
    out = runner.run_bound_task(task, tmp_path)
    assert out["status"] == "failed" and "no-such" in out["error"]
    assert "FAILED bounds/x" in runner.summary_line(out)


def test_store_keeps_each_scenarios_deployments(tmp_path):
    jobs, _ = expand_jobs(load_profile(TINY_PROFILE))
    run_jobs(jobs, tmp_path, n_workers=1, progress=False, log=lambda *_: None)
    facts = store.read_scenario_facts(tmp_path)
    assert {f["label"] for f in facts} == {j.scenario_label for j in jobs}
    for f in facts:
        sc = ub.load_scenario(
            f["spec"]["scenario"],
            user_seed=f["spec"]["user_seed"],
            overrides=f["spec"]["overrides"],
        )
        assert f["scenario_hash"] == sc.hash
        assert f["takm"]["clustering"] == "takm" and f["ckm"]["clustering"] == "ckm"
        assert f["takm"]["n_uavs"] == f["ckm"]["n_uavs"] == ub.deploy(sc).n_uavs
        np.testing.assert_array_equal(f["takm"]["centroids_m"], ub.deploy(sc).centroids)


def test_killed_run_resumes_without_corrupt_records(tmp_path):
    """SIGKILL a run-all mid-job; the same command again keeps the finished records and
    runs the rest. The kill lands at a known state: with one worker, the third job
    (hover seed 1) is parked at its gate (:mod:`jobgate`), mid-job, after exactly the
    first two (hover and loiter seed 0) finished."""
    from jobgate import Gate, launch

    profile = tmp_path / "many.yaml"
    profile.write_text(
        "name: many\nbudget: quick\nseeds: [0, 1, 2, 3, 4, 5, 6, 7]\n"
        "experiments: [{name: main, methods: [hover, loiter], scenarios: [paper]}]\n"
    )
    out = tmp_path / "store"
    args = ["--profile", str(profile), "--out", str(out), "--jobs", "1", "--no-progress"]
    jobs = seed_rounds(expand_jobs(load_profile(profile))[0])
    assert [(j.method, j.seed) for j in jobs[:3]] == [("hover", 0), ("loiter", 0), ("hover", 1)]
    gate = Gate(jobs[2], out)
    try:
        with launch([*args, "--no-report"], tmp_path) as run:
            run.parked(gate)
            os.killpg(run.pid, signal.SIGKILL)
            run.wait(timeout=60)
    finally:
        gate.remove()  # the resumed run solves that job as usual
    finished = sorted(out.glob("runs/*/record.json"))
    assert len(finished) == 2, f"{len(finished)} records at the kill, not 2: {finished}"
    for path in finished:
        assert json.loads(path.read_text())["status"] == "ok", path
    resume = [sys.executable, "-m", "uavbench", "run-all", *args]  # writes the report too
    done = subprocess.run(resume, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 finished job(s) found" in done.stdout, done.stdout
    assert "14 done, 0 failed, 2 skipped" in done.stdout, done.stdout
    records = list(out.glob("runs/*/record.json"))
    assert len(records) == 16, f"{len(records)} records after the resume, not 16"
    assert not list(out.glob("runs/*/.*.tmp"))
    report = (out / "REPORT.md").read_text()
    assert re.search(r"\| main \| loiter \| paper \| [^|]*\(n=8\) \|", report)


def test_local_and_ray_records_are_identical(tmp_path):
    pytest.importorskip("ray")
    profile = load_profile(TINY_PROFILE)
    jobs, _ = expand_jobs(profile, seeds=[0])
    quiet = {"n_workers": 2, "progress": False, "log": lambda *_: None}
    bounds = bound_experiments(profile)
    run_jobs(jobs, tmp_path / "local", bound_experiments=bounds, **quiet)
    run_jobs(jobs, tmp_path / "ray", executor="ray", bound_experiments=bounds, **quiet)
    local = store.load_records(tmp_path / "local")
    remote = store.load_records(tmp_path / "ray")
    assert len(local) == len(remote) == len(jobs)
    for a, b in zip(local, remote, strict=True):
        assert record_fingerprint(a) == record_fingerprint(b), a.key
        assert plan_digest(a.path) == plan_digest(b.path)
    refs_local = store.read_references(tmp_path / "local")
    refs_ray = store.read_references(tmp_path / "ray")  # bound tasks run as Ray tasks too
    assert set(refs_local) == set(refs_ray) and len(refs_local) == 2
    for key, ref in refs_local.items():
        for kind, bound in ref["bounds"].items():  # values equal; wall times differ
            assert bound["value"] == refs_ray[key]["bounds"][kind]["value"], (key, kind)


def test_run_all_exit_code_reports_failures(tmp_path):
    """An impossible rate target only shows when Algorithm 2 runs: a recorded failure,
    exit 1, the other jobs done (a fleet larger than K is refused up front instead)."""
    profile = tmp_path / "bad.yaml"
    profile.write_text(
        "name: bad\nexperiments: [{name: e, methods: [hover], scenarios: "
        "[tiny, {scenario: tiny, label: broken, overrides: "
        "{uavs: {count: auto, max: 2}, system: {r_min_bps: 1.0e8}}}]}]\n"
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "uavbench",
            "run-all",
            "--profile",
            str(profile),
            "--out",
            str(tmp_path / "s"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr
    assert "1 done, 1 failed" in proc.stdout
    assert "Failed jobs" in (tmp_path / "s" / "REPORT.md").read_text()
    assert np.isfinite(store.load_records(tmp_path / "s")[0].wall_s)


def test_a_changed_named_budget_reruns_its_jobs(tmp_path, monkeypatch):
    """The job hash names the budget, not its values: a finished job whose budget now
    resolves to other settings (a spec edited in code) is stale and runs again."""
    from uavbench.freshness import finished_or_why
    from uavbench.registry import get_method

    job = Job(
        experiment="main", method="gpso", label="gpso", scenario="tiny", scenario_label="tiny"
    )
    quiet = {"n_workers": 1, "progress": False}
    assert run_jobs([job], tmp_path, log=lambda *_: None, **quiet)["done"] == 1
    job_dir = tmp_path / "runs" / job.dirname
    assert finished_or_why(job_dir, job) is None
    spec = get_method("gpso")
    monkeypatch.setitem(spec.budgets, "quick", {**spec.budgets["quick"], "iterations": 3})
    why = finished_or_why(job_dir, job)
    assert why.startswith("its settings changed") and "iterations: 15 -> 3" in why
    lines = []
    assert run_jobs([job], tmp_path, log=lines.append, **quiet)["done"] == 1
    assert any(line.startswith("redo") and "iterations" in line for line in lines)
    # (the worker process does not see the monkeypatch, so the re-run used 15 again)


def test_a_setting_added_later_at_its_default_is_not_a_change(tmp_path):
    """Records written before a setting existed stay valid while it is at its default."""
    from uavbench.freshness import finished_or_why

    job = Job(
        experiment="main", method="gpso", label="gpso", scenario="tiny", scenario_label="tiny"
    )
    run_jobs([job], tmp_path, n_workers=1, progress=False, log=lambda *_: None)
    job_dir = tmp_path / "runs" / job.dirname
    rec = json.loads((job_dir / "record.json").read_text())
    del rec["stats"]["settings"]["c1"]  # as if c1 had not existed when it ran
    del rec["integrity"]["job_sha256"]  # (nor the seal of the job's stats, written since)
    (job_dir / "record.json").write_text(json.dumps(rec))
    assert finished_or_why(job_dir, job) is None
    rec["stats"]["settings"]["c1"] = 0.123  # ran with another value
    (job_dir / "record.json").write_text(json.dumps(rec))
    assert "c1" in finished_or_why(job_dir, job)


def test_dry_run_counts_what_is_left_and_writes_nothing(tmp_path, capsys):
    from uavbench.cli import main

    profile = tmp_path / "two.yaml"
    profile.write_text(
        "name: two\nbudget: quick\nseeds: [0, 1, 2]\n"
        "experiments: [{name: main, methods: [hover, loiter], scenarios: [tiny]}]\n"
    )
    out = tmp_path / "store"
    base = ["run-all", "--profile", str(profile), "--out", str(out), "--no-progress"]
    assert main([*base, "--seeds", "0,1", "--methods", "hover", "--no-report"]) == 0
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    capsys.readouterr()
    assert main([*base, "--dry-run", "--out", str(tmp_path / "empty")]) == 0
    empty = capsys.readouterr().out
    assert "6 job(s): 0 finished, 6 left, about 0.0 h of job time" in empty
    assert "6 of them from the documented estimates" in empty
    assert not (tmp_path / "empty").exists()  # a dry run creates no store
    assert main([*base, "--dry-run", "--jobs", "2"]) == 0
    text = capsys.readouterr().out
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    assert "dry run: nothing runs" in text
    assert re.search(r"main +hover +3 +2 +1 +[0-9.]+ s +0\.00\n", text)
    assert re.search(r"main +loiter +3 +0 +3 +- +0\.00 est\.", text)
    assert "left per experiment (core-h): main 0.00" in text
    assert "6 job(s): 2 finished, 4 left" in text
    assert "3 of them from the documented estimates" in text
    rows = {r["method"]: r for r in progress_rows(expand_jobs(load_profile(profile))[0], out)}
    assert rows["hover"]["finished"] == 2 and rows["hover"]["left"] == 1
    assert rows["hover"]["left_est_s"] == pytest.approx(rows["hover"]["mean_job_s"])
    assert rows["loiter"]["mean_job_s"] is None and rows["loiter"]["source"] == "estimate"
    assert rows["loiter"]["left_est_s"] == 3 * QUICK_JOB_S
    assert main([*base, "--no-report"]) == 0
    capsys.readouterr()
    assert main([*base, "--dry-run"]) == 0
    assert "6 job(s): all finished, nothing left to run." in capsys.readouterr().out


def test_jobs_run_in_seed_rounds():
    """Every method's first seed, then every method's second: a run stopped anywhere
    leaves the methods with about as many seeds each."""
    from uavbench.jobs import seed_rounds

    def job(label, seed, scenario="paper"):
        return Job(
            experiment="e",
            method="hover",
            label=label,
            scenario=scenario,
            scenario_label=scenario,
            seed=seed,
        )

    # profile order: methods outer, scenarios, seeds inner (as expand_jobs makes them)
    jobs = [job("a", s) for s in (3, 1, 2)] + [job("a", 1, "tiny")]
    jobs += [job("b", s) for s in (3, 1)] + [job("b", s, "tiny") for s in (1, 2)]
    later = dataclasses.replace(job("a", 3), experiment="f")
    order = [(j.experiment, j.label, j.scenario_label, j.seed) for j in seed_rounds(jobs + [later])]
    assert order == [
        ("e", "a", "paper", 3),  # round 1, scenario by scenario
        ("e", "b", "paper", 3),
        ("e", "a", "tiny", 1),
        ("e", "b", "tiny", 1),
        ("f", "a", "paper", 3),  # the next experiment's round 1
        ("e", "a", "paper", 1),  # round 2
        ("e", "b", "paper", 1),
        ("e", "b", "tiny", 2),
        ("e", "a", "paper", 2),  # round 3
    ]
    assert sorted(seed_rounds(jobs), key=jobs.index) == jobs  # a permutation


def test_a_profile_that_repeats_a_key_is_refused(tmp_path):
    """Two ``seeds:`` in one profile: PyYAML alone would keep the last without a word."""
    bad = tmp_path / "dup.yaml"
    bad.write_text(
        "name: dup\nseeds: [0]\nexperiments:\n  - {name: e, methods: [hover], scenarios: [tiny]}\n"
        "seeds: [0, 1]\n"
    )
    with pytest.raises(ProfileError, match="found key 'seeds' a second time"):
        load_profile(bad)


def test_a_closed_loop_experiment_gets_the_realised_bound_of_its_world(tmp_path):
    """A closed-loop experiment with bounds: a world that is one for every seed (a pop-up
    threat) gets its realised-world bound (SPEC 11), which every covered run respects; a
    world that depends on the seed (wind) gets the bound of each world seed its jobs fly
    (tests/test_seeded_bounds.py)."""
    profile_path = tmp_path / "cl.yaml"
    popup = "{disturbances: {popup_threat: {center: [60, 60], radius_m: 10, slot: 3}}}"
    wind = "{disturbances: {wind: {mean_mps: [2, 0], gust_sigma_mps: 0.5}}}"
    profile_path.write_text(
        "name: cl\nseeds: [0]\nbudget: quick\nexperiments:\n"
        "  - {name: e, closed_loop: true, bounds: {power_points: 4, max_boxes: 50},"
        " methods: [{method: hover, controller: replay}, {method: loiter, controller: replay}],"
        " scenarios: [{scenario: tiny, label: popup, disturbance: popup, level: 1,"
        f" overrides: {popup}}}, {{scenario: tiny, label: wind, disturbance: wind, level: 2,"
        f" overrides: {wind}}}]}}\n"
    )
    profile = load_profile(profile_path)
    jobs, _ = expand_jobs(profile)
    lines = []
    counts = run_jobs(
        jobs,
        tmp_path / "store",
        bound_experiments=bound_experiments(profile),
        n_workers=1,
        progress=False,
        log=lines.append,
    )
    assert counts["done"] == 4 and counts["bounds"] == 2 and counts["failed"] == 0
    assert any(line.startswith("done   bounds/wind/world-seed-0:") for line in lines)
    by_label = {r["label"]: r for r in store.read_references(tmp_path / "store").values()}
    refs = by_label["popup"]
    assert by_label["wind"]["world_seed"] == 0 and "world_seed" not in refs
    bound = refs["bounds"]["realised"]
    assert set(refs["bounds"]) == {"single-user", "realised"}
    records = [r for r in store.load_records(tmp_path / "store") if r.scenario_label == "popup"]
    covered = [
        r
        for r in records
        if covers_facts(bound, r.plan_facts["start_m"], r.plan_facts["min_tx_power_w"], r.feasible)
    ]
    assert covered and all(r.ee_bit_per_j <= bound["value"] for r in covered)


def test_a_new_bound_version_recomputes_the_bounds(tmp_path, monkeypatch):
    """Scenario facts keep their bound key; facts made by other bound code (another
    BOUND_VERSION) are made again, so their problems get bound tasks under new keys."""
    from uavbench import bounds, references, runner

    profile = load_profile(TINY_PROFILE)
    profile["experiments"][1]["bounds"] = True
    jobs, _ = expand_jobs(profile)
    exps = bound_experiments(profile)
    first = runner.record_scenarios(jobs, tmp_path, exps)
    assert first
    monkeypatch.setattr(store, "read_references", lambda root: {t.key: {} for t in first})
    assert runner.record_scenarios(jobs, tmp_path, exps) == []  # all stored, same version
    monkeypatch.setattr(bounds, "BOUND_VERSION", bounds.BOUND_VERSION + 1)
    monkeypatch.setattr(references, "BOUND_VERSION", bounds.BOUND_VERSION)
    again = runner.record_scenarios(jobs, tmp_path, exps)
    assert len(again) == len(first)
    assert {t.key for t in again}.isdisjoint(t.key for t in first)
    facts = store.read_scenario_facts(tmp_path)
    assert {f["bound_version"] for f in facts if "bound_key" in f} == {bounds.BOUND_VERSION}


DRIFT_PROFILE = """
name: drift
seeds: [0]
experiments:
  - name: calm
    bounds: true
    methods: [hover]
    scenarios: [tiny]
  - name: drift
    closed_loop: true
    bounds: {slot_group: 30, power_points: 4, max_boxes: 100}
    methods: [{method: loiter, label: loiter-replay, controller: replay}]
    scenarios:
      - {scenario: tiny, label: drift, overrides: {disturbances: {drift: [
          {hotspot: 0, route: [[400, 300]], speed_mps: 5.0}]}}}
"""


def test_a_new_moving_users_version_rekeys_only_the_worlds_whose_users_move(tmp_path, monkeypatch):
    """The facts of a world whose users move record the moving-user relaxation's version
    (references.facts_bound_version); a new one gives that problem a bound task under a
    new key, and leaves every other problem's facts and bound as they were."""
    from uavbench import realised_bound, runner

    path = tmp_path / "drift.yaml"
    path.write_text(DRIFT_PROFILE)
    profile = load_profile(path)
    jobs, _ = expand_jobs(profile)
    exps = bound_experiments(profile)
    root = tmp_path / "store"
    first = {t.label: t.key for t in runner.record_scenarios(jobs, root, exps)}
    assert set(first) == {"tiny", "drift"}
    versions = {f["label"]: f["bound_version"] for f in store.read_scenario_facts(root)}
    assert versions["drift"] == f"{versions['tiny']}+moving-users-v3"
    monkeypatch.setattr(store, "read_references", lambda root: {k: {} for k in first.values()})
    assert runner.record_scenarios(jobs, root, exps) == []
    monkeypatch.setattr(realised_bound, "MOVING_USERS_VERSION", 99)
    again = runner.record_scenarios(jobs, root, exps)
    assert [t.label for t in again] == ["drift"] and again[0].key != first["drift"]
