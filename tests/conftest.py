"""Shared fixtures: scenarios are loaded once per session (they are immutable); the
session fails when it leaves paths in the git work tree (:mod:`worktree`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import worktree

import uavbench as ub

IN_CI = os.environ.get("CI") == "true"
"""CI runs in a fresh clone nobody edits: there every new untracked file counts."""
TREE_BEFORE = pytest.StashKey[tuple]()
"""(work tree root, its entries at session start), or (None, None) outside a checkout."""


def pytest_sessionstart(session):
    """The work tree's entries before anything is collected or run."""
    root = worktree.git_root(Path(__file__).resolve().parent)
    state = worktree.tree_state(root, authored_ok=not IN_CI) if root else None
    session.config.stash[TREE_BEFORE] = (root, state)


@pytest.fixture(scope="session", autouse=True)
def clean_work_tree(request):
    """After the last test: fail (an error at its teardown) naming every path the session
    created in the git work tree, ignored ones included, caches excepted
    (``UAVBENCH_TREE_CHECK=0`` turns it off)."""
    yield
    root, before = request.config.stash[TREE_BEFORE]
    if root is None or os.environ.get("UAVBENCH_TREE_CHECK") == "0":
        return
    left = worktree.new_entries(before, worktree.tree_state(root, authored_ok=not IN_CI))
    if left:
        listing = "\n".join(f"  {entry}" for entry in left)
        pytest.fail(
            f"the test session left {len(left)} path(s) in the work tree {root} "
            f"(git status, ignored files included); a test must write under its tmp_path "
            f"(pass --out, or cwd=tmp_path):\n{listing}\n(paths you made yourself while "
            "the tests ran show too: then re-run, or set UAVBENCH_TREE_CHECK=0)",
            pytrace=False,
        )


@pytest.fixture(scope="session")
def paper():
    return ub.load_scenario("paper")


@pytest.fixture(scope="session")
def tiny():
    return ub.load_scenario("tiny")


@pytest.fixture(scope="session")
def two_users():
    """One UAV at (500, 900), users directly below it and 400 m east; no threats."""
    return ub.load_scenario(
        "tiny",
        overrides={
            "users": {"hotspots": [], "trapped": {"count": 0}, "points": [[500, 900], [900, 900]]},
            "threats": [],
            "uavs": {"count": 1},
        },
    )


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance (2 CPUs) per test module, shared by its tests that compare
    Ray actors with the local pool; skips where Ray is not installed. Code that finds Ray
    running reuses it; it is shut down after the module, so no other module sees it."""
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def write_file(root, rel: str, text: str) -> None:
    """Write ``text`` to ``root / rel``, making its folders (planted test packages)."""
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def console_metrics(**kw) -> dict:
    """A feasible plan's summary metrics as the console reads them, with ``kw`` over them."""
    base = {
        "ee": 5.0094e6,
        "coverage": 1.0,
        "feasible": True,
        "valid": True,
        "safety_violation_pct": 0.0,
        "safety_violation_slots": 0,
        "rate_violations": 0,
        "dynamics_violations": 0,
    }
    return {**base, **kw}


def hover(scenario, start, power_w=None):
    """A plan that holds ``start`` (M, 2) for the scenario's T slots."""
    t = scenario.params.n_slots
    start = np.asarray(start, dtype=float)
    power = scenario.params.p_max_w if power_w is None else power_w
    return ub.Plan(
        positions=np.broadcast_to(start, (t + 1,) + start.shape).copy(),
        tx_power_w=np.full((t, start.shape[0]), power),
    )
