"""Equal-budget tuning (uavbench.tuning, ``python -m uavbench tune``): the declared spaces,
trial 0 = the base budget, the score, the tuned budget file and its use, the held-out rule,
and one end-to-end run on a local Ray instance."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavbench import tuned, tuning
from uavbench.cli import main
from uavbench.generator import TRAIN_SEED_MIN, training_instance
from uavbench.jobs import Job
from uavbench.registry import get_method
from uavbench.scenario import build_scenario, load_scenario
from uavbench.store import Record
from uavbench.tuning import Choice, LogUniform, Protocol, TuneError


@pytest.mark.parametrize("name", ["gpso", "opso", "nlp", "sca", "matd3", "maddpg", "matd3-strong"])
@pytest.mark.parametrize("budget", ["quick", "paper"])
def test_every_space_contains_its_base_budget(name, budget):
    """Trial 0 reproduces the base budget: every declared space holds its point."""
    spec = get_method(name)
    base = spec.resolve_budget(budget)
    space = tuning.space_of(spec, base)
    point = tuning.default_point(space, base)
    assert point is not None
    again = spec.resolve_budget(budget, tuning.decode(space, point))
    assert again == base


def test_pso_swarm_shapes_keep_the_evaluation_count():
    spec = get_method("gpso")
    base = spec.resolve_budget("paper")
    shapes = tuning.space_of(spec, base)["swarm"].options
    assert {"n_particles": 250, "iterations": 400} in shapes
    for shape in shapes:
        assert shape["n_particles"] * shape["iterations"] == pytest.approx(100_000, rel=0.01)


def test_decode_merges_dict_choices_and_keeps_numbers():
    space = {"lr": LogUniform(1e-5, 1e-3), "nets": Choice(({"a": [1, 2], "b": [3]}, {"a": [4]}))}
    sample = {"lr": 3e-4, "nets": json.dumps({"a": [4]})}
    assert tuning.decode(space, sample) == {"lr": 3e-4, "a": [4]}


def test_default_point_is_none_outside_the_space():
    spec = get_method("sca")
    base = spec.resolve_budget("quick", {"trust_region_m": 500.0})
    assert tuning.default_point(tuning.space_of(spec, base), base) is None


def test_hover_and_loiter_have_nothing_to_tune():
    for name in ("hover", "loiter"):
        spec = get_method(name)
        with pytest.raises(TuneError, match="no tunable settings"):
            tuning.space_of(spec, spec.resolve_budget("quick"))


class _Met:
    def __init__(self, ee, feasible, unsafe=0.0, rate=0.0, dyn=0, t=10):
        self.ee, self.feasible = ee, feasible
        self.safety_violation_pct, self.rate_violation_pct = unsafe, rate
        self.dynamics_violations, self.ee_per_slot = dyn, [0.0] * t


def test_run_score_ranks_feasible_above_infeasible_by_hand():
    assert tuning.run_score(_Met(5.4e6, True)) == pytest.approx(5.4)
    assert tuning.run_score(_Met(9e6, False, unsafe=10.0, rate=0.5)) == pytest.approx(-10.5)
    assert tuning.run_score(_Met(9e6, False, dyn=2, t=10)) == pytest.approx(-20.0)
    assert tuning.run_score(_Met(0.1e6, True)) > tuning.run_score(_Met(9e6, False, rate=0.01))


def test_protocol_rejects_bad_input():
    with pytest.raises(TuneError, match="trials"):
        Protocol("gpso", trials=0)
    with pytest.raises(TuneError, match="layouts"):
        Protocol("gpso", layouts=())
    with pytest.raises(TuneError, match="time_budget_s"):
        Protocol("gpso", time_budget_s=-1)
    with pytest.raises(TuneError, match="search_seed"):
        Protocol("gpso", search_seed=-1)
    with pytest.raises(TuneError, match="n_uavs"):
        Protocol("gpso", n_uavs=0)


@pytest.mark.parametrize(
    "kwargs, jobs, message",
    [
        ({"scenario": "nope"}, 1, "unknown scenario 'nope'"),
        (
            {"scenario": "tiny", "n_uavs": 999},
            1,
            "n_uavs must be between 1 and the K = 40 users, got 999",
        ),
        ({"scenario": "tiny"}, 0, "--jobs must be an integer >= 1, got 0"),
        ({"scenario": "tiny"}, "file", "is a file"),
    ],
)
def test_tune_checks_what_ray_would_fail_on_before_starting_it(
    kwargs, jobs, message, tmp_path, monkeypatch
):
    """Bad input stops `tune` before Ray starts (ray.init would raise here)."""
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    pytest.importorskip("optuna")

    def no_ray(*args, **kw):
        raise AssertionError("ray.init was reached")

    monkeypatch.setattr(ray, "init", no_ray)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    root = tmp_path / "store"
    if jobs == "file":
        (tmp_path / "afile").write_text("x")
        root, jobs = tmp_path / "afile" / "store", 1
    with pytest.raises(ValueError, match=message):
        tuning.tune(Protocol("gpso", **kwargs), root, jobs=jobs)


def test_held_out_rule():
    p = Protocol("gpso", layouts=(2, 3), seeds=(100,))
    tuning.check_held_out(p, {1, 4}, {0, 1}, "x")
    with pytest.raises(TuneError, match=r"shared user seeds \[3\]"):
        tuning.check_held_out(p, {1, 3}, {0}, "x")
    with pytest.raises(TuneError, match=r"method seeds \[100\]"):
        tuning.check_held_out(p, {1}, {100}, "x")


def _fake_tuned(root, method="gpso", **settings):
    spec = get_method(method)
    full = spec.resolve_budget("quick", settings)
    from uavbench.settings import as_dict

    tuned.write_tuned(
        root,
        method,
        {"version": tuned.TUNED_VERSION, "method": method, "settings": as_dict(full)},
    )


def test_tuned_jobs_take_the_complete_settings_and_change_their_hash(tmp_path):
    _fake_tuned(tmp_path, w=0.5, n_particles=7)
    job = Job("e", "gpso", "gpso", budget="tuned", scenario="tiny", scenario_label="tiny")
    (resolved,) = tuned.resolve_tuned_jobs([job], tmp_path)
    settings = get_method("gpso").resolve_budget(resolved.budget, resolved.config)
    assert settings.w == 0.5 and settings.n_particles == 7 and settings.iterations == 15
    assert resolved.config_hash != job.config_hash
    _fake_tuned(tmp_path, w=0.6, n_particles=7)
    (again,) = tuned.resolve_tuned_jobs([job], tmp_path)
    assert again.config_hash != resolved.config_hash  # a re-tune re-runs the job
    other = replace(job, budget="quick")
    assert tuned.resolve_tuned_jobs([other], tmp_path) == [other]


def test_missing_tuned_budget_is_one_line_and_exit_2(tmp_path, capsys):
    rc = main(["run", "opso", "--scenario", "tiny", "--budget", "tuned", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "no tuned budget for opso" in err and "uavbench tune opso" in err
    assert len(err.strip().splitlines()) == 1


def test_run_budget_tuned_reads_the_store(tmp_path, capsys):
    _fake_tuned(tmp_path, w=0.5, n_particles=6, iterations=3)
    rc = main(
        ["run", "gpso", "--scenario", "tiny", "--budget", "tuned", "--out", str(tmp_path), "--json"]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["status"] == "ok"
    assert out["stats"]["settings"]["w"] == 0.5 and out["stats"]["settings"]["n_particles"] == 6


def test_tune_of_a_method_without_space_fails_before_ray(tmp_path, capsys):
    assert main(["tune", "loiter", "--scenario", "tiny", "--out", str(tmp_path)]) == 2
    assert "no tunable settings" in capsys.readouterr().err


def _profile(tmp_path, layouts):
    text = f"""
