"""The exact fast PSO objective: eq. 22 rewards of a swarm, the channel computed only where
the association can change (issue 30).

Every particle of one slot moves each UAV m at most ``V_max * delta_t`` (3 m) from where
the fleet is, so over the whole swarm UAV m stays in a small disc around its position.
For user k the channel gain g_mk (SPEC 2) of every such position lies between the gains
at the disc's farthest and nearest points (g falls strictly with the horizontal
distance: both the free-space term and P_LoS fall). With those bounds the association of
SPEC 3 (``argmax_m g_mk P_m``, ties to the lowest index) is decided without computing
g_mk for almost every (particle, user) pair: when the serving candidate's lower bound
times its power beats every other UAV's upper bound times its power, nothing inside the
discs can change the winner. Only the pairs where that fails get all M gains and the
evaluator's argmax; every pair then gets the gain of its serving UAV only. The gain work
drops from N x M x K to about N x K evaluations.

Bit-identical to :func:`uavbench.evaluator.score_slots`:

* Every gain is computed by the evaluator's own :func:`~uavbench.channel.gain_from_sq_distance`
  from the same squared distance ``(x - x_k)^2 + (y - y_k)^2`` with the same operations
  in the same order; numpy's elementwise ufuncs give the same bits for an element
  wherever it sits in an array (``tests/test_pso.py`` checks it on the running machine).
* The certificate is rigorous: the bounds are widened by a relative 1e-9 (the computed
  gain is within 1.4e-14 of SPEC 2's exact value over the paper's range, measured
  against 40-digit arithmetic) and the discs by 1e-6 m, so every computed gain of the
  swarm lies within its bounds, ``lo <= fl(g) <= hi``. Rounding is monotone, so
  ``fl(lo_a P_a) > fl(hi_m P_m)`` implies ``fl(g_a P_a) > fl(g_m P_m)``: the
  evaluator's argmax is a. Ties and all-zero powers are never certified; they take the
  evaluator's path.
* Rates, counts, the per-user sums and everything after them are the evaluator's
  operations on arrays of the same shapes (the (N, K) rate array is summed over its
  contiguous last axis, as in ``score_slots``), using its own helpers.

A world whose users differ between the N slots (never the PSO's: one slot's candidates)
is handed to ``score_slots`` unchanged.
"""

from __future__ import annotations

import numpy as np

from uavbench.channel import gain_from_sq_distance, rate_bps
from uavbench.evaluator import score_from_rates, score_slots
from uavbench.sim import SlotWorld

GAIN_MARGIN = 1e-9
"""Relative widening of the gain bounds; the computed gain's rounding error is ~1e-14."""
RADIUS_MARGIN_M = 1e-6
"""Widening of every disc radius, m (covers the rounding of measured distances)."""
MIN_POWER_W = 1e-100
"""The first test of :func:`certified_association` skips a particle whose largest transmit
power is below this, W: it reasons in exact arithmetic and needs ``g_a P_a`` to be a
normal float, where rounding is relative (any gain above 1e-200 then is)."""


