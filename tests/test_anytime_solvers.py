"""Anytime curves of the SCA, the NLP, their decompositions, their MPCs and the clairvoyant's
world SCA (docs/usage.md, "Anytime curves"): valid, more than one point, ending at the
returned plan's EE, inside the run's wall time, and recorded without changing the solve."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub
from uavbench.anytime import check_curve
from uavbench.closedloop import run_closed_loop
from uavbench.methods import make_problem, run_method
from uavbench.scenario import with_disturbances

ca = pytest.importorskip("casadi")
nlp = pytest.importorskip("uavbench.baselines.nlp")

UAV0_START = [266.31, 315.64]  # tiny's TAKM start of UAV 0 (tests/test_clairvoyant.py)
POPUP = {"popup_threat": {"center": UAV0_START, "radius_m": 20.0, "slot": 8}}
SPREAD = {"moving_threat": {"center": [250, 300], "radius_m": 10, "growth_mps": 3.0, "slot": 1}}
OFFLINE = {
    "sca": ("sca", {}),
    "sca_blocks": ("sca", {"block_uavs": 1, "max_iters": 4}),
    "nlp": ("nlp", {}),
    "nlp_blocks": ("nlp", {"block_uavs": 1, "block_iters": 2}),
}


def _columns(curve: dict) -> tuple[list, list]:
    """(evals, best EE) of every point: what a rerun must repeat (the times differ)."""
    return [p[2] for p in curve["points"]], [p[3] for p in curve["points"]]


def _rounds(stats: dict) -> list:
    """What each NLP round did, times left out."""
    keys = ("return_status", "iterations", "function_evals", "evaluator_ee", "accepted")
    return [[r[k] for k in keys] for r in stats["rounds"]]


def _check_record(curve: dict, metrics, wall_total_s: float) -> list:
    """The checks every record's curve passes; returns its points."""
    check_curve(curve)
    points = curve["points"]
    assert len(points) > 1
    assert all(p[0] <= wall_total_s for p in points)
    if metrics.feasible:
        assert points[-1][3] == float(metrics.ee)
    return points


@pytest.fixture(scope="module")
def offline(tiny):
    """{case: (first run, second run)} of each OFFLINE case, seed 0, quick budget."""
    return {
        case: tuple(run_method(name, tiny, 0, "quick", config) for _ in range(2))
        for case, (name, config) in OFFLINE.items()
    }


@pytest.mark.parametrize("case", list(OFFLINE))
def test_an_offline_solver_records_a_curve_that_ends_at_its_plan(offline, tiny, case):
    first, second = offline[case]
    points = _check_record(first.stats["anytime"], first.metrics, first.stats["wall_total_s"])
    assert first.metrics.feasible  # tiny: so the last point is the plan's EE
    assert ub.evaluate(tiny, first.plan).ee == points[-1][3]
    # a rerun: the same plan, the same points but for their times
    assert np.array_equal(first.plan.positions, second.plan.positions)
    assert np.array_equal(first.plan.tx_power_w, second.plan.tx_power_w)
    assert _columns(first.stats["anytime"]) == _columns(second.stats["anytime"])


@pytest.mark.parametrize("case", ["sca", "sca_blocks", "nlp_blocks"])
def test_the_sca_loop_has_a_point_for_its_warm_start_and_each_iteration(offline, case):
    stats = offline[case][0].stats
    evals, _ = _columns(stats["anytime"])
    assert len(evals) == stats["iterations"] + 1
    assert evals[0] == 1 and evals[-1] == stats["evaluator_calls"]


def test_the_nlp_has_a_point_per_ipopt_iteration(offline):
    stats = offline["nlp"][0].stats
    points = stats["anytime"]["points"]
    # the warm start, IPOPT's iterates 0..n of each round, and each round's scored plan
    assert len(points) == 1 + sum(r["iterations"] + 2 for r in stats["rounds"])
    assert [p[2] for p in points[:2]] == [1, 1] and points[-1][2] == 1 + len(stats["rounds"])
    assert stats["anytime_scoring_s"] >= 0.0


