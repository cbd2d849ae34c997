"""GPSO / OPSO (baselines/pso.py) on the tiny scenario with a tiny budget."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uavbench as ub

pytest.importorskip("pyswarms")

from uavbench.baselines.pso import SlotObjective, swarm_parts  # noqa: E402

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
