"""Planar geometry of SPEC 5, 6 and 8: the predicates every check and method shares.

The evaluator's violation checks (SPEC 6), TAKM's safe set (SPEC 8), the
scenario's validation, the environment's and PSO's action decoding and the
heuristics' path checks all call these functions, so a change to a rule is one
edit. Everything is numpy, vectorised over any leading shape; the only Python
loops run over the few threats.

``tol_m`` loosens a check by that many metres: the evaluator uses
:data:`~uavbench.evaluator.DIST_TOL_M` (1e-6 m), constructions use 0.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree


def inside_area(points_m, area_m, tol_m: float = 0.0) -> np.ndarray:
    """(...,) True where a point of ``points_m`` (..., 2) lies in ``area_m`` =
    (x_min, x_max, y_min, y_max), each edge moved out by ``tol_m`` (SPEC 6 bounds)."""
    pts = np.asarray(points_m, dtype=np.float64)
    x0, x1, y0, y1 = area_m
    x, y = pts[..., 0], pts[..., 1]
    return (x >= x0 - tol_m) & (x <= x1 + tol_m) & (y >= y0 - tol_m) & (y <= y1 + tol_m)


def outside_threats(points_m, centers_m, keep_out_m, tol_m: float = 0.0, active=None) -> np.ndarray:
    """(...,) True where a point (..., 2) is at least ``keep_out_m[n] - tol_m`` from every
    threat centre ``centers_m[n]`` (SPEC 6 threat check; keep-out radius r_n + d_safe).
    ``active`` (..., N) bool, broadcastable to the points' leading shape plus one threat
    axis, limits the check to the threats in force (SPEC 10 pop-up threats)."""
    pts = np.asarray(points_m, dtype=np.float64)
    ok = np.ones(pts.shape[:-1], dtype=bool)
    threats = zip(np.reshape(centers_m, (-1, 2)), np.ravel(keep_out_m), strict=True)
    for n, ((cx, cy), radius) in enumerate(threats):
        dx, dy = pts[..., 0] - cx, pts[..., 1] - cy
        clear = np.sqrt(dx * dx + dy * dy) >= radius - tol_m
        ok &= clear if active is None else clear | ~active[..., n]
    return ok


def keep_out_depth_m(points_m, centers_m, keep_out_m, tol_m: float = 0.0) -> np.ndarray:
    """(...,) how deep each point (..., 2) lies inside the keep-out discs, summed over
    them: sum_n max(0, keep_out_m[n] - tol_m - |p - c_n|), m; 0 where
    :func:`outside_threats` holds (SPEC 6). The recovering solvers' measure of a plan
    that starts inside a keep-out (docs/model.md, closed-loop track)."""
    pts = np.asarray(points_m, dtype=np.float64)
    d = np.linalg.norm(pts[..., None, :] - np.reshape(centers_m, (-1, 2)), axis=-1)
    return np.maximum(np.ravel(keep_out_m) - tol_m - d, 0.0).sum(axis=-1)


def safe_step_fraction(start_m, move_m, centers_m, keep_out_m, area_m, active=None) -> np.ndarray:
    """(...,) the largest s in [0, 1] such that ``start_m + s * move_m`` (..., 2) m stays
    outside every keep-out disc (centre ``centers_m[n]``, radius ``keep_out_m[n]``) and
    inside ``area_m`` = (x_min, x_max, y_min, y_max): the safety shield of the
    ``matd3-strong`` environment (:mod:`uavbench.env`). Every set is convex or the
    complement of a disc, so from a safe start the whole segment up to s is safe. A start
    already inside a disc (or outside the area) keeps a move that leaves it (or does not
    go deeper) and gets s = 0 for one that goes deeper. ``active`` (..., N) bool,
    broadcastable like the points' leading shape plus a threat axis, limits the discs to
    the threats in force (SPEC 10 pop-up threats)."""
    p = np.asarray(start_m, dtype=np.float64)
    m = np.asarray(move_m, dtype=np.float64)
    s = np.ones(np.broadcast_shapes(p.shape, m.shape)[:-1])
    centres = np.reshape(centers_m, (-1, 2))
    if len(centres):
        d = p[..., None, :] - centres  # (..., N, 2)
        mm = m[..., None, :]
        a = (mm * mm).sum(-1)
        b = 2.0 * (d * mm).sum(-1)
        c = (d * d).sum(-1) - np.ravel(keep_out_m) ** 2
        disc = b * b - 4.0 * a * c
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            entry = np.where(a > 0, (-b - root) / (2.0 * a), np.inf)
        enters = (c >= 0) & (disc > 0) & (entry >= 0) & (entry < 1)
        deeper = (c < 0) & (b < 0)  # inside already, heading further in
        limit = np.where(enters, entry, np.where(deeper, 0.0, 1.0))
        if active is not None:
            limit = np.where(active, limit, 1.0)
        s = np.minimum(s, limit.min(axis=-1))
    x0, x1, y0, y1 = area_m
    for axis, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
        q, v = p[..., axis], m[..., axis]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny v: inf
            room = np.where(v > 0, (hi - q) / v, np.where(v < 0, (lo - q) / v, np.inf))
        s = np.minimum(s, np.clip(room, 0.0, 1.0))
    return s


def pair_distances_m(positions_m) -> np.ndarray:
    """(..., M (M-1) / 2) distances of every UAV pair i < j of positions (..., M, 2), m."""
    pos = np.asarray(positions_m, dtype=np.float64)
    iu, ju = np.triu_indices(pos.shape[-2], k=1)
    return np.linalg.norm(pos[..., iu, :] - pos[..., ju, :], axis=-1)


def separated(positions_m, d_min_m: float, tol_m: float = 0.0) -> np.ndarray:
    """(...,) True where every pair of UAVs in positions (..., M, 2) is at least
    ``d_min_m - tol_m`` apart (SPEC 6 separation). One UAV is always separated."""
    pairs = pair_distances_m(positions_m)
    return (pairs >= d_min_m - tol_m).all(axis=-1)


def decode_actions(
    speed_frac,
    heading_frac,
    power_frac,
    prev_m,
    max_step_m: float,
    p_max_w: float,
    prev_move_m=None,
    max_step_change_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Actions in [0, 1] -> positions (..., M, 2) m and transmit powers (..., M) W.

    UAV m flies ``speed_frac * max_step_m`` metres from ``prev_m`` (..., M, 2) in
    direction ``2 pi heading_frac`` (counter-clockwise from +x) and transmits
    ``power_frac * p_max_w`` (P_max where ``power_frac`` is None). With an
    acceleration limit (``max_step_change_m = a_max dt^2``) and the previous move
    ``prev_move_m`` (..., M, 2), the commanded move is projected onto the moves the
    limits allow (:func:`limit_move`). The decoding of the environment (learners) and
    of the PSO particles (SPEC 5: move, then score; SPEC 10).
    """
    step = speed_frac * max_step_m
    heading = heading_frac * (2.0 * np.pi)
    positions = np.empty(np.shape(step) + (2,))
    if max_step_change_m is None or prev_move_m is None:
        positions[..., 0] = prev_m[..., 0] + step * np.cos(heading)
        positions[..., 1] = prev_m[..., 1] + step * np.sin(heading)
    else:
        move = np.stack([step * np.cos(heading), step * np.sin(heading)], axis=-1)
        prev_move = np.broadcast_to(prev_move_m, move.shape)
        positions[...] = prev_m + limit_move(move, prev_move, max_step_m, max_step_change_m)
    if power_frac is None:
        power = np.full(np.shape(step), float(p_max_w))
    else:
        power = power_frac * p_max_w
    return positions, power


