"""The per-slot world of a disturbed scenario (SPEC 10) and the UAV motion in it.

:func:`make_world` draws one episode's :class:`World` -- wind, GPS errors, user
paths, user activity, the threat set of every slot and the UAVs up in every slot (a
failure, SPEC 11) -- from a seed. Each
disturbance draws from its own child of ``SeedSequence([seed, WORLD_STREAM])``, so
for one seed every method faces the identical wind, noise and user paths (common
random numbers: comparisons are paired), and switching one disturbance on leaves
the draws of the others unchanged. Everything is numpy, vectorised over users and
UAVs; the only Python loops run over slots (and the few failures).

:func:`fly` is the motion model: a UAV commands an air velocity u (|u| <= V_max,
and |u_t - u_(t-1)| <= a_max when the scenario sets an acceleration limit; the
flight controller saturates larger commands by projection) and moves by
(u + w_t) x slot_s. The evaluator recovers the airspeed as ground velocity minus
wind, so the speed limit and P(|u|) of SPEC 4 hold for the air velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .disturbances import check_failure_fleet
from .geometry import inside_area, limit_move

WORLD_STREAM = 0x5EED
"""Second entropy word of every world's seed sequence (keeps it apart from method seeds)."""


@dataclass(frozen=True, eq=False)
class SlotWorld:
    """The world of N slots (leading axis N), as the evaluator's slot function takes it.
    A None field is static: the scenario's users, every user active, no wind, or the
    scenario's threats."""

    users_m: np.ndarray | None = None
    """(N, K, 2) user positions, m."""
    active: np.ndarray | None = None
    """(N, K) bool, users switched on."""
    wind_mps: np.ndarray | None = None
    """(N, 2) wind during the slot, m/s."""
    threat_centers_m: np.ndarray | None = None
    """(N', 2) centres of every threat that exists at some slot, m."""
    keep_out_m: np.ndarray | None = None
    """(N',) their keep-out radii r + d_safe, m."""
    threat_active: np.ndarray | None = None
    """(N, N') bool, threats in force in the slot."""
    alive_uavs: np.ndarray | None = None
    """(N, M) bool, UAVs not failed in the slot (SPEC 11; None: every UAV)."""

    def broadcast(self, n: int) -> SlotWorld:
        """This one-slot world (leading axis 1) for ``n`` candidate slots (read-only views)."""

        def spread(a):
            return None if a is None else np.broadcast_to(a, (n,) + a.shape[1:])

        return SlotWorld(
            spread(self.users_m),
            spread(self.active),
            spread(self.wind_mps),
            self.threat_centers_m,
            self.keep_out_m,
            spread(self.threat_active),
            spread(self.alive_uavs),
        )


