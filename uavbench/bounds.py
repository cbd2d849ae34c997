"""Certified upper bounds on a plan's energy efficiency (docs/model.md, "EE upper bounds").
This module gives the three kinds, the slot groups and :func:`covers`; the per-slot
relaxation of steps 1-5 below is :mod:`uavbench.slot_relaxation`.

Three kinds, loosest first. Each is a number no plan of its class can beat:

* ``single-user`` (any plan): a UAV's sum rate is at most the full bandwidth to
  one user directly below, ``B log2(1 + g(0) P / sigma^2)``, and it consumes at
  least ``P + P_min`` (P_min = min_v P(v), SPEC 4); a ratio of sums is at most its
  largest ratio, so ``EE <= max_P B log2(1 + g(0) P / sigma^2) / (P + P_min)``.
* ``static`` (feasible plans that start from the deployment, see "The power floor"):
  every UAV anywhere within the episode's reach ``T V_max dt`` of its start, in
  every slot: the per-slot relaxation below with those discs, ignoring how the
  positions evolve.
* ``reachable`` (the same plans): in slot t UAV m is within ``t V_max dt`` of its
  start, so slot t's EE is at most the per-slot relaxation with those discs; the plan
  EE, a mean over slots, is at most the mean of the slot bounds (slots are grouped; a
  group uses the disc of its last slot, or the smaller bound of a later group, whose
  discs contain its own). The static bound is its last group's.

A static bound with every UAV free over the whole area is not offered: the UAVs are
interchangeable there, every user is contested, and the double counting of step 2
makes it looser than the single-user bound (as found on ``paper`` while this module
was written; no command here computes that variant).

Feasible: every user at R_min in every slot, no safety and no dynamics violation
(SPEC 10). The per-slot relaxation (a maximisation over UAV positions in given
regions, powers, the strongest-signal association and R_min) is solved by branch
and bound, and every step only enlarges the feasible set or over-estimates:

1. Power boxes: each UAV's power lies in ``[Pl_m, Ph_m]``. User k can only be
   associated with UAV m when ``g(dmin_km) Ph_m >= max_{j != m} g(dmax_kj) Pl_j``
   (g decreases with distance; dmin / dmax are the user's distances to the
   regions), and only if m can give it R_min with at least as many users as m is
   forced to serve; users with one candidate are *forced*, the others *contested*.
   A UAV must reach R_min for its forced users, which raises ``Pl_m``; the three
   deductions repeat until nothing changes.
2. Counts: UAV m serves N_m users, all its forced users and some contested ones;
   ``sum_m N_m = K`` (every user is associated). Contested users may be counted by
   two UAVs (disjointness is relaxed for them only). At a given position, a user
   whose weakest signal from UAV m, ``g(dmax) Pl_m``, beats every other UAV's best
   is served by m: it joins m's users there.
3. Per UAV and N: the best sum rate over positions is bounded by a branch and bound
   over square cells with a second-order model: for users away from the cell,
   ``S(u) <= S(c) + |grad S(c)| rho + (1/2) n Lambda rho^2`` (Taylor with a bound
   Lambda on the largest Hessian eigenvalue of one user's rate, over distances >=
   ``near_m``); users near the cell get their exact best rate over the cell (at the
   nearest point). R_min: a user can be served only if its best rate over the cell
   reaches R_min.
4. Power inside a box: rates at the upper end of each sub-interval of a grid,
   power cost at its lower end; consumption ``P_m + P_min`` per UAV. The box that ends
   the search is re-bounded with each UAV's grid refined around its best sub-interval
   (``zoom_rounds``), which tightens interior power optima.
5. Dinkelbach: ``EE <= lambda`` when ``max sum_m (S_m - lambda C_m) <= 0``; the
   maximum over counts is a small dynamic programme; lambda by bisection.

The bound of a box is at least the true maximum over the box; boxes are split
best first until the best box has every UAV's power range within a factor
``class_ratio``, and the bound is that box's. The only numerical approximation is
Lambda, the supremum of a smooth function of one variable taken on a dense grid with
a safety margin (``curvature_margin``).

Tolerances. The bound covers every plan the evaluator accepts, including those at the
evaluator's tolerances: powers up to ``P_max + POWER_TOL_W`` (the top of the power boxes
and of the single-user search), R_min tested as ``R_min (1 - RATE_RTOL)`` (the bound's
rate arithmetic is not the evaluator's, so a plan exactly at R_min must not be pruned by
an ulp), discs widened by the start tolerance of :func:`covers`, and the single-user
value rounded outwards by ``1 + RATE_RTOL``. These move the values by about 1e-9
relative; ``BOUND_VERSION`` in the store's key (:mod:`uavbench.references`) makes stores
recompute bounds made before them.

Disturbances. The static and reachable bounds are for SPEC 1-9's world: wind lets a
ground move exceed ``V_max dt``, mobility moves the users and activity changes the
bandwidth split, so :func:`ee_upper_bounds` refuses a scenario whose world is not static.
GPS noise and decision delay change how a plan is made, not what a plan scores, and
the single-user bound holds for any world (one user at h = 0 with the whole band and
``P_min`` the least propulsion at any airspeed). A world that changes has the
realised-world bound of :mod:`uavbench.realised_bound` instead (SPEC 11).

The power floor. Step 2 lets a contested user be counted twice; it is harmless when
every UAV transmits a meaningful power, because then almost every user has one
candidate. A UAV that *whispers* (micro- to milliwatts) gets a huge rate for the one
user directly below it (the SNR at 300 m is about 6.3e5 per watt) while its other users
become contested, and the relaxation cannot tell that no other UAV can take them, so
boxes with a whispering UAV never close. The static and reachable bounds therefore
certify the plans in which every UAV transmits at least ``power_floor_frac`` P_max in
every slot (:func:`covers` checks a plan); below the floor only the single-user bound
holds. The floor is far below the powers good plans use: on ``paper`` the loiter plan
loses EE as soon as its power drops below P_max, and even on ``tiny``, whose users are
close enough for an interior optimum (about 0.8 P_max), 1/8 P_max costs about 11 % EE
(``python -m uavbench bound NAME`` prints the sweep). That is an observation, not a
proof: a plan below the floor is simply not certified.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.optimize import minimize_scalar

from .channel import gain_from_sq_distance
from .energy import min_propulsion_power_w
from .evaluator import DIST_TOL_M, POWER_TOL_W

# the per-slot relaxation (steps 1-5) lives in uavbench/slot_relaxation.py; its public
# names stay importable from here
from .slot_relaxation import COARSE_TOL as COARSE_TOL
from .slot_relaxation import FINE_TOL as FINE_TOL
from .slot_relaxation import LBLESS_HALF_M as LBLESS_HALF_M
from .slot_relaxation import LN2 as LN2
from .slot_relaxation import QUICK_DEPTH as QUICK_DEPTH
from .slot_relaxation import BoundSettings as BoundSettings
from .slot_relaxation import _Geometry, _Region
from .slot_relaxation import slot_bound as slot_bound
from .slot_relaxation import uav_table as uav_table

KINDS = ("single-user", "static", "reachable")
RATE_RTOL = 1e-9
"""Relative slack of the bound's R_min tests and of the single-user value (module doc,
"Tolerances")."""
START_ATOL_M = 1e-6
"""Largest per-axis distance of a covered plan's start from the bound's start, m."""
BOUND_VERSION = 2
"""Changes whenever the bound's values change; part of the store's key. 2: the
tolerances of the module doc."""


@dataclass(frozen=True)
class Bound:
    """A certified upper bound on the EE of the plans of one class."""

    value: float
    """bit/J."""
    kind: str
    """single-user | static | reachable."""
    details: dict = field(default_factory=dict)
    """How it was computed: settings, per-slot-group values, boxes, wall time."""

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"value": self.value, "kind": self.kind, "details": self.details}


# --------------------------------------------------------------------------- single user


def single_user_bound(scenario) -> Bound:
    """``max_P B log2(1 + g(0) P / sigma^2) / (P + P_min)`` over [0, P_max] (any plan)."""
    p = scenario.params
    g0 = float(gain_from_sq_distance(0.0, p))
    p_min = min_propulsion_power_w(p)

    def neg_ratio(power):
        return -p.bandwidth_hz * math.log2(1.0 + g0 * power / p.noise_w) / (power + p_min)

    top_w = p.p_max_w + POWER_TOL_W  # the most power the evaluator accepts
    res = minimize_scalar(
        neg_ratio, bounds=(0.0, top_w), method="bounded", options={"xatol": 1e-12}
    )
    # the ratio is unimodal (concave over linear); the end points guard the optimiser
    best = max(-neg_ratio(x) for x in (float(res.x), top_w, 1e-12))
    return Bound(best * (1.0 + RATE_RTOL), "single-user", {"p_min_w": p_min, "g0": g0})


# --------------------------------------------------------------------------- public


def _geometry(scenario, st: BoundSettings) -> _Geometry:
    """What the slot bounds read; R_min lowered by ``RATE_RTOL`` (module doc, "Tolerances")."""
    relaxed = replace(scenario.params, r_min_bps=scenario.params.r_min_bps * (1.0 - RATE_RTOL))
    return _Geometry(
        users=np.asarray(scenario.users, dtype=np.float64),
        params=relaxed,
        p_min_w=min_propulsion_power_w(scenario.params),
        keep_out_centers=scenario.threat_centers_m,
        keep_out_radii=scenario.keep_out_radii_m,
        near_m=st.near_m,
    )


def ee_upper_bound(
    scenario,
    deployment,
    kind: str = "reachable",
    settings: BoundSettings | None = None,
    progress=None,
) -> Bound:
    """A certified upper bound of one kind on the plan EE (module docstring)."""
    if kind not in KINDS:
        raise ValueError(f"bound kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "single-user":
        return single_user_bound(scenario)
    return ee_upper_bounds(scenario, deployment, settings, progress)[kind]


def slot_groups(n_slots: int, st: BoundSettings) -> list[tuple[int, int]]:
    """The reachable bound's slot groups: (first, last) slot, ``slot_group`` slots each."""
    ends = [*range(st.slot_group, n_slots, st.slot_group), n_slots]
    return list(zip([1, *(e + 1 for e in ends[:-1])], ends, strict=True))


