"""The exact model of ``sca`` under the fixed association, and its power block (numpy only).

Everything here is exact, not a bound: the fixed-association plan EE (SPEC 3-4, paper
eq. 16) that the SCA maximises (:func:`fixed_association_ee`, on a :class:`Fleet`), the
per-iterate numbers the position subproblem's bounds are built from (Wu, Zeng & Zhang
2018 rate-bound terms with the path-loss curvature, Zeng, Xu & Zhang 2019 induced-power
factor, minimum-rate radii, keep-out offsets), the power block, exact Dinkelbach per
slot by numpy bisection, and the records of the SCA loop (:class:`Iterate`,
:class:`Iteration`). The whole-fleet SCA (``baselines/sca.py``, which re-exports these
names), its decomposition (``baselines/sca_blocks.py``) and ``baselines/nlp_blocks.py``
share them; no cvxpy is imported here. The bounds and their proofs are in docs/model.md,
"The SCA baseline".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from uavbench.channel import gain_from_sq_distance, path_loss_derivatives, rate_bps
from uavbench.energy import induced_root, propulsion_power_w
from uavbench.geometry import hull_vertices
from uavbench.methods import Problem
from uavbench.params import SystemParams

DIST_MARGIN_M = 1e-3
"""Threat and separation constraints ask for this much more than the limit, m."""
RATE_MARGIN = 1e-6
"""Relative slack on the minimum-rate path loss (position block) and power (power block)."""


# --- exact model under the fixed association ---------------------------------------------------


@dataclass(frozen=True, eq=False)
class Fleet:
    """The fixed-association data of one problem.

    users (K, 2) m; assignment (K,) UAV of each user; counts (M,) N_m;
    onehot (K, M) association matrix; hulls: per UAV the user indices of the
    vertices of its cluster's convex hull; T slots, M UAVs.
    """

    params: SystemParams
    users: np.ndarray
    assignment: np.ndarray
    counts: np.ndarray
    onehot: np.ndarray
    hulls: tuple[np.ndarray, ...]
    threats: np.ndarray
    threat_radii_m: np.ndarray
    start: np.ndarray
    T: int
    M: int

    @classmethod
    def from_problem(cls, problem: Problem) -> Fleet:
        sc, dep = problem.scenario, problem.deployment
        m = dep.n_uavs
        assignment = np.asarray(dep.assignment, dtype=int)
        hulls = []
        for j in range(m):
            hulls.append(hull_vertices(sc.users, np.flatnonzero(assignment == j)))
        return cls(
            params=sc.params,
            users=np.asarray(sc.users),
            assignment=assignment,
            counts=np.bincount(assignment, minlength=m),
            onehot=np.eye(m)[assignment],
            hulls=tuple(hulls),
            threats=np.asarray(sc.threat_centers_m).reshape(-1, 2),
            threat_radii_m=sc.keep_out_radii_m,
            start=np.asarray(problem.start, dtype=np.float64),
            T=sc.params.n_slots,
            M=m,
        )


def fixed_association_ee(fleet: Fleet, positions: np.ndarray, tx_power_w: np.ndarray):
    """Exact plan EE (SPEC 3-4) under the fixed association, the quantity SCA maximises.

    positions (T+1, M, 2) m, tx_power_w (T, M) W. Returns (ee bit/J, ee_per_slot (T,),
    rates (T, K) bit/s, total power (T,) W). Equal to ``ub.evaluate(...).ee`` whenever
    the evaluator's strongest-signal association coincides with ``fleet.assignment``.
    """
    p = fleet.params
    a = fleet.assignment
    n_user = fleet.counts[a]
    diff = positions[1:, a, :] - fleet.users[None]
    gain = gain_from_sq_distance((diff * diff).sum(axis=-1), p)
    rates = rate_bps(gain, tx_power_w[:, a] / n_user, p.bandwidth_hz / n_user, p)
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=-1) / p.slot_s
    comm = np.where(fleet.counts > 0, tx_power_w, 0.0)
    total = (propulsion_power_w(speeds, p) + comm).sum(axis=1)
    ee_slot = rates.sum(axis=1) / total
    return float(ee_slot.mean()), ee_slot, rates, total


@lru_cache(maxsize=16)
def path_loss_curvature(p: SystemParams) -> float:
    """``kappa >= sup_S d2psi/dS2`` (1/m^4) over the area's distances, with a 2 % margin."""
    x0, x1, y0, y1 = p.area_m
    h = np.linspace(0.0, 1.5 * math.hypot(x1 - x0, y1 - y0), 400_001)
    return 1.02 * max(float(path_loss_derivatives(h * h, p)[2].max()), 0.0)


