"""Learners train on a training range of generator seeds (issue 28, "freeze the seeds"):
:func:`uavbench.generator.training_instance` and ``train_generator_seed``."""

from __future__ import annotations

import numpy as np
import pytest

from uavbench import generator
from uavbench.generator import TRAIN_SEED_MIN, GeneratorError, generate, training_instance
from uavbench.methods import make_problem, run_method
from uavbench.registry import get_method
from uavbench.scenario import build_scenario
from uavbench.settings import SettingsError

SMALL = {"users": 24, "hotspots": 2, "slots": 10, "threats": 1, "area_m": 2000.0}


@pytest.fixture(scope="module")
def test_instance():
    return generate("static", 7, SMALL)


def test_a_training_instance_has_the_test_knobs_and_another_map(test_instance):
    train = training_instance(test_instance, TRAIN_SEED_MIN)
    assert train["name"] == f"static-7-train-{TRAIN_SEED_MIN}"
    assert train["generator"]["family"] == "static"
    assert train["generator"]["knobs"] == test_instance["generator"]["knobs"]
    assert train["generator"]["seed"] >= TRAIN_SEED_MIN
    hotspots = [h["center"] for h in train["users"]["hotspots"]]
    assert hotspots != [h["center"] for h in test_instance["users"]["hotspots"]]
    assert train["threats"] != test_instance["threats"]
    assert training_instance(test_instance, TRAIN_SEED_MIN) == train  # deterministic
    sc = build_scenario(train)  # the strict loader accepts it
    assert sc.n_users == build_scenario(test_instance).n_users


def test_a_refused_draw_is_skipped(test_instance, monkeypatch):
    real = generator.generate

    def refuse_first(family, seed, knobs=None):
        if seed == TRAIN_SEED_MIN:
            raise GeneratorError("hotspots cannot be placed")
        return real(family, seed, knobs)

    monkeypatch.setattr(generator, "generate", refuse_first)
    train = training_instance(test_instance, TRAIN_SEED_MIN)
    assert train["generator"]["seed"] == TRAIN_SEED_MIN + 1


@pytest.mark.parametrize(
    ("config", "seed", "match"),
    [
        ({"name": "paper"}, TRAIN_SEED_MIN, "no generator: block"),
        (None, 5, "training range"),
        (None, True, "training range"),
    ],
)
def test_bad_training_requests_are_one_line_errors(test_instance, config, seed, match):
    with pytest.raises(GeneratorError, match=match) as err:
        training_instance(config or test_instance, seed)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("config", "match"),
    [
        ({"train_generator_seed": 3}, "training range"),
        ({"train_generator_seed": "big"}, "training range"),
        ({"train_generator_seed": TRAIN_SEED_MIN, "train_scenario": "paper"}, "not both"),
    ],
)
def test_bad_learner_settings_are_refused(config, match):
    with pytest.raises(SettingsError, match=match):
        get_method("matd3-strong").resolve_budget("quick", config)


def test_the_policy_trains_on_the_training_instance_and_flies_the_test(test_instance, tmp_path):
    """The policy never sees the test instance: its training scenario is the training
    instance (its own hash, so its own cache key), and the plan is the test's."""
    test = build_scenario(test_instance)
    cfg = {
        "episodes": 2,
        "learning_starts": 8,
        "batch_size": 8,
        "progress": False,
        "train_layouts": [5],
        "train_generator_seed": TRAIN_SEED_MIN,
    }
    res = run_method("matd3-strong", test, seed=0, config=cfg, work_dir=tmp_path)
    train = build_scenario(training_instance(test_instance, TRAIN_SEED_MIN))
    assert res.stats["train_scenario"] == train.name
    assert res.stats["train_scenario_hash"] != test.hash
    m = make_problem(test).n_uavs
    assert res.plan.positions.shape == (test.params.n_slots + 1, m, 2)
    np.testing.assert_allclose(res.plan.positions[0], make_problem(test).start)
    on_test = run_method(
        "matd3-strong",
        test,
        seed=0,
        config={**cfg, "train_generator_seed": None},
        work_dir=tmp_path,
    )
    assert on_test.stats["train_scenario_hash"] == test.hash


def test_a_profile_refuses_a_training_range_on_a_scenario_not_generated(tmp_path):
    from uavbench.jobs import ProfileError, expand_jobs, load_profile, validate_jobs

    profile = tmp_path / "p.yaml"
    profile.write_text(
        "name: p\nexperiments:\n- name: e\n  scenarios: [tiny]\n  methods:\n"
        "  - {method: matd3-strong, config: {train_generator_seed: 4611686018427387904}}\n"
    )
    jobs, _ = expand_jobs(load_profile(profile))
    with pytest.raises(ProfileError, match="needs a generated scenario"):
        validate_jobs(jobs)


def test_the_hard_profile_trains_its_learner_on_the_training_range():
    from uavbench.jobs import expand_jobs, load_profile

    jobs, _ = expand_jobs(load_profile("hard"))
    learners = [j for j in jobs if j.method == "matd3-strong"]
    assert learners and all(
        j.config.get("train_generator_seed", -1) >= TRAIN_SEED_MIN for j in learners
    )