def limit_move(move_m, prev_move_m, max_step_m: float, max_step_change_m: float) -> np.ndarray:
    """The allowed move nearest to ``move_m`` (..., 2) m: the Euclidean projection onto
    {s : |s| <= max_step_m, |s - prev_move_m| <= max_step_change_m} (SPEC 6 speed and
    SPEC 10 acceleration limits; both discs contain ``prev_move_m`` when it was allowed).
    Both radii are shrunk by 1e-9 m so that the result passes the evaluator's checks."""
    move = np.asarray(move_m, dtype=np.float64)
    prev = np.asarray(prev_move_m, dtype=np.float64)
    r1, r2 = max_step_m - 1e-9, max(max_step_change_m - 1e-9, 0.0)
    zero = np.zeros_like(move)
    p_speed, p_accel = _onto_disc(zero, r1, move), _onto_disc(prev, r2, move)
    # when neither single projection lies in the other disc, the answer is the nearer of
    # the two points where the circles cross
    d = np.linalg.norm(prev, axis=-1, keepdims=True)
    safe_d = np.maximum(d, 1e-300)
    # (no crossing point is used when prev is 0: the discs are then concentric)
    along = np.where(d > 1e-12, (d * d + r1 * r1 - r2 * r2) / (2.0 * safe_d), 0.0)
    half = np.sqrt(np.maximum(r1 * r1 - along * along, 0.0))
    unit = prev / safe_d
    normal = np.stack([-unit[..., 1], unit[..., 0]], axis=-1)
    cand_a, cand_b = unit * along + normal * half, unit * along - normal * half
    nearer_a = np.linalg.norm(cand_a - move, axis=-1) <= np.linalg.norm(cand_b - move, axis=-1)
    corner = np.where(nearer_a[..., None], cand_a, cand_b)
    out = np.where(
        _in_disc(prev, r2, p_speed)[..., None],
        p_speed,
        np.where(_in_disc(zero, r1, p_accel)[..., None], p_accel, corner),
    )
    both = _in_disc(zero, r1, move) & _in_disc(prev, r2, move)
    return np.where(both[..., None], move, out)