def induced_factor(step_m: np.ndarray, p: SystemParams) -> np.ndarray:
    """Zeng et al.'s induced-power factor ``y = (sqrt(1 + v^4/(4 v0^4)) - v^2/(2 v0^2))^(1/2)``
    of a step (m) in one slot: the induced power over ``Pi`` (SPEC 4)."""
    return 1.0 / induced_root((step_m / p.slot_s) ** 2, p)


def rate_bound_terms(fleet: Fleet, pos: np.ndarray, tx_power_w: np.ndarray, trust_m: float):
    """Per user-slot bound ``R_k(u_i + delta) >= r0 - 2 a (u_i - q_k)^T delta - b ||delta||^2``.

    pos (T, M, 2) m: the iterate's slot positions ``u_i``; tx_power_w (T, M) W.
    Valid for ``||delta|| <= trust_m`` and tight at ``delta = 0`` (module docstring).
    Returns r0 (T, K) bit/s, a and b (T, K) bit/s/m^2 (both >= 0), diff = u_i - q (T, K, 2) m.
    """
    p = fleet.params
    a_idx = fleet.assignment
    n_user = fleet.counts[a_idx]
    diff = pos[:, a_idx, :] - fleet.users[None]
    s0 = (diff * diff).sum(axis=-1)
    psi, dpsi, _ = path_loss_derivatives(s0, p)
    gamma = tx_power_w[:, a_idx] / (n_user * p.noise_w)  # SNR = gamma / psi
    bw = p.bandwidth_hz / n_user
    r0 = bw * np.log2(1.0 + gamma / psi)
    slope = bw / math.log(2.0) * gamma / (psi * (psi + gamma))  # -dR/dpsi >= 0
    a = slope * dpsi
    b = a + slope * 0.5 * path_loss_curvature(p) * (2.0 * np.sqrt(s0) + trust_m) ** 2
    return r0, a, b, diff


def min_rate_radius(fleet: Fleet, tx_power_w: np.ndarray) -> np.ndarray:
    """(T, M) largest distance h_max (m) at which a user of UAV m still gets R_min; -1 if none.

    Bisection on ``psi(h^2) = (1 - RATE_MARGIN) psi_req``, ``psi_req = gamma / (2^(R_min N/B) - 1)``
    and ``gamma = P_m / (N_m sigma^2)``: psi increases with h, so R_k >= R_min iff h_k <= h_max.
    """
    p = fleet.params
    # a UAV without users (a sensed receding problem, SPEC 11) gives 0 / 0: no radius
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        need = np.expm1(math.log(2.0) * p.r_min_bps * fleet.counts / p.bandwidth_hz)
        target = (1.0 - RATE_MARGIN) * tx_power_w / (fleet.counts * p.noise_w) / need
    target = np.nan_to_num(target, nan=0.0, posinf=np.finfo(float).max)
    x0, x1, y0, y1 = p.area_m
    lo = np.zeros_like(target)
    hi = np.full_like(target, 2.0 * math.hypot(x1 - x0, y1 - y0))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = path_loss_derivatives(mid * mid, p)[0] <= target
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return np.where(path_loss_derivatives(np.zeros(1), p)[0] <= target, lo, -1.0)


