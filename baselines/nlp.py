"""``nlp``: the whole episode as one smooth NLP under a fixed association, CasADi Opti + IPOPT.

Variables (scaled): ``x, y`` (T, M) offsets of ``positions[1:]`` from the start
in km, ``pn`` (T, M) = ``tx_power_w / P_max``. Objective: maximise the plan EE
of SPEC 4 (paper eq. 16) directly, with SPEC 2-4 from the evaluator's own
channel and propulsion functions in casadi arithmetic. Constraints: SPEC 6 in
smooth normalised form with a 1 mm margin, and R_min on each UAV's hull users.
Round 1 uses the deployment's clusters; each further round re-associates by the
evaluator's rule on the last accepted plan. Warm start: ``loiter``. With
``n_starts`` > 1 (multi-start) the rounds are repeated from further starts: the loiter
circles with each UAV's offset from its start scaled by a factor drawn from U(0.25, 1.5)
and each power by U(0.6, 1), from the method seed; the best accepted plan over every start
is kept.

Returns the best plan the evaluator finds feasible (zero dynamics and safety violations,
no more rate violations than the warm start): the best accepted round, or the warm start
when it is itself feasible and scores higher, or when nothing was accepted. A start
inside a keep-out (a closed-loop re-solve) makes the threat rows soft and ranks plans by
their depth in the keep-outs first (docs/model.md, closed-loop track). A failed solve is
recorded in the stats, never raised. Settings: :class:`NLPSettings`. The design, its
decisions and what limits it at paper size are in docs/model.md, "The NLP baseline"; its
anytime curve (a point per IPOPT iteration, ``baselines/nlp_anytime.py``) in docs/usage.md.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from functools import partial
from typing import ClassVar

import casadi as ca
import numpy as np

from uavbench.baselines.nlp_anytime import IpoptIterates, NlpCurve
from uavbench.channel import gain_from_sq_distance, rate_bps
from uavbench.closedloop import FLOP_PER_LINK, MpcController
from uavbench.energy import propulsion_power_w
from uavbench.evaluator import DIST_TOL_M, evaluate
from uavbench.geometry import hull_vertices, keep_out_depth_m
from uavbench.mathops import casadi_ops
from uavbench.methods import (
    MethodSpec,
    Problem,
    Solution,
    check_accel_margin,
    decomposable_memory_bytes,
)
from uavbench.plan import Plan
from uavbench.progress import progress_bar
from uavbench.settings import (
    CLUSTERINGS,
    SettingsError,
    check_bools,
    check_choice,
    check_ints,
    check_numbers,
)
from uavbench.spaces import Choice, LogUniform
from uavbench.subproblems import EXECUTORS
from uavbench.trajectories import WARM_STARTS, warm_plan

POS_SCALE_M = 1000.0
"""Unit of the position variables (km), m."""
EE_SCALE_BIT_PER_J = 1e6
"""Unit of the objective (E_max of SPEC 7), bit/J."""
MARGIN_M = 1e-3
"""Extra clearance on the threat, separation and area constraints, m."""
EPS_H2_M2 = 1e-6
"""Added to h^2 under the square root of the elevation angle (smooth at h = 0), m^2."""
ACCEL_MARGIN_M = 3e-3
"""The change of move between slots is kept this far below a_max dt^2 (it absorbs the step
repair, which moves a step by at most REPAIR_STEP_M), m."""
REPAIR_STEP_M = 1e-3
"""Largest speed excess per step that is repaired instead of rejected, m."""
IPOPT_OPTIONS = {"print_level": 0, "sb": "yes"}
"""Fixed IPOPT options; max_iter, tol and max_wall_time come from the settings."""
SLACK_PENALTY = 10.0
"""Recovery (a start inside a keep-out, SPEC 11): Mbit/J added to the minimised -EE per
metre of threat slack per (slot, UAV, threat); the slack s of ``d^2 / R^2 + s >= 1`` is
about 2 (R - d) / R, so it costs SLACK_PENALTY R s / 2, far above any EE gain of a metre."""
DEPTH_TOL_M = 1e-6
"""Recovery: plans whose summed keep-out depths (m x slots) differ by more than this are
ranked by depth, else by EE."""


# --------------------------------------------------------------------------- model


def fixed_association(problem: Problem) -> np.ndarray:
    """(T, K) serving UAV of every user-slot: the deployment's clusters (SPEC 8)."""
    t = problem.scenario.params.n_slots
    return np.broadcast_to(problem.deployment.assignment, (t, problem.scenario.n_users)).copy()


