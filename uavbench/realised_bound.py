"""The realised-world bound (SPEC 11): a certified EE upper bound for one realised world.

A world whose users, activity, threats (and, with a failure, fleet) change per slot has
no calm-world bound (:func:`uavbench.bounds.ee_upper_bounds` refuses it). Its realised
bound is the reachable bound of :mod:`uavbench.bounds` computed slot by slot on what the
world is in that slot:

* **users**: the slot's active users at their slot positions (an inactive or absent user
  takes no bandwidth and counts in neither R_min nor the sum rate, SPEC 10-11, so
  leaving it out is exact); a slot without an active user has EE 0;
* **fleet**: the UAVs alive in the slot (``World.alive_uavs``; a dead UAV draws no power
  and serves no one); a world where a failure could excuse a user's rate violation is
  refused (:func:`check_no_excusable_users`; none is generated or shipped);
* **reach**: UAV m is in slot t within ``R_t = sum_(s <= t) (V_max dt + tol + |w_s| dt)``
  of its start (the evaluator bounds the airspeed, so a ground move can add the wind's
  ``|w_s| dt``; propulsion is still at least P_min at any airspeed);
* **threats**: the keep-out discs in force in the slot, less those a *feasible* run may
  be inside: a disc whose event could trap a UAV (SPEC 11 "unavoidable violations",
  :func:`uavbench.evaluator.unavoidable_threat_pairs`) is dropped in every slot where
  some UAV could still be trapped in it, judged from the largest region it could have
  been in before the event. Dropping a constraint only enlarges the feasible set.

The plan EE is the mean of the slot EEs (SPEC 7), so the mean of the slot bounds bounds
it. Slots with the same active users and fleet are grouped (``slot_group`` at most, each
group using its last slot's discs, which contain the earlier slots' own); users that move
(a drift, a walk) are boxes holding their positions over the group's slots, read
optimistically by the relaxation (:mod:`uavbench.slot_relaxation`, "User boxes"), and a
user that stays is a point, as before boxes. A later group's smaller bound also holds for
an earlier group whose slots lie inside its world, as in the reachable bound. The world
is the same for every plan flown in it: the bound holds for every plan and every
closed-loop run of that world that starts from the bound's start with every power at the
power floor or above (:func:`uavbench.bounds.covers`), whatever the controller saw or
when it acted (GPS noise, decision delay and a sensing radius change decisions, not the
world).
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import asdict, replace
from typing import NamedTuple

import numpy as np

from .bounds import START_ATOL_M, Bound, _geometry, map_slot_bounds, single_user_bound
from .evaluator import DIST_TOL_M, POWER_TOL_W
from .failure import latest_failure_slots, service_radius_m
from .slot_relaxation import BoundSettings, _Region

KIND = "realised"
MOVING_USERS_VERSION = 3
"""Changes whenever the realised bound of a world whose users move changes (1: a slot bound
per slot; 2: slots grouped, each user a box of its positions; 3: such groups of at most
:data:`MOVING_SLOT_GROUP` slots). :func:`key_part` puts it in such a world's store key and
in no other's."""
MOVING_SLOT_GROUP = 10
"""The most slots a group of a world whose users move takes, whatever ``slot_group`` allows:
a longer group has larger reach discs and user boxes. Measured (CPU s on one core of a
shared machine, pool settings): ``hard-23-evacuation`` 10.07 Mbit/J in 282 s at 30 slots a
group, 7.94 in 750 s at 10, 7.02 in 3728 s at 1; ``hard-24-myopic`` 6.05 in 71 s, 5.88 in
42 s, 5.80 in 174 s. 10 keeps most of the tightness at a fifth of the per-slot cost."""


def users_move(scenario) -> bool:
    """True when the scenario's users can stand at different places in different slots
    (a hotspot drift at a positive speed, walking users): the worlds whose realised bound
    groups slots with user boxes (SPEC 10-11)."""
    d = scenario.disturbances
    walking = d.mobility is not None and d.mobility.speed_mps > 0
    return walking or any(x.speed_mps > 0 for x in d.drift or ())


def key_part(scenario) -> str:
    """What the store key of the scenario's bound (:func:`uavbench.references.bound_key`)
    adds to its inputs: ``MOVING_USERS_VERSION`` when its users move, "" otherwise (the
    keys of every other problem stay)."""
    return f"moving-users-v{MOVING_USERS_VERSION}" if users_move(scenario) else ""


