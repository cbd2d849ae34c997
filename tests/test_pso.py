"""GPSO / OPSO (baselines/pso.py) on the tiny scenario with a tiny budget, and the exact
fast kernel (baselines/pso_kernel.py) against the evaluator, bit for bit."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench.baselines import pso, pso_kernel
from uavbench.baselines.pso import SlotObjective, pyswarms_logging_off, swarm_parts
from uavbench.channel import gain_from_sq_distance
from uavbench.closedloop import run_closed_loop
from uavbench.evaluator import score_slots
from uavbench.sim import SlotWorld

with pyswarms_logging_off():  # pyswarms' import would open report.log in the cwd
    pytest.importorskip("pyswarms")

TINY_BUDGET = {"n_particles": 8, "iterations": 4}
REPO = Path(__file__).resolve().parents[1]


def run(method: str, scenario, seed: int = 0, **budget) -> ub.Result:
    return ub.run_method(method, scenario, seed=seed, budget={**TINY_BUDGET, **budget})


@pytest.fixture(scope="module")
def opso(tiny):
    return run("opso", tiny)


def test_plan_shape_validity_and_stats(opso, tiny):
    t, m, k = tiny.params.n_slots, opso.stats["n_uavs"], tiny.n_users
    assert opso.plan.positions.shape == (t + 1, m, 2)
    assert opso.plan.tx_power_w.shape == (t, m)
    start = ub.make_problem(tiny).start
    assert np.array_equal(opso.plan.positions[0], start), "plan must start at the deployment"
    mt = opso.metrics
    assert mt.dynamics_violations == 0, f"{mt.speed_violations} speed, {mt.power_violations} power"
    for name in ("ee", "coverage", "mean_reward"):
        assert np.isfinite(getattr(mt, name)), f"{name} = {getattr(mt, name)}"
    assert np.isfinite(mt.reward_per_slot).all()
    s = opso.stats
    evals = TINY_BUDGET["n_particles"] * TINY_BUDGET["iterations"] * t
    assert s["status"] == "ok" and s["wall_offline_s"] == 0.0
    assert s["objective_evals"] == evals, f"{s['objective_evals']} evals, expected {evals}"
    assert s["op_counts"]["link_evals"] == evals * m * k
    assert s["iterations"] == TINY_BUDGET["iterations"]
    assert s["n_particles"] == TINY_BUDGET["n_particles"]
    assert s["nonfinite_costs"] == 0
    assert 0.0 <= s["pyswarms_share"] < 1.0
    assert s["time_in_objective_s"] <= s["wall_online_s"]


def test_deterministic_for_a_seed(tiny, opso):
    again = run("opso", tiny)
    assert np.array_equal(again.plan.positions, opso.plan.positions)
    assert np.array_equal(again.plan.tx_power_w, opso.plan.tx_power_w)


def test_seeds_differ(tiny, opso):
    other = run("opso", tiny, seed=1)
    assert not np.array_equal(other.plan.positions, opso.plan.positions)


def test_threads_do_not_change_the_plan(tiny, opso):
    threaded = run("opso", tiny, threads=2)
    assert np.array_equal(threaded.plan.positions, opso.plan.positions)
    assert np.array_equal(threaded.plan.tx_power_w, opso.plan.tx_power_w)


def test_global_numpy_state_is_restored(tiny):
    np.random.seed(12345)  # noqa: NPY002 - the point is the legacy global state
    before = np.random.get_state()  # noqa: NPY002
    run("gpso", tiny)
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0] and before[2:] == after[2:]
    assert np.array_equal(before[1], after[1]), "a PSO run changed the global np.random state"


def test_no_report_log_and_root_logging_untouched(tiny, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    run("opso", tiny)
    assert not (tmp_path / "report.log").exists(), "pyswarms wrote report.log into the cwd"
    assert root.handlers == handlers and root.level == level, "pyswarms reconfigured logging"


def test_fresh_import_writes_no_log(tmp_path):
    """pyswarms configures logging at import time: check it in a fresh interpreter."""
    code = (
        "import logging, os, uavbench as ub\n"
        "import uavbench.baselines.pso\n"
        "ub.run_method('opso', ub.load_scenario('tiny'), budget={'n_particles': 4,"
        " 'iterations': 2})\n"
        "print(len(logging.getLogger().handlers), sorted(os.listdir('.')))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO), "UAVBENCH_PROGRESS": "0"}  # no progress lines
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "0 []", f"handlers, files: {out.stdout.strip()} {out.stderr}"
    assert out.stderr == "", f"unexpected output on stderr: {out.stderr}"


def test_gpso_transmits_p_max(tiny):
    res = run("gpso", tiny)
    assert (res.plan.tx_power_w == tiny.params.p_max_w).all()
    assert res.metrics.dynamics_violations == 0


def test_opso_beats_hover(tiny, opso):
    hover = ub.run_method("hover", tiny)
    first, first_hover = opso.metrics.reward_per_slot[0], hover.metrics.reward_per_slot[0]
    assert first >= first_hover, f"slot 1: opso {first:.6f} < hover {first_hover:.6f}"
    mean, mean_hover = opso.metrics.mean_reward, hover.metrics.mean_reward
    assert mean >= mean_hover, f"mean reward: opso {mean:.6f} < hover {mean_hover:.6f}"


def test_unknown_budget_key_is_an_error(tiny):
    with pytest.raises(ValueError, match="n_particle"):
        ub.run_method("opso", tiny, budget={"n_particle": 5})


def test_bad_budget_value_is_an_error(tiny):
    with pytest.raises(ValueError, match="n_particles"):
        run("gpso", tiny, n_particles=0)


def test_objective_is_the_evaluator_reward(tiny):
    problem = ub.make_problem(tiny)
    m = problem.n_uavs
    x = np.random.default_rng(0).uniform(size=(37, 3 * m))
    x[0] = 1.0  # full speed, heading 2 pi, full power: the corner of the box
    with SlotObjective(tiny, m, True) as one, SlotObjective(tiny, m, True, threads=2) as two:
        pos, power = one.decode(x, problem.start)
        cost = one(x, problem.start)
        assert np.array_equal(two(x, problem.start), cost), "threads changed the costs"
    prev = np.broadcast_to(problem.start, pos.shape)
    expected = -ub.slot_metrics(tiny, pos, prev, power).reward
    np.testing.assert_array_equal(cost, expected)
    step = np.linalg.norm(pos - prev, axis=-1)
    limit = tiny.params.v_max_mps * tiny.params.slot_s
    assert step.max() <= limit + 1e-9, f"step {step.max()} m > {limit} m"
    assert np.isclose(step[0], limit).all(), "speed fraction 1 must be exactly V_max"
    assert power.max() <= tiny.params.p_max_w and power.min() >= 0.0


@pytest.mark.parametrize(
    "n, links, threads", [(250, 1600, 1), (250, 1600, 2), (7, 10**6, 2), (1, 10, 4), (20, 80, 1)]
)
def test_swarm_parts_cover_the_swarm(n, links, threads):
    parts = swarm_parts(n, links, threads)
    covered = np.concatenate([np.arange(n)[p] for p in parts])
    assert np.array_equal(covered, np.arange(n)), f"parts {parts} do not tile 0..{n - 1}"


# --------------------------------------------------------------------------- the fast kernel


def _same_as_evaluator(scenario, pos, prev, pw, world=None) -> int:
    """Assert that the kernel's association, counts, rates and rewards equal the
    evaluator's bit for bit; returns how many pairs needed all M gains."""
    ref = score_slots(scenario, pos, prev, pw, world)
    rates, assoc, counts, unsure = pso_kernel.swarm_rates(
        scenario, pos, pw, SlotWorld() if world is None else world, prev[0]
    )
    assert np.array_equal(assoc, ref.association), "association differs"
    assert np.array_equal(counts, ref.users_per_uav), "users per UAV differ"
    assert np.array_equal(rates, ref.rates_bps), "rates differ"
    reward = pso_kernel.swarm_rewards(scenario, pos, prev, pw, world)
    assert reward.dtype == ref.reward.dtype and np.array_equal(reward, ref.reward)
    return unsure


