"""Equal-budget tuning (uavbench.tuning, ``python -m uavbench tune``): the declared spaces,
trial 0 = the base budget, the score, the tuned budget file and its use, the held-out rule,
and one end-to-end run on a local Ray instance."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from uavbench import tuning
from uavbench.cli import main
from uavbench.registry import get_method
from uavbench.runner import Job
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

    tuning.write_tuned(
        root,
        method,
        {"version": tuning.TUNED_VERSION, "method": method, "settings": as_dict(full)},
    )


def test_tuned_jobs_take_the_complete_settings_and_change_their_hash(tmp_path):
    _fake_tuned(tmp_path, w=0.5, n_particles=7)
    job = Job("e", "gpso", "gpso", budget="tuned", scenario="tiny", scenario_label="tiny")
    (resolved,) = tuning.resolve_tuned_jobs([job], tmp_path)
    settings = get_method("gpso").resolve_budget(resolved.budget, resolved.config)
    assert settings.w == 0.5 and settings.n_particles == 7 and settings.iterations == 15
    assert resolved.config_hash != job.config_hash
    _fake_tuned(tmp_path, w=0.6, n_particles=7)
    (again,) = tuning.resolve_tuned_jobs([job], tmp_path)
    assert again.config_hash != resolved.config_hash  # a re-tune re-runs the job
    other = replace(job, budget="quick")
    assert tuning.resolve_tuned_jobs([other], tmp_path) == [other]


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
    from uavbench.runner import expand_jobs, load_profile

    profile = load_profile(_profile(tmp_path, "[2, 4]"))
    jobs, _ = expand_jobs(profile)
    assert [p.layouts for p in tuning.profile_protocols(profile, jobs)] == [(2, 4)]
    tiny_seed = jobs[0].load_scenario().user_seed
    bad = load_profile(_profile(tmp_path, f"[{tiny_seed}]"))
    with pytest.raises(TuneError, match="must not see what is scored"):
        tuning.profile_protocols(bad, expand_jobs(bad)[0])


def test_tune_end_to_end_on_local_ray(tmp_path):
    """The CLI tunes GPSO on tiny (2 trials on a local Ray instance); trial 0 is the quick
    budget, the file holds complete settings, and a profile run reads them; a second
    run-all finds the tuning done and keeps it."""
    pytest.importorskip("ray.tune")
    pytest.importorskip("optuna")
    out = tmp_path / "store"
    rc = main(
        [
            "tune",
            "gpso",
            "--scenario",
            "tiny",
            "--trials",
            "2",
            "--layouts",
            "2",
            "--seeds",
            "100",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    content = tuning.read_tuned(out, "gpso")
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
    first = tuning.read_tuned(tmp_path / "p", "gpso")
    assert main(args) == 0
    assert tuning.read_tuned(tmp_path / "p", "gpso") == first
