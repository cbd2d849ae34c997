"""The decomposed SCA (``sca`` with ``block_uavs > 0``, baselines/sca_blocks.py) and the
subproblem pool it runs on (uavbench/subproblems.py)."""

from __future__ import annotations

import operator
from types import SimpleNamespace

import numpy as np
import pytest

import uavbench as ub
from uavbench.methods import SettingsError
from uavbench.registry import get_method
from uavbench.subproblems import SubproblemPool

pytest.importorskip("cvxpy")
sca = pytest.importorskip("uavbench.baselines.sca")
blocks = pytest.importorskip("uavbench.baselines.sca_blocks")

BUDGET = {"max_iters": 3, "tol": 1e-12, "block_uavs": 1}
"""Per-UAV blocks, a few iterations with the convergence test off."""


@pytest.fixture(scope="module")
def result(paper):
    return ub.run_method("sca", paper, seed=0, budget=BUDGET)


def test_decomposed_plan_is_valid_safe_and_no_worse_than_its_warm_start(paper, result):
    met = result.metrics
    assert met.dynamics_violations == 0 and met.safety_violation_slots == 0
    assert met.rate_violations == 0
    assert met.ee >= result.stats["ee_warm_eval"]
    loop = result.stats["loop"]
    kept = [ee for ee, ok in zip(loop["ee_fixed"], loop["accepted"], strict=True) if ok]
    assert kept, "no step was accepted"
    steps = [result.stats["ee_warm_fixed"], *kept]  # the warm start, then accepted steps
    never_worse = [b >= a * (1 - 1e-9) for a, b in zip(steps[:-1], steps[1:], strict=True)]
    assert all(never_worse), steps
    assert result.stats["ee_fixed"] == kept[-1]  # the plan is the last accepted step
    assert result.stats["predicted_gain_nonneg"]


def test_every_block_status_is_recorded(result):
    dec = result.stats["decomposition"]
    m = result.stats["n_uavs"]
    assert dec["n_blocks"] == m and dec["block_uavs"] == 1
    per_iteration = [rec["block_status"] for rec in result.stats["blocks"]]
    assert len(per_iteration) == result.stats["iterations"]
    assert all(len(s) == m for s in per_iteration)
    assert sum(dec["status_counts"].values()) == m * result.stats["iterations"]
    assert result.stats["op_counts"]["clarabel_solves"] == m * result.stats["iterations"]


def test_results_do_not_depend_on_workers_or_executor(paper, result):
    """The in-process loop and two local processes give the same plan."""
    local = ub.run_method("sca", paper, seed=0, budget={**BUDGET, "workers": 2})
    assert local.stats["decomposition"]["executor"] == "local"
    assert local.stats["decomposition"]["workers"] == 2
    np.testing.assert_array_equal(local.plan.positions, result.plan.positions)
    np.testing.assert_array_equal(local.plan.tx_power_w, result.plan.tx_power_w)


def test_ray_actors_give_the_local_plan(paper, result, local_ray):
    """Two Ray actors (a local Ray instance) give the in-process plan, bit for bit."""
    ray_run = ub.run_method(
        "sca", paper, seed=0, budget={**BUDGET, "workers": 2, "executor": "ray"}
    )
    assert ray_run.stats["decomposition"]["executor"] == "ray"
    for plan in [ray_run.plan]:
        np.testing.assert_array_equal(plan.positions, result.plan.positions)
        np.testing.assert_array_equal(plan.tx_power_w, result.plan.tx_power_w)


def _fleet(u_threats=(), radii=()):
    p = ub.load_scenario("tiny").params
    return SimpleNamespace(
        params=p,
        threats=np.asarray(u_threats, dtype=float).reshape(-1, 2),
        threat_radii_m=np.asarray(radii, dtype=float),
    )


def test_separation_halves_sum_to_the_whole_fleet_row():
    """Two UAVs closer than d_min + 2 rho: one half row each, which add up to the
    whole-fleet linearised row; a third UAV far away gets none."""
    fleet = _fleet()
    d_min, rho = fleet.params.d_min_m, 5.0
    u = np.array([[[0.0, 0.0], [d_min + 3.0, 4.0], [5000.0, 0.0]]])  # (T=1, M=3, 2)
    t, m, nx, ny, c = blocks.fleet_rows(fleet, u, rho)
    assert sorted(m.tolist()) == [0, 1] and np.all(t == 0)
    i, j = np.argsort(m)
    d = u[0, 0] - u[0, 1]
    dist = np.linalg.norm(d)
    np.testing.assert_allclose([nx[i], ny[i]], d / dist)
    np.testing.assert_allclose([nx[j], ny[j]], -d / dist)
    whole = sca.keep_out_offset(np.array(dist**2), d_min**2, rho)
    np.testing.assert_allclose(c[i] + c[j], whole / dist)  # n^T (delta_i - delta_j) >= whole


def test_keep_out_rows_no_step_can_violate_are_dropped():
    fleet = _fleet([[0.0, 0.0]], [100.0])
    rho = 10.0
    u = np.array([[[105.0, 0.0], [300.0, 0.0]]])  # 5 m and 200 m outside the keep-out
    t, m, nx, ny, c = blocks.fleet_rows(fleet, u, rho)
    assert m.tolist() == [0], "only the UAV a step of rho can bring inside keeps its row"
    np.testing.assert_allclose([nx[0], ny[0]], [1.0, 0.0])
    # n^T delta >= c with c = (r_margin^2 - |u - g|^2) / (2 |u - g|): moving 5 m inwards breaks it
    assert -5.0 < c[0] < -4.0


@pytest.mark.parametrize(
    ("config", "match"),
    [
        ({"block_uavs": -1}, "block_uavs"),
        ({"executor": "mpi"}, "executor"),
        ({"workers": 0}, "workers"),
    ],
)
def test_bad_decomposition_settings_are_one_line_errors(config, match):
    with pytest.raises(SettingsError, match=match) as info:
        get_method("sca").resolve_budget("quick", config)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("executor", ["local", "ray"])
def test_pool_keeps_each_subproblem_on_its_worker(executor, request):
    if executor == "ray":
        request.getfixturevalue("local_ray")
    specs = [(b, 10 * b) for b in range(5)]  # build = tuple, solve = getitem: picklable builtins
    with SubproblemPool(tuple, operator.getitem, specs, workers=2, executor=executor) as pool:
        assert pool.solve([1, 0, 1, 0, 1]) == [0, 1, 20, 3, 40]
        assert pool.solve([0] * 5) == [0, 1, 2, 3, 4]
        with pytest.raises(ValueError, match="5 subproblems, 2 parameter sets"):
            pool.solve([0, 0])
    inline = SubproblemPool(tuple, operator.getitem, specs, workers=1)
    assert inline.executor == "inline" and inline.solve([1] * 5) == [0, 10, 20, 30, 40]