def _swarm(rng, centre_m, n, step_m, power_w):
    """n candidate moves of at most step_m from centre_m (M, 2), with powers (n, M)."""
    m = len(centre_m)
    r = step_m * rng.uniform(size=(n, m))
    heading = 2 * np.pi * rng.uniform(size=(n, m))
    pos = np.empty((n, m, 2))
    pos[..., 0] = centre_m[:, 0] + r * np.cos(heading)
    pos[..., 1] = centre_m[:, 1] + r * np.sin(heading)
    return pos, np.broadcast_to(centre_m, pos.shape), np.broadcast_to(power_w, (n, m)).copy()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 4),
    k=st.integers(1, 30),
    n=st.integers(1, 6),
    spread_m=st.sampled_from([5.0, 60.0, 600.0]),
    powers=st.sampled_from(["random", "equal", "some zero", "all zero", "tiny"]),
    twin=st.booleans(),
    activity=st.booleans(),
)
def test_kernel_is_the_evaluator_on_random_swarms(
    tiny, seed, m, k, n, spread_m, powers, twin, activity
):
    """Random swarms and users, close enough for associations to change inside the swarm;
    twin UAVs (same place, same power: exact ties), users right below a UAV, equal, zero
    and subnormal powers, and users switched off."""
    rng = np.random.default_rng(seed)
    p_max = tiny.params.p_max_w
    centre = 500.0 + spread_m * rng.uniform(-1, 1, size=(m, 2))
    if twin and m > 1:
        centre[1] = centre[0]
    users = 500.0 + spread_m * rng.uniform(-1, 1, size=(k, 2))
    users[: min(k, m)] = centre[: min(k, m)]  # users right below the UAVs
    power = {
        "random": p_max * rng.uniform(size=m),
        "equal": np.full(m, p_max),
        "some zero": p_max * rng.uniform(size=m) * (rng.uniform(size=m) < 0.5),
        "all zero": np.zeros(m),
        "tiny": np.full(m, 1e-310),
    }[powers]
    pos, prev, pw = _swarm(rng, centre, n, 3.0, power)
    if twin and m > 1:
        pos[:, 1] = pos[:, 0]
        pw[:, 1] = pw[:, 0]
    if powers == "random":  # every particle its own powers
        pw = p_max * rng.uniform(size=(n, m))
    active = rng.uniform(size=(1, k)) < 0.7 if activity else None
    world = SlotWorld(users_m=users[None], active=active).broadcast(n)
    _same_as_evaluator(tiny, pos, prev, pw, world)