def reach_radii_m(scenario, world) -> np.ndarray:
    """(T + 1,) how far a UAV can be from its start after slot t = 0..T, m: the start
    tolerance of :func:`~uavbench.bounds.covers` plus every slot's ``V_max dt``, the
    evaluator's distance tolerance and the wind's ``|w_t| dt``."""
    p = scenario.params
    per_slot = np.full(world.n_slots, p.max_step_m + DIST_TOL_M)
    if world.wind_mps is not None:
        per_slot = per_slot + np.linalg.norm(world.wind_mps, axis=-1) * p.slot_s
    return math.sqrt(2.0) * START_ATOL_M + np.concatenate([[0.0], np.cumsum(per_slot)])


def trappable_discs(scenario, start_m: np.ndarray, world) -> np.ndarray:
    """(T, N') bool: some UAV may be inside disc n' in slot t in a feasible run, because a
    violation there could be unavoidable (SPEC 11). From q_(e-1), anywhere within
    ``R_(e-1)`` of its start, a UAV is trapped in slot t when even the evaluator's reach
    from the event slot e on leaves it inside (the test of
    :func:`~uavbench.evaluator.unavoidable_threat_pairs`); this is possible when the disc
    of radius ``keep_out - reach`` around the centre meets that region."""
    p = scenario.params
    t_count = world.n_slots
    slots = np.arange(1, t_count + 1)
    event = world.event_slots  # (N',)
    live = world.threat_live(slots)  # (T, N')
    if not world.threats_change:
        return np.zeros_like(live)  # nothing is excused (evaluator.excused_slots)
    reach = np.maximum(slots[:, None] - event[None, :] + 1, 0) * p.max_step_m
    if world.wind_mps is not None:
        gust = np.concatenate([[0.0], np.cumsum(np.linalg.norm(world.wind_mps, axis=-1))])
        reach = reach + np.maximum(gust[slots, None] - gust[event - 1][None, :], 0.0) * p.slot_s
    before_m = reach_radii_m(scenario, world)[event - 1]  # (N',) region radius at e - 1
    d_start = np.linalg.norm(start_m[:, None, :] - world.threat_centers_m[None], axis=-1)
    nearest = np.maximum(d_start.min(axis=0) - before_m, 0.0)  # (N',)
    return live & (nearest[None, :] + reach < world.keep_out_m[None, :] + DIST_TOL_M)


def check_no_excusable_users(scenario, start_m: np.ndarray, world) -> None:
    """A ValueError when, after a UAV failure, some run could have a user's rate violation
    excused (SPEC 11; :func:`uavbench.failure.excused_rate_violations`): the relaxation
    gives every active user R_min, so it would not bound such a run. That takes every
    surviving UAV, from anywhere within ``R_(e-1)`` of its start, beyond its reach plus
    the service radius of the user; with the shipped parameters that radius is above
    100 km, so no generated or shipped world has one."""
    alive = getattr(world, "alive_uavs", None)
    if alive is None:
        return
    p = scenario.params
    latest = latest_failure_slots(alive)
    radii = reach_radii_m(scenario, world)
    radius_m = service_radius_m(p, POWER_TOL_W) + DIST_TOL_M
    for t in np.flatnonzero(latest > 0) + 1:
        e = latest[t - 1]
        users = world.users_at(scenario, t)
        d = np.linalg.norm(start_m[alive[t - 1]][:, None, :] - users[None], axis=-1)
        farthest = d.min(axis=0) + radii[e - 1] - (t - e + 1) * p.max_step_m
        if (farthest > radius_m).any():
            raise ValueError(
                f"{scenario.name}: after the failure at slot {e} a user may be out of every "
                "surviving UAV's reach (an excused violation), which the realised-world "
                "bound does not cover"
            )


class SlotView(NamedTuple):
    """One slot's world (or a group's, :func:`group_world`) as the slot bound reads it."""

    users: np.ndarray
    """(K, 2) active users' positions, m; with ``users_hi``, their boxes' low corners."""
    centers: np.ndarray
    """(n, 2) keep-out centres, m."""
    keep_out: np.ndarray
    """(n,) their radii, m."""
    alive: np.ndarray
    """Indices of the alive UAVs."""
    ids: np.ndarray
    """(K,) indices of the active users in the scenario."""
    users_hi: np.ndarray | None = None
    """(K, 2) the boxes' high corners, m (a group whose users move); None: one point each."""


def slot_worlds(scenario, start_m: np.ndarray, world) -> list[SlotView]:
    """Per slot t = 1..T: the active users at their positions, the keep-out discs in force
    less the trappable ones and the alive UAVs (module docstring)."""
    check_no_excusable_users(scenario, start_m, world)
    trappable = trappable_discs(scenario, start_m, world)
    live = world.threat_live(np.arange(1, world.n_slots + 1)) & ~trappable
    alive = getattr(world, "alive_uavs", None)
    out = []
    for t in range(1, world.n_slots + 1):
        users = world.users_at(scenario, t)
        active = world.active_at(t)
        ids = np.arange(len(users)) if active is None else np.flatnonzero(active)
        users = users if active is None else users[active]
        m_alive = np.arange(len(start_m)) if alive is None else np.flatnonzero(alive[t - 1])
        lv = live[t - 1]
        out.append(SlotView(users, world.threat_centers_m[lv], world.keep_out_m[lv], m_alive, ids))
    return out


