"""The ``nlp`` method (baselines/nlp.py) on the ``tiny`` scenario, with small budgets."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub

ca = pytest.importorskip("casadi")
nlp = pytest.importorskip("uavbench.baselines.nlp")
from uavbench.baselines.heuristics import hover_plan, loiter_plan  # noqa: E402

SMALL = {"max_iter": 30, "outer_rounds": 1}
MODEST = {"max_iter": 300, "outer_rounds": 2}


@pytest.fixture(scope="module")
def tiny():
    return ub.load_scenario("tiny")


@pytest.fixture(scope="module")
def problem(tiny):
    return ub.make_problem(tiny)


@pytest.fixture(scope="module")
def small_run(tiny):
    return ub.run_method("nlp", tiny, seed=0, budget=SMALL)


def test_budgets_resolve_to_settings():
    quick, paper = nlp.NLP.resolve_budget("quick"), nlp.NLP.resolve_budget("paper")
    assert paper == nlp.NLPSettings(), "paper is the settings' defaults"
    assert (quick.max_iter, quick.outer_rounds) == (40, 1)
    with pytest.raises(ValueError, match="outer_rounds must be an integer >= 1, got 0"):
        nlp.NLP.resolve_budget({"outer_rounds": 0})


def test_plan_shape_valid_and_stats(tiny, small_run):
    p = tiny.params
    plan, m, s = small_run.plan, small_run.metrics, small_run.stats
    assert plan.positions.shape == (p.n_slots + 1, 2, 2), plan.positions.shape
    assert plan.tx_power_w.shape == (p.n_slots, 2), plan.tx_power_w.shape
    assert m.dynamics_violations == 0, f"{m.dynamics_violations} dynamics violations"
    assert m.safety_violation_slots == 0, f"{m.safety_violation_slots} safety slots"
    for key in (
        "status",
        "return_status",
        "success",
        "iterations",
        "build_s",
        "solve_s",
        "objective",
        "internal_ee",
        "warm_start_ee",
        "fallback",
        "repairs",
        "rounds",
    ):
        assert key in s, f"stats lack {key!r}: {sorted(s)}"
    assert isinstance(s["return_status"], str) and s["return_status"] != "unknown", s["status"]
    assert 0 < s["iterations"] <= SMALL["max_iter"], s["iterations"]
    assert s["build_s"] > 0 and s["solve_s"] > 0, (s["build_s"], s["solve_s"])
    assert not s["fallback"]  # IPOPT's own plan (30 iterations, not converged), so:
    assert s["objective"] == pytest.approx(-s["internal_ee"] / 1e6, rel=1e-9)
    assert s["internal_ee"] == pytest.approx(m.ee, rel=1e-3), (s["internal_ee"], m.ee)


def test_deterministic(tiny, small_run):
    again = ub.run_method("nlp", tiny, seed=0, budget=SMALL)
    np.testing.assert_array_equal(again.plan.positions, small_run.plan.positions)
    np.testing.assert_array_equal(again.plan.tx_power_w, small_run.plan.tx_power_w)
    assert again.stats["iterations"] == small_run.stats["iterations"]


@pytest.mark.parametrize("which", ["hover", "loiter", "loiter_lower_power"])
def test_internal_ee_matches_evaluator(tiny, problem, which):
    if which == "hover":
        plan = hover_plan(problem)
    else:
        plan, _ = loiter_plan(problem)
        if which == "loiter_lower_power":  # both UAVs equal, so association stays nearest-UAV
            plan = ub.Plan(plan.positions, np.full_like(plan.tx_power_w, 1.2))
    met = ub.evaluate(tiny, plan)
    fixed = nlp.fixed_association(problem)
    mismatch = int((met.association != fixed).sum())
    assert mismatch == 0, f"{which}: evaluator association differs in {mismatch} user-slots"
    model = nlp.internal_ee(problem, plan)
    np.testing.assert_allclose(
        model, met.ee_per_slot, rtol=1e-6, err_msg=f"{which}: NLP model EE != evaluator EE"
    )


def test_rate_critical_users_carry_the_minimum(tiny, problem):
    """Hull vertices of each cluster hold the cluster's weakest rate, wherever the UAV is."""
    plan, _ = loiter_plan(problem)
    rng = np.random.default_rng(0)
    jitter = np.cumsum(rng.uniform(-40, 40, plan.positions.shape), axis=0)
    rates = ub.evaluate(tiny, ub.Plan(plan.positions + jitter, plan.tx_power_w)).rates_bps
    assoc = nlp.fixed_association(problem)
    t, k = assoc.shape
    idx = np.array(nlp.rate_critical(problem, assoc))
    critical = np.zeros(t * k, dtype=bool)
    critical[idx] = True
    critical = critical.reshape((t, k), order="F")
    assert critical.sum() < t * k, "no reduction"
    for j in range(problem.n_uavs):
        members = assoc == j
        full = np.where(members, rates, np.inf).min(axis=1)
        reduced = np.where(members & critical, rates, np.inf).min(axis=1)
        np.testing.assert_array_equal(reduced, full, err_msg=f"UAV {j}")


