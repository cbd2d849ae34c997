"""Tests of the SCA baseline (baselines/sca.py) on `tiny` (2 UAVs, 40 users, 20 slots)."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub

cp = pytest.importorskip("cvxpy")
sca = pytest.importorskip("uavbench.baselines.sca")
from uavbench.baselines.heuristics import loiter_plan  # noqa: E402

BUDGET = {"max_iters": 5, "tol": 1e-12}
"""A few iterations with the convergence test off, so every check sees several steps."""


@pytest.fixture(scope="module")
def tiny():
    return ub.load_scenario("tiny")


@pytest.fixture(scope="module")
def result(tiny):
    return ub.run_method("sca", tiny, seed=0, budget=BUDGET)


@pytest.fixture(scope="module")
def fleet(tiny):
    return sca.Fleet.from_problem(ub.make_problem(tiny))


def test_plan_shape_valid_and_safe(tiny, result):
    p, m = tiny.params, result.stats["n_uavs"]
    assert result.plan.positions.shape == (p.n_slots + 1, m, 2)
    assert result.plan.tx_power_w.shape == (p.n_slots, m)
    start = ub.make_problem(tiny).start
    assert np.array_equal(result.plan.positions[0], start), "positions[0] must be the start"
    met = result.metrics
    assert met.dynamics_violations == 0, (
        f"{met.speed_violations} speed, {met.power_violations} power violations"
    )
    assert met.safety_violation_slots == 0, (
        f"collision {met.collision_slots}, threat {met.threat_slots}, bounds {met.bounds_slots}"
    )
    steps = np.linalg.norm(np.diff(result.plan.positions, axis=0), axis=-1)
    assert steps.max() <= p.max_step_m - sca.SPEED_MARGIN_M + 1e-6, f"max step {steps.max()} m"


def test_stats_recorded(result):
    st = result.stats
    for key in (
        "status",
        "iterations",
        "compile_s",
        "build_s",
        "wall_offline_s",
        "wall_online_s",
        "dpp",
        "surrogate_monotone",
        "surrogate_ascent",
        "ee_warm_eval",
        "warnings",
    ):
        assert key in st, f"stats lack {key!r}: {sorted(st)}"
    hist = st["sca"]
    n = st["iterations"]
    assert n == BUDGET["max_iters"], f"{n} iterations, status {st['status']}"
    for key in ("surrogate_ee", "ee_fixed", "ee_eval", "status", "solve_wall_s", "solver_s"):
        assert len(hist[key]) == n, f"sca/{key} has {len(hist[key])} entries for {n} iterations"
    assert all(s in ("optimal", "optimal_inaccurate") for s in hist["status"]), hist["status"]
    assert st["compile_s"] > 0 and all(t > 0 for t in hist["solve_wall_s"])


def test_deterministic(tiny, result):
    again = ub.run_method("sca", tiny, seed=0, budget=BUDGET)
    assert np.array_equal(again.plan.positions, result.plan.positions)
    assert np.array_equal(again.plan.tx_power_w, result.plan.tx_power_w)
    assert again.metrics.ee == result.metrics.ee


def test_surrogate_non_decreasing_and_ascent(result):
    hist = result.stats["sca"]
    sur = np.array([v for v, ok in zip(hist["surrogate_ee"], hist["accepted"], strict=True) if ok])
    assert len(sur) >= 2, f"only {len(sur)} accepted steps"
    tol = 1e-6 * sur[0]
    assert np.all(np.diff(sur) >= -tol), f"surrogate decreased: {np.diff(sur)}"
    at = np.array(hist["ee_at_iterate"])
    assert np.all(np.array(hist["surrogate_ee"]) >= at - tol), "a subproblem lost to its iterate"
    # the surrogate is a lower bound: the true (fixed-association) EE is at least as high
    assert np.all(np.array(hist["ee_position_step"]) >= np.array(hist["surrogate_ee"]) - tol)
    assert result.stats["surrogate_monotone"] and result.stats["surrogate_ascent"]


def test_internal_ee_equals_evaluator(tiny, fleet, result):
    for plan in (result.plan, loiter_plan(ub.make_problem(tiny))[0]):
        met = ub.evaluate(tiny, plan)
        same = met.association == fleet.assignment[None, :]
        assert same.all(), f"association differs in {(~same).sum()} user-slots"
        ee, per_slot, _, total = sca.fixed_association_ee(fleet, plan.positions, plan.tx_power_w)
        assert ee == pytest.approx(met.ee, rel=1e-6)
        np.testing.assert_allclose(per_slot, met.ee_per_slot, rtol=1e-6)
        np.testing.assert_allclose(total, met.total_power_w, rtol=1e-9)


def test_subproblem_is_dpp(fleet):
    for mode in ("hard", "keep", "off"):
        sub = sca.PositionSubproblem(fleet, mode)
        assert sub.problem.is_dcp(dpp=True), f"rate_constraints={mode}: not DPP"


@pytest.mark.parametrize("trust_m", [5.0, 20.0, 200.0])
def test_rate_bound_is_a_lower_bound(tiny, fleet, trust_m):
    """r0 - 2 a (u - q)^T delta - b |delta|^2 <= exact rate for every |delta| <= trust_m."""
    plan = loiter_plan(ub.make_problem(tiny))[0]
    u, pw = plan.positions[1:], plan.tx_power_w * 0.5
    r0, a, b, diff = sca.rate_bound_terms(fleet, u, pw, trust_m)
    _, _, exact0, _ = sca.fixed_association_ee(fleet, plan.positions, pw)
    np.testing.assert_allclose(r0, exact0, rtol=1e-12, err_msg="bound not tight at delta = 0")
    rng = np.random.default_rng(0)
    for _ in range(20):
        angle = rng.uniform(0, 2 * np.pi, u.shape[:2])
        radius = trust_m * np.sqrt(rng.uniform(0, 1, u.shape[:2]))
        delta = radius[..., None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        pos = plan.positions.copy()
        pos[1:] += delta
        _, _, exact, _ = sca.fixed_association_ee(fleet, pos, pw)
        d_user = delta[:, fleet.assignment, :]
        bound = r0 - 2 * a * (diff * d_user).sum(-1) - b * (d_user * d_user).sum(-1)
        gap = exact - bound
        assert gap.min() >= -1e-9 * exact.max(), f"bound above the rate by {-gap.min():.3g} bit/s"


def test_power_block_beats_random_powers(tiny, fleet):
    plan = loiter_plan(ub.make_problem(tiny))[0]
    pw, ok = sca.power_block(fleet, plan.positions, plan.tx_power_w, "off", iters=30)
    assert ok and (pw >= 0).all() and (pw <= tiny.params.p_max_w + 1e-12).all()
    _, best, _, _ = sca.fixed_association_ee(fleet, plan.positions, pw)
    rng = np.random.default_rng(1)
    for _ in range(50):
        trial = rng.uniform(0, tiny.params.p_max_w, pw.shape)
        _, other, _, _ = sca.fixed_association_ee(fleet, plan.positions, trial)
        assert np.all(best >= other * (1 - 1e-12)), "Dinkelbach lost to a random power"


def test_forced_failure_is_reported_not_raised():
    sc = ub.load_scenario("tiny", overrides={"system": {"r_min_bps": 1.5e8}})
    res = ub.run_method("sca", sc, seed=0, budget={"rate_constraints": "hard"})
    st = res.stats
    assert st["status"].startswith("failed"), st["status"]
    assert st["sca"]["status"][0] in ("infeasible", "infeasible_inaccurate") or st["sca"]["status"][
        0
    ].startswith("solver_error"), st["sca"]["status"]
    assert res.metrics.dynamics_violations == 0 and res.metrics.safety_violation_slots == 0
    warm = loiter_plan(ub.make_problem(sc))[0]
    assert np.array_equal(res.plan.positions, warm.positions), "failure must return the warm start"


def test_beats_loiter(tiny, result):
    loiter = ub.run_method("loiter", tiny, seed=0)
    assert result.metrics.ee >= loiter.metrics.ee, (
        f"sca {result.metrics.ee:.6g} < loiter {loiter.metrics.ee:.6g} bit/J"
    )
    assert result.stats["ee_warm_eval"] == pytest.approx(loiter.metrics.ee, rel=1e-12)


def test_budgets_resolve_and_typos_are_errors():
    quick, paper = sca.SCA.resolve_budget("quick"), sca.SCA.resolve_budget("paper")
    assert paper == sca.SCASettings(), "paper is the settings' defaults"
    assert (quick.max_iters, quick.tol) == (3, 1e-4)
    with pytest.raises(ValueError, match="max_iter"):
        sca.SCA.resolve_budget({"max_iter": 3})
    with pytest.raises(ValueError, match="rate_constraints"):
        sca.SCA.resolve_budget({"rate_constraints": "soft"})


@pytest.mark.slow
def test_paper_quick_is_valid_and_beats_loiter():
    sc = ub.load_scenario("paper")
    res = ub.run_method("sca", sc, seed=0, budget="quick")
    met = res.metrics
    assert met.dynamics_violations == 0 and met.safety_violation_slots == 0
    assert met.ee > res.stats["ee_warm_eval"], res.stats["status"]
    assert res.stats["dpp"] and res.stats["surrogate_monotone"]


def test_a_step_out_of_infeasibility_is_accepted_whatever_its_ee(tiny, fleet):
    """From an infeasible iterate (a receding-horizon solve's measured start) a feasible
    step is accepted even when its EE is lower; from a feasible one it is not."""
    problem = ub.make_problem(tiny)
    settings = sca.SCA.resolve_budget(BUDGET)
    warm = loiter_plan(problem)[0]
    sub = sca.PositionSubproblem(fleet, settings.rate_constraints)
    outcomes = {}
    for feasible in (True, False):
        cur = sca.Iterate(warm.positions.copy(), warm.tx_power_w.copy(), 1e12, feasible)
        rec, new, failure = sca.sca_iteration(problem, fleet, sub, cur, 20.0, settings)
        assert failure is None and new.feasible and new.ee < cur.ee
        outcomes[feasible] = rec.accepted
    assert outcomes == {True: False, False: True}
