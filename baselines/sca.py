"""``sca``: successive convex approximation of the whole-episode EE problem, cvxpy + Clarabel.

Maximises the plan EE of SPEC 4 (paper eq. 16) under the fixed association of the
deployment, warm-started from ``loiter``, alternating two blocks:

* position block: one convex subproblem per iteration in the displacement of every
  UAV-slot, built once with ``cp.Parameter`` s (DPP) and re-solved by Clarabel. Its objective
  is a global lower bound of the EE, tight at the iterate (Wu, Zeng & Zhang 2018 rate bound
  with a curvature term; Zeng, Xu & Zhang 2019 propulsion slack; Shen & Yu 2018 quadratic
  transform of the mean of T ratios), and its constraints are inner approximations of
  SPEC 6, so every accepted iterate is feasible and the EE never decreases;
* power block: exact Dinkelbach per slot (numpy bisection).

The exact fixed-association model (:class:`Fleet`, the EE, the bounds' per-iterate terms)
and the power block are in ``baselines/sca_model.py`` and re-exported here.

A step is accepted when the evaluator finds the plan valid and safe and its
fixed-association EE did not drop (else the trust region halves). From a start inside a
keep-out (a closed-loop re-solve; no plan is safe) the threat rows get slacks under an
exact penalty and a step is accepted when it leaves the plan less deep in the keep-outs (or
as deep, with the EE test) (:func:`starts_inside`, docs/model.md). Solver failures end the
loop and are recorded, never raised; the last accepted iterate (or the warm start) is
returned. Settings: :class:`SCASettings`. The bounds, their proofs and what limits the
convergence are in docs/model.md, "The SCA baseline"; ``stats["sca"]`` logs one
:class:`Iteration` per iteration, and ``stats["anytime"]`` has a point for the warm start
and each iteration (docs/usage.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import ClassVar

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

import uavbench as ub
from uavbench.anytime import AnytimeRecorder
from uavbench.baselines.sca_model import (
    DIST_MARGIN_M,  # noqa: F401  (the four noqa names: re-exported, as before the split)
    RATE_MARGIN,  # noqa: F401
    Fleet,
    Iterate,
    Iteration,
    fixed_association_ee,
    induced_factor,
    keep_out_offset,
    min_rate_radius,
    path_loss_curvature,  # noqa: F401
    per_uav_max,  # noqa: F401
    power_block,
    rate_bound_terms,
)
from uavbench.closedloop import FLOP_PER_LINK, MpcController
from uavbench.energy import blade_power_w, parasite_coefficient
from uavbench.evaluator import DIST_TOL_M
from uavbench.geometry import keep_out_depth_m
from uavbench.methods import (
    MethodSpec,
    Problem,
    Solution,
    check_accel_margin,
    decomposable_memory_bytes,
)
from uavbench.params import SystemParams
from uavbench.progress import progress_bar
from uavbench.settings import CLUSTERINGS, SettingsError, check_choice, check_ints, check_numbers
from uavbench.spaces import Choice, LogUniform
from uavbench.subproblems import EXECUTORS
from uavbench.trajectories import WARM_STARTS, warm_plan

RATE_SCALE = 1e-6
"""Rates enter the subproblem in Mbit/s (so the objective is in Mbit/J), for conditioning."""
OBJECTIVE_SCALE = 100.0
"""The subproblem maximises this times the surrogate EE in Mbit/J: an iteration changes the EE
by ~1e-4 relative, and without the factor Clarabel stalls on its dual residual."""
SPEED_MARGIN_M = 1e-3
"""Steps are capped at V_max dt minus this, m."""
SLACK_PENALTY = 10.0
"""Recovery (a start inside a keep-out, SPEC 11): Mbit/J taken off the surrogate EE per
metre of threat slack per (slot, UAV, threat), far above any EE gain of a metre, so the
slack is 0 wherever the step can meet the linearised threat row."""
DEPTH_TOL_M = 1e-6
"""Recovery: a step that takes the plan's summed keep-out depth down by more than this
(m x slots) is progress whatever its EE; within it, the EE decides."""


def hull_cones(cap, px, py, hull_points: list[np.ndarray]) -> tuple[list, list]:
    """Minimum-rate discs ``|u_m - q_k| <= cap[:, m]`` for every hull vertex q_k of UAV m,
    as SOC (t, x) parts. cap, px, py: (T, M) expressions (px, py the new positions, m);
    hull_points[m] (n, 2) m."""
    T = px.shape[0]
    soc_t, soc_x = [], []
    for m, pts in enumerate(hull_points):
        if len(pts) == 0:
            continue
        ones, col = np.ones((1, len(pts))), np.ones((T, 1))

        def spread(e, m=m, ones=ones):
            return cp.reshape(e[:, m], (T, 1), order="F") @ ones

        soc_t.append(cp.vec(spread(cap), order="F"))
        soc_x.append(
            cp.vstack(
                [
                    cp.vec(spread(px) - col @ pts[:, 0][None], order="F"),
                    cp.vec(spread(py) - col @ pts[:, 1][None], order="F"),
                ]
            )
        )
    return soc_t, soc_x


def speed_and_area(step, px, py, p: SystemParams) -> list:
    """Linear constraints: step length (slack) <= V_max dt - margin, new positions px, py
    inside the area; (T, M) expressions."""
    x0, x1, y0, y1 = p.area_m
    return [step <= p.max_step_m - SPEED_MARGIN_M, px >= x0, px <= x1, py >= y0, py <= y1]


def accel_cones(step_x, step_y, limit_m: float | None) -> tuple[list, list]:
    """Acceleration (SPEC 10) ``|step_t - step_(t-1)| <= limit - margin`` as SOC (t, x)
    parts; step_x, step_y (T, M) expressions of the new steps, m. None: no limit."""
    T, M = step_x.shape
    if limit_m is None or T < 2:
        return [], []
    dx, dy = step_x[1:] - step_x[:-1], step_y[1:] - step_y[:-1]
    return [np.full((T - 1) * M, limit_m - SPEED_MARGIN_M)], [
        cp.vstack([cp.vec(dx, order="F"), cp.vec(dy, order="F")])
    ]


class PositionSubproblem:
    """The SCA position subproblem in ``delta`` (T, M, 2) m, compiled once (DPP).

    Variables (T, M) unless noted: dx, dy displacements, m; step >= step length, m;
    step2 >= step^2, m^2; step3 >= step^3, m^3; y >= induced-power factor (Zeng's slack);
    inv_y >= 1/y; sq >= |delta|^2, m^2; root (T,) <= sqrt(numerator bound in Mbit/s).
    ``set_iterate`` writes every linearisation into parameters; ``solve`` re-solves.
    The objective value is the surrogate plan EE in Mbit/J (a lower bound of the
    fixed-association EE at the solution, equal to it at ``delta = 0``).

    cvxpy's compile cost grows with (canonical variables) x (parameter entries), so
    parameters are shared: the iterate ``u_i`` (ux, uy) enters the steps, bounds,
    threat, separation and hull constraints as a parameter-affine expression, and
    only genuinely new numbers (offsets, aggregated rate-bound coefficients) get
    parameters of their own.
    """

    def __init__(self, fleet: Fleet, rate_mode: str, soft_threats: bool = False):
        self.fleet, self.rate_mode, self.par = fleet, rate_mode, {}
        self.soft_threats, self.slacks = soft_threats, []
        v = self._variables()
        soc_t, soc_x = self._cones(v)
        cons = [
            cp.SOC(cp.hstack(soc_t), cp.hstack(soc_x), axis=0),
            cp.SOC(
                v.vec(v.sq + 1.0),
                cp.vstack([2.0 * v.vec(v.dx), 2.0 * v.vec(v.dy), v.vec(v.sq - 1.0)]),
                axis=0,
            ),  # |delta|^2 <= sq
            *self._linear_constraints(v),
        ]
        objective = self._objective(v) + self._param("obj_c", ())
        if self.slacks:  # recovery: the exact penalty of the threat slacks
            objective = objective - SLACK_PENALTY * cp.sum(cp.hstack(self.slacks))
        self.problem = cp.Problem(cp.Maximize(OBJECTIVE_SCALE * objective), cons)
        self.dx, self.dy = v.dx, v.dy
        self.compile_s: float | None = None
        """cvxpy's compile time of the first solve (later solves only re-parametrise), s."""

    def _param(self, name: str, shape, **kw) -> cp.Parameter:
        self.par[name] = cp.Parameter(shape, name=name, **kw)
        return self.par[name]

    def _variables(self) -> SimpleNamespace:
        """The variables, the iterate's parameters and the expressions built on them."""
        f, T, M = self.fleet, self.fleet.T, self.fleet.M
        v = SimpleNamespace(
            dx=cp.Variable((T, M), name="dx"),
            dy=cp.Variable((T, M), name="dy"),
            step=cp.Variable((T, M), nonneg=True, name="step"),  # >= |u[t] - u[t-1]|, m
            y=cp.Variable((T, M), nonneg=True, name="y"),  # induced-power factor
            sq=cp.Variable((T, M), nonneg=True, name="sq"),  # >= |delta|^2, m^2
            step2=cp.Variable((T, M), nonneg=True, name="step2"),  # >= step^2, m^2
            step3=cp.Variable((T, M), nonneg=True, name="step3"),  # >= step^3, m^3
            inv_y=cp.Variable((T, M), nonneg=True, name="inv_y"),  # >= 1 / y
            root=cp.Variable(T, nonneg=True, name="root"),  # <= sqrt(numerator)
            vec=lambda e: cp.vec(e, order="F"),
        )
        v.ux, v.uy = self._param("ux", (T, M)), self._param("uy", (T, M))
        diff = sp.eye(T, format="csr") - sp.eye(T, k=-1, format="csr")  # row t: t minus t-1
        first = np.zeros((T, M))
        first[0] = 1.0
        v.sx0 = diff @ v.ux - first * f.start[:, 0]  # iterate's steps, m
        v.sy0 = diff @ v.uy - first * f.start[:, 1]
        v.ddx, v.ddy = diff @ v.dx, diff @ v.dy
        return v

    def _cones(self, v) -> tuple[list, list]:
        """The second-order cones as (t, x) parts, stacked into one cone object.

        cvxpy's DPP compile pays a pass over (variables x parameters) per cone object,
        so 3 objects compile ~10x faster than 13. Rotated cones a^2 <= b c are written
        |(2a, b - c)| <= b + c. step^3 <= step3 via step2^2 <= step3 step (with step2 >=
        step^2); y^-2 <= rhs via 1 <= inv_y y and inv_y^2 <= rhs. (Clarabel's power
        cones stalled on `paper`; these SOCs are robust.)
        """
        f, p, T, M, vec = self.fleet, self.fleet.params, self.fleet.T, self.fleet.M, v.vec
        vv = (p.hover_induced_velocity_mps * p.slot_s) ** 2
        # numerator lower bound, Mbit/s: sum over users of r0 - 2 a (u_i - q)^T delta - b |delta|^2
        numerator = self._param("num_c", T) - cp.sum(
            cp.multiply(self._param("num_b", (T, M), nonneg=True), v.sq)
            + 2.0
            * (
                cp.multiply(self._param("num_gx", (T, M)), v.dx)
                + cp.multiply(self._param("num_gy", (T, M)), v.dy)
            ),
            axis=1,
        )
        # Zeng 2019: y^-2 <= y0^2 + 2 y0 (y - y0) + (|du0|^2 + 2 du0^T d(delta)) / (v0 dt)^2
        induced_rhs = (
            self._param("ind_c", (T, M))
            + cp.multiply(self._param("ind_y", (T, M)), v.y)
            + (2.0 / vv) * (cp.multiply(v.sx0, v.ddx) + cp.multiply(v.sy0, v.ddy))
        )
        two, ones_tm = 2.0 * np.ones(T * M), np.ones(T * M)
        soc_t = [
            self._param("rho", (), nonneg=True) * ones_tm,  # trust region
            vec(v.step),  # step length
            vec(v.step2) + 1.0,  # step^2 <= step2
            vec(v.step3 + v.step),  # step2^2 <= step3 step
            vec(v.inv_y + v.y),  # 1 <= inv_y y
            vec(induced_rhs) + 1.0,  # inv_y^2 <= rhs
            numerator + 1.0,
        ]  # root^2 <= numerator
        soc_x = [
            cp.vstack([vec(v.dx), vec(v.dy)]),
            cp.vstack([vec(v.sx0 + v.ddx), vec(v.sy0 + v.ddy)]),
            cp.vstack([2.0 * vec(v.step), vec(v.step2) - 1.0]),
            cp.vstack([2.0 * vec(v.step2), vec(v.step3 - v.step)]),
            cp.vstack([two, vec(v.inv_y - v.y)]),
            cp.vstack([2.0 * vec(v.inv_y), vec(induced_rhs) - 1.0]),
            cp.vstack([2.0 * v.root, numerator - 1.0]),
        ]
        if self.rate_mode != "off":  # min rate: |u_m - q_k| <= h_max for the hull vertices k of m
            cap = self._param("hull_r", (T, M))
            hull_t, hull_x = hull_cones(
                cap, v.ux + v.dx, v.uy + v.dy, [f.users[h] for h in f.hulls]
            )
            soc_t += hull_t
            soc_x += hull_x
        accel_t, accel_x = accel_cones(v.sx0 + v.ddx, v.sy0 + v.ddy, f.params.max_step_change_m)
        return soc_t + accel_t, soc_x + accel_x

    def _linear_constraints(self, v) -> list:
        """Speed cap, area, and the linearised threat and separation constraints
        ``(u_i - g)^T delta >= (r^2 - |u_i - g|^2) / 2`` (inner approximations). With
        ``soft_threats`` each threat row gets ``r s``, s >= 0 (T, M) m, in ``slacks``."""
        f, p = self.fleet, self.fleet.params
        cons = speed_and_area(v.step, v.ux + v.dx, v.uy + v.dy, p)
        for i, ((gx, gy), r) in enumerate(zip(f.threats, f.threat_radii_m, strict=True)):
            row = cp.multiply(v.ux - gx, v.dx) + cp.multiply(v.uy - gy, v.dy)
            if self.soft_threats:
                self.slacks.append(cp.Variable((f.T, f.M), nonneg=True, name=f"thr_s{i}"))
                row = row + float(r) * self.slacks[-1]
            cons.append(row >= self._param(f"thr_c{i}", (f.T, f.M)))
        self.pairs = [(i, j) for i in range(f.M) for j in range(i + 1, f.M)]
        for i, j in self.pairs:
            cons.append(
                cp.multiply(v.ux[:, i] - v.ux[:, j], v.dx[:, i] - v.dx[:, j])
                + cp.multiply(v.uy[:, i] - v.uy[:, j], v.dy[:, i] - v.dy[:, j])
                >= self._param(f"sep_c{i}_{j}", f.T)
            )
        return cons

    def _objective(self, v):
        """Quadratic transform of the mean of T ratios: mean_t 2 y_t sqrt(N_t) - y_t^2 D_t,
        with D_t the fleet's propulsion (SPEC 4 term by term: blade and parasite in the step
        slacks, induced through y) plus the constant transmit power in ``obj_c``."""
        p, T = self.fleet.params, self.fleet.T
        prop_var = (
            blade_power_w(v.step2 / p.slot_s**2, p)
            + p.induced_power_w * v.y
            + (parasite_coefficient(p) / p.slot_s**3) * v.step3
        )
        return (
            2.0 * self._param("qt_y", T, nonneg=True) @ v.root
            - self._param("qt_y2", T, nonneg=True) @ cp.sum(prop_var, axis=1)
        ) / T

    def set_iterate(self, positions: np.ndarray, tx_power_w: np.ndarray, rho: float) -> None:
        """Linearise at the iterate: positions (T+1, M, 2) m, tx_power_w (T, M) W; rho m."""
        f, p, par = self.fleet, self.fleet.params, self.par
        u, steps = positions[1:], np.diff(positions, axis=0)  # (T, M, 2)
        par["rho"].value = rho
        par["ux"].value, par["uy"].value = u[..., 0], u[..., 1]
        step0 = np.linalg.norm(steps, axis=-1)
        y0 = induced_factor(step0, p)
        par["ind_c"].value = -y0 * y0 + step0**2 / (p.hover_induced_velocity_mps * p.slot_s) ** 2
        par["ind_y"].value = 2.0 * y0
        # quadratic-transform weights and the numerator's aggregated rate bound
        _, _, rates, total = fixed_association_ee(f, positions, tx_power_w)
        num = RATE_SCALE * rates.sum(axis=1)
        qt_y = np.sqrt(num) / total
        par["qt_y"].value, par["qt_y2"].value = qt_y, qt_y * qt_y
        const_power = np.where(f.counts > 0, tx_power_w, 0.0).sum(axis=1)
        par["obj_c"].value = -float((qt_y * qt_y * const_power).sum()) / f.T
        r0, a, b, d = rate_bound_terms(f, u, tx_power_w, rho)
        par["num_c"].value = RATE_SCALE * r0.sum(axis=1)
        par["num_b"].value = RATE_SCALE * b @ f.onehot
        par["num_gx"].value = RATE_SCALE * (a * d[..., 0]) @ f.onehot
        par["num_gy"].value = RATE_SCALE * (a * d[..., 1]) @ f.onehot
        for i, (g, r) in enumerate(zip(f.threats, f.threat_radii_m, strict=True)):
            par[f"thr_c{i}"].value = keep_out_offset(((u - g) ** 2).sum(axis=-1), r * r, rho)
        for i, j in self.pairs:
            d2 = ((u[:, i] - u[:, j]) ** 2).sum(axis=-1)
            par[f"sep_c{i}_{j}"].value = keep_out_offset(d2, p.d_min_m**2, rho)
        if self.rate_mode != "off":
            cap = min_rate_radius(f, tx_power_w)  # (T, M)
            if self.rate_mode == "keep":
                far = [
                    np.linalg.norm(u[:, m, None] - f.users[h][None], axis=-1).max(axis=1)
                    if len(h)
                    else np.zeros(f.T)
                    for m, h in enumerate(f.hulls)
                ]
                cap = np.maximum(cap, np.stack(far, axis=1))
            par["hull_r"].value = cap

    def solve(self) -> dict:
        """Re-solve with Clarabel; never raises. Returns status, value (bit/J), delta, times."""
        t0 = time.perf_counter()
        try:
            self.problem.solve(solver=cp.CLARABEL)
            status = self.problem.status
        except cp.SolverError as exc:
            status = f"solver_error: {exc}"[:200]
        wall = time.perf_counter() - t0
        if self.compile_s is None:
            self.compile_s = self.problem.compilation_time
        out = {
            "status": status,
            "wall_s": wall,
            "compile_s": self.problem.compilation_time,
            "solver_s": getattr(self.problem.solver_stats, "solve_time", None),
        }
        usable = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.dx.value is not None
        if usable:
            out["value"] = float(self.problem.value) / (OBJECTIVE_SCALE * RATE_SCALE)
            out["delta"] = np.stack([self.dx.value, self.dy.value], axis=-1)
        return out


# --- the SCA loop -------------------------------------------------------------------------------


def warm_iterate(
    problem: Problem, fleet: Fleet, warm_start: str, mode: str, recovering: bool = False
):
    """The first iterate, the warm start: its fixed-association EE and whether the
    evaluator finds it feasible in rate ``mode`` (threats judged by depth when
    ``recovering``); and the warm start's metrics."""
    warm = warm_plan(problem, warm_start)
    ee, _, rates, _ = fixed_association_ee(fleet, warm.positions, warm.tx_power_w)
    metrics = ub.evaluate(problem.scenario, warm)
    viol = int((rates < fleet.params.r_min_bps).sum())
    feasible = _feasible(metrics, viol, mode, recovering)
    depth = plan_depth_m(fleet, warm.positions) if recovering else 0.0
    pos, power, ok = warm.positions.copy(), warm.tx_power_w.copy(), bool(metrics.feasible)
    return Iterate(pos, power, ee, feasible, depth, ok), metrics


def starts_inside(fleet: Fleet) -> bool:
    """A UAV starts inside a keep-out (beyond the evaluator's tolerance): no plan is safe,
    and the SCA recovers (soft threat rows, progress by depth; docs/model.md)."""
    depth = keep_out_depth_m(fleet.start, fleet.threats, fleet.threat_radii_m, DIST_TOL_M)
    return bool(depth.sum() > 0.0)


def plan_depth_m(fleet: Fleet, positions: np.ndarray) -> float:
    """Summed keep-out depth of slots 1..T of ``positions`` (T+1, M, 2), m x slots."""
    depth = keep_out_depth_m(positions[1:], fleet.threats, fleet.threat_radii_m, DIST_TOL_M)
    return float(depth.sum())


def improves(ee_new: float, cur: Iterate) -> bool:
    """A step's EE is good enough to accept: no lower than the iterate's (to solver
    tolerance), or any EE when the iterate is infeasible (the step leaves infeasibility)."""
    return ee_new >= cur.ee * (1.0 - 1e-9) or not cur.feasible


def progresses(ee_new: float, depth_m: float, cur: Iterate) -> bool:
    """:func:`improves`, or in a recovery a step deeper out of the keep-outs: less depth
    than the iterate's (by DEPTH_TOL_M) whatever the EE, the EE's test at equal depth."""
    if depth_m < cur.depth_m - DEPTH_TOL_M:
        return True
    return depth_m <= cur.depth_m + DEPTH_TOL_M and improves(ee_new, cur)


def _feasible(metrics, rate_viol: int, mode: str, recovering: bool = False) -> bool:
    """Valid and safe per the evaluator; with hard rate constraints also R_min everywhere.
    ``recovering``: threat violations are left to the depth (collisions and bounds count)."""
    rate_ok = mode != "hard" or rate_viol == 0
    if recovering:
        safe = metrics.collision_slots == 0 and metrics.bounds_slots == 0
    else:
        safe = metrics.safety_violation_slots == 0
    return metrics.dynamics_violations == 0 and safe and rate_ok


def sca_iteration(
    problem: Problem,
    fleet: Fleet,
    sub: PositionSubproblem,
    cur: Iterate,
    rho: float,
    settings: SCASettings,
):
    """Linearise at ``cur``, solve the position subproblem, run the power block, judge.

    Returns the :class:`Iteration`, the new :class:`Iterate` (None when the subproblem
    failed) and a failure message (None unless the run must stop).
    """
    sub.set_iterate(cur.positions, cur.tx_power_w, rho)
    res = sub.solve()
    rec = Iteration(res["status"], res["wall_s"], res["solver_s"], rho, cur.ee, res.get("value"))
    if "delta" not in res:
        return rec, None, f"failed: {res['status']}"
    new_pos = cur.positions.copy()
    new_pos[1:] += res["delta"]
    rec.ee_position_step = fixed_association_ee(fleet, new_pos, cur.tx_power_w)[0]
    mode = settings.rate_constraints
    new_pw, power_ok = power_block(fleet, new_pos, cur.tx_power_w, mode, settings.dinkelbach_iters)
    ee_new, _, rates, _ = fixed_association_ee(fleet, new_pos, new_pw)
    metrics = ub.evaluate(problem.scenario, ub.Plan(positions=new_pos, tx_power_w=new_pw))
    rate_viol = int((rates < fleet.params.r_min_bps).sum())
    rec.ee_fixed, rec.ee_eval = ee_new, float(metrics.ee)
    feasible = _feasible(metrics, rate_viol, mode, sub.soft_threats)
    depth = plan_depth_m(fleet, new_pos) if sub.soft_threats else 0.0
    rec.accepted = bool(progresses(ee_new, depth, cur) and power_ok and feasible)
    failure = None if power_ok else "failed: power block infeasible (R_min above P_max)"
    new = Iterate(new_pos, new_pw, ee_new, feasible, depth, bool(metrics.feasible))
    return rec, new, failure


def offer_iteration(recorder: AnytimeRecorder, accepted: bool, ee_eval, new, evals: int) -> None:
    """An iteration's anytime point (docs/usage.md): an accepted step, the plan the SCA would
    now return, with its evaluator EE ``ee_eval`` (bit/J) if feasible; else the best stays."""
    if accepted and new is not None:
        recorder.offer(float(ee_eval), new.eval_feasible, evals)
    else:
        recorder.offer(math.nan, False, evals)


def trust_region_loop(step, cur: Iterate, settings: SCASettings, recorder, evals: int, label: str):
    """The SCA's outer loop: ``step(cur, rho)`` (as :func:`sca_iteration`) until an accepted
    step from a feasible iterate gains less than ``tol`` with no keep-out depth left to shed,
    a failure, or ``max_iters``; a rejected step halves ``rho``. One anytime point per
    iteration. Returns (last accepted iterate, log, status, evaluator calls so far)."""
    log: list[Iteration] = []
    status, rho = "max_iters", settings.trust_region_m
    bar = progress_bar(settings.max_iters, label, "iterations")
    for _ in range(settings.max_iters):
        rec, new, failure = step(cur, rho)
        log.append(rec)
        bar.update()
        evals += rec.ee_eval is not None
        offer_iteration(recorder, rec.accepted, rec.ee_eval, new, evals)
        if failure is not None:
            status = failure
            break
        if not rec.accepted:
            rho *= 0.5
            continue
        gain = (new.ee - cur.ee) / max(cur.ee, 1e-300)
        out_m = cur.depth_m - new.depth_m  # 0 unless recovering
        was_feasible, cur = cur.feasible, new
        if was_feasible and gain < settings.tol and out_m <= DEPTH_TOL_M:  # out: go on
            status = "converged"
            break
    bar.close()
    return cur, log, status, evals


def _solve_sca(problem: Problem, settings: SCASettings, seed: int) -> Solution:
    """Warm start from loiter, then :func:`sca_iteration` until converged or out of budget;
    a rejected step (solver inaccuracy) halves the trust region and retries. With
    ``block_uavs > 0``, the decomposed SCA of ``baselines/sca_blocks.py``."""
    check_accel_margin("sca", problem.scenario.params, SPEED_MARGIN_M)
    if settings.block_uavs:
        from uavbench.baselines.sca_blocks import solve_blocks

        return solve_blocks(problem, settings, seed)
    recorder = AnytimeRecorder(problem.scenario)  # the curve: one point per iteration
    fleet = Fleet.from_problem(problem)
    mode, recovering = settings.rate_constraints, starts_inside(fleet)
    cur, warm_metrics = warm_iterate(problem, fleet, settings.warm_start, mode, recovering)
    evals = 1  # the warm start's
    recorder.offer(float(warm_metrics.ee), cur.eval_feasible, evals)
    t0 = time.perf_counter()
    sub = PositionSubproblem(fleet, mode, soft_threats=recovering)
    build_s = time.perf_counter() - t0

    def step(at: Iterate, rho: float):
        return sca_iteration(problem, fleet, sub, at, rho, settings)

    cur, log, status, _ = trust_region_loop(step, cur, settings, recorder, evals, "sca")
    solution = _solution(fleet, sub, cur, log, status, build_s, warm_metrics)
    solution.stats["anytime"] = recorder.to_dict()
    return solution


def _solution(
    fleet,
    sub,
    best: Iterate,
    log: list[Iteration],
    status: str,
    build_s: float,
    warm_metrics,
) -> Solution:
    """The best accepted iterate as the plan; the iteration log and its checks as stats."""
    hist = {f.name: [getattr(r, f.name) for r in log] for f in fields(Iteration)}
    # Non-decrease of the surrogate over accepted steps, and ascent of each subproblem over
    # its own iterate (both hold exactly in theory; solver tolerance ~1e-8 relative).
    surrogate = [r.surrogate_ee for r in log if r.accepted]
    tol_abs = 1e-6 * max(best.ee, 1.0)
    ascent = [
        r.surrogate_ee >= r.ee_at_iterate - tol_abs for r in log if r.surrogate_ee is not None
    ]
    compile_s = sub.compile_s
    evaluator_calls = sum(r.ee_eval is not None for r in log) + 1
    stats = {
        "status": status,
        "chosen": "iterate" if any(r.accepted for r in log) else "warm_start",
        "iterations": len(log),
        "warnings": [
            f"iteration {i}: optimal_inaccurate"
            for i, r in enumerate(log)
            if r.status == cp.OPTIMAL_INACCURATE
        ],
        "build_s": build_s,
        "compile_s": compile_s,
        "evaluator_calls": evaluator_calls,
        "dpp": bool(sub.problem.is_dcp(dpp=True)),
        "surrogate_monotone": bool(np.all(np.diff(surrogate) >= -tol_abs)),
        "surrogate_ascent": bool(all(ascent)),
        "ee_warm_fixed": log[0].ee_at_iterate if log else best.ee,
        "ee_warm_eval": float(warm_metrics.ee),
        "ee_fixed": best.ee,
        "hull_vertices": [len(h) for h in fleet.hulls],
        "sca": hist,
    }
    if sub.soft_threats:  # a recovery: how deep in the keep-outs the plan still is
        stats["keep_out_depth_m"] = best.depth_m
    ops = {
        "sca_iterations": len(log),
        "clarabel_solves": len(log),
        "evaluator_evals": evaluator_calls,
    }
    curves = {"ee_fixed": hist["ee_fixed"], "surrogate_ee": hist["surrogate_ee"]}
    plan = ub.Plan(positions=best.positions, tx_power_w=best.tx_power_w)
    return Solution(plan, stats, curves, offline_s=build_s + (compile_s or 0.0), op_counts=ops)


@dataclass(frozen=True)
class SCASettings:
    """Every setting of one SCA run; defaults are the ``paper`` budget."""

    method_name: ClassVar[str] = "sca"
    max_iters: int = 50
    """SCA iterations (one position and one power block each)."""
    tol: float = 1e-6
    """Stop when an accepted iteration raises the fixed-association EE by less than this,
    relative."""
    trust_region_m: float = 20.0
    """rho, the largest move of one UAV-slot per iteration, m (halved after a rejected step)."""
    rate_constraints: str = "keep"
    """hard (R_min on every user-slot) | keep (R_min where the iterate meets it, no worse
    elsewhere) | off."""
    dinkelbach_iters: int = 20
    """Dinkelbach updates per power block."""
    mpc_horizon: int = 20
    """Closed-loop track (``controller: replan``): slots of each receding-horizon solve."""
    mpc_every: int = 10
    """Closed-loop track: re-solve every this many slots."""
    clustering: str = "takm"
    """Deployment (start and fixed association): takm | ckm."""
    warm_start: str = "loiter"
    """loiter | hover: the plan the SCA starts from. Hover holds the deployment's starts,
    where the evaluator's association is the clustering's, so it is feasible wherever the
    deployment is; loiter is more efficient but its circles can hand a boundary user to a
    neighbour (city-20k); the decomposition accepts no step that adds one."""
    block_uavs: int = 0
    """0: one position subproblem over the whole fleet (above); n > 0: the decomposition
    into independent subproblems of n UAVs each under per-slot Dinkelbach weights
    (``baselines/sca_blocks.py``), which scales to city fleets."""
    workers: int = 1
    """Decomposition: processes (or Ray actors) solving the blocks; the result does not
    depend on it."""
    executor: str = "local"
    """Decomposition: local (processes; in process when workers = 1) | ray (actors)."""

    def __post_init__(self) -> None:
        check_ints(self, "max_iters", "dinkelbach_iters", "mpc_horizon", "mpc_every", "workers")
        check_ints(self, "block_uavs", minimum=0)
        if self.mpc_every > self.mpc_horizon:
            raise SettingsError(
                f"{self.method_name}: mpc_every ({self.mpc_every}) must be <= mpc_horizon "
                f"({self.mpc_horizon}): a re-solve must come before the last plan runs out"
            )
        check_numbers(self, "tol", low=0.0)
        check_numbers(self, "trust_region_m", low=0.0, low_open=True)
        check_choice(self, "rate_constraints", ("hard", "keep", "off"))
        check_choice(self, "clustering", CLUSTERINGS)
        check_choice(self, "executor", EXECUTORS)
        check_choice(self, "warm_start", WARM_STARTS)


BLOCK_BYTES_PER_USER_SLOT = 400.0
"""What the decomposed SCA holds per (slot, user) under the fixed association (rate-bound
terms, offsets, the power block's arrays), bytes (``baselines/sca_blocks.py``)."""


def solve_flops(op_counts: dict, links: int) -> float:
    """FLOPs of one solve, a lower bound: each SCA iteration and each evaluator call
    counted as one evaluation of every link; Clarabel's factorisations are not counted
    (closed-loop delay)."""
    evals = op_counts["sca_iterations"] + op_counts["evaluator_evals"]
    return float(evals * links * FLOP_PER_LINK)


def _mpc(problem: Problem, settings: SCASettings, seed: int) -> MpcController:
    return MpcController(
        _solve_sca, problem, settings, seed, settings.mpc_horizon, settings.mpc_every, solve_flops
    )


def _solve_in_world(problem: Problem, world, settings: SCASettings, warm):
    from .sca_world import solve_in_world  # lazy: sca_world imports this module

    return solve_in_world(problem, world, settings, warm)


def sca_space(base: SCASettings) -> dict:
    """Tunable SCA settings: the trust region and the SCA iterations (half, the same, twice
    the base budget's)."""
    iters = tuple(sorted({max(1, base.max_iters // 2), base.max_iters, 2 * base.max_iters}))
    return {"trust_region_m": LogUniform(5.0, 80.0), "max_iters": Choice(iters)}


SCA = MethodSpec(
    name="sca",
    solve=_solve_sca,
    settings_type=SCASettings,
    budgets={"quick": {"max_iters": 3, "tol": 1e-4}, "paper": {}},
    search_space=sca_space,
    family="whole-horizon solver",
    description=(
        "successive convex approximation of the whole-episode EE problem (cvxpy + "
        "Clarabel), warm-started from loiter; every accepted iterate is feasible"
    ),
    bytes_per_link=4000.0,  # measured ~2.4 kB (benchmarks/bench_scale_costs.py)
    memory_bytes=decomposable_memory_bytes(BLOCK_BYTES_PER_USER_SLOT),
    memory_hint=", sca's block_uavs (the decomposition),",
    controller=_mpc,
    world_solver=_solve_in_world,
    plan_seeded=lambda s: False,  # deterministic from the warm start, blocks or not
)