def test_the_nlp_hook_changes_no_solve(tiny, monkeypatch):
    settings = nlp.NLP.resolve_budget("quick")
    problem = make_problem(tiny, clustering=settings.clustering)
    hooked = nlp._solve(problem, settings, 0)
    unwatched = nlp._solve(problem, settings, 0, iterates=False)  # the MPC's re-solves
    real = ca.Opti.solver

    def without_hook(self, name, opts, *rest):
        return real(self, name, {k: v for k, v in opts.items() if k != "iteration_callback"}, *rest)

    monkeypatch.setattr(ca.Opti, "solver", without_hook)
    bare = nlp._solve(problem, settings, 0)  # IPOPT without the callback
    for other in (unwatched, bare):
        assert np.array_equal(hooked.plan.positions, other.plan.positions)
        assert np.array_equal(hooked.plan.tx_power_w, other.plan.tx_power_w)
        for key in ("iterations", "objective", "internal_ee", "chosen"):
            assert hooked.stats[key] == other.stats[key]
        assert _rounds(hooked.stats) == _rounds(other.stats)
    assert len(hooked.stats["anytime"]["points"]) > 2
    for other in (unwatched, bare):  # the warm start and the round's plan only
        assert len(other.stats["anytime"]["points"]) == 2


def test_the_ipopt_hook_sees_the_iterate_ipopt_returns(tiny):
    settings = nlp.NLP.resolve_budget("quick")
    problem = make_problem(tiny, clustering=settings.clustering)
    built = nlp.build_nlp(problem, nlp.fixed_association(problem), settings)
    seen = []
    built.iterates.on_iterate = seen.append
    res = nlp.solve_nlp(built, nlp.plan_to_scaled(problem, ub.run_method("loiter", tiny).plan))
    assert len(seen) == res["iterations"] + 1  # iterates 0 .. n
    final = np.concatenate([v.ravel(order="F") for v in res["values"]])
    assert np.array_equal(seen[-1][: final.size], final)


@pytest.mark.parametrize("name", ["sca", "nlp"])
def test_an_mpc_has_one_point_per_solve(tiny, name):
    res = run_closed_loop(name, with_disturbances(tiny, POPUP), 0, "replan", "quick")
    points = _check_record(res.stats["anytime"], res.metrics, res.stats["wall_total_s"])
    solves = res.stats["mpc_solve_s"]
    assert len(points) == len(solves) + 1  # the controller's anytime_points, then the end
    assert all(p[3] is None for p in points[:-1])  # no finished plan before the flight ends
    assert [p[0] for p in points[:-1]] == pytest.approx(np.cumsum(solves).tolist())
    assert points[-2][2] > 0  # the solves' evaluator calls


def test_the_clairvoyant_curve_has_its_world_sca_before_the_flight(tiny):
    res = run_closed_loop("sca", with_disturbances(tiny, SPREAD), 0, "clairvoyant", "quick")
    points = _check_record(res.stats["anytime"], res.metrics, res.stats["wall_total_s"])
    info = res.stats["clairvoyant"]
    assert info["chosen"] != "offline plan (calm world)"
    # the warm start, each iteration, the choice; then the flight's end
    assert len(points) == info["iterations"] + 3
    assert all(p[0] <= res.stats["wall_offline_s"] for p in points[:-1])
    assert points[0][2] == len(info["candidates"]) + 2  # candidates, association, warm start
    assert points[-2][3] == points[-1][3]  # the plan flown is the plan solved


def test_the_gpso_replanner_has_one_point_per_decision(tiny):
    res = run_closed_loop("gpso", with_disturbances(tiny, POPUP), 0, "replan", "quick")
    points = _check_record(res.stats["anytime"], res.metrics, res.stats["wall_total_s"])
    n_decisions = len(points) - 1  # the controller's points, then the end
    assert n_decisions >= tiny.params.n_slots
    assert all(p[3] is None for p in points[:-1])  # no finished plan before the flight ends
    evals = [p[2] for p in points[:-1]]
    step = 20 * 15  # the quick swarm: particles x iterations a decision, at least
    assert evals[0] >= step and (np.diff(evals) >= step).all()
