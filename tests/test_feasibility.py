"""Feasibility-aware ranking (SPEC 10): a plan that abandons users scores a high EE but is
infeasible, and the report never ranks it above a feasible plan."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub
from uavbench import store
from uavbench.report import tables

ABANDON_M = [[3800.0, 3600.0], [3400.0, 3800.0], [3500.0, 3700.0], [3200.0, 3000.0]]
"""Four UAVs hovering in paper's north-east corner, over the 63-user hotspot: three of
them serve a handful of nearby users at a high rate, the fourth everyone else (found by a
coordinate search for the slot EE with coverage ignored)."""


@pytest.fixture(scope="module")
def abandon(paper):
    p = paper.params
    pos = np.broadcast_to(np.array(ABANDON_M), (p.n_slots + 1, 4, 2)).copy()
    plan = ub.Plan(positions=pos, tx_power_w=np.full((p.n_slots, 4), p.p_max_w))
    return ub.evaluate(paper, plan)


@pytest.fixture(scope="module")
def loiter(paper):
    return ub.run_method("loiter", paper).metrics


def test_abandoning_users_pays_in_ee_but_is_infeasible(abandon, loiter):
    assert abandon.ee > 1.05 * loiter.ee, (abandon.ee, loiter.ee)
    assert abandon.coverage < 0.2
    assert abandon.valid and abandon.safety_violation_slots == 0
    assert not abandon.feasible
    assert abandon.worst_rate_bps < ub.load_scenario("paper").params.r_min_bps
    assert loiter.feasible


def _record(label, metrics, seed):
    job = {
        "experiment": "main",
        "method": label,
        "label": label,
        "scenario": "paper",
        "scenario_label": "paper",
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
        "seed": seed,
    }
    stats = {"wall_offline_s": 0.0, "wall_online_s": 0.0}
    summary = metrics.summary()
    return store.Record(
        job=job,
        key=f"main/{label}/paper/seed{seed}",
        config_hash="h",
        status="ok",
        metrics=summary,
        stats=stats,
    )


def test_ranking_puts_every_feasible_method_first(abandon, loiter, paper):
    hover = ub.run_method("hover", paper).metrics
    records = [_record("abandon", abandon, s) for s in range(2)]
    records += [_record("loiter", loiter, s) for s in range(2)]
    records += [_record("hover", hover, s) for s in range(2)]
    table = tables.ee_table(records).set_index("method")
    assert table.loc["loiter", "rank"] == "1"
    assert table.loc["hover", "rank"] == "2"
    assert table.loc["abandon", "rank"] == "infeasible"
    assert table.loc["abandon", "feasible"] == "0/2"
    assert table.loc["loiter", "feasible"] == "2/2"
    assert table.loc["loiter", "EE/best (%)"] == "100.0"
    assert "(n=2)" in table.loc["loiter", "EE (Mbit/J) [95% CI] (n)"]


def test_partly_feasible_cells_rank_after_feasible_ones(abandon, loiter, paper):
    """A method with one feasible run ranks by that run's EE, after every fully feasible
    method, even when its mean EE (with the infeasible run) is the highest."""
    hover = ub.run_method("hover", paper).metrics
    mixed = [_record("mixed", abandon, 0), _record("mixed", loiter, 1)]
    records = [*mixed, _record("hover", hover, 0), _record("hover", hover, 1)]
    ranks = tables.feasibility_ranks(tables.group_records(records))
    assert ranks[("main", "hover", "paper")] == "1"
    assert ranks[("main", "mixed", "paper")] == "2*"


def test_equal_means_share_a_rank(loiter, paper):
    """Two methods with the same plan's EE (loiter and an NLP that keeps its warm start)
    share rank 1, and the next method is 3rd, as in competition ranking."""
    hover = ub.run_method("hover", paper).metrics
    records = [_record(name, loiter, s) for name in ("loiter", "twin") for s in range(2)]
    records += [_record("hover", hover, s) for s in range(2)]
    ranks = tables.feasibility_ranks(tables.group_records(records))
    assert ranks[("main", "loiter", "paper")] == ranks[("main", "twin", "paper")] == "1"
    assert ranks[("main", "hover", "paper")] == "3"