def test_repair_counts_and_fixes(tiny, problem):
    p = tiny.params
    plan, _ = loiter_plan(problem)
    x, y, pn = nlp.plan_to_scaled(problem, plan)
    step = p.max_step_m
    x = x.copy()
    pn = pn.copy()
    x[:, 0] = np.arange(1, p.n_slots + 1) * (step + 1e-5) / nlp.POS_SCALE_M  # straight, a bit fast
    y = y.copy()
    y[:, 0] = 0.0
    pn[0, 0], pn[1, 1] = -1e-9, 1.0 + 1e-9
    fixed, counts = nlp.repair(problem, (x, y, pn))
    assert counts["power_clipped"] == 2, counts
    assert counts["steps_scaled"] == p.n_slots, counts
    met = ub.evaluate(tiny, fixed)
    assert met.dynamics_violations == 0, met.dynamics_violations
    np.testing.assert_allclose(met.speeds_mps[:, 0], p.v_max_mps, rtol=1e-9)


def test_iteration_limit_is_reported_not_raised(tiny):
    res = ub.run_method("nlp", tiny, seed=0, budget={"max_iter": 1})
    s = res.stats
    assert s["success"] is False, s["status"]
    assert s["return_status"] == "Maximum_Iterations_Exceeded", s["return_status"]
    assert res.metrics.dynamics_violations == 0, res.metrics.dynamics_violations


def test_infeasible_rate_target_is_reported_not_raised():
    sc = ub.load_scenario("tiny", overrides={"system": {"r_min_bps": 1.5e8}})
    res = ub.run_method("nlp", sc, seed=0, budget={"max_iter": 50})
    s = res.stats
    assert s["success"] is False, s["return_status"]
    assert isinstance(s["return_status"], str) and s["return_status"], s
    assert res.metrics.dynamics_violations == 0, res.metrics.dynamics_violations
    assert res.plan.positions.shape == (sc.params.n_slots + 1, 2, 2)


def test_ee_not_below_warm_start(tiny):
    res = ub.run_method("nlp", tiny, seed=0, budget=MODEST)
    warm = ub.run_method("loiter", tiny, seed=0)
    s = res.stats
    assert s["warm_start_ee"] == pytest.approx(warm.metrics.ee, rel=1e-12)
    if s["fallback"]:
        assert res.metrics.ee == pytest.approx(warm.metrics.ee, rel=1e-12), s["rounds"]
    else:
        assert res.metrics.ee >= warm.metrics.ee, (
            f"NLP EE {res.metrics.ee:.6e} < loiter {warm.metrics.ee:.6e}; {s['rounds']}"
        )
    assert res.metrics.dynamics_violations == 0 and res.metrics.safety_violation_slots == 0


@pytest.mark.slow
def test_infeasible_rate_target_detected_by_ipopt():
    """With room to finish, IPOPT itself reports the infeasibility (about 10 s)."""
    sc = ub.load_scenario("tiny", overrides={"system": {"r_min_bps": 1.5e8}})
    res = ub.run_method("nlp", sc, seed=0, budget={"max_iter": 3000})
    s = res.stats
    assert s["return_status"] == "Infeasible_Problem_Detected", s["return_status"]
    assert s["success"] is False
    assert res.metrics.dynamics_violations == 0, res.metrics.dynamics_violations


def _unsafe_warm_start(tiny):
    """tiny plus a threat whose keep-out (100 m) ends 1 m beyond UAV 0's start, towards
    its loiter circle, and that circle as the warm start: a receding-horizon solve's
    situation, an unsafe warm start (17 threat slots) with a high EE."""
    import dataclasses

    warm, _ = loiter_plan(ub.make_problem(tiny))
    start = ub.make_problem(tiny).start[0]
    toward = warm.positions[:, 0].mean(axis=0) - start
    center = start + toward / np.linalg.norm(toward) * 101.0
    threat = {"center": [float(x) for x in center], "radius_m": 100.0 - tiny.params.d_safe_m}
    threats = [{"center": [500, 500], "radius_m": 150}, threat]
    sc = ub.load_scenario("tiny", overrides={"threats": threats})
    return sc, dataclasses.replace(ub.make_problem(sc), warm_start=warm), warm


def test_an_unsafe_warm_start_never_beats_a_feasible_round(tiny):
    sc, problem, warm = _unsafe_warm_start(tiny)
    warm_met = ub.evaluate(sc, warm)
    assert warm_met.safety_violation_slots > 0
    settings = nlp.NLP.resolve_budget("quick")
    sol = nlp.NLP.solve(problem, settings, 0)
    met = ub.evaluate(sc, sol.plan)
    assert sol.stats["warm_start_feasible"] is False and sol.stats["chosen"] == "round 1"
    assert met.safety_violation_slots == 0 and met.ee < warm_met.ee  # safe beats faster


def test_an_acceleration_limit_inside_the_margin_is_refused(tiny):
    sc = ub.load_scenario("tiny", overrides={"system": {"a_max_mps2": 0.01}})
    for method in ("nlp", "sca"):
        with pytest.raises(ValueError, match="margin; raise a_max_mps2") as info:
            ub.run_method(method, sc, budget="quick")
        assert "\n" not in str(info.value)
