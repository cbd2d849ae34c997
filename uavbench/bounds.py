"""Certified upper bounds on a plan's energy efficiency (docs/model.md, "EE upper bounds").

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
``P_min`` the least propulsion at any airspeed).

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

import heapq
import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.optimize import minimize_scalar

from .channel import gain_from_sq_distance, path_loss_derivatives
from .energy import min_propulsion_power_w
from .evaluator import DIST_TOL_M, POWER_TOL_W
from .settings import check_ints, check_numbers

KINDS = ("single-user", "static", "reachable")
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


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class _Geometry:
    users: np.ndarray
    params: object
    p_min_w: float
    keep_out_centers: np.ndarray
    keep_out_radii: np.ndarray
    near_m: float


@dataclass(frozen=True)
class _Region:
    """Where a UAV can be in a slot: a disc (intersected with the area and the safe set)."""

    center: tuple[float, float]
    radius_m: float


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


def _prefix_sums(rates_desc: np.ndarray) -> np.ndarray:
    """Sums of the first j rates, j = 0..n, along the last axis."""
    zero = np.zeros(rates_desc.shape[:-1] + (1,))
    return np.concatenate([zero, np.cumsum(rates_desc, axis=-1)], axis=-1)


def _take(arr: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.take_along_axis(arr, idx[..., None], axis=-1)[..., 0]


def _best_selection(gains, must, bw3, gam3, r_min, c_lo, c_hi):
    """Largest sum rate of between c_lo and c_hi users, every one at R_min, that includes
    every ``must`` user, when the users' gains are ``gains`` (nb, n). Rates are
    nonnegative and ordered by gain for every (power, count): the must users plus the
    strongest others, as many as allowed; -inf when impossible. Shapes (nb, Q, R)."""
    nb, n = gains.shape
    shape = (nb,) + np.broadcast_shapes(np.shape(gam3)[1:3], np.shape(c_lo))
    lo, hi = np.broadcast_to(c_lo, shape), np.broadcast_to(c_hi, shape)
    if n == 0:
        return np.where(lo == 0, 0.0, -np.inf)
    order = np.argsort(np.where(must, -np.inf, -gains), axis=1, kind="stable")
    g_ord = np.take_along_axis(gains, order, axis=1)
    must_ord = np.take_along_axis(must, order, axis=1)[:, None, None, :]
    rates = _rate(g_ord[:, None, None, :], bw3, gam3)
    ok = rates >= r_min
    n_must = must.sum(axis=1).reshape(nb, 1, 1)
    must_ok = (ok | ~must_ord).all(axis=-1)
    eligible = n_must + (ok & ~must_ord).sum(axis=-1)
    total = _take(_prefix_sums(rates), np.minimum(hi, eligible))
    feasible = must_ok & (n_must <= hi) & (eligible >= lo)
    return np.where(feasible, total, -np.inf)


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
    qf, qc = geom.users[forced], geom.users[contested]
    n_f = len(forced)
    force = None
    if p_low_w > 0 and rival_w is not None:
        others = np.setdiff1d(np.arange(len(geom.users)), np.concatenate([forced, contested]))
        force = (p_low_w, rival_w[contested], geom.users[others], rival_w[others])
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
    every N in the range is below it."""
    p = geom.params
    valid, centre_ok = _cell_validity(geom, region, cx, cy, a)
    rho = a * math.sqrt(2.0)

    def distances(points):
        dx = points[None, :, 0] - cx[:, None]
        dy = points[None, :, 1] - cy[:, None]
        near_x = np.maximum(np.abs(dx) - a[:, None], 0.0)
        near_y = np.maximum(np.abs(dy) - a[:, None], 0.0)
        return dx, dy, dx * dx + dy * dy, near_x * near_x + near_y * near_y

    g = (len(cx), 1, 1)
    bw3, gam3, lam3 = bw[None, None, :, None], gamma[None, :, :, None], lam[None]
    # forced users: second-order model for the far ones, exact best rate for the near ones
    dx, dy, s_c, s_min = distances(qf)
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
    dx2, dy2, s_c2, s_min2 = distances(qc)
    must_cell = must_centre = np.zeros(s_c2.shape, dtype=bool)
    if force is not None:
        p_low, rival_c, q_out, rival_out = force
        far_sq = lambda ddx, ddy: (np.abs(ddx) + a[:, None]) ** 2 + (np.abs(ddy) + a[:, None]) ** 2  # noqa: E731
        must_cell = gain_from_sq_distance(far_sq(dx2, dy2), p) * p_low > rival_c[None]
        must_centre = gain_from_sq_distance(s_c2, p) * p_low > rival_c[None]
        if len(q_out):  # a user that is not this UAV's candidate cannot be handed to it
            ox, oy, o_c, _ = distances(q_out)
            valid &= ~(gain_from_sq_distance(far_sq(ox, oy), p) * p_low > rival_out[None]).any(1)
            centre_ok &= ~(gain_from_sq_distance(o_c, p) * p_low > rival_out[None]).any(1)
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
        users = geom.users
        d_lo, d_hi = [], []
        for r in regions:
            d = np.linalg.norm(users - np.asarray(r.center), axis=1)
            d_lo.append(np.maximum(d - r.radius_m, 0.0))
            d_hi.append(d + r.radius_m)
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
    out = np.full(min(len(a) + len(b) - 1, k + 1), -np.inf)
    for j in np.flatnonzero(np.isfinite(b)):
        seg = a[: len(out) - j]
        out[j : j + len(seg)] = np.maximum(out[j : j + len(seg)], seg + b[j])
    return out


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
    """:func:`slot_bound` of every slot group, in order; the largest discs (the slowest)
    go first to a process pool when ``n_workers`` > 1."""
    out: list = [None] * len(regions)
    if n_workers == 1:
        for i, reg in enumerate(regions):
            out[i] = slot_bound(geom, reg, st)
            if progress is not None:
                progress(i + 1, len(regions))
        return out
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx) as pool:
        futures = {
            pool.submit(slot_bound, geom, regions[i], st): i for i in reversed(range(len(regions)))
        }
        for done, fut in enumerate(as_completed(futures), start=1):
            out[futures[fut]] = fut.result()
            if progress is not None:
                progress(done, len(regions))
    return out


def covers(bound: Bound, plan, metrics) -> bool:
    """True when ``bound`` is certified for ``plan`` (with its evaluator ``metrics``).

    single-user: every plan. static and reachable: feasible plans that start from the
    bound's start and whose every transmit power is at least the power floor.
    """
    return covers_facts(
        bound.to_dict(), plan.positions[0], float(np.min(plan.tx_power_w)), metrics.feasible
    )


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