def seen_at(view: SlotView, start_m: np.ndarray, radius_m: float) -> SlotView:
    """The slot (or group) world as the relaxation with every UAV within ``radius_m`` of
    its start reads it: a keep-out disc that meets no UAV's disc leaves every cell valid
    (the cells of :func:`~uavbench.slot_relaxation.uav_table` meet the UAV's disc), so it
    is left out; users and alive UAVs are kept."""
    d = np.linalg.norm(start_m[view.alive][:, None, :] - view.centers[None], axis=-1)  # (M', n)
    meets = (d < radius_m + view.keep_out[None, :] + DIST_TOL_M).any(axis=0)
    return view._replace(centers=view.centers[meets], keep_out=view.keep_out[meets])


def _inside_every(centers, radii, worlds, first: int, last: int) -> np.ndarray:
    """(n,) bool: disc n lies inside some keep-out disc of every slot first..last."""
    ok = np.ones(len(radii), dtype=bool)
    for s in range(first, last + 1):
        c_s, r_s = worlds[s - 1].centers, worlds[s - 1].keep_out
        gap = np.linalg.norm(centers[:, None, :] - c_s[None], axis=-1) + radii[:, None]
        ok &= (gap <= r_s[None, :]).any(axis=1)
    return ok


def _same_users(a: SlotView, b: SlotView) -> bool:
    """The same active users (by index, or at the same positions) and the same fleet."""
    ids = _same((a.ids,), (b.ids,)) or _same((a.users,), (b.users,))
    return ids and _same((a.alive,), (b.alive,))


def group_world(worlds: list[SlotView], first: int, last: int) -> SlotView | None:
    """One world whose relaxation holds for each of slots first..last, or None when their
    active users or alive UAVs differ. Its users are boxes (section "User boxes" of
    :mod:`uavbench.slot_relaxation`): user k's box is the smallest axis-aligned box that
    holds its positions in every one of the slots, of zero size (``users_hi`` None, the
    exact slot bound of one position) when it does not move. Its keep-out discs are those
    (of any of the slots) inside a keep-out disc of every one of them, so that its safe
    set contains each slot's (a growing threat keeps its first disc, a moving one is left
    out)."""
    views = worlds[first - 1 : last]
    if not all(_same_users(v, views[0]) for v in views[1:]):
        return None
    stack = np.stack([v.users for v in views])  # (n, K, 2)
    lo, hi = stack.min(axis=0), stack.max(axis=0)
    centers = np.concatenate([v.centers for v in views]).reshape(-1, 2)
    radii = np.concatenate([v.keep_out for v in views])
    keep = _inside_every(centers, radii, worlds, first, last)
    discs = np.unique(np.c_[centers[keep], radii[keep]], axis=0)  # each disc once
    moves = not np.array_equal(lo, hi)
    return SlotView(
        lo, discs[:, :2], discs[:, 2], views[0].alive, views[0].ids, hi if moves else None
    )


def user_box_m(view: SlotView) -> float:
    """The largest diagonal of a user's box in ``view``, m (0: every user at one point)."""
    if view.users_hi is None or not len(view.users):
        return 0.0
    return float(np.linalg.norm(view.users_hi - view.users, axis=1).max())


def _same(a: tuple, b: tuple) -> bool:
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def slot_groups_of(worlds: list[SlotView], slot_group: int) -> list[tuple]:
    """Greedy groups (first, last) of at most ``slot_group`` slots (1-based) with one
    :func:`group_world`: the group's bound, with the last slot's discs (which contain the
    earlier slots' own) and each user's box over its slots, holds for each of its slots.
    Slots whose users move group as slots whose users stay: ``slot_group`` caps both how
    far a UAV and how far a user moves within a group (docs/model.md, realised bound)."""
    groups, a, t_count = [], 1, len(worlds)
    while a <= t_count:
        b = a
        while b < t_count and b + 1 - a < slot_group and group_world(worlds, a, b + 1):
            b += 1
        groups.append((a, b))
        a = b + 1
    return groups