@dataclass(frozen=True, eq=False)
class World:
    """One episode's realised world (T slots; slot t is index t - 1 of every (T, ...) array).

    None fields are static (see :class:`SlotWorld`); ``gps_noise_m[t]`` is the error on
    the controllers' view of positions q_t (t = 0..T).
    """

    n_slots: int
    users_m: np.ndarray | None
    active: np.ndarray | None
    wind_mps: np.ndarray | None
    threat_centers_m: np.ndarray
    keep_out_m: np.ndarray
    threat_from_slot: np.ndarray
    """(N',) first slot (1..T) of each threat: 1 for the scenario's, t0 for a pop-up."""
    gps_noise_m: np.ndarray | None
    """(T+1, M, 2) position errors, m."""
    seed: int | None = None
    """The world seed it was drawn from (``make_world(scenario, M, seed)`` draws it again);
    None for a world without disturbances."""
    threat_to_slot: np.ndarray | None = None
    """(N',) last slot of each threat (None: every threat lasts to T); a moving threat is
    one disc per slot (SPEC 11)."""
    threat_event_slot: np.ndarray | None = None
    """(N',) the slot of the event each disc belongs to: its first slot, or for the discs
    of a moving threat that threat's first slot (None: ``threat_from_slot``); unavoidable
    violations are judged from the state before it (SPEC 11)."""
    alive_uavs: np.ndarray | None = None
    """(T, M) bool: False from its failure slot on for a failed UAV (SPEC 11); None when no
    UAV fails."""

    @property
    def event_slots(self) -> np.ndarray:
        """(N',) :attr:`threat_event_slot`, defaulting to each threat's first slot."""
        return self.threat_from_slot if self.threat_event_slot is None else self.threat_event_slot

    def threat_live(self, slots: np.ndarray) -> np.ndarray:
        """(n, N') bool: threat n' in force in each of the 1-based ``slots`` (n,)."""
        slots = np.asarray(slots)[:, None]
        live = self.threat_from_slot[None, :] <= slots
        if self.threat_to_slot is not None:
            live &= self.threat_to_slot[None, :] >= slots
        return live

    @property
    def is_static(self) -> bool:
        """True when users, activity, wind, threats and the fleet never change (SPEC 1-9
        scoring)."""
        return (
            self.users_m is None
            and self.active is None
            and self.wind_mps is None
            and self.alive_uavs is None
            and not self.threats_change
        )

    @property
    def threats_change(self) -> bool:
        """True when some threat starts after slot 1 or ends before T."""
        ends = self.threat_to_slot is not None and bool((self.threat_to_slot < self.n_slots).any())
        return ends or not bool((self.threat_from_slot <= 1).all())

    def threats_at(self, slot: int) -> tuple[np.ndarray, np.ndarray]:
        """Centres (n, 2) and keep-out radii (n,) of the threats in force in ``slot``."""
        live = self.threat_live(np.array([slot]))[0]
        return self.threat_centers_m[live], self.keep_out_m[live]

    def users_at(self, scenario, slot: int) -> np.ndarray:
        """(K, 2) user positions in ``slot`` (1..T), m."""
        return scenario.users if self.users_m is None else self.users_m[slot - 1]

    def active_at(self, slot: int) -> np.ndarray | None:
        """(K,) activity in ``slot`` (1..T), or None when every user is always on."""
        return None if self.active is None else self.active[slot - 1]

    def slots(self, index: np.ndarray) -> SlotWorld | None:
        """The :class:`SlotWorld` of 0-based slot indices ``index`` (n,); None if static."""
        if self.is_static:
            return None
        dynamic = self.threats_change
        return SlotWorld(
            users_m=None if self.users_m is None else self.users_m[index],
            active=None if self.active is None else self.active[index],
            wind_mps=None if self.wind_mps is None else self.wind_mps[index],
            threat_centers_m=self.threat_centers_m if dynamic else None,
            keep_out_m=self.keep_out_m if dynamic else None,
            threat_active=self.threat_live(np.asarray(index) + 1) if dynamic else None,
            alive_uavs=None if self.alive_uavs is None else self.alive_uavs[index],
        )


def static_world(scenario, n_uavs: int) -> World:
    """The world of a scenario without disturbances (also the explicit way to score a plan
    of a disturbed scenario in its calm world, SPEC 1-9)."""
    return make_world(scenario, n_uavs, seed=0, disturbances=None)


SEEDED_DISTURBANCES = ("wind", "mobility", "activity")
"""The disturbances whose draws change how a given plan scores (SPEC 10). A pop-up
threat, a moving one, drift, bursts and a UAV failure are the same in every world; GPS
errors, the compute rate and a sensing radius change what the controllers see and when
they act, never the score of a given plan."""


def seeded_disturbances(scenario) -> list[str]:
    """The scenario's disturbances in :data:`SEEDED_DISTURBANCES`: empty when every world
    seed scores a given plan alike (so ``make_world(scenario, M, 0)`` is its world)."""
    d = scenario.disturbances
    return [name for name in SEEDED_DISTURBANCES if getattr(d, name) is not None]