@dataclass(frozen=True)
class Model:
    """The NLP's smooth model of SPEC 2-4 under a fixed association, as casadi Functions.

    Inputs of both, each (T, M): ``x``, ``y`` position offsets from the start in
    POS_SCALE_M, ``pn`` = tx_power_w / P_max.

    * ``rates(x, y, pn) -> (s, rate_ratio)``: s (T, M) sum rate of each UAV's
      users / B; rate_ratio (T, K) R_k / R_min (SPEC 3).
    * ``power(x, y, pn) -> (c, step_ratio)``: c (T, M) consumption
      C_m = P_m + P(v_m) in W, with P_m = 0 for a UAV without users (SPEC 4);
      step_ratio (T, M) ||step||^2 / (V_max dt)^2 (SPEC 6).

    Slot EE (bit/J) is ``bandwidth_hz * sum_m s / sum_m c`` (:meth:`ee`).
    """

    rates: ca.Function
    power: ca.Function
    bandwidth_hz: float

    def ee(self, s, c):
        """(T, 1) slot EE in bit/J from s and c, each (T, M) (casadi types)."""
        return self.bandwidth_hz * ca.sum2(s) / ca.sum2(c)

    def slot_ee(self, x, y, pn):
        """(T, 1) slot EE in bit/J of scaled variables (casadi types)."""
        return self.ee(self.rates(x, y, pn)[0], self.power(x, y, pn)[0])


def model_function(problem: Problem, association: np.ndarray, eps_speed_mps: float) -> Model:
    """The :class:`Model` of ``problem`` with users served as ``association`` (T, K) says."""
    sc, p = problem.scenario, problem.scenario.params
    t, m, k = p.n_slots, problem.n_uavs, sc.n_users
    assoc = np.asarray(association, dtype=np.int64)
    counts = np.stack([(assoc == j).sum(axis=1) for j in range(m)], axis=1)  # (T, M)
    n_user = np.take_along_axis(counts, assoc, axis=1).astype(np.float64)  # (T, K)
    gather = (np.arange(t)[:, None] + t * assoc).flatten(order="F").tolist()

    x, y, pn = (ca.MX.sym(name, t, m) for name in ("x", "y", "pn"))
    px = ca.DM(np.tile(problem.start[:, 0], (t, 1))) + POS_SCALE_M * x  # (T, M) m
    py = ca.DM(np.tile(problem.start[:, 1], (t, 1))) + POS_SCALE_M * y

    def served(v):  # (T, M) -> (T, K): the value of each user's serving UAV, one MX node
        return ca.reshape(v.nz[gather], t, k)

    qx = ca.DM(np.tile(sc.users[:, 0], (t, 1)))
    qy = ca.DM(np.tile(sc.users[:, 1], (t, 1)))
    rate = user_rate(served(px), served(py), served(pn), qx, qy, ca.DM(n_user), p)  # (T, K)
    uav_rate = ca.horzcat(
        *[ca.sum2(rate * ca.sparsify(ca.DM((assoc == j).astype(np.float64)))) for j in range(m)]
    )  # (T, M) bit/s
    rates = ca.Function(
        "nlp_rates",
        [x, y, pn],
        [uav_rate / p.bandwidth_hz, rate / p.r_min_bps],
        ["x", "y", "pn"],
        ["s", "rate_ratio"],
    )

    # Propulsion of SPEC 4 with the smooth speed sqrt(v^2 + eps^2).
    zero = ca.DM.zeros(1, m)
    sx = x - ca.vertcat(zero, x[: t - 1, :])
    sy = y - ca.vertcat(zero, y[: t - 1, :])
    step2 = POS_SCALE_M**2 * (sx * sx + sy * sy)  # (T, M) m^2
    speed = ca.sqrt(step2 / p.slot_s**2 + eps_speed_mps**2)
    propulsion = propulsion_power_w(speed, p, casadi_ops())
    comm = p.p_max_w * pn * ca.DM((counts > 0).astype(np.float64))  # no users: P_m = 0
    power = ca.Function(
        "nlp_power",
        [x, y, pn],
        [comm + propulsion, step2 / p.max_step_m**2],
        ["x", "y", "pn"],
        ["c", "step_ratio"],
    )
    return Model(rates, power, p.bandwidth_hz)