def test_kernel_where_associations_change(tiny):
    """Users on the bisector of two UAVs 100 m apart: inside the 3 m discs the serving UAV
    changes from particle to particle, exact ties included (a user on the bisector and a
    particle that keeps both UAVs in place)."""
    centre = np.array([[450.0, 500.0], [550.0, 500.0]])
    users = np.stack([np.linspace(494, 506, 49), np.full(49, 500.0)], axis=1)
    rng = np.random.default_rng(3)
    pos, prev, pw = _swarm(rng, centre, 40, 3.0, tiny.params.p_max_w)
    pos[0] = centre  # hover: the user at x = 500 ties, and goes to UAV 0
    world = SlotWorld(users_m=users[None]).broadcast(40)
    unsure = _same_as_evaluator(tiny, pos, prev, pw, world)
    assoc = score_slots(tiny, pos, prev, pw, world).association
    assert unsure > 0 and (assoc == 0).any() and (assoc == 1).any()
    assert (assoc != assoc[:1]).any(axis=0).sum() >= 3, "associations must differ across particles"
    assert assoc[0, 24] == 0, "the tie at x = 500 goes to the lowest index"
    pw[:, 1] = tiny.params.p_max_w * rng.uniform(0.5, 1.0, size=40)  # OPSO: power moves it too
    assert _same_as_evaluator(tiny, pos, prev, pw, world) > 0


@pytest.mark.parametrize("name", ["tiny", "paper", "paper-accel"])
@pytest.mark.parametrize("optimise_power", [False, True])
def test_kernel_is_the_evaluator_on_decoded_swarms(name, optimise_power):
    """Decoded PSO swarms from the scenario's deployment (and, with an acceleration limit,
    after a previous move), the decision box's corners included."""
    sc = ub.load_scenario(name)
    problem = ub.make_problem(sc)
    m = problem.n_uavs
    rng = np.random.default_rng(7)
    x = rng.uniform(size=(24, (3 if optimise_power else 2) * m))
    x[:4] = rng.integers(0, 2, size=(4, x.shape[1]))  # corners: speed, power 0 or 1
    prev_move = rng.uniform(-2, 2, size=(m, 2))
    with SlotObjective(sc, m, optimise_power) as objective:
        pos, pw = objective.decode(x, problem.start, prev_move)
    prev = np.broadcast_to(problem.start, pos.shape)
    _same_as_evaluator(sc, pos, prev, pw)


