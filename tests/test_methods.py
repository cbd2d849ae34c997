"""Every registered method, through the registry, on the tiny scenario (BenchMARL style)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uavbench as ub
from uavbench.methods import Dims, MethodSpec
from uavbench.registry import METHODS, get_method

INSTALLED = ub.methods()


def test_registry_entries_resolve():
    for name in INSTALLED:
        spec = get_method(name)
        assert isinstance(spec, MethodSpec) and spec.name == name
        assert {"quick", "paper"} <= set(spec.budgets), name
        for budget in spec.budgets:
            settings = spec.resolve_budget(budget)
            assert isinstance(settings, spec.settings_type), (name, budget)
            assert settings.clustering in ("takm", "ckm"), (name, budget)
            with pytest.raises(dataclasses.FrozenInstanceError):
                settings.clustering = "ckm"


def test_unknown_method_and_setting():
    with pytest.raises(ub.MethodError, match="unknown method 'nope'"):
        get_method("nope")
    with pytest.raises(ValueError, match="unknown budget 'huge'"):
        get_method("hover").resolve_budget("huge")
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['particles'\]"):
        get_method("hover").resolve_budget({"particles": 3})


def test_every_shipped_method_is_installed_here():
    """The test install (".[dev]") can run every method: each one's spec loads, and the
    libraries the methods import when they solve are present, so no method's tests
    are skipped or fail for a missing dependency."""
    import importlib

    assert set(INSTALLED) == set(METHODS)
    for name in METHODS:
        assert get_method(name).name == name
    from uavbench.baselines.pso import pyswarms_logging_off

    for library in ("casadi", "cvxpy", "clarabel", "pyswarms", "torch", "pettingzoo", "ray"):
        with pyswarms_logging_off():  # pyswarms' import would open report.log in the cwd
            importlib.import_module(library)


@pytest.mark.parametrize("name", INSTALLED)
def test_method_on_tiny(name, tiny):
    a = ub.run_method(name, tiny, seed=0, budget="quick")
    p = tiny.params
    m = ub.deploy(tiny).n_uavs
    assert a.plan.positions.shape == (p.n_slots + 1, m, 2)
    assert a.plan.tx_power_w.shape == (p.n_slots, m)
    assert a.metrics.valid and a.metrics.dynamics_violations == 0, a.metrics.summary()
    assert np.isfinite(a.metrics.ee) and a.metrics.ee > 0
    assert a.metrics.summary() == ub.evaluate(tiny, a.plan).summary()
    b = ub.run_method(name, tiny, seed=0, budget="quick")
    np.testing.assert_array_equal(a.plan.positions, b.plan.positions, err_msg=name)
    np.testing.assert_array_equal(a.plan.tx_power_w, b.plan.tx_power_w, err_msg=name)


def test_loiter_beats_hover_on_paper(paper):
    hover = ub.run_method("hover", paper).metrics
    loiter = ub.run_method("loiter", paper).metrics
    assert loiter.ee > hover.ee, (loiter.ee, hover.ee)
    assert loiter.safety_violation_slots == 0 and loiter.coverage == 1.0
    assert loiter.speeds_mps == pytest.approx(5.761, abs=1e-3)


def _tight(scenario, factor: float):
    """``scenario`` with R_min at ``factor`` times hover's worst rate, at its M."""
    from uavbench.baselines.heuristics import hover_plan

    problem = ub.make_problem(scenario)
    worst = float(ub.evaluate(scenario, hover_plan(problem)).rates_bps.min())
    tight = ub.load_scenario("tiny", overrides={"system": {"r_min_bps": factor * worst}})
    return tight, ub.make_problem(tight, n_uavs=problem.n_uavs)


def test_loiter_repair_serves_every_user_hover_serves(tiny):
    """R_min just under hover's worst rate: the first circles miss it, the repaired
    plan serves everyone and still beats hover."""
    from uavbench.baselines.heuristics import hover_plan, loiter_plan

    sc, problem = _tight(tiny, 0.999)
    plan, stats = loiter_plan(problem)
    metrics = ub.evaluate(sc, plan)
    assert stats["repair_rounds"] > 0 and stats["uavs_rerouted"] >= 1, stats
    assert stats["repair"] == "repaired" and stats["rate_misses"] == 0, stats
    assert metrics.feasible, metrics.summary()
    assert metrics.ee > ub.evaluate(sc, hover_plan(problem)).ee
    assert ub.run_method("loiter", sc, n_uavs=problem.n_uavs).stats["rate_misses"] == 0