def user_rate(ux, uy, pn, qx, qy, n, p):
    """Rate R = B/N log2(1 + g P / N / sigma^2) of SPEC 2-3, elementwise, bit/s.

    ux, uy: serving UAV position, m; pn: its power / P_max; qx, qy: user, m;
    n: users of the serving UAV. The gain and rate are the evaluator's own
    functions in casadi arithmetic; ``EPS_H2_M2`` keeps the elevation angle
    differentiable directly above a user.
    """
    ops = casadi_ops()
    h2 = (ux - qx) ** 2 + (uy - qy) ** 2 + EPS_H2_M2
    gain = gain_from_sq_distance(h2, p, ops)
    return rate_bps(gain, (p.p_max_w * pn) / n, p.bandwidth_hz / n, p, ops)


def rate_critical(problem: Problem, association: np.ndarray) -> list[int]:
    """Column-major indices into the (T, K) rate block of the user-slots that need R >= R_min.

    All users of one UAV-slot share N and P_m, and g is strictly decreasing in
    the horizontal distance h (SPEC 2: both d and the mean excess loss grow
    with h), so the weakest user is the one farthest from the UAV. Wherever the
    UAV is, the farthest point of a set is a vertex of its convex hull, so the
    hull vertices of each UAV-slot's user set carry the whole constraint: an
    exact reduction from T*K constraints to T * (hull sizes).
    """
    users, t = problem.scenario.users, association.shape[0]
    hulls: dict[bytes, np.ndarray] = {}  # the association is usually constant over slots
    index = []
    for s in range(t):
        for j in range(problem.n_uavs):
            members = np.flatnonzero(association[s] == j)
            key = members.tobytes()
            if key not in hulls:
                hulls[key] = hull_vertices(users, members)
            index.append(s + t * hulls[key])
    return sorted(int(i) for i in np.concatenate(index)) if index else []


