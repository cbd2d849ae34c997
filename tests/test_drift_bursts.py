"""Hotspot drift and arrivals/departures (SPEC 11): hand-computed paths and presence,
their effect on scoring (absent users count nowhere), what the controllers see, strict
parsing; deterministic, so scored without a world seed."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hover

import uavbench as ub
from uavbench.closedloop import observe
from uavbench.scenario import ScenarioError, with_disturbances
from uavbench.sim import burst_presence, hotspot_members, make_world, route_offsets


def test_a_route_offset_is_travel_along_the_polyline_then_a_stop():
    off = route_offsets([0.0, 0.0], [[30.0, 0.0], [30.0, 40.0]], 10.0, 10, 1.0)
    np.testing.assert_allclose(off[0], [10.0, 0.0])
    np.testing.assert_allclose(off[2], [30.0, 0.0])  # the corner after 30 m
    np.testing.assert_allclose(off[4], [30.0, 20.0])
    np.testing.assert_allclose(off[6:], [[30.0, 40.0]] * 4)  # 70 m: the shelter


def test_a_drifting_hotspot_moves_its_users_and_only_them(tiny):
    sc = with_disturbances(
        tiny, {"drift": [{"hotspot": 1, "route": [[750, 900]], "speed_mps": 10.0}]}
    )
    world = make_world(sc, 2, seed=0)
    members = hotspot_members(sc.config)
    moved, still = np.asarray(members[1]), np.asarray(members[0])
    step = 10.0 * sc.params.slot_s
    t = sc.params.n_slots
    expected = np.minimum(step * np.arange(1, t + 1), 200.0)  # centre (750, 700) -> (750, 900)
    shift = world.users_m[:, moved] - sc.users[moved]
    inside = (world.users_m[:, moved, 1] < 1000.0 - 1e-9) & (sc.users[moved, 1] + 200 < 1000)
    np.testing.assert_allclose(
        shift[..., 1][:, inside.all(0)], np.repeat(expected[:, None], inside.all(0).sum(), axis=1)
    )
    np.testing.assert_array_equal(
        world.users_m[:, still], np.broadcast_to(sc.users[still], (t, len(still), 2))
    )
    assert (world.users_m[..., 1] <= 1000.0).all()  # kept in the area
    assert not world.is_static and world.seed is not None


def test_arrivals_and_departures_set_who_is_present(tiny):
    sc = with_disturbances(
        tiny,
        {
            "bursts": [
                {"slot": 5, "hotspot": 0, "share": 0.5, "arrive": True},
                {"slot": 10, "hotspot": 1, "share": 1.0, "arrive": False},
            ]
        },
    )
    present = burst_presence(sc, sc.disturbances.bursts)
    first, second = hotspot_members(sc.config)
    late = np.asarray(first)[:9]  # ceil(0.5 x 18)
    assert not present[:4, late].any() and present[4:, late].all()
    assert present[:, np.asarray(first)[9:]].all()
    assert present[:9, np.asarray(second)].all() and not present[9:, np.asarray(second)].any()
    met = ub.evaluate(sc, hover(tiny, ub.deploy(tiny, seed=0).start))
    assert (met.rates_bps[~present] == 0).all()
    assert met.users_per_uav.sum(axis=1).tolist() == present.sum(axis=1).tolist()
    world = make_world(sc, 2, seed=0)
    seen = observe(sc, world, np.zeros((21, 2, 2)), 12, None)
    assert seen.active.sum() == present[11].sum()


@pytest.mark.parametrize(
    ("part", "message"),
    [
        ({"drift": [{"hotspot": 5, "route": [[10, 10]]}]}, "the scenario has 2 hotspot"),
        ({"drift": [{"hotspot": 0, "route": [[5000, 10]]}]}, "outside the area"),
        ({"drift": [{"hotspot": 0, "route": []}]}, "route must be a non-empty list"),
        ({"drift": {"hotspot": 0}}, "must be a non-empty list of mappings"),
        ({"bursts": [{"slot": 1, "hotspot": 0}]}, "slot must be >= 2"),
        ({"bursts": [{"slot": 50, "hotspot": 0}]}, "slot must be <= T = 20"),
        ({"bursts": [{"slot": 3, "hotspot": 0, "share": 1.5}]}, "share must be <= 1"),
        ({"bursts": [{"slot": 3, "hotspot": 0, "arrive": "yes"}]}, "arrive must be true"),
    ],
)
def test_bad_drifts_and_bursts_are_refused(tiny, part, message):
    with pytest.raises(ScenarioError, match=message):
        with_disturbances(tiny, part)
