"""The ``clairvoyant`` closed-loop reference (SPEC 10-11): the world SCA of
``baselines/sca_world.py`` handed the realised world before slot 1, flown open loop."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub
from uavbench.baselines.sca_world import (
    hold_failed,
    lanes,
    world_ee,
    world_fleet,
    world_power_block,
)
from uavbench.closedloop import (
    CONTROLLERS,
    ClairvoyantController,
    ReplayController,
    make_controller,
    rollout,
    run_closed_loop,
)
from uavbench.methods import make_problem
from uavbench.realised_bound import realised_bounds
from uavbench.registry import get_method
from uavbench.scenario import with_disturbances
from uavbench.sim import make_world
from uavbench.trajectories import loiter_plan

UAV0_START = [266.31, 315.64]  # tiny's TAKM start of UAV 0, over hotspot 0
WORLDS = {
    "popup": {"popup_threat": {"center": UAV0_START, "radius_m": 20.0, "slot": 8}},
    "spread": {
        "moving_threat": {"center": [250, 300], "radius_m": 10, "growth_mps": 3.0, "slot": 1}
    },
    "drift": {"drift": [{"hotspot": 1, "route": [[750, 900]], "speed_mps": 10.0}]},
    "fail": {"failure": {"uav": 1, "slot": 10}},
}


@pytest.fixture(scope="module")
def runs(tiny):
    """{world: {controller: ClosedLoopResult}} of sca, seed 0, quick budget."""
    out = {}
    for name, dist in WORLDS.items():
        sc = with_disturbances(tiny, dist)
        ctrls = (
            ("replay", "clairvoyant", "replan") if name == "popup" else ("replay", "clairvoyant")
        )
        out[name] = {c: run_closed_loop("sca", sc, 0, c, "quick") for c in ctrls}
    return out


def test_clairvoyant_is_a_controller():
    assert "clairvoyant" in CONTROLLERS


@pytest.mark.parametrize("name", list(WORLDS))
def test_feasible_and_never_below_the_replayed_offline_plan(runs, name):
    """A feasible plan exists in every one of these worlds (the clairvoyant's own), and
    the clairvoyant starts from the replayed plan and never returns a worse one."""
    cv, replay = runs[name]["clairvoyant"].metrics, runs[name]["replay"].metrics
    assert cv.feasible and cv.dynamics_violations == 0
    assert (cv.feasible, cv.ee) >= (replay.feasible, replay.ee)
    assert cv.ee > replay.ee or not replay.feasible  # it improves, not just keeps


def test_a_popup_over_the_hotspot_beats_the_replanner(runs):
    """Knowing the pop-up over UAV 0 in advance (slot 8): the replayed plan sits in it
    (avoidable violations), the replanner flies out once it appears, the clairvoyant
    leaves earlier and keeps more EE; both are feasible."""
    r = runs["popup"]
    assert not r["replay"].metrics.feasible
    assert r["replan"].metrics.feasible and r["clairvoyant"].metrics.feasible
    assert r["clairvoyant"].metrics.ee > r["replan"].metrics.ee
    assert r["clairvoyant"].metrics.threat_slots <= r["replan"].metrics.threat_slots


@pytest.mark.parametrize("name", ["popup", "fail"])
def test_below_the_realised_world_bound(runs, tiny, name):
    res = runs[name]["clairvoyant"]
    sc = with_disturbances(tiny, WORLDS[name])
    bound = realised_bounds(sc, res.deployment, res.world)["realised"].value
    assert res.metrics.ee <= bound


def test_the_flown_plan_is_the_solved_plan_and_records_its_solve(runs):
    res = runs["spread"]["clairvoyant"]
    info = res.stats["clairvoyant"]
    assert res.stats["controller"] == "clairvoyant" and info["chosen"] == "iterate"
    assert info["recovering"] and info["warm_start"] in info["candidates"]
    assert res.stats["delay_slots"] == 1 and res.stats["wall_offline_s"] >= info["solve_s"]


def test_deterministic_for_a_seed(tiny, runs):
    sc = with_disturbances(tiny, WORLDS["drift"])
    again = run_closed_loop("sca", sc, 0, "clairvoyant", "quick")
    first = runs["drift"]["clairvoyant"].plan
    assert np.array_equal(again.plan.positions, first.positions)
    assert np.array_equal(again.plan.tx_power_w, first.tx_power_w)


def test_a_calm_world_flies_the_offline_solve_bit_for_bit(tiny):
    spec = get_method("sca")
    st = spec.resolve_budget("quick")
    problem = make_problem(tiny, clustering=st.clustering)
    offline = spec.solve(problem, st, 0).plan
    world = make_world(tiny, problem.n_uavs, 0)
    ctrl = make_controller("clairvoyant", spec, problem, st, 0, offline, world)
    assert np.array_equal(ctrl.plan.positions, offline.positions)
    res = run_closed_loop("sca", tiny, 0, "clairvoyant", "quick")
    replay = run_closed_loop("sca", tiny, 0, "replay", "quick")
    assert np.array_equal(res.plan.positions, replay.plan.positions)
    assert res.metrics.ee == replay.metrics.ee


def test_without_a_world_it_is_refused(tiny):
    spec = get_method("sca")
    problem = make_problem(tiny)
    with pytest.raises(ValueError, match="world"):
        make_controller("clairvoyant", spec, problem, spec.resolve_budget("quick"), 0)


# --- the world model, without a solve -----------------------------------------------------------


def test_wind_is_taken_off_the_commands(tiny):
    """Under wind the clairvoyant commands air moves = ground moves - w dt, so the
    realised plan is its plan (a replay drifts off it)."""
    sc = with_disturbances(tiny, {"wind": {"mean_mps": [2.0, -1.0], "gust_sigma_mps": 0.5}})
    problem = make_problem(sc)
    plan = loiter_plan(problem)[0]
    world = make_world(sc, problem.n_uavs, 3)
    wind = world.wind_mps * sc.params.slot_s
    flown = rollout(
        sc, ClairvoyantController(plan, sc.params.slot_s, wind_step_m=wind), problem.start, 3, world
    )
    assert np.allclose(flown.plan.positions, plan.positions, atol=1e-9)
    drift = rollout(sc, ReplayController(plan, sc.params.slot_s), problem.start, 3, world)
    assert not np.allclose(drift.plan.positions, plan.positions, atol=1.0)


def test_fixed_association_ee_is_the_evaluators_at_the_warm_start(tiny):
    """With activity, drift and a failure, the world EE under the warm start's own
    association equals the evaluator's (SPEC 10-11), and so does the power block's
    output when scored."""
    dist = {
        "activity": {"off_fraction": 0.3, "mean_off_slots": 3},
        "drift": [{"hotspot": 0, "route": [[300, 100]], "speed_mps": 5.0}],
        "failure": {"uav": 0, "slot": 6},
    }
    sc = with_disturbances(tiny, dist)
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, 1)
    warm = rollout(
        sc, ReplayController(loiter_plan(problem)[0], sc.params.slot_s), problem.start, 1, world
    ).plan
    f = world_fleet(problem, world, warm)
    assert world_ee(f, warm.positions, warm.tx_power_w)[0] == pytest.approx(
        ub.evaluate(sc, warm, world).ee, rel=1e-12
    )
    pw, _ = world_power_block(f, warm.positions, warm.tx_power_w, "off", 20)
    assert (pw[~f.alive] == 0).all()
    better = ub.evaluate(sc, ub.Plan(warm.positions, pw), world).ee
    assert better >= ub.evaluate(sc, warm, world).ee * (1 - 1e-12)  # Dinkelbach's optimum


def test_hold_failed_and_lanes_by_hand(tiny):
    sc = with_disturbances(
        tiny,
        {
            "failure": {"uav": 1, "slot": 3},
            "popup_threat": {"center": [100, 100], "radius_m": 5.0, "slot": 4},
        },
    )
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, 0)
    disc, live = lanes(world)
    assert disc.shape == (2, 20)  # tiny's threat, then the pop-up from slot 4
    assert live[0].all() and list(live[1]) == [False] * 3 + [True] * 17
    assert (disc[1, 3:] == 1).all()
    warm = rollout(
        sc, ReplayController(loiter_plan(problem)[0], sc.params.slot_s), problem.start, 0, world
    ).plan
    f = world_fleet(problem, world, warm)
    moved = warm.positions + 1.0
    held = hold_failed(f, moved)
    assert np.array_equal(held[:3], moved[:3]) and np.array_equal(held[:, 0], moved[:, 0])
    assert (held[3:, 1] == moved[2, 1]).all()  # q_3.. q_T of UAV 1 stay at q_2