def plan_to_scaled(problem: Problem, plan: Plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A plan as the NLP's scaled variables (x, y, pn), each (T, M)."""
    offset = (plan.positions[1:] - problem.start[None]) / POS_SCALE_M
    return offset[..., 0], offset[..., 1], plan.tx_power_w / problem.scenario.params.p_max_w


def internal_ee(
    problem: Problem, plan: Plan, association: np.ndarray | None = None, eps_speed_mps: float = 1e-3
) -> np.ndarray:
    """(T,) slot EE of ``plan`` in bit/J as the NLP's casadi model computes it.

    ``association`` (T, K) defaults to the deployment's clusters. Equal to the
    evaluator's ``ee_per_slot`` when the evaluator's association is the same.
    """
    assoc = fixed_association(problem) if association is None else association
    model = model_function(problem, assoc, eps_speed_mps)
    return np.asarray(model.slot_ee(*plan_to_scaled(problem, plan))).reshape(-1)


# --------------------------------------------------------------------------- NLP


@dataclass
class BuiltNlp:
    """One built NLP: its solver function, model and build time.

    ``solver(x0, y0, pn0) -> (x, y, pn, objective)`` runs IPOPT from an initial
    guess of the scaled variables, each (T, M); ``solver.stats()`` describes the
    last run; ``iterates`` is its per-iteration hook (the anytime curve).
    """

    solver: ca.Function
    model: Model
    build_s: float
    iterates: object = None


def threat_constraints(opti, px, py, problem: Problem, soft: bool):
    """SPEC 6 threats ``|u - g|^2 / (r + d_safe + margin)^2 >= 1`` on ``opti`` for the
    positions px, py (T, M) m; with ``soft`` (a recovery) each row gets a slack s >= 0.
    Returns the slacks' penalty in the objective's unit (0 unless ``soft``)."""
    sc, p = problem.scenario, problem.scenario.params
    penalty = 0.0
    for (cx, cy), radius in zip(sc.threat_centers_m, sc.threat_radii_m, strict=True):
        keep_out = (radius + p.d_safe_m + MARGIN_M) ** 2
        ratio = ca.vec(((px - cx) ** 2 + (py - cy) ** 2) / keep_out)
        if soft:
            slack = opti.variable(ratio.shape[0])
            opti.subject_to(slack >= 0.0)
            ratio = ratio + slack
            penalty = penalty + SLACK_PENALTY * 0.5 * np.sqrt(keep_out) * ca.sum1(slack)
        opti.subject_to(ratio >= 1.0)
    return penalty


def starts_inside(problem: Problem) -> bool:
    """A UAV starts inside a keep-out (beyond the evaluator's tolerance): no plan is safe,
    and the NLP recovers (soft threat rows, plans ranked by depth; docs/model.md)."""
    return _depth_m(problem, problem.start[None]) > 0.0


def _depth_m(problem: Problem, points_m: np.ndarray) -> float:
    """Summed keep-out depth of ``points_m`` (..., 2), m (x slots for a plan's slots)."""
    sc = problem.scenario
    depth = keep_out_depth_m(points_m, sc.threat_centers_m, sc.keep_out_radii_m, DIST_TOL_M)
    return float(depth.sum())


def _ranks_above(met, depth_m: float, other_met, other_depth_m: float) -> bool:
    """Plan (met, depth) ranks above the other: less keep-out depth (by DEPTH_TOL_M), or
    about as deep and a higher evaluator EE (without a recovery both depths are 0)."""
    if depth_m < other_depth_m - DEPTH_TOL_M:
        return True
    return depth_m <= other_depth_m + DEPTH_TOL_M and met.ee > other_met.ee


def build_nlp(
    problem: Problem, association: np.ndarray, settings: NLPSettings, soft_threats: bool = False
) -> BuiltNlp:
    """The whole-horizon NLP of the module docstring under ``association`` (T, K); with
    ``soft_threats`` (a recovery) the threat rows are soft (:func:`threat_constraints`)."""
    t0 = time.perf_counter()
    p = problem.scenario.params
    t, m = p.n_slots, problem.n_uavs
    model = model_function(problem, association, settings.eps_speed)
    opti = ca.Opti()
    x, y, pn = opti.variable(t, m), opti.variable(t, m), opti.variable(t, m)
    s, rate_ratio = model.rates(x, y, pn)
    c, step_ratio = model.power(x, y, pn)
    objective = -ca.sum1(model.ee(s, c)) / (t * EE_SCALE_BIT_PER_J)
    opti.minimize(objective)

    opti.subject_to(ca.vec(step_ratio) <= 1.0)  # speed
    if p.max_step_change_m is not None and t > 1:  # acceleration (SPEC 10)
        zero = ca.DM.zeros(1, m)
        sx, sy = x - ca.vertcat(zero, x[: t - 1, :]), y - ca.vertcat(zero, y[: t - 1, :])
        ax, ay = sx[1:, :] - sx[: t - 1, :], sy[1:, :] - sy[: t - 1, :]
        limit = (p.max_step_change_m - ACCEL_MARGIN_M) / POS_SCALE_M
        opti.subject_to(ca.vec(ax * ax + ay * ay) / limit**2 <= 1.0)
    px = ca.DM(np.tile(problem.start[:, 0], (t, 1))) + POS_SCALE_M * x  # (T, M) m
    py = ca.DM(np.tile(problem.start[:, 1], (t, 1))) + POS_SCALE_M * y
    if soft_threats:  # a recovery: the exact penalty of the threat slacks
        opti.minimize(objective + threat_constraints(opti, px, py, problem, True))
    else:
        threat_constraints(opti, px, py, problem, False)
    for i in range(m):
        for j in range(i + 1, m):
            d2 = (px[:, i] - px[:, j]) ** 2 + (py[:, i] - py[:, j]) ** 2
            opti.subject_to(d2 / (p.d_min_m + MARGIN_M) ** 2 >= 1.0)
    x0, x1, y0, y1 = p.area_m
    lo = (np.array([x0, y0]) + MARGIN_M - problem.start) / POS_SCALE_M  # (M, 2)
    hi = (np.array([x1, y1]) - MARGIN_M - problem.start) / POS_SCALE_M
    opti.subject_to(opti.bounded(np.tile(lo[:, 0], (t, 1)), x, np.tile(hi[:, 0], (t, 1))))
    opti.subject_to(opti.bounded(np.tile(lo[:, 1], (t, 1)), y, np.tile(hi[:, 1], (t, 1))))
    has_users = np.stack([(association == j).any(axis=1) for j in range(m)], axis=1)
    opti.subject_to(opti.bounded(0.0, ca.vec(pn), ca.vec(ca.DM(has_users.astype(float)))))
    critical = rate_critical(problem, association)
    if settings.rate_constraints and critical:
        opti.subject_to(ca.vec(rate_ratio)[critical] >= 1.0)

    iterates = IpoptIterates(opti.nx, opti.ng, opti.np)  # never changes the solve
    opti.solver(
        "ipopt",
        {"print_time": False, "expand": False, "iteration_callback": iterates},
        {
            **IPOPT_OPTIONS,
            "max_iter": settings.max_iter,
            "tol": float(settings.tol),
            "max_wall_time": float(settings.max_wall_s),
        },
    )
    solver = opti.to_function(
        "nlp_solve",
        [x, y, pn],
        [x, y, pn, objective],
        ["x0", "y0", "pn0"],
        ["x", "y", "pn", "objective"],
    )
    return BuiltNlp(solver, model, time.perf_counter() - t0, iterates)


def solve_nlp(nlp: BuiltNlp, init: tuple[np.ndarray, np.ndarray, np.ndarray]) -> dict:
    """Run IPOPT from ``init`` (scaled x, y, pn, each (T, M)); never raises.

    Returns IPOPT's final iterate (``values``, scaled, or None if CasADi raised),
    ``return_status``, ``success``, ``iterations``, ``objective``, ``solve_s`` and
    ``function_evals`` (CasADi's ``n_call_nlp_*`` counters: f, g, grad_f, jac_g, hess_l).
    """
    t0 = time.perf_counter()
    try:
        out = nlp.solver(*init)
    except RuntimeError as exc:  # e.g. a NaN in a derivative: no iterate to keep
        return {
            "values": None,
            "return_status": f"error: {str(exc).splitlines()[0]}",
            "success": False,
            "iterations": 0,
            "objective": None,
            "solve_s": time.perf_counter() - t0,
            "function_evals": {},
        }
    solve_s = time.perf_counter() - t0
    stats, shape, pre = nlp.solver.stats(), init[0].shape, "n_call_nlp_"
    return {
        "values": tuple(np.asarray(v, dtype=np.float64).reshape(shape) for v in out[:3]),
        "return_status": str(stats.get("return_status", "unknown")),
        "success": bool(stats.get("success", False)),
        "iterations": int(stats.get("iter_count", 0)),
        "objective": float(out[3]),
        "solve_s": solve_s,
        "function_evals": {
            k.removeprefix(pre): int(v) for k, v in stats.items() if k.startswith(pre)
        },
    }


def repair(problem: Problem, values) -> tuple[Plan, dict]:
    """Plan from scaled NLP values, with the documented repairs and their counts.

    Powers are clipped into [0, P_max]. Slot by slot, a step longer than
    V_max dt by at most REPAIR_STEP_M is scaled to exactly V_max dt; the next
    step is then measured from the repaired position. Larger excesses are left
    for the evaluator to reject.
    """
    p = problem.scenario.params
    x, y, pn = values
    power = pn * p.p_max_w
    clipped = int(((power < 0.0) | (power > p.p_max_w)).sum())
    power = np.clip(power, 0.0, p.p_max_w)
    raw = problem.start[None] + POS_SCALE_M * np.stack([x, y], axis=-1)  # (T, M, 2)
    positions = np.empty((p.n_slots + 1, problem.n_uavs, 2))
    positions[0] = problem.start
    scaled = 0
    for t in range(p.n_slots):
        step = raw[t] - positions[t]
        length = np.linalg.norm(step, axis=1)
        fix = (length > p.max_step_m) & (length <= p.max_step_m + REPAIR_STEP_M)
        step[fix] *= (p.max_step_m / length[fix])[:, None]
        scaled += int(fix.sum())
        positions[t + 1] = positions[t] + step
    fixes = {"power_clipped": clipped, "steps_scaled": scaled}
    return Plan(positions=positions, tx_power_w=power), fixes


# --------------------------------------------------------------------------- method


@dataclass
class Round:
    """One outer round: associate, build, solve, repair, judge (JSON-ready via asdict)."""

    return_status: str
    success: bool
    iterations: int
    objective: float | None
    solve_s: float
    build_s: float
    function_evals: dict
    reassociated_user_slots: int
    accepted: bool = False
    rejected_because: str = ""
    internal_ee: float | None = None
    """Model EE (bit/J) of the repaired plan under the round's association."""
    evaluator_ee: float | None = None
    repairs: dict = field(default_factory=dict)
    start: int = 0
    """Which start of the multi-start the round belongs to (0: the warm start)."""


def _judge(met, warm_met, depth_m: float | None = None, warm_depth_m: float = 0.0) -> list[str]:
    """Why an evaluated plan is not feasible by the evaluator's checks (empty: it is). In a
    recovery (``depth_m``, its summed keep-out depth) threat slots are allowed, but no
    deeper than the warm start's ``warm_depth_m``."""
    reasons = []
    if met.dynamics_violations:
        reasons.append(f"{met.dynamics_violations} dynamics violations")
    if depth_m is None and met.safety_violation_slots:
        reasons.append(f"{met.safety_violation_slots} safety-violation slots")
    if depth_m is not None and (met.collision_slots or met.bounds_slots):
        reasons.append(f"{met.collision_slots} collision, {met.bounds_slots} bounds slots")
    if depth_m is not None and depth_m > warm_depth_m + DEPTH_TOL_M:
        reasons.append(f"keep-out depth {depth_m:.6g} m, deeper than the warm start's")
    if met.rate_violations > warm_met.rate_violations:
        reasons.append(
            f"{met.rate_violations} rate-violating user-slots, more than the "
            f"warm start's {warm_met.rate_violations}"
        )
    return reasons


def run_round(
    problem: Problem,
    association: np.ndarray,
    init,
    settings: NLPSettings,
    warm_met,
    changed: int,
    curve,
    warm_depth_m: float | None = None,
):
    """Build and solve the NLP under ``association`` from ``init``; repair and judge its
    iterate (``curve``: the anytime curve, ``nlp_anytime.NlpCurve``; ``warm_depth_m``: a
    recovery, the warm start's keep-out depth). Returns the :class:`Round`, and the plan with
    its evaluator metrics when the round is accepted (else None, None)."""
    recovering = warm_depth_m is not None
    nlp = build_nlp(problem, association, settings, soft_threats=recovering)
    curve.watch(nlp, problem)
    res = solve_nlp(nlp, init)
    head = (res[k] for k in ("return_status", "success", "iterations", "objective", "solve_s"))
    rnd = Round(*head, nlp.build_s, res["function_evals"], changed)
    if res["values"] is None:
        rnd.rejected_because = "no iterate"
        return rnd, None, None
    plan, rnd.repairs = repair(problem, res["values"])
    met = evaluate(problem.scenario, plan)
    curve.scored(met)
    rnd.internal_ee = float(np.asarray(nlp.model.slot_ee(*plan_to_scaled(problem, plan))).mean())
    rnd.evaluator_ee = float(met.ee)
    depth = _depth_m(problem, plan.positions[1:]) if recovering else None
    reasons = _judge(met, warm_met, depth, warm_depth_m or 0.0)
    rnd.accepted, rnd.rejected_because = not reasons, "; ".join(reasons)
    return (rnd, plan, met) if rnd.accepted else (rnd, None, None)


def _solve(problem: Problem, settings: NLPSettings, seed: int, iterates: bool = True) -> Solution:
    """Outer rounds of :func:`run_round` from each start, re-associating on each accepted
    plan, then the best feasible plan visited (module docstring); ``iterates``: a point of
    the anytime curve per IPOPT iteration. With ``block_uavs > 0``, the decomposed NLP of
    ``baselines/nlp_blocks.py``."""
    check_accel_margin("nlp", problem.scenario.params, ACCEL_MARGIN_M)
    if settings.block_uavs:
        from uavbench.baselines.nlp_blocks import solve_nlp_blocks

        return solve_nlp_blocks(problem, settings, seed)
    curve = NlpCurve(iterates)
    warm = warm_plan(problem, settings.warm_start)
    warm_met = evaluate(problem.scenario, warm)
    curve.scored(warm_met)
    recovering = starts_inside(problem)
    warm_depth = _depth_m(problem, warm.positions[1:]) if recovering else None
    rounds, best = [], None
    bar = progress_bar(settings.outer_rounds * settings.n_starts, "nlp (IPOPT solves)", "rounds")
    for k, start_plan in enumerate(multi_starts(problem, warm, settings.n_starts, seed)):
        association, init = fixed_association(problem), plan_to_scaled(problem, start_plan)
        changed = 0
        for _ in range(settings.outer_rounds):
            rnd, plan, met = run_round(
                problem, association, init, settings, warm_met, changed, curve, warm_depth
            )
            rnd.start = k
            rounds.append(rnd)
            bar.update()
            if plan is None:
                break  # an infeasible plan is no basis for the next association
            depth = _depth_m(problem, plan.positions[1:]) if recovering else 0.0
            if best is None or _ranks_above(met, depth, best[1], best[3]):
                best = (len(rounds) - 1, met, plan, depth)
            new_association = np.asarray(met.association)
            changed = int((new_association != association).sum())
            if changed == 0:
                break
            association, init = new_association, plan_to_scaled(problem, plan)
    bar.close()
    return _solution(problem, settings, (warm, warm_met, warm_depth), rounds, best, curve)


def multi_starts(problem: Problem, warm: Plan, n_starts: int, seed: int) -> list[Plan]:
    """The warm start and ``n_starts - 1`` perturbed copies (module docstring), seeded."""
    rng = np.random.default_rng([seed, 7])
    p = problem.scenario.params
    starts = [warm]
    for _ in range(n_starts - 1):
        scale = rng.uniform(0.25, 1.5, size=problem.n_uavs)
        offset = (warm.positions - warm.positions[0]) * scale[None, :, None]
        power = warm.tx_power_w * rng.uniform(0.6, 1.0, size=warm.tx_power_w.shape)
        starts.append(
            Plan(positions=warm.positions[0] + offset, tx_power_w=np.minimum(power, p.p_max_w))
        )
    return starts


def _solution(problem, settings, warm_start, rounds: list[Round], best, curve) -> Solution:
    """The returned plan (the best accepted round, or the warm start when it is feasible
    and ranks higher, or when nothing was accepted) and the stats of the module
    docstring. ``warm_start``: the warm plan, its metrics and (a recovery) its depth;
    ``curve``: the run's ``nlp_anytime.NlpCurve``."""
    warm, warm_met, warm_depth = warm_start
    warm_ok = not _judge(warm_met, warm_met, warm_depth, warm_depth or 0.0)  # may be unsafe
    beats_warm = best is not None and (
        _ranks_above(best[1], best[3], warm_met, warm_depth or 0.0) or not warm_ok
    )
    if beats_warm:
        r, _, plan, _ = best
        chosen, kept = f"round {r + 1}", rounds[r]
        objective, model_ee, fixes = kept.objective, kept.internal_ee, kept.repairs
    else:
        plan, chosen, fixes, objective = warm, "warm_start", {}, None
        model_ee = float(internal_ee(problem, warm, eps_speed_mps=settings.eps_speed).mean())
    last = rounds[-1]
    build_s = sum(x.build_s for x in rounds)
    ops = {"ipopt_iterations": sum(x.iterations for x in rounds)}
    for x in rounds:
        for name, count in x.function_evals.items():
            ops[f"evals_{name}"] = ops.get(f"evals_{name}", 0) + count
    stats = {
        "status": last.return_status,
        "return_status": last.return_status,
        "success": last.success,
        "iterations": ops["ipopt_iterations"],
        "build_s": build_s,
        "solve_s": sum(x.solve_s for x in rounds),
        "objective": objective,
        "internal_ee": model_ee,
        "warm_start_ee": float(warm_met.ee),
        "beats_warm_start": beats_warm,
        "warm_start_feasible": warm_ok,
        "fallback": best is None,
        "chosen": chosen,
        "repairs": {"power_clipped": 0, "steps_scaled": 0, **fixes},
        "rounds": [asdict(x) for x in rounds],
        **curve.stats(),
    }
    if warm_depth is not None:  # a recovery: how deep in the keep-outs the plan still is
        stats["keep_out_depth_m"] = _depth_m(problem, plan.positions[1:])
    return Solution(plan, stats, offline_s=build_s, online_s=stats["solve_s"], op_counts=ops)


@dataclass(frozen=True)
class NLPSettings:
    """Every setting of one NLP run; defaults are the ``paper`` budget."""

    method_name: ClassVar[str] = "nlp"
    max_iter: int = 1000
    """IPOPT iterations per outer round."""
    outer_rounds: int = 3
    """Association rounds (re-associate on the last accepted plan, rebuild, re-solve)."""
    n_starts: int = 1
    """Multi-start: starts of the rounds, the loiter warm start first (module docstring)."""
    tol: float = 1e-6
    """IPOPT's ``tol``."""
    eps_speed: float = 1e-3
    """Smoothing speed of P(v), m/s: v = sqrt(||step||^2 / dt^2 + eps^2)."""
    rate_constraints: bool = True
    """Impose R_k >= R_min on the user-slots that can be the weakest of their UAV."""
    max_wall_s: float = 1e5
    """IPOPT's ``max_wall_time`` per round, s: a safety net only, far above what
    ``max_iter`` allows (results would depend on the machine's load if it ever bound; the
    old 600 s was within reach of a paper-size solve on a busy machine)."""
    mpc_horizon: int = 20
    """Closed-loop track (``controller: replan``): slots of each receding-horizon solve."""
    mpc_every: int = 10
    """Closed-loop track: re-solve every this many slots."""
    clustering: str = "takm"
    """Deployment (start and round-1 association): takm | ckm."""
    warm_start: str = "loiter"
    """loiter | hover: the plan the NLP starts from (hover: the deployment's starts, at
    P_max)."""
    block_uavs: int = 0
    """0: the whole-horizon NLP above; n > 0: the decomposition into independent IPOPT
    subproblems of n UAVs each under per-slot Dinkelbach weights and a trust region
    (``baselines/nlp_blocks.py``), which scales to city fleets."""
    block_iters: int = 10
    """Decomposition: iterations (every block solved once, then the acceptance test)."""
    trust_region_m: float = 20.0
    """Decomposition: the largest move of one UAV-slot per iteration, m (halved after a
    rejected step)."""
    workers: int = 1
    """Decomposition: processes (or Ray actors) solving the blocks; the result does not
    depend on it."""
    executor: str = "local"
    """Decomposition: local (processes; in process when workers = 1) | ray (actors)."""

    def __post_init__(self) -> None:
        check_ints(self, "max_iter", "outer_rounds", "n_starts", "mpc_horizon", "mpc_every")
        check_ints(self, "block_iters", "workers")
        check_ints(self, "block_uavs", minimum=0)
        check_numbers(self, "trust_region_m", low=0.0, low_open=True)
        check_choice(self, "warm_start", WARM_STARTS)
        check_choice(self, "executor", EXECUTORS)
        if self.mpc_every > self.mpc_horizon:
            raise SettingsError(
                f"{self.method_name}: mpc_every ({self.mpc_every}) must be <= mpc_horizon "
                f"({self.mpc_horizon}): a re-solve must come before the last plan runs out"
            )
        check_numbers(self, "tol", "eps_speed", "max_wall_s", low=0.0, low_open=True)
        check_bools(self, "rate_constraints")
        check_choice(self, "clustering", CLUSTERINGS)


BLOCK_BYTES_PER_USER_SLOT = 400.0
"""What the decomposed NLP holds per (slot, user): the fleet's rates and offsets, and
its blocks' CasADi graphs over their own users, bytes."""


def solve_flops(op_counts: dict, links: int) -> float:
    """FLOPs of one solve, a lower bound: every IPOPT function, gradient, Jacobian and
    Hessian evaluation counted as one evaluation of every link (closed-loop delay)."""
    evals = sum(v for k, v in op_counts.items() if k.startswith("evals_"))
    return float(evals * links * FLOP_PER_LINK)


def _mpc(problem: Problem, settings: NLPSettings, seed: int) -> MpcController:
    solve = partial(_solve, iterates=False)  # a point per re-solve, no IPOPT iterate scored
    return MpcController(
        solve, problem, settings, seed, settings.mpc_horizon, settings.mpc_every, solve_flops
    )


def nlp_space(base: NLPSettings) -> dict:
    """Tunable NLP settings: IPOPT's tolerance and the multi-start count."""
    return {"tol": LogUniform(1e-8, 1e-4), "n_starts": Choice((1, 2, 3))}


NLP = MethodSpec(
    name="nlp",
    solve=_solve,
    settings_type=NLPSettings,
    budgets={"quick": {"max_iter": 40, "outer_rounds": 1, "max_wall_s": 120.0}, "paper": {}},
    family="whole-horizon solver",
    description=(
        "the whole episode as one smooth NLP maximising the plan EE under a fixed "
        "association (CasADi + IPOPT), warm-started from loiter"
    ),
    bytes_per_link=2000.0,  # measured ~1.2 kB (benchmarks/bench_scale_costs.py)
    memory_bytes=decomposable_memory_bytes(BLOCK_BYTES_PER_USER_SLOT),
    memory_hint=", nlp's block_uavs (the decomposition),",
    controller=_mpc,
    search_space=nlp_space,
    plan_seeded=lambda s: s.block_uavs == 0 and s.n_starts > 1,  # only multi_starts draws
)