def group_regions(scenario, deployment, st: BoundSettings) -> list[list[_Region]]:
    """Per slot group (:func:`slot_groups`), the discs every UAV is confined to by its last
    slot: radius ``end (V_max dt + tolerance)`` around its start, plus the start tolerance
    of :func:`covers`."""
    p = scenario.params
    start_tol = math.sqrt(2.0) * START_ATOL_M  # a covered plan's start may be that far off
    return [
        [
            _Region((float(c[0]), float(c[1])), end * (p.max_step_m + DIST_TOL_M) + start_tol)
            for c in deployment.start
        ]
        for _, end in slot_groups(p.n_slots, st)
    ]


def ee_upper_bounds(
    scenario,
    deployment,
    settings: BoundSettings | None = None,
    progress=None,
    n_workers: int = 1,
) -> dict[str, Bound]:
    """All three bounds of the module docstring from one computation.

    ``deployment`` gives M and the start positions. The reachable bound averages the
    slot-group bounds, each replaced by the smallest bound of its own or a later group (a
    later group's discs contain its own); the static bound is the last group's (every UAV
    anywhere within the episode's reach ``T V_max dt`` of its start, in every slot).
    ``progress`` is called with (done, total) slot groups; ``n_workers`` > 1 bounds the
    groups in that many processes (the result is identical).
    """
    st = settings or BoundSettings()
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"n_workers must be a positive integer, got {n_workers!r}")
    if not scenario.disturbances.world_is_static:
        raise ValueError(
            f"{scenario.name}: the static and reachable EE bounds hold for a static world "
            "only (wind, user mobility, activity and pop-up threats change what a plan can "
            "score); bound the undisturbed scenario"
        )
    t0 = time.perf_counter()
    geom = _geometry(scenario, st)
    p = scenario.params
    common = {
        "settings": asdict(st),
        "power_floor_w": st.power_floor_frac * p.p_max_w,
        "start_m": np.asarray(deployment.start, dtype=np.float64).tolist(),
    }
    starts, ends = zip(*slot_groups(p.n_slots, st), strict=True)
    regions = group_regions(scenario, deployment, st)
    found = _map_groups(geom, regions, st, n_workers, progress)
    groups = [
        {"slots": [a, b], "radius_m": reg[0].radius_m, "bound": value, **info}
        for a, b, reg, (value, info) in zip(starts, ends, regions, found, strict=True)
    ]
    # a later group's discs contain an earlier group's, so its bound holds there too
    total, tightest = 0.0, math.inf
    for g in reversed(groups):
        tightest = min(tightest, g["bound"])
        g["used"] = tightest
        total += (g["slots"][1] - g["slots"][0] + 1) * tightest
    wall = time.perf_counter() - t0
    reach = {**common, "groups": groups, "wall_s": wall}
    static = {**common, "radius_m": groups[-1]["radius_m"], "wall_s": wall}
    return {
        "single-user": single_user_bound(scenario),
        "static": Bound(groups[-1]["bound"], "static", static),
        "reachable": Bound(total / p.n_slots, "reachable", reach),
    }


