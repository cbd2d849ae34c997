"""Recovery from inside a keep-out (SPEC 11, issue 28): a UAV that starts a decision
inside a keep-out disc (a pop-up threat over it, a moving or growing threat that caught
it) flies out in about the slots a straight exit at V_max needs, with every closed-loop
controller: the SCA and NLP receding horizons (soft threat rows), the GPSO replanner (a
depth term in its swarm cost) and the ``matd3-strong`` shield. With no UAV inside, the
solvers are unchanged (no slack, no depth term)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uavbench as ub
from uavbench.closedloop import MpcController, Observation, receding_problem, rollout
from uavbench.env import BatchedUAVEnv
from uavbench.methods import Solution, make_problem
from uavbench.registry import get_method
from uavbench.scenario import Threat, with_disturbances

CENTRE_M = np.array([300.0, 300.0])
RADIUS_M = 20.0
"""The trapping threat: keep-out 30 m with tiny's d_safe of 10 m."""
OFFSET_M = 1.0
"""UAV 0 starts 1 m east of the centre: 29 m to go at 3 m per slot."""
MPC = {"mpc_horizon": 8, "mpc_every": 5}


@pytest.fixture(scope="module")
def trapped(tiny):
    """tiny with one small threat, UAV 0 starting inside it: (scenario, problem, start)."""
    sc = dataclasses.replace(tiny, threats=(Threat(center=tuple(CENTRE_M), radius_m=RADIUS_M),))
    problem = make_problem(sc)
    start = problem.start.copy()
    start[0] = CENTRE_M + [OFFSET_M, 0.0]
    return sc, problem, start


def inside_slots(sc, positions: np.ndarray) -> np.ndarray:
    """The slots (1..T) in which UAV 0 is inside the keep-out (the evaluator's check)."""
    d = np.linalg.norm(positions[1:, 0] - CENTRE_M, axis=-1)
    return np.flatnonzero(d < RADIUS_M + sc.params.d_safe_m - 1e-6) + 1


def straight_exit_slots(sc) -> int:
    """Slots inside on the fastest way out, straight away from the centre at V_max: 9."""
    k = np.arange(1, sc.params.n_slots + 1)
    return int((OFFSET_M + k * sc.params.max_step_m < RADIUS_M + sc.params.d_safe_m).sum())


def recorded(ctrl: MpcController) -> list:
    """Wrap the controller's solver so that every solve's stats are kept (returned list)."""
    solve, stats = ctrl.solve, []

    def keep(sub, settings, seed):
        solution = solve(sub, settings, seed)
        stats.append(solution.stats)
        return solution

    ctrl.solve = keep
    return stats


@pytest.mark.parametrize("method", ["sca", "nlp", "gpso"])
def test_every_replanner_flies_straight_out(trapped, method):
    """Out within one slot of the straight exit (measured: 9 slots inside with each, the
    straight exit's 9; the solvers' 1 mm margins can cost a slot), and out for good."""
    sc, problem, start = trapped
    spec, mpc = get_method(method), method != "gpso"
    ctrl = spec.controller(problem, spec.resolve_budget("quick", MPC if mpc else None), 0)
    stats = recorded(ctrl) if mpc else []
    run = rollout(sc, ctrl, start, 0)
    inside = inside_slots(sc, run.plan.positions)
    assert len(inside) and inside.max() <= straight_exit_slots(sc) + 1
    assert ub.evaluate(sc, run.plan).dynamics_violations == 0
    if stats:  # re-solved in every slot inside (soft threats), then every 5 slots
        assert all("keep_out_depth_m" in s for s in stats[: len(inside)])
        assert not any(s["chosen"] == "warm_start" for s in stats[:2])


def test_mpc_leaves_a_moving_threat_that_caught_it(tiny):
    """A threat appears over UAV 0 at slot 5 and moves east at 5 m/s: re-solved in every
    slot it moves, the SCA is out as soon as the unavoidable count allows (one slot
    more at most)."""
    start = make_problem(tiny).start
    block = {"center": list(start[0]), "radius_m": 20.0, "slot": 5, "velocity_mps": [5.0, 0.0]}
    sc = with_disturbances(tiny, {"moving_threat": block})
    spec = get_method("sca")
    ctrl = spec.controller(make_problem(sc), spec.resolve_budget("quick", MPC), 0)
    met = ub.evaluate(sc, rollout(sc, ctrl, start, 0).plan)
    assert 0 < met.unavoidable_slots <= met.threat_slots <= met.unavoidable_slots + 1
    assert len(ctrl.solve_times_s) >= sc.params.n_slots - 5  # every slot from the threat on


# --------------------------------------------------------------------------- unchanged


@pytest.mark.parametrize("method", ["sca", "nlp"])
def test_no_uav_inside_no_slack(tiny, method):
    """A pop-up threat away from the fleet: no solve recovers (no slack, no depth)."""
    sc = with_disturbances(tiny, {"popup_threat": {"center": [250, 300], "radius_m": 5, "slot": 5}})
    spec = get_method(method)
    ctrl = spec.controller(make_problem(sc), spec.resolve_budget("quick", MPC), 0)
    stats = recorded(ctrl)
    rollout(sc, ctrl, make_problem(sc).start, 0)
    assert len(stats) >= 4 and not any("keep_out_depth_m" in s for s in stats)