def make_world(scenario, n_uavs: int, seed: int, disturbances=...) -> World:
    """Draw the world of one episode of ``scenario`` for a fleet of ``n_uavs`` (module
    docstring); ``disturbances`` defaults to the scenario's own (None: none). A function
    of (scenario, M, seed) only: the environment and the closed loop draw their episodes'
    worlds through it, so the seed they report (``World.seed``, ``Plan.world_seed``)
    draws the identical world again."""
    d = scenario.disturbances if disturbances is ... else disturbances
    p = scenario.params
    t = p.n_slots
    wind_ss, gps_ss, walk_ss, activity_ss = np.random.SeedSequence([int(seed), WORLD_STREAM]).spawn(
        4
    )
    centers, keep_out = scenario.threat_centers_m, scenario.keep_out_radii_m
    from_slot = np.ones(len(keep_out), dtype=np.int64)
    wind = users = active = noise = None
    if d is not None:
        if d.wind is not None:
            wind = wind_series(d.wind, t, p.slot_s, np.random.default_rng(wind_ss))
        if d.gps is not None:
            rng = np.random.default_rng(gps_ss)
            noise = rng.normal(0.0, d.gps.sigma_m, size=(t + 1, n_uavs, 2))
        if d.mobility is not None:
            users = walk_users(scenario, d.mobility, np.random.default_rng(walk_ss))
        if d.activity is not None:
            active = activity_series(d.activity, t, scenario.n_users, activity_ss)
        if d.drift:
            users = drift_users(scenario, d.drift, users)
        if d.bursts:
            present = burst_presence(scenario, d.bursts)
            active = present if active is None else active & present
        if d.popup_threat is not None:
            pt = d.popup_threat
            centers = np.vstack([centers, np.array(pt.center)[None]])
            keep_out = np.append(keep_out, pt.radius_m + p.d_safe_m)
            from_slot = np.append(from_slot, pt.slot)
    to_slot = event = None
    if d is not None and d.moving_threat is not None:  # one disc per slot (SPEC 11)
        slots, disc_centers, radii = d.moving_threat.discs(t, p.slot_s)
        to_slot = np.append(np.full(len(keep_out), t), slots)
        event = np.append(from_slot, np.full(len(slots), d.moving_threat.slot))
        centers = np.vstack([centers, disc_centers])
        keep_out = np.append(keep_out, radii + p.d_safe_m)
        from_slot = np.append(from_slot, slots)
    alive = None if d is None or not d.failure else alive_series(d, t, n_uavs)
    drawn = None if d is None or not d.any else int(seed)
    return World(
        t, users, active, wind, centers, keep_out, from_slot, noise, drawn, to_slot, event, alive
    )


def alive_series(disturbances, n_slots: int, n_uavs: int) -> np.ndarray:
    """(T, M) bool: UAV m is up in slot t, False from its failure slot on (SPEC 11); a
    failure of a UAV the fleet does not have is a one-line ``ScenarioError``."""
    check_failure_fleet(disturbances, n_uavs, "this run's fleet")
    alive = np.ones((n_slots, n_uavs), dtype=bool)
    for f in disturbances.failure:  # a few failures, each once
        alive[f.slot - 1 :, f.uav] = False
    return alive


def wind_series(wind, n_slots: int, slot_s: float, rng: np.random.Generator) -> np.ndarray:
    """(T, 2) wind per slot: the mean plus a stationary Ornstein-Uhlenbeck gust per axis,
    g_t = g_(t-1) e^(-dt/tau) + sigma sqrt(1 - e^(-2 dt/tau)) e_t, g_1 ~ N(0, sigma^2)."""
    decay = np.exp(-slot_s / wind.gust_tau_s)
    shocks = rng.normal(0.0, 1.0, size=(n_slots, 2))
    gust = np.empty((n_slots, 2))
    gust[0] = wind.gust_sigma_mps * shocks[0]
    scale = wind.gust_sigma_mps * np.sqrt(1.0 - decay * decay)
    for i in range(1, n_slots):
        gust[i] = decay * gust[i - 1] + scale * shocks[i]
    return np.asarray(wind.mean_mps, dtype=np.float64) + gust


def _threat_membership(points: np.ndarray, scenario) -> np.ndarray:
    """(K, N) True where a point lies strictly inside threat n's disc (radius r_n)."""
    d = np.linalg.norm(points[:, None, :] - scenario.threat_centers_m[None], axis=-1)
    return d < scenario.threat_radii_m[None]


def walk_users(scenario, mobility, rng: np.random.Generator) -> np.ndarray:
    """(T, K, 2) Gauss-Markov user paths; slot t holds the positions after t steps. A step
    that leaves the area or crosses a threat edge is not taken and reverses the velocity."""
    p = scenario.params
    k, t = scenario.n_users, p.n_slots
    a = mobility.memory
    sigma = mobility.speed_mps / np.sqrt(2.0)
    vel = rng.normal(0.0, sigma, size=(k, 2))
    shocks = rng.normal(0.0, sigma, size=(t, k, 2))
    pos = scenario.users.copy()
    inside = _threat_membership(pos, scenario)
    out = np.empty((t, k, 2))
    for i in range(t):
        vel = a * vel + np.sqrt(1.0 - a * a) * shocks[i]
        cand = pos + vel * p.slot_s
        ok = inside_area(cand, p.area_m) & (_threat_membership(cand, scenario) == inside).all(-1)
        pos = np.where(ok[:, None], cand, pos)
        vel = np.where(ok[:, None], vel, -vel)
        out[i] = pos
    return out


