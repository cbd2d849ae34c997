"""The decomposed NLP (``nlp`` with ``block_uavs > 0``, baselines/nlp_blocks.py) on `tiny`."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub
from uavbench.methods import SettingsError
from uavbench.registry import get_method

pytest.importorskip("casadi")
pytest.importorskip("cvxpy")  # the shared loop lives beside the SCA's decomposition

BUDGET = {"block_uavs": 1, "block_iters": 2, "max_iter": 300}
"""Per-UAV blocks, two iterations, IPOPT allowed to converge."""


@pytest.fixture(scope="module")
def result(tiny):
    return ub.run_method("nlp", tiny, seed=0, budget=BUDGET)


def test_decomposed_nlp_is_valid_safe_and_no_worse_than_its_warm_start(result):
    met = result.metrics
    assert met.dynamics_violations == 0 and met.safety_violation_slots == 0
    assert met.rate_violations == 0
    assert met.ee >= result.stats["ee_warm_eval"]
    assert any(result.stats["loop"]["accepted"]), "no step was accepted"


def test_every_ipopt_status_is_recorded(result):
    m = result.stats["n_uavs"]
    statuses = [s for rec in result.stats["blocks"] for s in rec["block_status"]]
    assert len(statuses) == m * result.stats["iterations"]
    assert sum(result.stats["decomposition"]["status_counts"].values()) == len(statuses)
    assert all(s in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for s in statuses)


def test_predicted_gain_matches_the_first_accepted_step(result):
    """The block model equals the EE to first order: on the first step the summed block
    gains predict the fixed-association gain within 20 %."""
    loop = result.stats["loop"]
    gain = loop["ee_fixed"][0] - loop["ee_at_iterate"][0]
    assert gain > 0
    assert loop["predicted_gain"][0] == pytest.approx(gain, rel=0.2)


def test_local_processes_give_the_in_process_plan(tiny, result):
    run = ub.run_method("nlp", tiny, seed=0, budget={**BUDGET, "workers": 2})
    np.testing.assert_array_equal(run.plan.positions, result.plan.positions)
    np.testing.assert_array_equal(run.plan.tx_power_w, result.plan.tx_power_w)


def test_ray_actors_give_the_in_process_plan(tiny, result, local_ray):
    budget = {**BUDGET, "workers": 2, "executor": "ray"}
    for run in [ub.run_method("nlp", tiny, seed=0, budget=budget)]:
        np.testing.assert_array_equal(run.plan.positions, result.plan.positions)
        np.testing.assert_array_equal(run.plan.tx_power_w, result.plan.tx_power_w)


@pytest.mark.parametrize(
    ("config", "match"),
    [
        ({"block_uavs": -1}, "block_uavs"),
        ({"trust_region_m": 0.0}, "trust_region_m"),
        ({"warm_start": "circle"}, "warm_start"),
        ({"executor": "slurm"}, "executor"),
    ],
)
def test_bad_decomposition_settings_are_one_line_errors(config, match):
    with pytest.raises(SettingsError, match=match) as info:
        get_method("nlp").resolve_budget("quick", config)
    assert "\n" not in str(info.value)


def test_a_block_stopped_short_keeps_its_start_and_the_run_says_stalled(tiny):
    """One IPOPT iteration per block: once no block has a usable point, every block keeps
    its UAVs in place and the run ends as stalled (not converged), with the last accepted
    plan."""
    res = ub.run_method("nlp", tiny, seed=0, budget={**BUDGET, "max_iter": 1, "block_iters": 5})
    assert res.stats["status"].startswith("stalled")
    assert all(res.stats["blocks"][-1]["block_kept_start"])
    assert not res.stats["loop"]["accepted"][-1]
    assert res.metrics.ee >= res.stats["ee_warm_eval"]
    assert res.metrics.dynamics_violations == 0 and res.metrics.safety_violation_slots == 0