def test_gain_bounds_hold(paper):
    """Every gain inside a disc lies within the bounds of :func:`gain_bounds`."""
    rng = np.random.default_rng(0)
    p = paper.params
    centre = rng.uniform(0, 4000, size=(4, 2))
    users = np.vstack([paper.users, centre])  # and users right below the UAVs
    lo, hi = pso_kernel.gain_bounds(p, centre, np.full(4, 3.0), users)
    pos, _, _ = _swarm(rng, centre, 200, 3.0, 1.0)
    pos[0] = centre + 3.0 * np.array([1.0, 0.0])  # on the rim
    h2 = ((pos[:, :, None, :] - users[None, None]) ** 2).sum(-1)
    gain = gain_from_sq_distance(h2, p)
    assert (gain >= lo).all() and (gain <= hi).all()


def test_ufuncs_do_not_depend_on_the_layout():
    """The kernel computes gains and rates on arrays of other shapes than the evaluator;
    numpy's elementwise functions must give an element the same bits wherever it sits."""
    x = np.random.default_rng(0).uniform(0.0, 1e7, size=1031)
    for f in (np.sqrt, np.arctan, np.exp, np.log2):
        arg = -x / 1e6 if f is np.exp else x
        whole = f(arg)
        for start, stop in [(0, 1), (3, 4), (5, 22), (7, 1031), (1, 1030)]:
            assert np.array_equal(f(arg[start:stop].copy()), whole[start:stop]), f.__name__
        assert np.array_equal(f(arg.reshape(-1, 1)).ravel(), whole), f.__name__


def test_unknown_kernel_is_an_error(tiny):
    with pytest.raises(ValueError, match="kernel"):
        SlotObjective(tiny, 2, True, kernel="fastest")


def _plan_with(kernel, monkeypatch, solve):
    monkeypatch.setattr(pso, "KERNEL", kernel)
    return solve()


@pytest.mark.parametrize("method", ["gpso", "opso"])
def test_threaded_run_equals_the_full_kernel(tiny, monkeypatch, method):
    """Two objective threads (the swarm scored in parts), fast kernel against full."""
    full, fast = (
        _plan_with(k, monkeypatch, lambda: run(method, tiny, seed=5, threads=2))
        for k in ("full", "fast")
    )
    assert np.array_equal(full.plan.positions, fast.plan.positions)
    assert np.array_equal(full.plan.tx_power_w, fast.plan.tx_power_w)


@pytest.mark.parametrize("method", ["gpso", "opso"])
def test_quick_budget_run_equals_the_full_kernel(tiny, monkeypatch, method):
    """The whole quick budget (20 x 15) on ``tiny``, open loop: the same plan, rewards and
    EE bit for bit."""
    full, fast = (
        _plan_with(k, monkeypatch, lambda: ub.run_method(method, tiny, seed=0))
        for k in ("full", "fast")
    )
    assert np.array_equal(full.plan.positions, fast.plan.positions)
    assert np.array_equal(full.plan.tx_power_w, fast.plan.tx_power_w)
    assert np.array_equal(full.metrics.reward_per_slot, fast.metrics.reward_per_slot)
    assert full.metrics.ee == fast.metrics.ee


@pytest.mark.parametrize("method", ["gpso", "opso"])
def test_replanning_equals_the_full_kernel(monkeypatch, method):
    """Closed loop (ReplanController): moving users, users switching off, wind and a
    pop-up threat."""
    sc = ub.load_scenario(
        "tiny",
        overrides={
            "disturbances": {
                "wind": {"mean_mps": [2.0, -1.0], "gust_sigma_mps": 1.0},
                "mobility": {"speed_mps": 2.0},
                "activity": {"off_fraction": 0.3},
                "popup_threat": {"center": [250, 300], "radius_m": 5, "slot": 5},
            }
        },
    )
    full, fast = (
        _plan_with(k, monkeypatch, lambda: run_closed_loop(method, sc, seed=0, config=TINY_BUDGET))
        for k in ("full", "fast")
    )
    assert np.array_equal(full.plan.positions, fast.plan.positions)
    assert np.array_equal(full.plan.tx_power_w, fast.plan.tx_power_w)
    assert np.array_equal(full.metrics.reward_per_slot, fast.metrics.reward_per_slot)