def _feasible_sub(tiny):
    """The pre-flight receding problem of tiny from its deployment (outside the threat)."""
    problem = make_problem(tiny)
    obs = _obs(tiny, 1, problem.start, tiny.threat_centers_m, tiny.keep_out_radii_m)
    return receding_problem(problem, obs, MPC["mpc_horizon"], None)


def test_the_sca_penalty_is_exact(tiny, monkeypatch):
    """From a safe start the soft subproblem (forced on) finds the hard one's plan: the
    slacks stay 0, so the penalty changes nothing where the threats can be met."""
    sca = pytest.importorskip("uavbench.baselines.sca")
    sub, settings = _feasible_sub(tiny), get_method("sca").resolve_budget("quick", MPC)
    assert not sca.starts_inside(sca.Fleet.from_problem(sub))
    hard = sca._solve_sca(sub, settings, 0)
    monkeypatch.setattr(sca, "starts_inside", lambda fleet: True)
    soft = sca._solve_sca(sub, settings, 0)
    assert "keep_out_depth_m" not in hard.stats and soft.stats["keep_out_depth_m"] == 0.0
    np.testing.assert_allclose(soft.plan.positions, hard.plan.positions, atol=1e-3)


def test_the_nlp_penalty_is_exact(tiny, monkeypatch):
    """The same for the NLP, solved to convergence: no depth, the same EE (the optimum is
    flat along the loiter, so the points differ by up to a metre or two)."""
    nlp = pytest.importorskip("uavbench.baselines.nlp")
    sub = _feasible_sub(tiny)
    settings = get_method("nlp").resolve_budget("quick", {**MPC, "max_iter": 300})
    hard = nlp._solve(sub, settings, 0)
    monkeypatch.setattr(nlp, "starts_inside", lambda problem: True)
    soft = nlp._solve(sub, settings, 0)
    assert hard.stats["return_status"] == soft.stats["return_status"] == "Solve_Succeeded"
    assert soft.stats["keep_out_depth_m"] == 0.0
    ee_hard, ee_soft = (ub.evaluate(sub.scenario, s.plan).ee for s in (hard, soft))
    assert ee_soft == pytest.approx(ee_hard, rel=1e-6)


# --------------------------------------------------------------------------- when to re-solve


def _scripted(tiny):
    """An MpcController whose solver hovers at 1 W; ``solves`` records its problems."""
    solves = []

    def solve(sub, settings, seed):
        solves.append(sub)
        t, m = sub.scenario.params.n_slots, sub.n_uavs
        positions = np.broadcast_to(sub.deployment.start, (t + 1, m, 2)).copy()
        return Solution(ub.Plan(positions, np.ones((t, m))), {"status": "ok"}, op_counts={})

    problem = make_problem(tiny)
    return MpcController(solve, problem, None, 0, 20, 10, lambda ops, links: 1.0), solves


def _obs(tiny, slot, positions, centres, keep_out):
    return Observation(slot, positions, None, tiny.users, None, centres, keep_out)


def test_mpc_re_solves_when_a_threat_moves_or_grows_and_while_inside(tiny):
    ctrl, solves = _scripted(tiny)
    start = make_problem(tiny).start
    centres, keep_out = np.array([[100.0, 900.0]]), np.array([30.0])
    ctrl.reset(_obs(tiny, 1, start, centres, keep_out))
    for slot in (1, 2):  # the same threat: one solve
        ctrl.act(_obs(tiny, slot, start, centres, keep_out))
    assert len(solves) == 1
    ctrl.act(_obs(tiny, 3, start, centres + [1.5, 0.0], keep_out))  # it moved
    ctrl.act(_obs(tiny, 4, start, centres + [1.5, 0.0], keep_out + 0.9))  # it grew
    assert len(solves) == 3
    caught = np.array([start[0], start[1]])
    over = (caught[:1] + [5.0, 0.0], np.array([30.0]))  # UAV 0 inside, the threat still
    for slot in (5, 6, 7):
        ctrl.act(_obs(tiny, slot, caught, *over))
    assert len(solves) == 6  # every slot inside


# --------------------------------------------------------------------------- the shield


def test_the_shield_lets_a_uav_fly_out_and_never_deeper(trapped):
    """``matd3-strong``'s shield from inside a keep-out: straight out at V_max is flown
    whole (the straight-exit count exactly); straight in is held (no deeper)."""
    sc, problem, start = trapped
    env = BatchedUAVEnv(sc, deployment=problem.deployment, start=start, shield=True)
    for heading, want in ((0.0, straight_exit_slots(sc)), (0.5, sc.params.n_slots)):
        a = np.zeros((1, 2, 3))
        a[0, 0] = [1.0, heading, 1.0]  # east is out, west is in; UAV 1 hovers
        env.reset()
        for _ in range(sc.params.n_slots):
            env.step(a)
        positions = env.plan(0).positions
        assert len(inside_slots(sc, positions)) == want
        d = np.linalg.norm(positions[:, 0] - CENTRE_M, axis=-1)
        assert np.all(np.diff(d) >= 0.0)  # never deeper