def _onto_disc(centre, radius, x):
    d = x - centre
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return centre + d * np.minimum(1.0, radius / np.maximum(n, 1e-300))


def _in_disc(centre, radius, x):
    return np.linalg.norm(x - centre, axis=-1) <= radius + 1e-12


def safe_grid(area_m, centers_m, keep_out_m, grid_m: float) -> np.ndarray:
    """The safe set S of Algorithm 1 (SPEC 8): (P, 2) points of a ``grid_m`` grid over
    ``area_m`` that are at least the keep-out radius from every threat. Cached, read-only."""
    key = tuple(map(float, np.ravel(centers_m))) + tuple(map(float, np.ravel(keep_out_m)))
    return _safe_grid(tuple(map(float, area_m)), key, len(np.ravel(keep_out_m)), float(grid_m))


def safe_grid_tree(area_m, centers_m, keep_out_m, grid_m: float) -> cKDTree:
    """A k-d tree over :func:`safe_grid` (cached: TAKM projects onto it in every Lloyd
    iteration of every restart and every fleet size Algorithm 2 tries)."""
    key = tuple(map(float, np.ravel(centers_m))) + tuple(map(float, np.ravel(keep_out_m)))
    return _safe_tree(tuple(map(float, area_m)), key, len(np.ravel(keep_out_m)), float(grid_m))


@lru_cache(maxsize=8)
def _safe_tree(area_m, threat_key, n_threats, grid_m) -> cKDTree:
    return cKDTree(_safe_grid(area_m, threat_key, n_threats, grid_m))


@lru_cache(maxsize=32)
def _safe_grid(area_m, threat_key, n_threats, grid_m) -> np.ndarray:
    x0, x1, y0, y1 = area_m
    xs = np.arange(x0, x1 + 1e-9, grid_m)
    ys = np.arange(y0, y1 + 1e-9, grid_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    centers = np.array(threat_key[: 2 * n_threats]).reshape(-1, 2)
    out = pts[outside_threats(pts, centers, threat_key[2 * n_threats :])]
    out.setflags(write=False)
    return out


def hull_vertices(points_m: np.ndarray, members: np.ndarray) -> np.ndarray:
    """Sorted indices (into ``points_m``) of the convex-hull vertices of ``points_m[members]``.

    The farthest point of a set from any location is one of its hull vertices, so
    a per-UAV minimum-rate constraint needs only these users (NLP, SCA). Sets of
    fewer than three points, or collinear or coincident ones, keep every member.
    """
    members = np.asarray(members, dtype=np.int64)
    if len(members) < 3:
        return np.sort(members)
    try:
        return np.sort(members[ConvexHull(points_m[members]).vertices])
    except QhullError:
        return np.sort(members)