def _map_groups(geom, regions, st, n_workers: int, progress) -> list[tuple[float, dict]]:
    """:func:`slot_bound` of every slot group of one geometry, in order."""
    return map_slot_bounds([(geom, reg) for reg in regions], st, n_workers, progress)


def map_slot_bounds(tasks, st, n_workers: int, progress) -> list[tuple[float, dict]]:
    """:func:`slot_bound` of every (geometry, regions) task, in order; the last tasks (the
    largest discs, the slowest) go first to a process pool when ``n_workers`` > 1."""
    out: list = [None] * len(tasks)
    if n_workers == 1:
        for i, (geom, reg) in enumerate(tasks):
            out[i] = slot_bound(geom, reg, st)
            if progress is not None:
                progress(i + 1, len(tasks))
        return out
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx) as pool:
        futures = {pool.submit(slot_bound, *tasks[i], st): i for i in reversed(range(len(tasks)))}
        for done, fut in enumerate(as_completed(futures), start=1):
            out[futures[fut]] = fut.result()
            if progress is not None:
                progress(done, len(tasks))
    return out


def covers(bound: Bound, plan, metrics, world=None) -> bool:
    """True when ``bound`` is certified for ``plan`` (with its evaluator ``metrics``).

    single-user: every plan. static, reachable and realised: feasible plans that start from
    the bound's start and whose every transmit power is at least the power floor (of a
    UAV alive in the slot, with ``world``'s failures: :func:`live_min_tx_power_w`).
    """
    alive = None if world is None else getattr(world, "alive_uavs", None)
    low = live_min_tx_power_w(plan.tx_power_w, alive)
    return covers_facts(bound.to_dict(), plan.positions[0], low, metrics.feasible)


def live_min_tx_power_w(tx_power_w, alive_uavs=None) -> float:
    """The lowest transmit power (T, M) W of a UAV alive in its slot (``alive_uavs`` (T, M)
    bool, None: all alive): a failed UAV transmits nothing and the bounds leave it out
    (SPEC 11), so it does not count against the power floor; inf when none is alive."""
    pw = np.asarray(tx_power_w, dtype=np.float64)
    live = pw if alive_uavs is None else pw[np.asarray(alive_uavs, dtype=bool)]
    return float(live.min()) if live.size else math.inf


def covers_facts(bound: dict, start_m, min_tx_power_w: float, feasible: bool) -> bool:
    """:func:`covers` from a stored bound (:meth:`Bound.to_dict`) and a plan's stored facts:
    its start positions, lowest transmit power and feasibility."""
    if bound["kind"] == "single-user":
        return True
    if not bool(feasible):
        return False
    if min_tx_power_w < bound["details"]["power_floor_w"]:  # the boxes start at the floor
        return False
    start, want = np.asarray(start_m, dtype=np.float64), np.asarray(bound["details"]["start_m"])
    # both discs are centred on the deployment's start
    return start.shape == want.shape and bool(np.allclose(start, want, rtol=0, atol=START_ATOL_M))