def per_uav_max(values: np.ndarray, assignment: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(T, M) the largest of ``values`` (T, K) over each UAV's users; 0 for a UAV with none."""
    out = np.zeros((values.shape[0], len(counts)))
    order = np.argsort(assignment, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    if has.any():
        out[:, has] = np.maximum.reduceat(values[:, order], starts[has], axis=1)
    return out


def keep_out_offset(d2: np.ndarray, limit2: float, rho: float) -> np.ndarray:
    """Right side of the linearised keep-out ``(u_i - g)^T delta >= c`` (threat or
    separation): half of ``r^2 - |u_i - g|^2`` with ``d2 = |u_i - g|^2``, ``limit2 = r^2``.

    The limit r^2 is raised to (r + margin)^2 unless the iterate is inside the margin. A
    right side below -|u_i - g| rho cannot bind in the trust region; it is raised to
    -2 |u_i - g| rho so that inactive rows stay well scaled for the solver."""
    raised = np.clip(d2, limit2, (np.sqrt(limit2) + DIST_MARGIN_M) ** 2)
    return np.maximum(0.5 * (raised - d2), -2.0 * np.sqrt(d2) * rho)


# --- power block: exact Dinkelbach per slot -----------------------------------------------------


def power_block(
    fleet: Fleet, positions: np.ndarray, tx_power_w: np.ndarray, mode: str, iters: int
) -> tuple[np.ndarray, bool]:
    """Best powers (T, M) W for fixed positions (T+1, M, 2): per slot, Dinkelbach on
    ``sum_m f_m(P_m) / (sum_m P_m + C_prop)`` with ``f_m(P) = sum_k (B/N_m) log2(1 + P s_k)``.

    Bounds ``lo <= P <= P_max`` with ``lo`` the minimum-rate power (``mode``). Returns the
    powers and False when ``mode == "hard"`` and some R_min cannot be met at P_max.
    """
    p = fleet.params
    a = fleet.assignment
    n_user = fleet.counts[a]
    diff = positions[1:, a, :] - fleet.users[None]
    psi = path_loss_derivatives((diff * diff).sum(axis=-1), p)[0]
    s = 1.0 / (psi * n_user * p.noise_w)  # (T, K) SNR per W
    bw = p.bandwidth_hz / n_user / math.log(2.0)  # nats -> bits, per user
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=-1) / p.slot_s
    prop = propulsion_power_w(speeds, p).sum(axis=1)  # (T,)
    active = fleet.counts > 0
    hi = np.where(active, p.p_max_w, 0.0) * np.ones_like(tx_power_w)
    with np.errstate(over="ignore"):
        need = np.expm1(math.log(2.0) * p.r_min_bps * fleet.counts / p.bandwidth_hz)
    worst = per_uav_max(psi, fleet.assignment, fleet.counts)
    p_req = (1.0 + 2.0 * RATE_MARGIN) * worst * fleet.counts * p.noise_w * need
    ok = True
    if mode == "off":
        lo = np.zeros_like(hi)
    elif mode == "keep":
        lo = np.minimum(p_req, tx_power_w)
    else:
        ok = bool((p_req <= hi).all())
        lo = np.minimum(p_req, hi)

    def ee(pw):
        num = ((bw * np.log1p(pw[:, a] * s)) @ fleet.onehot).sum(axis=1)
        return num / (np.where(active, pw, 0.0).sum(axis=1) + prop)

    pw = np.clip(tx_power_w, lo, hi)
    lam = ee(pw)
    for _ in range(iters):
        # argmax_P f_m(P) - lam P on [lo, hi]: f_m' is decreasing, bisect f_m'(P) = lam
        lo_b, hi_b = lo.copy(), hi.copy()
        for _ in range(50):
            mid = 0.5 * (lo_b + hi_b)
            grad = (bw * s / (1.0 + mid[:, a] * s)) @ fleet.onehot
            up = grad > lam[:, None]
            lo_b, hi_b = np.where(up, mid, lo_b), np.where(up, hi_b, mid)
        cand = np.where(active, 0.5 * (lo_b + hi_b), 0.0)
        better = ee(cand) > lam
        pw = np.where(better[:, None], cand, pw)
        new = ee(pw)
        if np.all(new - lam <= 1e-12 * np.abs(lam)):
            break
        lam = new
    return pw, ok


# --- position block: the convex subproblem, built once ------------------------------------------


# --- the SCA loop's records -----------------------------------------------------------------


@dataclass
class Iterate:
    """A point of the SCA: positions (T+1, M, 2) m, tx_power_w (T, M) W, its
    fixed-association EE, bit/J, and whether the evaluator finds it feasible (the warm
    start may not be: a receding-horizon solve starts from a measured position). In a
    recovery (``sca.starts_inside``) feasible leaves the threats out and ``depth_m``, the
    summed keep-out depth of slots 1..T (m x slots), judges them; else it is 0."""

    positions: np.ndarray
    tx_power_w: np.ndarray
    ee: float
    feasible: bool = True
    depth_m: float = 0.0
    eval_feasible: bool = False
    """The evaluator's ``Metrics.feasible`` of the plan (the anytime curve's test)."""


@dataclass
class Iteration:
    """One SCA iteration (a position block and a power block), as logged in ``stats["sca"]``."""

    status: str
    """Clarabel's status of the position subproblem."""
    solve_wall_s: float
    solver_s: float | None
    trust_region_m: float
    ee_at_iterate: float
    """Fixed-association EE at the iterate the subproblem linearises, bit/J."""
    surrogate_ee: float | None
    """The subproblem's optimum, bit/J (a lower bound of the EE after the position block)."""
    ee_position_step: float | None = None
    ee_fixed: float | None = None
    """Fixed-association EE after the power block, bit/J."""
    ee_eval: float | None = None
    """The evaluator's EE of the new plan, bit/J."""
    accepted: bool | None = None