def test_loiter_repair_skipped_when_hover_misses_too(tiny):
    """R_min above hover's worst rate: no repair can serve everyone, so the plain circles
    (higher EE than any partly hovering plan) come back, with their misses counted."""
    from uavbench.baselines.heuristics import loiter_plan

    sc, problem = _tight(tiny, 1.001)
    plan, stats = loiter_plan(problem)
    assert stats["repair"] == "hover misses R_min" and stats["repair_rounds"] == 0, stats
    assert stats["rate_misses"] == ub.evaluate(sc, plan).rate_violations > 0
    plain = loiter_plan(ub.make_problem(tiny))[0]  # the same circles at the file's R_min
    np.testing.assert_array_equal(plan.positions, plain.positions)


def test_loiter_repair_that_fails_returns_the_plain_circles(tiny, monkeypatch):
    """When no UAV to blame can move (here: no later circle is ever separated), the
    repair gives up and returns the plain plan, not a half-repaired one."""
    from uavbench import trajectories

    sc, problem = _tight(tiny, 0.999)
    plain = trajectories.loiter_plan(ub.make_problem(tiny))[0]
    real = trajectories._first_separated
    monkeypatch.setattr(
        trajectories,
        "_first_separated",
        lambda options, start, others, d: real(options, 0, others, d) if start == 0 else None,
    )
    plan, stats = trajectories.loiter_plan(problem)
    assert stats["repair"] == "failed" and stats["rate_misses"] > 0, stats
    np.testing.assert_array_equal(plan.positions, plain.positions)


def test_loiter_plain_where_nothing_misses(paper):
    from uavbench.baselines.heuristics import loiter_plan

    stats = loiter_plan(ub.make_problem(paper))[1]
    assert stats == {
        "uavs_hovering": 0,
        "uavs_rerouted": 0,
        "repair_rounds": 0,
        "rate_misses": 0,
        "repair": "not needed",
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", INSTALLED)
def test_method_paper_budget_on_paper(name, paper):
    """Paper-scale run of every method (minutes each): `pytest -m slow`."""
    res = ub.run_method(name, paper, seed=0, budget="paper")
    assert res.metrics.valid, res.metrics.summary()


def test_pso_formula_is_the_papers_count():
    # I_PSO N_p (MK + M^2 + MN) T = 400 * 250 * (1600 + 16 + 8) * 100 = 1.624e10 (paper: 1.6e10)
    spec = get_method("opso")
    ops = spec.op_formula({"particle_evals": 400 * 250 * 100}, Dims(4, 400, 100, 2, 0))
    assert ops["online"] == pytest.approx(1.624e10) and spec.paper_ops_key == "pso"


def test_matd3_formula_is_the_papers_offline_count():
    pytest.importorskip("torch")
    spec = get_method("matd3")
    counts = {
        "actor_layers": [2, 256, 256, 256, 3],
        "critic_layers": [20, 256, 256, 256, 1],
        "episodes": 400,
    }
    ops = spec.op_formula(counts, Dims(4, 400, 100, 2, 0))
    assert ops["offline"] == pytest.approx(6.4e10, rel=0.02), ops  # the paper's 6.4e10
    # MADDPG: 2 critic passes instead of 4 (5.3e10 here; the paper prints 5.8e10)
    maddpg = get_method("maddpg").op_formula(counts, Dims(4, 400, 100, 2, 0))
    assert 5.0e10 < maddpg["offline"] < ops["offline"], maddpg


def test_run_method_fills_the_common_fields(tiny):
    res = ub.run_method("gpso", tiny, budget={"n_particles": 3, "iterations": 2})
    st = res.stats
    assert st["wall_total_s"] >= st["wall_online_s"] >= 0 and st["wall_offline_s"] == 0
    assert st["online_per_slot_s"] == pytest.approx(st["wall_online_s"] / tiny.params.n_slots)
    t, m, k = tiny.params.n_slots, res.dims.n_uavs, tiny.n_users
    assert st["formula_ops"]["online"] == 2 * 3 * (m * k + m * m + m * 1) * t
    assert st["settings"]["n_particles"] == 3 and res.deployment.n_uavs == m
    assert res.dims.kmeans_iterations == res.deployment.kmeans_iterations >= 1
