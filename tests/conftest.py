"""Shared fixtures: scenarios are loaded once per session (they are immutable)."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub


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


def hover(scenario, start, power_w=None):
    """A plan that holds ``start`` (M, 2) for the scenario's T slots."""
    t = scenario.params.n_slots
    start = np.asarray(start, dtype=float)
    power = scenario.params.p_max_w if power_w is None else power_w
    return ub.Plan(
        positions=np.broadcast_to(start, (t + 1,) + start.shape).copy(),
        tx_power_w=np.full((t, start.shape[0]), power),
    )