name: t
seeds: [0]
experiments:
  - name: tune
    tune: {{trials: 2, layouts: {layouts}, seeds: [100], budget: quick}}
    methods:
      - {{method: gpso, label: gpso-default}}
      - {{method: gpso, label: gpso-tuned, budget: tuned}}
    scenarios: [tiny]
"""
    path = tmp_path / "t.yaml"
    path.write_text(text)
    return path


def test_profile_tuning_refuses_a_scored_layout(tmp_path):
    from uavbench.jobs import expand_jobs, load_profile

    profile = load_profile(_profile(tmp_path, "[2, 4]"))
    jobs, _ = expand_jobs(profile)
    assert [p.layouts for p in tuning.profile_protocols(profile, jobs)] == [(2, 4)]
    tiny_seed = jobs[0].load_scenario().user_seed
    bad = load_profile(_profile(tmp_path, f"[{tiny_seed}]"))
    with pytest.raises(TuneError, match="must not see what is scored"):
        tuning.profile_protocols(bad, expand_jobs(bad)[0])


def test_tune_end_to_end_on_local_ray(tmp_path, capsys):
    """The CLI tunes GPSO on tiny (2 trials on a local Ray instance); trial 0 is the quick
    budget, the file holds complete settings, and a profile run reads them; a second
    run-all finds the tuning done and keeps it. `tune` names its Ray Tune experiment by
    what makes the tuning, so the same tuning run again restores it (Tuner.restore): a
    finished one gives back its trials without running any, where it used to start a
    fresh experiment beside it."""
    pytest.importorskip("ray.tune")
    pytest.importorskip("optuna")
    out = tmp_path / "store"
    args = ["tune", "gpso", "--scenario", "tiny", "--trials", "2", "--layouts", "2"]
    args += ["--seeds", "100", "--out", str(out)]
    assert main(args) == 0
    content = tuned.read_tuned(out, "gpso")
    (experiment,) = (out / "tune").iterdir()
    assert experiment.name.startswith("gpso-") and not content["resumed"]
    tuned.tuned_path(out, "gpso").unlink()  # as if the run died before writing its file
    capsys.readouterr()
    assert main(args) == 0
    log = capsys.readouterr().out
    assert f"resuming {experiment}" in log and "trial 1/2" not in log  # nothing ran again
    again = tuned.read_tuned(out, "gpso")
    assert [t["params"] for t in again["trials"]] == [t["params"] for t in content["trials"]]
    assert [t["score"] for t in again["trials"]] == [t["score"] for t in content["trials"]]
    assert again["crashed"] == [] and again["resumed"]
    assert list((out / "tune").iterdir()) == [experiment]
    assert len(content["trials"]) == 2
    base = get_method("gpso").resolve_budget("quick")
    assert content["default"] is not None
    assert get_method("gpso").resolve_budget("quick", content["default"]["params"]) == base
    assert content["best"]["score"] >= content["default"]["score"]
    assert all(math.isfinite(t["score"]) for t in content["trials"])
    assert content["settings"]["iterations"] * content["settings"]["n_particles"] in range(280, 321)
    profile = _profile(tmp_path, "[2]")
    args = [
        "run-all",
        "--profile",
        str(profile),
        "--out",
        str(tmp_path / "p"),
        "--no-progress",
        "--no-report",
    ]
    assert main(args) == 0
    first = tuned.read_tuned(tmp_path / "p", "gpso")
    assert main(args) == 0
    assert tuned.read_tuned(tmp_path / "p", "gpso") == first


def test_the_experiment_name_follows_what_makes_the_tuning():
    protocol = Protocol("gpso", scenario="tiny", trials=2)
    spec = get_method("gpso")
    base = tuning.base_settings(protocol)
    space = tuning.space_of(spec, base)
    name = tuning.experiment_name(protocol, base, space)
    assert name == tuning.experiment_name(protocol, base, space)
    assert name.startswith("gpso-") and len(name) == len("gpso-") + 12
    assert tuning.experiment_name(replace(protocol, trials=3), base, space) != name
    other_base = replace(base, iterations=base.iterations + 1)
    assert tuning.experiment_name(protocol, other_base, space) != name
    assert tuning.experiment_name(protocol, base, {}) != name


class _RayTaskError(Exception):
    """Stands in for Ray's wrapper of a trial's exception (its ``cause``)."""

    def __init__(self, cause):
        super().__init__("wrapped")
        self.cause = cause


def _result(index, config, score=None, error=None):
    """A Ray Tune result as `_finish` reads it (trial folder, config, metrics, error)."""
    from types import SimpleNamespace

    metrics = None
    if score is not None:
        metrics = {"score": score, "runs": "[]", "error": "", "trial_wall_s": 2.0}
    path = f"/store/tune/x/_trial_abc12_{index:05d}_{index}_w=0.5_2026-12-18"
    return SimpleNamespace(config=config, metrics=metrics, error=error, path=path)


class _Grid(list):
    """Stands in for Ray Tune's ResultGrid: results, and the trials' end states."""

    experiment_path = "/store/tune/x"

    def __init__(self, results, unfinished: int = 0):
        super().__init__(results)
        self.num_errors = sum(r.error is not None for r in results)
        self.num_terminated = len(results) - self.num_errors - unfinished


def test_a_crashed_trial_is_listed_and_left_out_of_the_best(tmp_path):
    """A trial that raised something other than a refusal used to vanish from the tuned
    file; it is now listed under `crashed` with its error, and the best trial is taken
    from the trials that finished. When none finished, the error names the crash; a run
    with a trial still pending was interrupted and writes no file."""
    protocol = Protocol("gpso", scenario="tiny", trials=2)
    spec = get_method("gpso")
    base = tuning.base_settings(protocol)
    space = tuning.space_of(spec, base)
    point = tuning.default_point(space, base)
    crash = _RayTaskError(ZeroDivisionError("float division by zero"))
    grid = _Grid([_result(1, point, error=crash), _result(0, point, score=5.0)])
    content = tuning._finish(spec, protocol, space, base, None, grid, tmp_path, 9.0)
    assert [t["score"] for t in content["trials"]] == [5.0]
    assert content["crashed"] == [
        {
            "params": tuning.decode(space, point),
            "error": "ZeroDivisionError: float division by zero",
        }
    ]
    assert tuned.read_tuned(tmp_path, "gpso")["crashed"] == content["crashed"]
    budgeted = replace(protocol, time_budget_s=60.0)  # the budget ended after one trial
    with pytest.raises(TuneError, match="1 crashed, first: ZeroDivisionError: float division"):
        tuning._finish(spec, budgeted, space, base, None, _Grid(grid[:1]), tmp_path, 9.0)
    with pytest.raises(TuneError, match="interrupted after 0 of 2 trial"):  # no budget
        tuning._finish(spec, protocol, space, base, None, _Grid(grid[:1]), tmp_path, 9.0)
    pending = _Grid([*grid, _result(2, point)], unfinished=1)
    with pytest.raises(TuneError, match="interrupted after 1 of 2 trial"):
        tuning._finish(spec, budgeted, space, base, None, pending, tmp_path, 9.0)
    error_file = tmp_path / "error.txt"
    error_file.write_text("Traceback (most recent call last):\n  ...\nKeyError: 'x'\n")
    assert tuning._error_line(str(error_file)) == "KeyError: 'x'"


@pytest.mark.slow
def test_a_killed_tuning_resumes_with_its_finished_trials(tmp_path):
    """Kill `tune` (SIGINT, as Ctrl+C) after its first trial; the same command again
    resumes the experiment: the first trial is kept, and the tuning ends with every
    trial it asked for."""
    import os
    import signal
    import subprocess
    import sys
    import time

    pytest.importorskip("ray.tune")
    pytest.importorskip("optuna")
    out = tmp_path / "store"
    cmd = [sys.executable, "-m", "uavbench", "tune", "gpso", "--scenario", "tiny"]
    cmd += ["--trials", "4", "--layouts", "2", "--seeds", "100", "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    first_line, deadline = None, time.monotonic() + 300
    for line in proc.stdout:
        if "trial 1/4 score" in line.decode():
            first_line = line.decode()
            break
        assert time.monotonic() < deadline, "no trial finished in 300 s"
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode != 0 and "tuning interrupted after" in rest, rest
    assert first_line is not None and not tuned.tuned_path(out, "gpso").exists()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "resuming" in done.stdout
    content = tuned.read_tuned(out, "gpso")
    assert len(content["trials"]) == 4
    first_score = float(first_line.split("score ")[1].split()[0])
    assert any(abs(t["score"] - first_score) < 1e-4 for t in content["trials"])


def _tuned_file(root, protocol: Protocol, **best):
    """A tuned file as `tune` writes it, with one trial whose parameters are ``best``."""
    spec = get_method(protocol.method)
    base = tuning.base_settings(protocol)
    space = tuning.space_of(spec, base)
    trial = {"params": best, "score": 1.0, "runs": [], "error": None, "wall_s": 1.0}
    content = tuning._tuned_content(spec, protocol, space, base, None, [trial], 1.0)
    tuned.write_tuned(root, protocol.method, content)
    return content


def test_a_tuning_is_up_to_date_only_while_this_code_makes_the_same_settings(tmp_path):
    """A budget or settings field changed since the tuning (a field's new default, say)
    would compare the tuned settings, another algorithm, with today's default: tune again.
    A field added since, at its default, is no change."""
    protocol = Protocol("gpso", scenario="tiny", trials=2)
    content = _tuned_file(tmp_path, protocol, w=0.5)
    assert tuning.up_to_date(tmp_path, protocol)
    assert not tuning.up_to_date(tmp_path, replace(protocol, trials=3))  # another protocol
    changed = {**content, "settings": {**content["settings"], "iterations": 99}}
    tuned.write_tuned(tmp_path, "gpso", changed)
    assert not tuning.up_to_date(tmp_path, protocol)  # the quick budget resolves otherwise
    older = {**content, "settings": dict(content["settings"])}
    del older["settings"]["max_link_evals"]  # written before the field existed: its default
    tuned.write_tuned(tmp_path, "gpso", older)
    assert tuning.up_to_date(tmp_path, protocol)
    other_space = {**content, "space": {}}
    tuned.write_tuned(tmp_path, "gpso", other_space)
    assert not tuning.up_to_date(tmp_path, protocol)


def test_the_tuning_table_pairs_current_runs_by_scenario_and_seed():
    """Default and tuned runs meet on the same scenario and seed; a tuned run of an older
    tuning (other settings) and a default run of a changed budget are left out."""

    from uavbench.report.tuning import tuning_table
    from uavbench.settings import as_dict

    quick = as_dict(get_method("gpso").resolve_budget("quick"))
    tuned_settings = {**quick, "w": 0.5}
    info = {"method": "gpso", "settings": tuned_settings, "protocol": {"trials": 2}}

    def rec(budget, settings, seed, ee, label="paper"):
        job = {
            "experiment": "tune",
            "method": "gpso",
            "budget": budget,
            "config": None,
            "scenario_label": label,
            "seed": seed,
        }
        return Record(
            job=job,
            key=f"{label}/{seed}",
            config_hash="",
            status="ok",
            stats={"settings": settings},
            metrics={"ee": ee, "feasible": True},
        )

    records = [
        rec("quick", quick, 0, 5.0e6),
        rec("quick", quick, 1, 4.0e6),
        rec({"tuned": tuned_settings}, tuned_settings, 0, 5.5e6),
        rec({"tuned": tuned_settings}, tuned_settings, 1, 4.4e6),
        rec({"tuned": tuned_settings}, tuned_settings, 2, 9.9e6),  # no default partner
        rec({"tuned": {**quick, "w": 0.9}}, {**quick, "w": 0.9}, 0, 1.0e6),  # an older tuning
        rec("quick", {**quick, "iterations": 99}, 2, 1.0e6),  # ran before the budget changed
    ]
    (row,) = tuning_table(records, [info]).to_dict("records")
    assert row["default EE (Mbit/J)"].endswith("(n=2)") and row["tuned EE (Mbit/J)"].startswith(
        "4.950"
    )
    assert row["change (%) [95% CI]"].startswith("10 ")  # +10 % on both seeds
    assert row["trials"] == "0/2" and row["tuning wall (s)"] == "-"
    crashed = {**info, "crashed": [{"params": {}, "error": "KeyError: 'x'"}], "resumed": True}
    crashed["wall_s"] = 12.0
    (row,) = tuning_table(records, [crashed]).to_dict("records")
    assert row["trials"] == "0/2 (1 crashed)" and row["tuning wall (s)"] == "12 (resumed)"


# --------------------------------------------------------------------------- generated instances

GENERATED = str(Path(__file__).resolve().parents[1] / "scenarios" / "hard" / "hard-02-static.yaml")
"""A committed test instance of the hard set (it has a ``generator:`` block)."""


def test_a_generated_instance_is_tuned_on_its_training_instance_by_default():
    assert tuning.tuning_seed(GENERATED, None) == TRAIN_SEED_MIN
    assert tuning.tuning_seed(GENERATED, TRAIN_SEED_MIN + 7) == TRAIN_SEED_MIN + 7
    assert tuning.tuning_seed("tiny", None) is None
    with pytest.raises(TuneError, match="needs a generated scenario.*tiny has none"):
        tuning.tuning_seed("tiny", TRAIN_SEED_MIN)
    with pytest.raises(TuneError, match="training range"):
        tuning.tuning_seed(GENERATED, 5)
    with pytest.raises(TuneError, match="training range"):
        Protocol("gpso", scenario=GENERATED, train_generator_seed=2**31)
    with pytest.raises(TuneError, match="generated test instance: tune it on a training"):
        tuning.objective(Protocol("loiter", scenario=GENERATED), {})


def test_only_a_protocol_with_a_training_seed_names_it():
    """Tuned files of scenarios that are not generated keep their protocol (and so stay
    up to date); a generated instance's records the seed it was tuned at."""
    assert "train_generator_seed" not in Protocol("gpso").as_dict()
    p = Protocol("gpso", scenario=GENERATED, train_generator_seed=TRAIN_SEED_MIN)
    assert p.as_dict()["train_generator_seed"] == TRAIN_SEED_MIN


def test_the_trials_never_run_on_the_test_instance(monkeypatch):
    seen = []
    real = tuning.run_method

    def spy(method, scenario, **kw):
        seen.append(scenario)
        return real(method, scenario, **kw)

    monkeypatch.setattr(tuning, "run_method", spy)
    test = load_scenario(GENERATED)
    p = Protocol("loiter", scenario=GENERATED, layouts=(2, 3), train_generator_seed=TRAIN_SEED_MIN)
    out = tuning.objective(p, {})
    assert len(out["runs"]) == len(seen) == 2
    expected = build_scenario(training_instance(test.config, TRAIN_SEED_MIN))
    for sc, layout in zip(seen, (2, 3), strict=True):
        assert sc.name == f"{test.name}-train-{TRAIN_SEED_MIN}" and sc.user_seed == layout
        assert not np.array_equal(sc.users, test.users)
        assert np.array_equal(sc.threat_centers_m, expected.threat_centers_m)
    assert not np.array_equal(expected.threat_centers_m, test.threat_centers_m)


def test_a_profile_tunes_a_generated_instance_on_its_training_range(tmp_path):
    from uavbench.jobs import expand_jobs, load_profile

    path = _profile(tmp_path, "[2, 4]")
    path.write_text(path.read_text().replace("[tiny]", f"[{GENERATED}]"))
    profile = load_profile(path)
    [p] = tuning.profile_protocols(profile, expand_jobs(profile)[0])
    assert p.train_generator_seed == TRAIN_SEED_MIN
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        _profile(tmp_path, "[2, 4]")
        .read_text()
        .replace("budget: quick}", f"budget: quick, train_generator_seed: {TRAIN_SEED_MIN}}}")
    )
    bad_profile = load_profile(bad)
    with pytest.raises(TuneError, match="needs a generated scenario"):
        tuning.profile_protocols(bad_profile, expand_jobs(bad_profile)[0])