def hotspot_members(config: dict) -> list[range]:
    """The user indices of each of ``users.hotspots`` (they come first, in order)."""
    out, start = [], 0
    for spot in config["users"].get("hotspots", []):
        out.append(range(start, start + spot["count"]))
        start += spot["count"]
    return out


def route_offsets(start, route, speed_mps: float, n_slots: int, slot_s: float) -> np.ndarray:
    """(T, 2) offset of a point that leaves ``start`` at slot 1 along the polyline
    ``route`` at ``speed_mps`` and stops at its end: slot t is t slots of travel."""
    points = np.vstack([np.asarray(start, dtype=np.float64), np.asarray(route, dtype=np.float64)])
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(legs)])
    travelled = np.minimum(speed_mps * slot_s * np.arange(1, n_slots + 1), along[-1])
    x = np.interp(travelled, along, points[:, 0])
    y = np.interp(travelled, along, points[:, 1])
    return np.stack([x, y], axis=1) - points[0]


def drift_users(scenario, drifts, users: np.ndarray | None) -> np.ndarray:
    """(T, K, 2) user positions with each drifting hotspot's users moved by its centre's
    offset (SPEC 11; on top of the walk when users also walk), kept inside the area."""
    p = scenario.params
    t = p.n_slots
    start = scenario.users if users is None else users
    out = np.broadcast_to(start, (t, *scenario.users.shape)).copy()
    members = hotspot_members(scenario.config)
    for drift in drifts:
        center = scenario.config["users"]["hotspots"][drift.hotspot]["center"]
        offset = route_offsets(center, drift.route, drift.speed_mps, t, p.slot_s)
        idx = np.asarray(members[drift.hotspot])
        out[:, idx] += offset[:, None, :]
    x0, x1, y0, y1 = p.area_m
    out[..., 0] = np.clip(out[..., 0], x0, x1)
    out[..., 1] = np.clip(out[..., 1], y0, y1)
    return out


def burst_presence(scenario, bursts) -> np.ndarray:
    """(T, K) bool: users present in each slot given the arrivals and departures (SPEC
    11): the first ceil(share n_h) users of the hotspot, absent before an arrival's slot
    or from a departure's slot on."""
    t = scenario.params.n_slots
    members = hotspot_members(scenario.config)
    present = np.ones((t, scenario.n_users), dtype=bool)
    slots = np.arange(1, t + 1)[:, None]
    for burst in bursts:
        group = members[burst.hotspot]
        idx = np.asarray(group)[: int(np.ceil(burst.share * len(group)))]
        absent = slots < burst.slot if burst.arrive else slots >= burst.slot
        present[:, idx] &= ~absent
    return present


def activity_series(activity, n_slots: int, n_users: int, seed_seq) -> np.ndarray:
    """(T, K) bool: two-state Markov chains (on -> off p, off -> on q), slot 1 drawn from
    the stationary law (off with probability ``off_fraction``)."""
    rng = np.random.default_rng(seed_seq)
    u = rng.uniform(size=(n_slots, n_users))
    on = np.empty((n_slots, n_users), dtype=bool)
    on[0] = u[0] >= activity.off_fraction
    p, q = activity.p_on_to_off, activity.p_off_to_on
    for i in range(1, n_slots):
        on[i] = np.where(on[i - 1], u[i] >= p, u[i] < q)
    return on


def fly(
    prev_m: np.ndarray,
    air_velocity_mps: np.ndarray,
    wind_mps: np.ndarray | None,
    params,
    prev_air_move_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One slot of motion: the commanded air velocities (..., M, 2) saturated by the speed
    (and acceleration, after ``prev_air_move_m``) limits, then q_t = q_(t-1) + (u + w) dt.
    Returns the new positions and the air moves u dt actually flown, m."""
    move = np.asarray(air_velocity_mps, dtype=np.float64) * params.slot_s
    limit = params.max_step_m - 1e-9
    norm = np.linalg.norm(move, axis=-1, keepdims=True)
    move = move * np.minimum(1.0, limit / np.maximum(norm, 1e-300))
    if params.max_step_change_m is not None and prev_air_move_m is not None:
        move = limit_move(move, prev_air_move_m, params.max_step_m, params.max_step_change_m)
    drift = 0.0 if wind_mps is None else np.asarray(wind_mps) * params.slot_s
    return prev_m + move + drift, move
