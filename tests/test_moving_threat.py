"""A moving or growing threat (SPEC 11): one disc per slot in the world, counted by the
safety check in its own slot only, seen by the controllers as it is then, strictly
parsed; a scenario without one scores bit for bit as before."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hover

import uavbench as ub
from uavbench.closedloop import observe, run_closed_loop
from uavbench.scenario import ScenarioError, with_disturbances
from uavbench.sim import make_world


def growing(tiny, **extra):
    block = {"center": [100, 100], "radius_m": 20, "slot": 3, "growth_mps": 50.0, **extra}
    return with_disturbances(tiny, {"moving_threat": block})


def test_a_growing_threat_reaches_a_hovering_uav_when_its_keep_out_does(tiny):
    """UAV 1 hovers 50 m from the centre: the keep-out 20 + 50 (t - 3) 0.3 + d_safe
    reaches 50 m at the first t with 15 (t - 3) > 20 (d_safe 10 m): t = 5; UAV 2 is far."""
    sc = growing(tiny)
    start = np.array([[150.0, 100.0], [900.0, 900.0]])
    met = ub.evaluate(sc, hover(tiny, start))
    slot_s, d_safe = sc.params.slot_s, sc.params.d_safe_m
    slots = np.arange(1, sc.params.n_slots + 1)
    keep_out = 20 + 50.0 * (slots - 3) * slot_s + d_safe
    expected = ((slots >= 3) & (keep_out > 50.0)).sum()
    assert expected == sc.params.n_slots - 4  # slots 5..T
    assert met.threat_slots == expected


def test_a_moving_threat_is_one_disc_per_slot_and_leaves_behind_it(tiny):
    sc = with_disturbances(
        tiny, {"moving_threat": {"center": [100, 100], "radius_m": 30, "velocity_mps": [50, 0]}}
    )
    world = make_world(sc, 2, seed=0)
    t = sc.params.n_slots
    assert len(world.keep_out_m) == len(tiny.threats) + t and world.threats_change
    for slot in (1, 7, t):
        centers, keep_out = world.threats_at(slot)
        moved = centers[-1]
        assert len(keep_out) == len(tiny.threats) + 1
        assert moved == pytest.approx([100 + 50 * (slot - 1) * sc.params.slot_s, 100])
    # a UAV at the start point is unsafe while the centre is within the keep-out 30 + 10 m:
    # 15 (t - 1) < 40 in slots 1, 2 and 3; then the zone has moved on
    start = np.array([[100.0, 100.0], [900.0, 900.0]])
    assert ub.evaluate(sc, hover(tiny, start)).threat_slots == 3


def test_the_controllers_see_the_disc_of_the_slot(tiny):
    sc = growing(tiny)
    plan = hover(tiny, np.array([[500.0, 900.0], [900.0, 900.0]]))
    world = make_world(sc, 2, seed=0)
    seen = [observe(sc, world, plan.positions, t, None).keep_out_m for t in range(5)]
    assert [len(k) for k in seen] == [1, 1, 2, 2, 2]  # the zone exists from slot 3 on
    assert seen[3][-1] < seen[4][-1]  # growing


def test_the_closed_loop_runs_and_scores_without_a_seed(tiny):
    sc = growing(tiny)
    res = run_closed_loop("loiter", sc, seed=0, controller="replay")
    assert res.metrics.ee > 0 and res.plan.world_seed is not None
    again = ub.evaluate(sc, res.plan)
    assert again.ee == res.metrics.ee


@pytest.mark.parametrize(
    ("block", "message"),
    [
        ({"center": [100, 100]}, "missing key"),
        ({"center": [5000, 100], "radius_m": 10}, "outside the area"),
        ({"center": [100, 100], "radius_m": 0}, "radius_m must be > 0"),
        ({"center": [100, 100], "radius_m": 10, "growth_mps": -1}, "growth_mps must be >= 0"),
        ({"center": [100, 100], "radius_m": 10, "slot": 99}, "slot must be <= T = 20"),
        ({"center": [100, 100], "radius_m": 10, "speed": 3}, "unknown key"),
        ({"center": [100, 100], "radius_m": 10, "growth_mps": 100}, "plausible largest value"),
    ],
)
def test_bad_moving_threats_are_refused(tiny, block, message):
    with pytest.raises(ScenarioError, match=message):
        with_disturbances(tiny, {"moving_threat": block})
