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


def hover(scenario, start, power_w=None):
    """A plan that holds ``start`` (M, 2) for the scenario's T slots."""
    t = scenario.params.n_slots
    start = np.asarray(start, dtype=float)
    power = scenario.params.p_max_w if power_w is None else power_w
    return ub.Plan(
        positions=np.broadcast_to(start, (t + 1,) + start.shape).copy(),
        tx_power_w=np.full((t, start.shape[0]), power),
    )
