"""A UAV failure in the evaluator (SPEC 11): what a failed UAV is left out of, and which
rate violations after a failure no plan could have avoided.

A failed UAV (``alive_uavs`` False in a slot, :class:`~uavbench.sim.World`) serves no one,
draws no power and is out of the separation, threat, area, speed, power and acceleration
checks; :mod:`uavbench.evaluator` applies those masks. This module holds the two pieces
that need more than a mask:

* :func:`live_collisions`: the separation check over the pairs of live UAVs only;
* :func:`excused_rate_violations`: the rate violations after a failure that count as
  unavoidable. A user-slot (k, t) below R_min, with t at or after a failure, is excused
  when no UAV alive in slot t could give user k R_min even alone with the whole band at
  P_max, from anywhere it can reach by slot t starting at its position q_(e-1) before the
  latest failure slot e <= t. The reach is (t - e + 1) (V_max dt + tol) plus the wind's
  |w_i| dt of slots e..t, and "could give R_min" is "within :func:`service_radius_m`".

The rule is sound: it never excuses an avoidable violation, because every relaxation
gives a UAV more than any plan has. It ignores the bandwidth and power shared with other
users, the threats, the area, the separation and the acceleration limit, and it takes
the whole wind in the UAV's favour. It is loose: a user-slot it leaves counted may still
be unavoidable, for example when the survivors can reach every orphaned user but cannot
serve all of them and their own users at once. Violations before the first failure are
never excused.
"""

from __future__ import annotations

import math

import numpy as np

from .channel import channel_gain
from .geometry import pair_distances_m

CHUNK_LINKS = 1 << 20
"""(user-slot, UAV) pairs per chunk of :func:`excused_rate_violations`."""


def live_collisions(pos: np.ndarray, alive: np.ndarray, d_min_m: float, tol_m: float):
    """(N,) bool: two live UAVs of positions (N, M, 2) are closer than ``d_min_m - tol_m``
    in the slot; ``alive`` (N, M) bool (SPEC 6 separation, a failed UAV left out)."""
    iu, ju = np.triu_indices(pos.shape[-2], k=1)
    close = pair_distances_m(pos) < d_min_m - tol_m
    return (close & alive[:, iu] & alive[:, ju]).any(axis=-1)


def service_radius_m(params, power_tol_w: float) -> float:
    """The largest horizontal distance, m, at which one UAV gives a user R_min with the
    whole band B at P_max + ``power_tol_w`` (SPEC 2-3), rounded outwards: beyond it no
    UAV can serve the user at R_min whatever it shares. The gain falls with the distance,
    so a bisection finds it. -inf when not even a user directly below gets R_min."""
    p = params
    need = math.expm1(p.r_min_bps / p.bandwidth_hz * math.log(2.0)) * p.noise_w
    need = need / (p.p_max_w + power_tol_w) * (1.0 - 1e-9)  # the gain R_min needs, less
    if float(channel_gain(0.0, p)) < need:
        return -math.inf
    lo, hi = 0.0, max(p.altitude_m, 1.0)
    while float(channel_gain(hi, p)) >= need:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if float(channel_gain(mid, p)) >= need else (lo, mid)
    return hi * (1.0 + 1e-9) + 1e-6


def latest_failure_slots(alive: np.ndarray) -> np.ndarray:
    """(T,) the latest slot e <= t in which some UAV fails, per slot t; 0 before the
    first failure. ``alive`` (T, M) bool."""
    fails = ~alive & np.vstack([np.ones((1, alive.shape[1]), dtype=bool), alive[:-1]])
    slots = np.arange(1, len(alive) + 1)
    return np.maximum.accumulate(np.where(fails.any(axis=1), slots, 0))


def excused_rate_violations(
    scenario, positions_m, world, rates_bps, wind_mps=None, *, tol_m: float, power_tol_w: float
) -> np.ndarray:
    """(B,) the rate-violating user-slots of B plans that no plan could have avoided after
    a failure (module docstring). positions (B, T+1, M, 2) m, rates (B, T, K) bit/s as the
    evaluator scored them in ``world`` (its ``alive_uavs``, users and activity), wind
    (T, 2) or (B, T, 2) m/s or None; ``tol_m`` and ``power_tol_w`` the evaluator's."""
    pos = np.asarray(positions_m, dtype=np.float64)
    b, m = pos.shape[0], pos.shape[2]
    p = scenario.params
    alive = world.alive_uavs
    latest = latest_failure_slots(alive)
    below = (np.asarray(rates_bps) < p.r_min_bps) & (latest > 0)[None, :, None]
    if world.active is not None:
        below &= world.active[None]
    bi, si, ki = np.nonzero(below)
    if not len(bi):
        return np.zeros(b, dtype=np.int64)
    event = latest[si]
    reach = (si + 2 - event) * (p.max_step_m + tol_m)  # slots e..t, t = si + 1
    if wind_mps is not None:
        gust = np.linalg.norm(np.asarray(wind_mps, dtype=np.float64), axis=-1) * p.slot_s
        gust = gust.reshape(-1, alive.shape[0])  # (1 or B, T)
        run = np.concatenate([np.zeros((len(gust), 1)), np.cumsum(gust, axis=1)], axis=1)
        row = bi if len(run) > 1 else np.zeros_like(bi)
        reach = reach + run[row, si + 1] - run[row, event - 1]
    users = scenario.users[ki] if world.users_m is None else world.users_m[si, ki]
    radius = service_radius_m(p, power_tol_w) + tol_m
    excused = np.empty(len(bi), dtype=bool)
    per = max(1, CHUNK_LINKS // m)
    for a in range(0, len(bi), per):  # chunks of user-slots, never T x M x K at once
        s = slice(a, a + per)
        ref = pos[bi[s], event[s] - 1]  # (n, M, 2): q_(e-1)
        gap = np.linalg.norm(ref - users[s, None, :], axis=-1) - reach[s, None]
        excused[s] = ~((gap <= radius) & alive[si[s]]).any(axis=1)
    return np.bincount(bi[excused], minlength=b).astype(np.int64)