def gain_bounds(
    params, centers_m: np.ndarray, radius_m: np.ndarray, users_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (M, K) on the computed gain g_mk (SPEC 2) of any UAV position within
    ``radius_m`` (M,) m of ``centers_m`` (M, 2) m, for users ``users_m`` (K, 2) m.

    Returns (lo, hi): the gains at the disc's farthest and nearest points, widened by
    :data:`GAIN_MARGIN`; the radius is widened by :data:`RADIUS_MARGIN_M` first.
    """
    dx = centers_m[:, 0, None] - users_m[None, :, 0]
    dy = centers_m[:, 1, None] - users_m[None, :, 1]
    centre = np.sqrt(dx * dx + dy * dy)
    radius = radius_m[:, None] * (1.0 + 1e-9) + RADIUS_MARGIN_M
    near = np.maximum(centre - radius, 0.0)
    far = centre + radius
    hi = gain_from_sq_distance(near * near, params) * (1.0 + GAIN_MARGIN)
    lo = gain_from_sq_distance(far * far, params) * (1.0 - GAIN_MARGIN)
    return lo, hi


def slot_candidates(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per user, the UAV with the largest lower bound, a (K,), and its margin over every
    other UAV's upper bound, ``gap = lo_a / max_(m != a) hi_m`` (K,), shrunk by 1e-12 so
    that the computed gap never exceeds the exact quotient. lo, hi (M, K), M >= 2."""
    a = lo.argmax(axis=0)
    users = np.arange(lo.shape[1])
    others = hi.copy()
    others[a, users] = -np.inf
    return a, lo[a, users] / others.max(axis=0) * (1.0 - 1e-12)


def certified_association(lo: np.ndarray, hi: np.ndarray, pw: np.ndarray) -> np.ndarray:
    """Association (N, K) of SPEC 3 where the gain bounds ``lo``, ``hi`` (M, K) decide it
    for the powers ``pw`` (N, M) W; -1 where they do not.

    Two tests, each sufficient for the evaluator's strict argmax a:

    * per pair, one multiply: ``gap_k P_(n, a_k) > max_m P_(n, m)`` with the slot's
      candidate a_k and gap_k (:func:`slot_candidates`); with equal powers (GPSO) it is
      ``gap_k > 1`` for every particle. It gives ``lo_a P_a > hi_m P_m`` exactly, and
      the 1e-9 margins of the bounds make the rounded products strictly ordered (for a
      largest power of at least :data:`MIN_POWER_W`);
    * for the pairs that fail it, the rounded bounds with the particle's powers: the
      largest ``fl(lo_m P_m)`` must be the only one that ``fl(hi_m P_m)`` reaches (then
      ``fl(g_a P_a) >= fl(lo_a P_a) > fl(hi_m P_m) >= fl(g_m P_m)``, module docstring).
    """
    n, m = pw.shape
    k = lo.shape[1]
    if m == 1:
        return np.zeros((n, k), dtype=np.intp)
    a, gap = slot_candidates(lo, hi)
    top = pw.max(axis=1)
    top = np.where(top >= MIN_POWER_W, top, np.inf)
    assoc = np.repeat(a[None, :], n, axis=0)
    fail = np.flatnonzero(pw[:, a] * gap <= top[:, None])  # (inputs are finite)
    if fail.size:
        n_idx, k_idx = np.divmod(fail, k)
        np.put(assoc, fail, _certify_pairs(lo.T[k_idx], hi.T[k_idx], pw[n_idx]))
    return assoc


def _certify_pairs(lo: np.ndarray, hi: np.ndarray, pw: np.ndarray) -> np.ndarray:
    """The second test of :func:`certified_association` for U pairs: bounds lo, hi (U, M),
    powers pw (U, M) W. Returns the certified UAV (U,) or -1."""
    rx = lo * pw
    winner = rx.argmax(axis=1)
    best = np.take_along_axis(rx, winner[:, None], axis=1)
    reach = (np.multiply(hi, pw, out=rx) >= best).sum(axis=1)
    return np.where(reach == 1, winner, -1)


def resolve_uncertain(
    params, pos: np.ndarray, pw: np.ndarray, users_m: np.ndarray, assoc: np.ndarray
) -> int:
    """Fill the -1 entries of ``assoc`` (N, K) in place with the evaluator's association:
    all M gains of those (particle, user) pairs and the first argmax of ``g P`` (SPEC 3).

    pos (N, M, 2) m, pw (N, M) W, users_m (K, 2) m. Returns the number of pairs resolved.
    """
    unsure = np.flatnonzero(assoc < 0)
    if unsure.size == 0:
        return 0
    n_idx, k_idx = np.divmod(unsure, assoc.shape[1])
    h2 = pos[n_idx, :, 0] - users_m[k_idx, 0, None]  # (U, M)
    h2 *= h2
    dy = pos[n_idx, :, 1] - users_m[k_idx, 1, None]
    dy *= dy
    h2 += dy
    rx = gain_from_sq_distance(h2, params) * pw[n_idx]
    np.put(assoc, unsure, rx.argmax(axis=1))  # ties -> lowest index, as the evaluator's
    return int(unsure.size)


def serving_gain(params, pos: np.ndarray, users_m: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Gain (N, K) of each user's serving UAV (SPEC 2): ``flat`` (N, K) indexes the serving
    UAV in ``pos`` (N, M, 2) m flattened to (N M,); users_m (K, 2) m."""
    dx = np.take(pos[..., 0].ravel(), flat)
    dx -= users_m[:, 0]
    dx *= dx
    dy = np.take(pos[..., 1].ravel(), flat)
    dy -= users_m[:, 1]
    dy *= dy
    dx += dy
    return gain_from_sq_distance(dx, params)


def swarm_rates(
    scenario, pos: np.ndarray, pw: np.ndarray, world: SlotWorld, centre_m: np.ndarray | None = None
):
    """The evaluator's ``_rates`` (SPEC 3) for N candidates of one slot: rates (N, K)
    bit/s, association (N, K), users per UAV (N, M), and the count of pairs that needed
    all M gains. pos (N, M, 2) m, pw (N, M) W; ``world.users_m`` rows all equal or None.
    The discs are centred on ``centre_m`` (M, 2) m (the fleet's position: radius
    V_max * delta_t; default the first candidate) with the swarm's largest distance
    from it as radius, so they hold every candidate whatever the centre."""
    p = scenario.params
    n, m, _ = pos.shape
    users = scenario.users if world.users_m is None else world.users_m[0]
    centre = pos[0] if centre_m is None else centre_m
    move = pos - centre
    radius = np.sqrt((move * move).sum(axis=-1).max(axis=0))  # (M,)
    lo, hi = gain_bounds(p, centre, radius, users)
    assoc = certified_association(lo, hi, pw)
    uncertain = resolve_uncertain(p, pos, pw, users, assoc)
    flat = assoc + (m * np.arange(n))[:, None]
    g_user = serving_gain(p, pos, users, flat)
    active = world.active
    if active is None:
        counts = np.bincount(flat.ravel(), minlength=n * m).reshape(n, m)
    else:
        weights = active.ravel().astype(np.float64)
        counts = np.bincount(flat.ravel(), weights, n * m).astype(np.int64).reshape(n, m)
    # the evaluator divides per user by its UAV's count (at least 1 with activity); the
    # same quotients per UAV, gathered, are the same numbers
    n_per_uav = np.maximum(counts, 1)
    p_user = np.take((pw / n_per_uav).ravel(), flat)
    b_user = np.take((p.bandwidth_hz / n_per_uav).ravel(), flat)
    rates = rate_bps(g_user, p_user, b_user, p)
    if active is not None:
        rates = np.where(active, rates, 0.0)
    return rates, assoc, counts, uncertain


def swarm_rewards(
    scenario, pos: np.ndarray, prev: np.ndarray, pw: np.ndarray, world: SlotWorld | None = None
) -> np.ndarray:
    """``score_slots(scenario, pos, prev, pw, world).reward`` (SPEC 3-7, eq. 22), bit for bit.

    pos, prev (N, M, 2) float64 m, pw (N, M) float64 W, finite, pw >= 0 (the PSO's
    decoded swarm); ``world`` as for ``score_slots``. Returns the rewards (N,).
    """
    world = SlotWorld() if world is None else world
    if not _shared_users(world.users_m):
        return score_slots(scenario, pos, prev, pw, world).reward
    rates, assoc, counts, _ = swarm_rates(scenario, pos, pw, world, prev[0])
    return score_from_rates(scenario, pos, prev, pw, world, rates, assoc, counts).reward


def _shared_users(users_m: np.ndarray | None) -> bool:
    """True when the (N, K, 2) users of N slots are one slot's (a broadcast view, the
    PSO's case, or equal rows) or static (None)."""
    if users_m is None or users_m.shape[0] <= 1 or users_m.strides[0] == 0:
        return True
    return bool((users_m == users_m[:1]).all())
