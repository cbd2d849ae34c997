"""Where the environment's episodes start and the world they fly in (SPEC 8 and 10).

It holds the episode setup of :class:`~uavbench.env.BatchedUAVEnv` as plain functions:
the start positions of every ``init`` variant (TAKM / CKM deployments, SPEC 8, the
clustering-free pre-placement and uniform random safe starts), the per-layout
deployments of a batch of user layouts, a fixed start's check, and the disturbed worlds
(SPEC 10) -- one :func:`~uavbench.sim.make_world` per episode, seeded from the
environment's generator and stacked slot-major across the batch -- with the views the
environment reads from them: one episode's :class:`~uavbench.sim.World` and the batch's
:class:`~uavbench.sim.SlotWorld` of one slot. The variants are described in
:mod:`uavbench.env`, which re-exports :data:`INITS` and the start functions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .deploy import DEPLOY_SEED, Deployment, deploy
from .geometry import separated
from .scenario import Scenario
from .sim import SlotWorld, World, make_world

INITS = ("takm", "ckm", "preplace", "random")

WorldStack = dict[str, np.ndarray | World | None]
"""The batch's worlds: ``users_m``, ``active``, ``wind_mps``, ``gps_noise_m`` stacked
slot-major, (T, B, ...) (None where static), and ``world``, the first episode's
:class:`~uavbench.sim.World` (its threats are every episode's)."""


# --------------------------------------------------------------------------- starts


def default_deployment(scenario: Scenario, init: str, n_uavs: int | None = None) -> Deployment:
    """The shared deployment of ``init`` (seed 0, SPEC 8): CKM for ``ckm``, else TAKM, which
    for ``preplace`` and ``random`` only fixes the fleet size M (Algorithm 2 or ``n_uavs``)."""
    return deploy(
        scenario, seed=DEPLOY_SEED, clustering="ckm" if init == "ckm" else "takm", n_uavs=n_uavs
    )


def preplace_positions(scenario: Scenario, n_uavs: int) -> np.ndarray:
    """(M, 2) clustering-free pre-placement, m.

    The UAVs take the centres of the cells of a ``cols x rows`` grid over the
    area (``cols = ceil(sqrt(M))``, ``rows = ceil(M / cols)``), the first M in
    row-major order from (x_min, y_min). A centre inside a buffered threat is
    moved to the nearest point of TAKM's safe set S (SPEC 8) that is at least
    d_min from the UAVs already placed. Independent of the users.
    """
    p = scenario.params
    x0, x1, y0, y1 = p.area_m
    cols = math.ceil(math.sqrt(n_uavs))
    rows = math.ceil(n_uavs / cols)
    cells = [
        (x0 + (i + 0.5) * (x1 - x0) / cols, y0 + (j + 0.5) * (y1 - y0) / rows)
        for j in range(rows)
        for i in range(cols)
    ][:n_uavs]
    safe = scenario.safe_grid()
    tree = scenario.safe_grid_tree()
    placed: list[np.ndarray] = []
    for cell in np.array(cells):  # M points, once per environment
        candidates = [cell] if scenario.outside_threats(cell) else []
        k = min(len(safe), 64)
        candidates += list(safe[np.atleast_1d(tree.query(cell, k=k)[1])])
        for c in candidates:
            if separated(np.stack([*placed, c]), p.d_min_m):
                placed.append(np.array(c, dtype=np.float64))
                break
        else:
            raise ValueError(f"preplace: no safe point near {cell} at d_min from the others")
    return np.stack(placed)


def random_safe_positions(
    scenario: Scenario, n_uavs: int, rng: np.random.Generator, n: int = 1
) -> np.ndarray:
    """(n, M, 2) uniform random starts inside the area, outside every buffered threat,
    at least d_min apart (rejection sampling from ``rng``), m."""
    p = scenario.params
    x0, x1, y0, y1 = p.area_m
    out = np.empty((n, n_uavs, 2))
    for m in range(n_uavs):  # M is small; each UAV is drawn for all n episodes at once
        todo = np.arange(n)
        for _ in range(1000):
            cand = rng.uniform((x0, y0), (x1, y1), size=(len(todo), 2))
            ok = scenario.outside_threats(cand)
            if m:
                gap = np.linalg.norm(out[todo, :m] - cand[:, None], axis=-1).min(axis=1)
                ok &= gap >= p.d_min_m
            out[todo[ok], m] = cand[ok]
            todo = todo[~ok]
            if len(todo) == 0:
                break
        else:
            raise ValueError("random init: cannot find a safe start (threats cover the area?)")
    return out


def start_positions(
    scenario: Scenario,
    init: str,
    n_uavs: int,
    rng: np.random.Generator | None = None,
    n: int = 1,
    deployment: Deployment | None = None,
) -> np.ndarray:
    """(n, M, 2) start positions of variant ``init`` (see :mod:`uavbench.env`), m.

    ``takm`` and ``ckm`` start at ``deployment.start`` (default: :func:`default_deployment`).
    """
    if init in ("takm", "ckm"):
        if deployment is None:
            deployment = default_deployment(scenario, init, n_uavs)
        if deployment.clustering != init or deployment.n_uavs != n_uavs:
            raise ValueError(
                f"init {init!r} with M = {n_uavs} needs a {init} deployment of M = "
                f"{n_uavs}, got {deployment.clustering} with M = {deployment.n_uavs}"
            )
        return np.broadcast_to(deployment.start, (n, n_uavs, 2)).copy()
    if init == "preplace":
        start = preplace_positions(scenario, n_uavs)
        return np.broadcast_to(start, (n,) + start.shape).copy()
    if init == "random":
        if rng is None:
            raise ValueError("random init needs a generator")
        return random_safe_positions(scenario, n_uavs, rng, n)
    raise ValueError(f"init must be one of {INITS}, got {init!r}")


def fixed_start(start: np.ndarray | None, n_envs: int, n_uavs: int) -> np.ndarray | None:
    """(B, M, 2) copy of a fixed (M, 2) or (B, M, 2) start, m; None without one;
    ``ValueError`` when not finite."""
    if start is None:
        return None
    fixed = np.broadcast_to(np.asarray(start, dtype=np.float64), (n_envs, n_uavs, 2)).copy()
    if not np.isfinite(fixed).all():
        raise ValueError("start must be finite")
    return fixed


def layout_deployments(
    layouts: Sequence[Scenario] | None,
    init: str,
    scenario: Scenario,
    deployment: Deployment,
    n_envs: int,
) -> list[Deployment]:
    """The deployment of each layout (M = ``deployment.n_uavs`` fixed; the first is
    ``deployment``), or ``[deployment]`` without layouts."""
    if not layouts:
        return [deployment]
    if init not in ("takm", "ckm"):
        raise ValueError(
            f"layouts start from each layout's deployment; init must be takm or ckm, got {init!r}"
        )
    first = layouts[0]
    if len(layouts) != n_envs:
        raise ValueError(f"{len(layouts)} layouts for n_envs = {n_envs}")
    for sc in layouts[1:]:
        same = (
            sc.params == first.params
            and sc.threats == first.threats
            and sc.n_users == first.n_users
        )
        if not same:
            raise ValueError(
                f"layout {sc.name!r} (user seed {sc.user_seed}) differs from "
                f"{first.name!r} in more than its users (area, threats, parameters or K)"
            )
    if first is not scenario:
        raise ValueError("with layouts, scenario must be layouts[0]")
    rest = [default_deployment(sc, init, deployment.n_uavs) for sc in layouts[1:]]
    return [deployment, *rest]


# --------------------------------------------------------------------------- worlds


def draw_worlds(
    scenario: Scenario, n_uavs: int, rng: np.random.Generator, n_envs: int
) -> tuple[tuple[int, ...], WorldStack]:
    """One world per episode, each from a world seed drawn from ``rng``: the (B,) seeds
    and the worlds stacked slot-major (:data:`WorldStack`)."""
    seeds = rng.integers(0, 2**32, size=n_envs)
    world_seeds = tuple(int(x) for x in seeds)
    worlds = [make_world(scenario, n_uavs, x) for x in world_seeds]
    first = worlds[0]

    def stack(name):
        if getattr(first, name) is None:
            return None
        return np.stack([getattr(w, name) for w in worlds], axis=1)  # (T, B, ...)

    stacked = {
        "users_m": stack("users_m"),
        "active": stack("active"),
        "wind_mps": stack("wind_mps"),
        "gps_noise_m": stack("gps_noise_m"),
        "world": first,
    }
    return world_seeds, stacked


def episode_world(worlds: WorldStack, i: int, world_seed: int) -> World:
    """The :class:`~uavbench.sim.World` of episode ``i`` (read-only views of the stacked
    arrays, the same numbers as ``make_world(scenario, M, world_seed)``)."""
    w, first = worlds, worlds["world"]

    def one(name):
        return None if w[name] is None else w[name][:, i]

    return World(
        first.n_slots,
        one("users_m"),
        one("active"),
        one("wind_mps"),
        first.threat_centers_m,
        first.keep_out_m,
        first.threat_from_slot,
        one("gps_noise_m"),
        world_seed,
        first.threat_to_slot,
        first.threat_event_slot,
        first.alive_uavs,  # a failure is the same in every world (SPEC 11)
    )


def slot_world(worlds: WorldStack, t: int, n_envs: int) -> SlotWorld:
    """The batch's :class:`~uavbench.sim.SlotWorld` in slot t + 1 (index t); its threats
    only when one pops up later than slot 1, its live UAVs only when one fails."""
    w = worlds
    first = w["world"]
    dynamic = first.threats_change
    live = first.threat_live(np.array([t + 1]))[0]
    return SlotWorld(
        users_m=None if w["users_m"] is None else w["users_m"][t],
        active=None if w["active"] is None else w["active"][t],
        wind_mps=None if w["wind_mps"] is None else w["wind_mps"][t],
        threat_centers_m=first.threat_centers_m if dynamic else None,
        keep_out_m=first.keep_out_m if dynamic else None,
        threat_active=np.broadcast_to(live, (n_envs, len(live))) if dynamic else None,
        alive_uavs=None
        if first.alive_uavs is None
        else np.broadcast_to(first.alive_uavs[t], (n_envs, first.alive_uavs.shape[1])),
    )
