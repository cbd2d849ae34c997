"""The per-slot relaxation behind the static and reachable EE bounds (docs/model.md, "EE
upper bounds"): :class:`BoundSettings`, its resolution; the geometry one slot bound reads
(users, keep-out discs and each UAV's disc, :class:`_Region`); one UAV's sum-rate bounds
over its region by branch and bound over square cells (:func:`uav_table`, step 3); and
one slot's bound, best-first branch and bound over power boxes with a dynamic programme
over user counts and Dinkelbach bisection (:func:`slot_bound`, steps 1, 2, 4 and 5). "The
module docstring", its steps and sections ("Tolerances", "The power floor") named below
are those of :mod:`uavbench.bounds`, which builds the discs, combines the slot bounds
into the three kinds and says which plans they cover; nothing here knows of plans, slot
groups or stores.

User boxes (SPEC 11 drift, SPEC 10 walking users; :mod:`uavbench.realised_bound`). A
geometry may give each user an axis-aligned box ``[users, users_hi]`` instead of a point:
the relaxation then holds for the user anywhere in its box, so one bound covers slots in
which the users stand at different places. Every distance between a UAV's region or cell
and a user is the optimistic one for what reads it (:func:`_box_offsets`): rates, the R_min
tests, the least power for R_min and the power a rival can deliver (upper bounds) read the
box's nearest point; the strongest-signal rule's guaranteed signals, ``g(dmax) Pl`` of
step 1 and the weakest signal that forces a user onto a UAV in step 2 (lower bounds), read
its farthest corner. Step 3's second-order model is of ``u -> r(d(u, box)^2)``: its
gradient points to the box's nearest point, and its Hessian is a point user's (off a
corner) or flatter (0 along a face), so Lambda still bounds it, with "near" judged on the
distance to the box. The cell-centre values only prune (a pruned cell's bound is below
the returned value whatever they are): rate at the nearest point, forcing at the farthest
corner. A box, not a disc: its nearest and farthest points are a clip and a max, a user
that stays is a box of zero size that gives the point computation bit for bit, and for a
straight drift (a hotspot between two route points) the box spanned by the segment lies
inside the smallest disc holding it (its half-diagonal is that disc's radius); a drift
along an axis gives a box of zero width.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from .channel import gain_from_sq_distance, path_loss_derivatives
from .evaluator import DIST_TOL_M, POWER_TOL_W
from .settings import check_ints, check_numbers

COARSE_TOL = 1e-2
"""Relative cell tolerance of the first bound of a power box."""
FINE_TOL = 1e-3
"""Relative cell tolerance of the box that ends the search."""
QUICK_DEPTH = 3
"""First bounds of a power box refine cells at most this many times (halvings)."""
LBLESS_HALF_M = 2.0
"""Cells are not split below this half side for table entries that no cell centre can
reach (no lower bound to prune against), m."""
LN2 = math.log(2.0)


@dataclass(frozen=True)
class BoundSettings:
    """Resolution of the per-slot branch and bound (module docstring, steps 1-5)."""

    power_floor_frac: float = 0.125
    """The class the static and reachable bounds certify: every UAV transmits at least this
    fraction of P_max in every slot (module docstring, "The power floor")."""
    slot_group: int = 10
    """Slots per group of the reachable bound (a group uses its last slot's discs)."""
    power_points: int = 8
    """Power values per box for the rate / consumption trade-off in the final box (step 4;
    spaced densely towards the top of the box, where the optimum lies); first bounds use
    half as many."""
    class_ratio: float = 2.0
    """A UAV's power box is resolved when Ph / Pl <= this (step 1)."""
    cell_tol_bps: float = 1e3
    """Cells whose bound is within this of the best value found are not refined, bit/s."""
    min_half_side_m: float = 0.25
    """Cells are not split below this half side, m."""
    near_m: float = 10.0
    """Users closer than this to a cell get the first-order (exact per-user) bound, m."""
    curvature_margin: float = 0.1
    """Relative margin on the grid supremum Lambda (step 3)."""
    zoom_rounds: int = 2
    """Times a resolved box at the top of the search is re-bounded with each UAV's power grid
    refined around its best sub-interval (tightens interior power optima)."""
    max_boxes: int = 2000
    """Power boxes evaluated per slot group; when reached, the largest bound of the open
    boxes is returned (still an upper bound, only looser)."""

    def __post_init__(self) -> None:
        check_ints(self, "slot_group", "power_points", "max_boxes")
        check_ints(self, "zoom_rounds", minimum=0)
        check_numbers(self, "power_floor_frac", low=0.0, high=1.0, low_open=True)
        check_numbers(self, "class_ratio", low=1.0, low_open=True)
        check_numbers(
            self,
            "cell_tol_bps",
            "min_half_side_m",
            "near_m",
            "curvature_margin",
            low=0.0,
            low_open=True,
        )


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class _Geometry:
    users: np.ndarray
    """(K, 2) user positions, m; with ``users_hi``, the low corners of the users' boxes."""
    params: object
    p_min_w: float
    keep_out_centers: np.ndarray
    keep_out_radii: np.ndarray
    near_m: float
    users_hi: np.ndarray | None = None
    """(K, 2) high corners of the users' boxes (``[users, users_hi]`` holds every position
    a user takes in the slots bounded together, SPEC 11 drift), m; None: each user at one
    point. Every distance from a UAV's cell or region to a user is then the optimistic one
    for the test that reads it (section "User boxes")."""

    def box(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(low corners, high corners or None) of users ``idx``."""
        return self.users[idx], None if self.users_hi is None else self.users_hi[idx]


@dataclass(frozen=True)
class _Region:
    """Where a UAV can be in a slot: a disc (intersected with the area and the safe set)."""

    center: tuple[float, float]
    radius_m: float


def _box_offsets(lo, hi, cx, cy):
    """(dx, dy, fx, fy) between points (cx, cy) and boxes [lo, hi] (broadcast, lo (..., 2)):
    the offset to the box's nearest point and the per-axis distance to its farthest corner.
    With ``hi`` None (boxes of zero size) both are the offset to the user, computed as
    before boxes existed (``fx = |dx|``); a box of zero size gives the same bits."""
    dx, dy = lo[..., 0] - cx, lo[..., 1] - cy
    if hi is None:
        return dx, dy, np.abs(dx), np.abs(dy)
    hx, hy = hi[..., 0] - cx, hi[..., 1] - cy
    near_x, near_y = np.minimum(np.maximum(dx, 0.0), hx), np.minimum(np.maximum(dy, 0.0), hy)
    return near_x, near_y, np.maximum(-dx, hx), np.maximum(-dy, hy)


def _rate(gain, bw, gamma):
    """(B/N) log2(1 + g P / (N sigma^2)) with bw = B/N, gamma = P / (N sigma^2)."""
    return bw * np.log2(1.0 + gain * gamma)


def _rate_derivatives(sq_m2, bw, gamma, p):
    """Rate r(S) and its first two derivatives in S = h^2 (broadcast over inputs)."""
    psi, d1, d2 = path_loss_derivatives(sq_m2, p)
    f1 = -gamma / (psi * (psi + gamma))
    f2 = gamma * (2.0 * psi + gamma) / (psi * psi * (psi + gamma) ** 2)
    c = bw / LN2
    return bw * np.log2(1.0 + gamma / psi), c * f1 * d1, c * (f2 * d1 * d1 + f1 * d2)


def _rate_and_slope(psi, dpsi, bw, gamma):
    """Rate and dr/dS from the path loss psi and dpsi/dS (cheaper than the full set)."""
    x = gamma / psi
    return bw * np.log2(1.0 + x), (-bw / LN2) * x * dpsi / (psi * (1.0 + x))


def _curvature(geom: _Geometry, bw: np.ndarray, gamma: np.ndarray, st: BoundSettings):
    """Lambda >= sup over h >= near_m of the largest Hessian eigenvalue (in u) of one user's
    rate, for each (bw, gamma): max(0, 2 r'(S) + 4 r''(S) S), on a geometric grid of h with
    ratio 1.002, times (1 + curvature_margin)."""
    p = geom.params
    x0, x1, y0, y1 = p.area_m
    h_max = 3.0 * math.hypot(x1 - x0, y1 - y0)
    h = np.exp(np.arange(math.log(st.near_m), math.log(h_max), math.log(1.002)))
    s = h * h
    out = np.empty(np.shape(gamma))
    flat_bw, flat_gamma = np.ravel(np.broadcast_to(bw, out.shape)), np.ravel(gamma)
    for i in range(0, len(flat_gamma), 64):  # 64 x |h| values at a time
        sl = slice(i, i + 64)
        _, r1, r2 = _rate_derivatives(s[None], flat_bw[sl, None], flat_gamma[sl, None], p)
        out.flat[i : i + 64] = np.maximum(0.0, (2.0 * r1 + 4.0 * r2 * s[None]).max(axis=1))
    return out * (1.0 + st.curvature_margin)


# --------------------------------------------------------------------------- one UAV


def _cell_validity(geom, region, cx, cy, a):
    """(cell may hold a valid position, its centre is a valid position) for square cells."""
    p = geom.params
    x0, x1, y0, y1 = p.area_m
    tol = DIST_TOL_M
    meets_area = (
        (cx + a >= x0 - tol) & (cx - a <= x1 + tol) & (cy + a >= y0 - tol) & (cy - a <= y1 + tol)
    )
    centre_ok = (cx >= x0 - tol) & (cx <= x1 + tol) & (cy >= y0 - tol) & (cy <= y1 + tol)
    rx, ry = region.center
    ddx = np.maximum(np.abs(cx - rx) - a, 0.0)
    ddy = np.maximum(np.abs(cy - ry) - a, 0.0)
    meets_area &= np.hypot(ddx, ddy) <= region.radius_m
    centre_ok &= np.hypot(cx - rx, cy - ry) <= region.radius_m
    for (tx, ty), radius in zip(geom.keep_out_centers, geom.keep_out_radii, strict=True):
        far_x = np.abs(cx - tx) + a
        far_y = np.abs(cy - ty) + a
        meets_area &= np.hypot(far_x, far_y) >= radius - tol  # not entirely inside
        centre_ok &= np.hypot(cx - tx, cy - ty) >= radius - tol
    return meets_area, centre_ok & meets_area


def _sum_of_first(rates_desc: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The sum of the first ``j`` rates along the last axis (a running sum, so the value
    does not depend on the rates after them; 0 for j = 0)."""
    total = _take(np.cumsum(rates_desc, axis=-1), np.maximum(j - 1, 0))
    return np.where(j > 0, total, 0.0)


def _take(arr: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.take_along_axis(arr, idx[..., None], axis=-1)[..., 0]


def _best_selection(gains, must, bw3, gam3, r_min, c_lo, c_hi):
    """Largest sum rate of between c_lo and c_hi users, every one at R_min, that includes
    every ``must`` user, when the users' gains are ``gains`` (nb, n). Rates are
    nonnegative and ordered by gain for every (power, count): the must users plus the
    strongest others, as many as allowed; -inf when impossible. Shapes (nb, Q, R).

    Only the first c_hi users of that order count (their sum, their R_min tests), so the
    count ranges go in chunks (:func:`_chunks`), each over as many users as its largest
    c_hi: the same values as over all n users, at a fraction of the rates."""
    nb, n = gains.shape
    shape = (nb,) + np.broadcast_shapes(np.shape(gam3)[1:3], np.shape(c_lo))
    lo, hi = np.broadcast_to(c_lo, shape), np.broadcast_to(c_hi, shape)
    if n == 0:
        return np.where(lo == 0, 0.0, -np.inf)
    order = np.argsort(np.where(must, -np.inf, -gains), axis=1, kind="stable")
    g_ord = np.take_along_axis(gains, order, axis=1)[:, None, None, :]
    must_ord = np.take_along_axis(must, order, axis=1)[:, None, None, :]
    n_must = must.sum(axis=1).reshape(nb, 1, 1)
    any_must = bool(must.any())
    bw_qr = np.broadcast_to(bw3, (1, *shape[1:], 1))
    gam_qr = np.broadcast_to(gam3, (1, *shape[1:], 1))
    out = np.empty(shape)
    for r0, r1, width in _chunks(hi.reshape(-1, shape[-1]).max(axis=0), n):
        sl = slice(r0, r1)
        rates = _rate(g_ord[..., :width], bw_qr[:, :, sl], gam_qr[:, :, sl])
        ok = rates >= r_min
        if any_must:
            m_ord = must_ord[..., :width]
            must_ok = (ok | ~m_ord).all(axis=-1)
            eligible = n_must + (ok & ~m_ord).sum(axis=-1)
        else:  # the same counts, without the masks
            must_ok, eligible = True, ok.sum(axis=-1)
        total = _sum_of_first(rates, np.minimum(hi[:, :, sl], eligible))
        feasible = must_ok & (n_must <= hi[:, :, sl]) & (eligible >= lo[:, :, sl])
        out[:, :, sl] = np.where(feasible, total, -np.inf)
    return out


def _chunks(caps: np.ndarray, n: int) -> list[tuple[int, int, int]]:
    """(first, end, width): consecutive count ranges whose caps (the most users each
    takes, ``caps`` (R,)) fall in one power-of-two class, with width = their largest cap,
    at least 1 and at most n. With the must users first (n_must <= cap or the range is
    infeasible) and the others by gain, the first ``width`` users hold every user a
    range may take and its R_min count up to its cap."""
    width = np.clip(caps, 1, n).astype(np.int64)
    klass = np.ceil(np.log2(width)).astype(np.int64)
    cuts = [0, *(np.flatnonzero(np.diff(klass)) + 1).tolist(), len(caps)]
    return [(a, b, int(width[a:b].max())) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def uav_table(
    geom: _Geometry,
    region: _Region,
    forced: np.ndarray,
    contested: np.ndarray,
    n_ranges: np.ndarray,
    powers_w: np.ndarray,
    st: BoundSettings,
    tol_rel: float,
    p_low_w: float = 0.0,
    rival_w: np.ndarray | None = None,
    min_half_m: float | None = None,
) -> np.ndarray:
    """Upper bound (Q, R) of one UAV's sum rate, bit/s, over its region, for each power
    ``powers_w[q]`` and each count range ``n_ranges[r] = (Nl, Nh)``: all ``forced`` users
    plus between Nl and Nh minus their number of ``contested`` ones, every one at R_min.
    -inf where no position allows it. Branch and bound over cells (module step 3); a cell
    is refined while its bound exceeds the best value found for some entry by more than
    max(cell_tol_bps, tol_rel x that value).

    ``rival_w`` (K,) is the largest power any other UAV can deliver to each user and
    ``p_low_w`` this UAV's lowest power: a user whose weakest signal from this UAV's
    position, ``g(max distance) p_low_w``, beats it is associated with this UAV (strongest
    signal, SPEC 3), so it must be among the served users, or the position is impossible
    when it is not a candidate of this UAV at all. ``min_half_m`` stops the refinement at
    that half side (a quick, looser bound; default ``st.min_half_side_m``)."""
    p = geom.params
    qf, qc = geom.box(forced), geom.box(contested)
    n_f = len(forced)
    force = None
    if p_low_w > 0 and rival_w is not None:
        others = np.setdiff1d(np.arange(len(geom.users)), np.concatenate([forced, contested]))
        force = (p_low_w, rival_w[contested], geom.box(others), rival_w[others])
    nl = n_ranges[:, 0].astype(np.float64)
    bw = p.bandwidth_hz / nl  # (R,)
    gamma = powers_w[:, None] / (nl[None, :] * p.noise_w)  # (Q, R)
    bw_qr = np.broadcast_to(bw, gamma.shape)
    lam = _curvature(geom, bw_qr, gamma, st) if n_f else np.zeros(gamma.shape)
    c_lo = (n_ranges[:, 0] - n_f)[None, :]
    c_hi = (n_ranges[:, 1] - n_f)[None, :]
    shape = gamma.shape
    best_lb = np.full(shape, -np.inf)
    final_ub = np.full(shape, -np.inf)
    cells = [(*region.center, region.radius_m, np.full(shape, np.inf))]
    tol = np.full(shape, st.cell_tol_bps)  # per entry; nondecreasing, so pruning stays valid
    while cells:
        batch, cells = cells[:64], cells[64:]
        parent_ub = np.stack([c[3] for c in batch])
        live = (parent_ub > best_lb + tol).any(axis=(1, 2))
        batch = [c for c, keep in zip(batch, live, strict=True) if keep]
        if not batch:
            continue
        cx, cy, a = (np.array([c[i] for c in batch]) for i in range(3))
        ub, lb = _cell_bounds(geom, region, cx, cy, a, qf, qc, bw, gamma, lam, c_lo, c_hi, force)
        best_lb = np.maximum(best_lb, lb.max(axis=0))
        tol = np.maximum(tol, np.where(np.isfinite(best_lb), tol_rel * best_lb, 0.0))
        above = ub > best_lb + tol
        keep = above.any(axis=(1, 2))
        # entries no cell centre has reached yet cannot prune: they stop at LBLESS_HALF_M
        lbless = (above & ~np.isfinite(best_lb)).any(axis=(1, 2))
        needed = (above & np.isfinite(best_lb)).any(axis=(1, 2))
        floor = st.min_half_side_m if min_half_m is None else min_half_m
        small = (a <= floor) | (lbless & ~needed & (a <= max(LBLESS_HALF_M, floor)))
        if (keep & small).any():
            final_ub = np.maximum(final_ub, ub[keep & small].max(axis=0))
        for i in np.flatnonzero(keep & ~small):
            h = 0.5 * a[i]
            for sx in (-h, h):
                for sy in (-h, h):
                    cells.append((cx[i] + sx, cy[i] + sy, h, ub[i]))
    return np.maximum(np.where(np.isfinite(best_lb), best_lb + tol, -np.inf), final_ub)


def _cell_bounds(geom, region, cx, cy, a, qf, qc, bw, gamma, lam, c_lo, c_hi, force):
    """(upper bound over each cell, value at each cell centre) of the relaxed sum rate of
    :func:`uav_table`, shapes (nb, Q, R). For a count range (Nl < Nh) the relaxed value
    gives every user the rate of Nl users and takes up to Nh of them: the true value of
    every N in the range is below it. ``qf``, ``qc`` and the others of ``force`` are
    (low, high or None) user boxes (:meth:`_Geometry.box`): rates and the R_min tests
    read the nearest point of a box, the strongest-signal rule its farthest."""
    p = geom.params
    valid, centre_ok = _cell_validity(geom, region, cx, cy, a)
    rho = a * math.sqrt(2.0)

    def distances(box):
        """Per (cell, user): offset from the centre to the box's nearest point (dx, dy),
        its square, the least squared distance from the cell, and the per-axis distance
        from the centre to the farthest corner (fx, fy)."""
        lo, hi = box
        dx, dy, fx, fy = _box_offsets(
            lo[None], None if hi is None else hi[None], cx[:, None], cy[:, None]
        )
        near_x = np.maximum(np.abs(dx) - a[:, None], 0.0)
        near_y = np.maximum(np.abs(dy) - a[:, None], 0.0)
        return dx, dy, dx * dx + dy * dy, near_x * near_x + near_y * near_y, fx, fy

    g = (len(cx), 1, 1)
    bw3, gam3, lam3 = bw[None, None, :, None], gamma[None, :, :, None], lam[None]
    # forced users: second-order model for the far ones, exact best rate for the near ones
    dx, dy, s_c, s_min, _, _ = distances(qf)
    r_best = _rate(gain_from_sq_distance(s_min, p)[:, None, None, :], bw3, gam3)
    eligible_f = (r_best >= p.r_min_bps).all(axis=-1)
    far = (np.sqrt(s_c) >= rho[:, None] + geom.near_m)[:, None, None, :]
    psi, dpsi, _ = path_loss_derivatives(s_c, p)
    r_c, r1 = _rate_and_slope(psi[:, None, None, :], dpsi[:, None, None, :], bw3, gam3)
    grad_x = np.where(far, r1 * (-2.0 * dx)[:, None, None, :], 0.0).sum(-1)
    grad_y = np.where(far, r1 * (-2.0 * dy)[:, None, None, :], 0.0).sum(-1)
    n_far = far.sum(-1)
    forced_ub = (
        np.where(far, r_c, r_best).sum(-1)
        + np.hypot(grad_x, grad_y) * rho.reshape(g)
        + 0.5 * n_far * lam3 * (rho * rho).reshape(g)
    )
    forced_lb = r_c.sum(-1)
    forced_lb_ok = (r_c >= p.r_min_bps).all(axis=-1)
    # contested users: exact best rate per user; those the strongest-signal rule hands to
    # this UAV must be served; the rest as many as allowed, strongest first
    _, _, s_c2, s_min2, fx2, fy2 = distances(qc)
    must_cell = must_centre = np.zeros(s_c2.shape, dtype=bool)
    if force is not None:  # the weakest signal: from the cell's and the box's far corners
        p_low, rival_c, q_out, rival_out = force
        far_sq = lambda fx, fy: (fx + a[:, None]) ** 2 + (fy + a[:, None]) ** 2  # noqa: E731
        must_cell = gain_from_sq_distance(far_sq(fx2, fy2), p) * p_low > rival_c[None]
        must_centre = gain_from_sq_distance(fx2 * fx2 + fy2 * fy2, p) * p_low > rival_c[None]
        if len(q_out[0]):  # a user that is not this UAV's candidate cannot be handed to it
            _, _, _, _, ox, oy = distances(q_out)
            valid &= ~(gain_from_sq_distance(far_sq(ox, oy), p) * p_low > rival_out[None]).any(1)
            centre_ok &= ~(
                gain_from_sq_distance(ox * ox + oy * oy, p) * p_low > rival_out[None]
            ).any(1)
    ub = forced_ub + _best_selection(
        gain_from_sq_distance(s_min2, p), must_cell, bw3, gam3, p.r_min_bps, c_lo, c_hi
    )
    lb = forced_lb + _best_selection(
        gain_from_sq_distance(s_c2, p), must_centre, bw3, gam3, p.r_min_bps, c_lo, c_hi
    )
    ub = np.where(valid.reshape(g) & eligible_f, ub, -np.inf)
    lb = np.where(centre_ok.reshape(g) & forced_lb_ok, lb, -np.inf)
    return ub, lb


# --------------------------------------------------------------------------- one slot


def _power_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """n + 1 powers from lo to hi, denser towards hi (where the optimum lies)."""
    frac = 1.0 - (1.0 - np.linspace(0.0, 1.0, n + 1)) ** 2
    return lo + (hi - lo) * frac


def _ranges(n_f: int, n_c: int, zero_ok: bool) -> np.ndarray:
    """Count ranges (Nl, Nh) covering [n_f, n_f + n_c]: unit ones near n_f, then doubling."""
    out = [(0, 0)] if zero_ok else []
    start = max(n_f, 1)
    step = 1
    while start <= n_f + n_c:
        end = min(start + step - 1, n_f + n_c)
        out.append((start, end))
        start = end + 1
        if start - max(n_f, 1) >= 32:
            step *= 2
    return np.array(out, dtype=np.int64).reshape(-1, 2)


class _SlotProblem:
    """The per-slot relaxation for given regions: power boxes, DP over counts, bisection."""

    def __init__(self, geom: _Geometry, regions: list[_Region], st: BoundSettings):
        self.geom, self.regions, self.st = geom, regions, st
        p = geom.params
        lo, hi = geom.users, geom.users_hi
        d_lo, d_hi = [], []
        for r in regions:  # nearest and farthest points of each user's box
            dx, dy, fx, fy = _box_offsets(lo, hi, *r.center)
            d_lo.append(np.maximum(np.linalg.norm(np.stack([dx, dy], 1), axis=1) - r.radius_m, 0.0))
            d_hi.append(np.linalg.norm(np.stack([fx, fy], 1), axis=1) + r.radius_m)
        self.g_near = gain_from_sq_distance(np.stack(d_lo, 1) ** 2, p)  # (K, M)
        self.g_far = gain_from_sq_distance(np.stack(d_hi, 1) ** 2, p)
        self.cache: dict = {}
        self.inner_calls = 0
        self.quick_half_m = [r.radius_m / 2**QUICK_DEPTH for r in regions]

    def box_bound(
        self, pl: np.ndarray, ph: np.ndarray, tol_rel: float, zoom: int = 0
    ) -> tuple[float, dict]:
        """lambda* of a power box: no configuration in it has a higher slot EE. Inner
        tables are computed (and cached) with cell tolerance ``tol_rel``; ``zoom`` times
        (fine bounds only, ``tol_rel <= FINE_TOL``) each UAV's power grid is then refined
        around its best sub-interval (earlier rounds come from the cache)."""
        pl = pl.copy()
        for _ in range(8):  # candidates, forced users and least powers tighten each other
            cand = self._eligible_candidates(self._strongest_signal(pl, ph), ph)
            if cand is None:
                return -np.inf, {"contested": 0, "infeasible": True}
            need = self._required_power(cand)
            if (need > ph * (1.0 + 1e-12)).any():
                return -np.inf, {"contested": 0, "infeasible": True}
            if (need <= pl).all():
                break
            pl = np.maximum(pl, np.minimum(need, ph))
        fine = tol_rel <= FINE_TOL
        points = self.st.power_points if fine else max(2, self.st.power_points // 2)
        grids = [_power_grid(lo, hi, points) for lo, hi in zip(pl, ph, strict=True)]
        sets = self._user_sets(cand, ph)
        propulsion = len(self.regions) * self.geom.p_min_w
        tables = self._tables(sets, pl, grids, tol_rel)
        value, best_q = _dinkelbach(tables, grids, len(self.geom.users), propulsion)
        for _ in range(zoom if fine and np.isfinite(value) else 0):
            grids = [_zoom(g, q, points) for g, q in zip(grids, best_q, strict=True)]
            tables = self._tables(sets, pl, grids, tol_rel)
            value, best_q = _dinkelbach(tables, grids, len(self.geom.users), propulsion)
        return value, {"contested": int((cand.sum(axis=1) > 1).sum()), "pl": pl}

    def _user_sets(self, cand: np.ndarray, ph: np.ndarray) -> list[tuple]:
        """Per UAV: forced users, contested users, count ranges and the best power any
        other UAV can deliver to each user (the rival of step 2)."""
        k, m_count = cand.shape
        deliver = self.g_near * ph[None, :]  # (K, M)
        top = np.sort(deliver, axis=1)
        best_d, second_d = top[:, -1], top[:, -2] if m_count > 1 else np.zeros(k)
        own = deliver.argmax(axis=1)[:, None] == np.arange(m_count)[None]
        rival = np.where(own, second_d[:, None], best_d[:, None])  # (K, M)
        n_cand = cand.sum(axis=1)
        sets = []
        for m in range(m_count):
            forced = np.flatnonzero(cand[:, m] & (n_cand == 1))
            contested = np.flatnonzero(cand[:, m] & (n_cand > 1))
            ranges = _ranges(len(forced), len(contested), zero_ok=len(forced) == 0)
            sets.append((forced, contested, ranges, rival[:, m]))
        return sets

    def _tables(self, sets, pl, grids, tol_rel) -> list[tuple]:
        """(count ranges, sum-rate bounds (Q, R)) per UAV, from the cache when known."""
        out = []
        for m, ((forced, contested, ranges, rival), grid) in enumerate(
            zip(sets, grids, strict=True)
        ):
            key = (
                m,
                float(pl[m]),
                grid.tobytes(),
                forced.tobytes(),
                contested.tobytes(),
                tol_rel,
                rival.tobytes(),
            )
            if key not in self.cache:
                nz = ranges[:, 1] > 0
                table = np.full((len(grid) - 1, len(ranges)), -np.inf)
                table[:, ~nz] = 0.0
                if nz.any():
                    self.inner_calls += 1
                    quick = None if tol_rel <= FINE_TOL else self.quick_half_m[m]
                    table[:, nz] = uav_table(
                        self.geom,
                        self.regions[m],
                        forced,
                        contested,
                        ranges[nz],
                        grid[1:],
                        self.st,
                        tol_rel,
                        float(pl[m]),
                        rival,
                        quick,
                    )
                self.cache[key] = (ranges, table)
            out.append(self.cache[key])
        return out

    def _strongest_signal(self, pl: np.ndarray, ph: np.ndarray) -> np.ndarray:
        """(K, M) True where UAV m can be user k's strongest signal (module step 1)."""
        k, m_count = self.g_near.shape
        strongest = self.g_far * pl[None, :]
        order = np.sort(strongest, axis=1)
        best, second = order[:, -1], order[:, -2] if m_count > 1 else np.zeros(k)
        arg = strongest.argmax(axis=1)
        rival = np.where(arg[:, None] == np.arange(m_count)[None], second[:, None], best[:, None])
        return self.g_near * ph[None, :] >= rival

    def _required_power(self, cand: np.ndarray) -> np.ndarray:
        """(M,) the least power that gives every forced user of each UAV R_min (module step
        1): with N >= |F_m| users and the user at least dmin away, user k needs
        ``P >= (2^(R_min N / B) - 1) N sigma^2 / g(dmin)``, smallest at N = |F_m|."""
        p = self.geom.params
        forced = cand & (cand.sum(axis=1) == 1)[:, None]
        n_f = forced.sum(axis=0).astype(np.float64)  # (M,)
        need = np.expm1(LN2 * p.r_min_bps * np.maximum(n_f, 1.0) / p.bandwidth_hz)
        per_user = need[None, :] * np.maximum(n_f, 1.0)[None, :] * p.noise_w / self.g_near
        return np.where(forced, per_user, 0.0).max(axis=0)

    def _eligible_candidates(self, cand: np.ndarray, ph: np.ndarray) -> np.ndarray | None:
        """Remove the candidates that cannot give a user R_min (module step 1).

        If user k is served by UAV m, m also serves all its forced users, so it has at
        least ``|F_m|`` users (``|F_m| + 1`` when k is not one of them), and k's rate is at
        most the rate at its nearest distance at ``Ph_m`` with that many users. Pairs below
        R_min are impossible in a feasible slot; removing them can force more users, so the
        test repeats until nothing changes. None when some user has no candidate left.
        """
        p = self.geom.params
        while True:
            n_cand = cand.sum(axis=1)
            if (n_cand == 0).any():
                return None
            forced = cand & (n_cand == 1)[:, None]
            n_req = forced.sum(axis=0)[None, :] + ~forced  # (K, M)
            rate = _rate(self.g_near, p.bandwidth_hz / n_req, ph[None, :] / (n_req * p.noise_w))
            kept = cand & (rate >= p.r_min_bps)
            if (kept == cand).all():
                return cand
            cand = kept


def _dinkelbach(tables, grids, k: int, propulsion_w: float) -> tuple[float, list[int]]:
    """Smallest lambda with max over counts (sum N_m = K) and powers of
    sum_m (S_m - lambda P_m) - lambda * propulsion <= 0 (-inf if no count vector fits),
    and per UAV the power sub-interval that is best at that lambda."""

    def per_uav(lam: float):
        out = []
        for (ranges, table), grid in zip(tables, grids, strict=True):
            cost = grid[:-1, None] * np.where(ranges[:, 1] > 0, 1.0, 0.0)[None]  # (Q, R)
            out.append(table - lam * cost)
        return out

    def value(lam: float) -> float:
        dp = np.zeros(1)
        for (ranges, _), net in zip(tables, per_uav(lam), strict=True):
            v = np.full(k + 1, -np.inf)
            for (lo, hi), val in zip(ranges, net.max(axis=0), strict=True):
                v[lo : hi + 1] = np.maximum(v[lo : hi + 1], val)
            dp = _max_plus(dp, v, k)
        return dp[k] - lam * propulsion_w

    lo, hi = 0.0, 1.0
    while value(hi) > 0:
        hi *= 2.0
        if hi > 1e15:
            raise RuntimeError("EE bound: the slot relaxation did not close (bug)")
    if not np.isfinite(value(lo)):
        return -np.inf, [0] * len(tables)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if value(mid) > 0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * hi:
            break
    best_q = [int(np.unravel_index(np.argmax(net), net.shape)[0]) for net in per_uav(hi)]
    return hi, best_q


def _zoom(grid: np.ndarray, q: int, points: int) -> np.ndarray:
    """``grid`` plus ``points`` evenly spaced powers over the sub-intervals next to
    sub-interval q (its lower end is grid[q], its upper end grid[q + 1])."""
    lo, hi = grid[max(q - 1, 0)], grid[min(q + 2, len(grid) - 1)]
    return np.unique(np.concatenate([grid, np.linspace(lo, hi, points + 1)]))


def _max_plus(a: np.ndarray, b: np.ndarray, k: int) -> np.ndarray:
    """c[n] = max_j a[n - j] + b[j] for n = 0..K (max-plus convolution, -inf padded)."""
    n_out = min(len(a) + len(b) - 1, k + 1)
    j = np.flatnonzero(np.isfinite(b))[:, None]  # (J, 1); every term at once (a max is exact)
    idx = np.arange(n_out)[None, :] - j  # (J, n_out) into a
    terms = np.where(idx >= 0, a[np.clip(idx, 0, len(a) - 1)] + b[j], -np.inf)
    terms = np.where(idx < len(a), terms, -np.inf)
    return terms.max(axis=0, initial=-np.inf)


def slot_bound(geom: _Geometry, regions: list[_Region], st: BoundSettings) -> tuple[float, dict]:
    """Upper bound on the EE of one slot with UAV m in ``regions[m]`` and every power in
    [power_floor, P_max] (module steps 1-5).

    Best-first branch and bound over power boxes, split at the geometric middle of the
    widest range. Boxes are first bounded with a coarse cell tolerance; a resolved box
    popped first is re-bounded with the fine one and pushed back, then (when popped
    first again) with its power grids zoomed, ``zoom_rounds`` times, so the returned value
    is a fully refined bound that no open box exceeds.
    """
    p = geom.params
    problem = _SlotProblem(geom, regions, st)
    m = len(regions)
    root = (np.full(m, st.power_floor_frac * p.p_max_w), np.full(m, p.p_max_w + POWER_TOL_W))
    value, info = problem.box_bound(*root, COARSE_TOL)
    if not np.isfinite(value):
        return value, {"boxes": 1, "inner_solves": problem.inner_calls, "resolved": True}
    heap = [(-value, 0, -1, (info["pl"], root[1]))]  # stage -1: coarse, >= 0: fine + zooms
    counter, boxes = 1, 1
    while True:
        neg, _, stage, (pl, ph) = heapq.heappop(heap)
        open_dims = ph / pl > st.class_ratio
        done = {
            "boxes": boxes,
            "inner_solves": problem.inner_calls,
            "resolved": not open_dims.any(),
        }
        if boxes >= st.max_boxes or (stage == st.zoom_rounds and not open_dims.any()):
            return -neg, done  # the largest bound of any open box
        if not open_dims.any():
            val, _ = problem.box_bound(pl, ph, FINE_TOL, zoom=stage + 1)
            heapq.heappush(heap, (-min(val, -neg), counter, stage + 1, (pl, ph)))
            counter += 1
            continue
        j = int(np.argmax(np.where(open_dims, ph / pl, 0.0)))
        cut = math.sqrt(pl[j] * ph[j])
        for lo, hi in ((pl[j], cut), (cut, ph[j])):
            cpl, cph = pl.copy(), ph.copy()
            cpl[j], cph[j] = lo, hi
            val, info = problem.box_bound(cpl, cph, COARSE_TOL)
            boxes += 1
            if np.isfinite(val):  # else no feasible configuration in the box
                heapq.heappush(heap, (-min(val, -neg), counter, -1, (info["pl"], cph)))
                counter += 1
        if not heap:
            return -np.inf, done
