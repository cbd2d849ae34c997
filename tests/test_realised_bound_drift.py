"""The realised-world bound of worlds whose users move (SPEC 10-11, uavbench/realised_bound.py
and the user boxes of uavbench/slot_relaxation.py): slots whose active users and fleet
agree group even when the users' positions differ, each user a box holding its positions
over the group's slots. The bound stays above the brute-force best of every slot and every
shipped method's closed-loop run; when no user moves it is the computation without boxes,
bit for bit; and a planted bug (the box centre instead of its nearest point) is caught by
the brute force.

The worlds are :func:`test_realised_bound.small`'s (1-2 UAVs, 3-6 users, 20 m of reach a
slot at 100 m altitude) and the bound coarse, so the file runs in well under a minute."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_realised_bound import (
    COARSE,
    HOTSPOTS,
    RTOL,
    brute_force,
    case_world,
    check_bound,
    covered_runs,
    small,
    used_per_slot,
)

import uavbench as ub
from uavbench import realised_bound as rb
from uavbench import slot_relaxation as sr
from uavbench.bounds import _geometry
from uavbench.methods import make_problem
from uavbench.sim import make_world
from uavbench.slot_relaxation import _Region, slot_bound, uav_table

CASES = {
    "diagonal": ({"drift": [{"hotspot": 0, "route": [[420, 420]], "speed_mps": 10.0}]}, 4, 4, {}),
    "two-hotspots": (
        {
            "drift": [
                {"hotspot": 0, "route": [[220, 420]], "speed_mps": 8.0},
                {"hotspot": 1, "route": [[840, 600]], "speed_mps": 12.0},
            ]
        },
        4,
        2,
        {},
    ),
    "escape": (
        {"drift": [{"hotspot": 0, "route": [[900, 300]], "speed_mps": 40.0}]},
        3,
        3,
        {"uavs": 1, "hotspots": HOTSPOTS[:1]},
    ),
    "drift-burst": (
        {
            "drift": [{"hotspot": 1, "route": [[600, 820]], "speed_mps": 10.0}],
            "bursts": [{"slot": 3, "hotspot": 0, "share": 0.5, "arrive": True}],
        },
        5,
        5,
        {},
    ),
}
"""(disturbances, slots, slot_group, more :func:`small` arguments): a diagonal drift as fast
as a UAV (one group of 4 slots, 2-D boxes); two hotspots in two directions (two groups,
one inheriting nothing from the other); a hotspot escaping at twice a UAV's speed from a
lone UAV (its best EE of each slot is at the edge of the reach disc, and a group's box
centre lies beyond slot 1's users: the planted bug's case); a burst that splits a
drifting stretch (groups 1-2 and 3-5)."""


def case(name: str):
    """(scenario, problem, world of seed 0, settings) of :data:`CASES` ``name``."""
    dist, slots, group, more = CASES[name]
    sc = small(dist, slots=slots, **more)
    problem = make_problem(sc)
    return sc, problem, make_world(sc, problem.n_uavs, 0), replace(COARSE, slot_group=group)


# --------------------------------------------------------------------------- boxes


def test_box_offsets_by_hand():
    """A box [0, 10] x [0, 4] from three points: (15, 2) beside a face, (-3, -4) off a corner
    and (5, 1) inside; the offsets to the nearest point and the per-axis distances to the
    farthest corner."""
    lo, hi = np.array([[0.0, 0.0]]), np.array([[10.0, 4.0]])
    cx, cy = np.array([[15.0], [-3.0], [5.0]]), np.array([[2.0], [-4.0], [1.0]])
    dx, dy, fx, fy = sr._box_offsets(lo[None], hi[None], cx, cy)
    assert dx[:, 0].tolist() == [-5.0, 3.0, 0.0] and dy[:, 0].tolist() == [0.0, 4.0, 0.0]
    assert fx[:, 0].tolist() == [15.0, 13.0, 5.0] and fy[:, 0].tolist() == [2.0, 8.0, 3.0]
    point = sr._box_offsets(lo[None], None, cx, cy)  # a user at the low corner
    assert [a[:, 0].tolist() for a in point] == [[-15, 3, -5], [-2, 4, -1], [15, 3, 5], [2, 4, 1]]


def geometry(users_hi=None):
    """:func:`small`'s six users, a keep-out disc near hotspot 0; with ``users_hi`` each
    user the box [users, users_hi]."""
    geom = _geometry(small(), COARSE)
    users = geom.users
    centres, radii = np.array([[330.0, 300.0]]), np.array([15.0])
    hi = None if users_hi is None else users_hi(users)
    return replace(geom, users=users, users_hi=hi, keep_out_centers=centres, keep_out_radii=radii)


REGIONS = [_Region((300.0, 300.0), 40.0), _Region((700.0, 700.0), 40.0)]


def test_boxes_of_zero_size_give_the_point_computation_bit_for_bit():
    point = geometry()
    zero = geometry(lambda u: u.copy())
    """uav_table with forced (0, 1), contested (2, 3) and other (4, 5) users, with and
    without the strongest-signal rule, and slot_bound: the same bits."""
    args = (np.array([0, 1]), np.array([2, 3]), np.array([[2, 3], [4, 4]]))
    powers = np.array([0.5, 1.0, 2.0])
    rival_w = np.array([1e-9, 1e-9, 1e-9, 1e-6, 1e-3, 1e-3])
    for p_low in (0.0, 0.3):
        a = uav_table(point, REGIONS[0], *args, powers, COARSE, 1e-3, p_low, rival_w)
        b = uav_table(zero, REGIONS[0], *args, powers, COARSE, 1e-3, p_low, rival_w)
        assert np.isfinite(a).any() and np.array_equal(a, b)
    assert slot_bound(point, REGIONS, COARSE) == slot_bound(zero, REGIONS, COARSE)


def test_a_box_bounds_each_of_its_points():
    """The slot bound with each user anywhere in a 40 m box is at least the bound with the
    users at any corner of their boxes (the relaxation only grows; 1e-2 for the two
    searches' own slack); with the box the bound is above the users' own position."""
    boxed = slot_bound(geometry(lambda u: u + 40.0), REGIONS, COARSE)[0]
    base = geometry()
    for corner in ([0.0, 0.0], [40.0, 0.0], [0.0, 40.0], [40.0, 40.0]):
        moved = replace(base, users=base.users + corner)
        assert slot_bound(moved, REGIONS, COARSE)[0] <= boxed * (1.0 + 1e-2), corner
    assert boxed > slot_bound(base, REGIONS, COARSE)[0]


# --------------------------------------------------------------------------- brute force


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_grouped_bound_is_above_the_brute_force_best_of_every_slot(name):
    sc, problem, world, st = case(name)
    bound = rb.realised_bound(sc, problem.deployment, world, st)
    assert np.isfinite(bound.value)
    check_bound(sc, problem.start, world, bound)
    groups = bound.details["groups"]
    assert all(g["user_box_m"] > 0 for g in groups if g["slots"][1] > g["slots"][0])


def test_each_case_groups_as_its_users_and_fleet_allow():
    """Moving users group up to ``slot_group``; a change of the active users splits."""
    spans = {}
    for name in CASES:
        sc, problem, world, st = case(name)
        worlds = rb.slot_worlds(sc, problem.start, world)
        spans[name] = rb.slot_groups_of(worlds, st.slot_group)
        assert not np.array_equal(world.users_m[0], world.users_m[1]), name  # users move
    assert spans == {
        "diagonal": [(1, 4)],
        "two-hotspots": [(1, 2), (3, 4)],
        "escape": [(1, 3)],
        "drift-burst": [(1, 2), (3, 5)],
    }
    sc, problem, world, _ = case("escape")
    view = rb.group_world(rb.slot_worlds(sc, problem.start, world), 1, 3)
    box = view.users_hi - view.users  # 2 slots of 80 m along x between slots 1 and 3
    np.testing.assert_allclose(box, np.tile([160.0, 0.0], (3, 1)), atol=1e-9)


def test_a_box_centre_instead_of_the_nearest_point_is_caught(monkeypatch):
    """With the users escaping at twice the UAV's speed, slot 1's best EE has the users
    60 m from the edge of the UAV's reach; a box centre puts them 100 m off in slot 3's
    larger disc, below slot 1's best (measured: the sabotaged bound is below the brute
    force, the true one above)."""
    sc, problem, world, st = case("escape")
    honest = rb.realised_bound(sc, problem.deployment, world, st)
    check_bound(sc, problem.start, world, honest)

    def centre(lo, hi, cx, cy):
        mid = lo if hi is None else 0.5 * (lo + hi)
        dx, dy = mid[..., 0] - cx, mid[..., 1] - cy
        return dx, dy, np.abs(dx), np.abs(dy)

    monkeypatch.setattr(sr, "_box_offsets", centre)
    sabotaged = rb.realised_bound(sc, problem.deployment, world, st)
    assert sabotaged.value < honest.value
    with pytest.raises(AssertionError):
        check_bound(sc, problem.start, world, sabotaged)


# --------------------------------------------------------------------------- old = new


PINNED = {
    "popup": 12409669.3046875,
    "growing-threat": 12410563.4765625,
    "burst": 12555866.57421875,
    "wind": 12410574.6953125,
}
"""Realised bounds of :func:`test_realised_bound.case_world` worlds whose users stay, at
``slot_group`` 4, printed by the code before user boxes (commit 76e9628)."""
PER_SLOT = {"drift": 12307449.111979166, "one-uav": 12161270.466145834}
"""The same of two drifting worlds at ``slot_group`` 1 (one slot a group: no boxes)."""


@pytest.mark.parametrize("name", sorted(PINNED) + sorted(PER_SLOT))
def test_worlds_without_boxes_keep_their_bound_to_the_last_bit(name):
    sc, problem, world, st = case_world(name)
    st = replace(st, slot_group=4) if name in PINNED else st
    bound = rb.realised_bound(sc, problem.deployment, world, st)
    assert bound.value == {**PINNED, **PER_SLOT}[name]
    assert all(g["user_box_m"] == 0.0 for g in bound.details["groups"])


def test_only_a_world_whose_users_move_changes_its_store_key():
    """:func:`realised_bound.key_part` (for :func:`uavbench.references.bound_key`): the
    version of the moving-user relaxation for drifting or walking users, nothing for any
    other world, so that their stored and shipped bounds keep their keys."""
    assert rb.key_part(case("diagonal")[0]) == f"moving-users-v{rb.MOVING_USERS_VERSION}"
    assert rb.key_part(small({"mobility": {"speed_mps": 1.0}})) != ""
    for name in ("popup", "growing-threat", "burst", "wind", "failure", "idle-slot"):
        assert rb.key_part(case_world(name)[0]) == "", name
    assert rb.key_part(ub.load_scenario("paper")) == rb.key_part(small()) == ""
    assert rb.key_part(small({"drift": [{"hotspot": 0, "route": [[1, 1]], "speed_mps": 0}]})) == ""


# --------------------------------------------------------------------------- rollouts


def test_every_covered_run_of_a_drifting_world_is_below_the_one_group_bound():
    dist = {
        "drift": [
            {"hotspot": 0, "route": [[380, 380]], "speed_mps": 6.0},
            {"hotspot": 1, "route": [[620, 760]], "speed_mps": 6.0},
        ],
        "moving_threat": {"center": [600, 760], "radius_m": 10, "slot": 2, "velocity_mps": [5, 0]},
    }
    sc = small(dist, slots=5)
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, 0)
    bound = rb.realised_bound(sc, problem.deployment, world, replace(COARSE, slot_group=5))
    assert [g["slots"] for g in bound.details["groups"]] == [[1, 5]]
    plans, covered = covered_runs(sc, problem, 0, world, bound)
    # measured: all 8 runs and plans are feasible and covered, the best (nlp) 2.6 % below
    assert len(covered) == len(plans) == 8, sorted(set(plans) - set(covered))
    best = brute_force(sc, problem.start, world)
    assert (best <= used_per_slot(bound) * (1.0 + RTOL)).all()


def test_a_world_whose_users_move_groups_at_most_moving_slot_group_slots():
    """``slot_group`` 30 on 12 slots: one group while the users stay, groups of at most
    ``MOVING_SLOT_GROUP`` (10) once a hotspot drifts."""
    st = replace(COARSE, slot_group=30)
    drift = {"drift": [{"hotspot": 0, "route": [[400, 300]], "speed_mps": 2.0}]}
    for dist, expected in (({}, [[1, 12]]), (drift, [[1, 10], [11, 12]])):
        sc = small(dist, slots=12)
        problem = make_problem(sc)
        world = make_world(sc, problem.n_uavs, 0)
        bound = rb.realised_bound(sc, problem.deployment, world, st)
        assert [g["slots"] for g in bound.details["groups"]] == expected, dist