def _inherits(worlds: list[SlotView], relaxed: SlotView, first: int, last: int) -> bool:
    """True when the relaxation of world ``relaxed`` holds for slots first..last: in each of
    those slots as many active users, the i-th inside the i-th box of ``relaxed`` (for
    boxes of zero size: the same positions), the same fleet, and every disc of ``relaxed``
    inside a keep-out disc of the slot."""
    lo = relaxed.users
    hi = lo if relaxed.users_hi is None else relaxed.users_hi
    for w in worlds[first - 1 : last]:
        if w.users.shape != lo.shape or not _same((w.alive,), (relaxed.alive,)):
            return False
        if not ((w.users >= lo) & (w.users <= hi)).all():
            return False
    return bool(_inside_every(relaxed.centers, relaxed.keep_out, worlds, first, last).all())


def realised_bound(
    scenario,
    deployment,
    world,
    settings: BoundSettings | None = None,
    progress=None,
    n_workers: int = 1,
) -> Bound:
    """The realised-world bound (module docstring) of ``world`` (a
    :class:`~uavbench.sim.World` of ``scenario`` for the deployment's fleet), kind
    ``realised``; -inf when some slot admits no feasible configuration. ``progress`` and
    ``n_workers`` as in :func:`~uavbench.bounds.ee_upper_bounds`."""
    st = settings or BoundSettings()
    t0 = time.perf_counter()
    p = scenario.params
    start = np.asarray(deployment.start, dtype=np.float64)
    if world.n_slots != p.n_slots:
        raise ValueError(f"the world has {world.n_slots} slots, the scenario {p.n_slots}")
    alive = getattr(world, "alive_uavs", None)
    if alive is not None and alive.shape[1] != len(start):
        raise ValueError(f"the world is of {alive.shape[1]} UAVs, the deployment of {len(start)}")
    worlds = slot_worlds(scenario, start, world)
    radii = reach_radii_m(scenario, world)
    cap = min(st.slot_group, MOVING_SLOT_GROUP) if users_move(scenario) else st.slot_group
    spans = slot_groups_of(worlds, cap)
    groups, tasks, relaxed = [], [], []
    base = _geometry(scenario, st)
    for i, (a, b) in enumerate(spans):
        relaxed.append(seen_at(group_world(worlds, a, b), start, radii[b]))
        view = relaxed[-1]
        groups.append(
            {
                "slots": [a, b],
                "radius_m": float(radii[b]),
                "users": len(view.users),
                "user_box_m": user_box_m(view),
                "bound": 0.0,
            }
        )
        if len(view.users) and len(view.alive):  # else no rate: EE 0 (SPEC 7)
            geom = replace(
                base,
                users=view.users,
                users_hi=view.users_hi,
                keep_out_centers=view.centers,
                keep_out_radii=view.keep_out,
            )
            regions = [_Region(tuple(map(float, start[m])), float(radii[b])) for m in view.alive]
            tasks.append((i, geom, regions))
    found = map_slot_bounds([(g, r) for _, g, r in tasks], st, n_workers, progress)
    for (i, _, _), (value, info) in zip(tasks, found, strict=True):
        groups[i].update(bound=value, **info)
    total = 0.0
    for i, (a, b) in enumerate(spans):
        used = groups[i]["bound"]
        for j in range(i + 1, len(spans)):  # a later group whose relaxation holds here
            if not _inherits(worlds, relaxed[j], a, b):
                break
            used = min(used, groups[j]["bound"])
        groups[i]["used"] = used
        total += (b - a + 1) * used
    details = {
        "settings": asdict(st),
        "power_floor_w": st.power_floor_frac * p.p_max_w,
        "start_m": start.tolist(),
        "world_seed": world.seed,
        "world_digest": world_digest(world),
        "groups": groups,
        "wall_s": time.perf_counter() - t0,
    }
    return Bound(total / p.n_slots, KIND, details)


def world_digest(world) -> str:
    """sha256 (16 hex) of what the realised bound reads of a world (users, activity, wind,
    threats and their slots, alive UAVs): two runs share a bound only in the same world."""
    h = hashlib.sha256()
    h.update(str(world.n_slots).encode())
    for name in (
        "users_m",
        "active",
        "wind_mps",
        "threat_centers_m",
        "keep_out_m",
        "threat_from_slot",
        "threat_to_slot",
        "threat_event_slot",
        "alive_uavs",
    ):
        arr = getattr(world, name, None)
        h.update(name.encode())
        if arr is not None:
            h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def realised_bounds(scenario, deployment, world, settings=None, progress=None, n_workers=1):
    """{single-user, realised} :class:`~uavbench.bounds.Bound` of one realised world (the
    single-user bound holds in any world)."""
    return {
        "single-user": single_user_bound(scenario),
        KIND: realised_bound(scenario, deployment, world, settings, progress, n_workers),
    }
