"""``sca`` with ``block_uavs > 0``: the SCA decomposed into independent subproblems of a
few UAVs each, solved in parallel, for city-scale fleets.

Why the whole-fleet position subproblem (``baselines/sca.py``) does not scale: it holds
M (M - 1) / 2 separation constraints, its quadratic transform couples every UAV of a
slot through ``sqrt(sum of rates)``, and cvxpy's compile grows with (variables) x
(parameters), so ``methods.check_memory`` refuses city problems.

The decomposition. Under the fixed association, slot t of the iterate has rate sum
``N_t`` and power ``D_t``, and ``lambda_t = N_t / D_t`` (its EE). The plan EE is
``mean_t N_t / D_t``; its gradient in every UAV's variables equals that of the
separable per-slot Dinkelbach model

    F(delta) = (1 / T) sum_t (N_t(delta) - lambda_t D_t(delta)) / D_t = sum_m F_m(delta_m).

Block b (UAVs ``b * block_uavs ...``) maximises a concave minorant of its part of F,
built from the same bounds as the whole-fleet subproblem (Wu 2018 rate bound with the
curvature term, Zeng 2019 propulsion slack), in the trust region ``|delta| <= rho`` and
under the same inner approximations of the speed, area, threat, acceleration and
minimum-rate constraints. Each block's value is a lower bound of its predicted gain,
0 at ``delta = 0``.

Separation couples blocks. A pair closer than ``d_min + 2 rho`` (plus the margin) splits
its linearised constraint ``(u_i - u_j)^T (delta_i - delta_j) >= c`` into halves, one per
UAV, ``(u_i - u_j)^T delta_i >= c / 2``: their sum is the whole-fleet constraint, so the
combined step stays inside its inner approximation. A pair farther apart cannot come
within ``d_min`` in the trust region and needs no constraint; nor does any threat or
separation row that no step in the trust region can violate, so a block holds only the
rows that can bind, each normalised to a unit normal (positions are 1e4 m at city scale).

F agrees with the EE to first order only, so the combined step, after the exact
per-slot Dinkelbach power block, is accepted only when its fixed-association EE did not
drop, the evaluator finds the plan valid and safe, and the evaluator's rate violations
did not grow (else rho halves), as in the whole-fleet SCA: the EE never decreases. A
block whose solve fails keeps its UAVs where they are for that iteration.

Blocks are contiguous runs of UAV indices, solved by a
:class:`~uavbench.subproblems.SubproblemPool` of ``workers`` processes or Ray actors;
the result does not depend on ``workers`` or ``executor`` (tests/test_sca_blocks.py).
``stats["blocks"]`` records every block's status in every iteration; ``stats["anytime"]``
(docs/usage.md) has a point for the warm start and each iteration, as the SCA's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

import uavbench as ub
from uavbench.anytime import AnytimeRecorder
from uavbench.baselines.sca import (
    DIST_MARGIN_M,
    OBJECTIVE_SCALE,
    RATE_SCALE,
    Fleet,
    Iterate,
    _feasible,
    accel_cones,
    fixed_association_ee,
    hull_cones,
    improves,
    induced_factor,
    keep_out_offset,
    min_rate_radius,
    offer_iteration,
    per_uav_max,
    power_block,
    rate_bound_terms,
    speed_and_area,
    warm_iterate,
)
from uavbench.energy import blade_power_w, parasite_coefficient, propulsion_power_w
from uavbench.methods import Problem, Solution
from uavbench.params import SystemParams
from uavbench.progress import progress_bar
from uavbench.subproblems import SubproblemPool

# --- one block: the convex subproblem of a few UAVs ---------------------------------------------


@dataclass(frozen=True, eq=False)
class BlockSpec:
    """What a block's subproblem is built from (picklable, sent to its worker once).

    start (G, 2) m; hulls: per UAV the (n, 2) hull vertices of its users, m.
    """

    params: SystemParams
    start: np.ndarray
    hulls: tuple[np.ndarray, ...]
    n_slots: int
    rate_mode: str


class BlockProblem:
    """The block's subproblem in ``delta`` (T, G, 2), cvxpy DPP, Clarabel.

    Variables (T, G) as in ``sca.PositionSubproblem``: dx, dy, step, step2, step3, y,
    inv_y, sq. Parameters are written by :func:`block_parameters`; :meth:`solve` re-solves.
    """

    def __init__(self, spec: BlockSpec):
        self.spec = spec

    def _build(self, values: dict) -> None:
        """The problem at ``values``, with the values as constants: a DPP form (parameters)
        compiles in time (parameter entries) x (variables), quadratic in T G, so a block is
        rebuilt per solve instead, linear in its size."""
        spec, self.values = self.spec, values
        T, G = spec.n_slots, len(spec.start)
        v = SimpleNamespace(
            **{
                n: cp.Variable((T, G), name=n, nonneg=n != "dx" and n != "dy")
                for n in ("dx", "dy", "step", "step2", "step3", "y", "inv_y", "sq")
            }
        )
        diff = sp.eye(T, format="csr") - sp.eye(T, k=-1, format="csr")
        v.ddx, v.ddy = diff @ v.dx, diff @ v.dy
        for n in ("ux", "uy", "sx0", "sy0"):  # iterate positions and steps, m
            setattr(v, n, self._param(n, (T, G)))
        soc_t, soc_x = self._cones(v)
        cons = [
            cp.SOC(cp.hstack(soc_t), cp.hstack(soc_x), axis=0),
            cp.SOC(
                cp.vec(v.sq + 1.0, order="F"),
                cp.vstack([2.0 * self._vec(v.dx), 2.0 * self._vec(v.dy), self._vec(v.sq - 1.0)]),
                axis=0,
            ),
            *self._linear_constraints(v),
        ]
        self.problem = cp.Problem(cp.Maximize(self._objective(v)), cons)
        self.dx, self.dy = v.dx, v.dy

    @staticmethod
    def _vec(e):
        return cp.vec(e, order="F")

    def _param(self, name: str, shape) -> np.ndarray:
        """The value ``name`` of shape ``shape`` (a constant of the built problem)."""
        return np.broadcast_to(np.asarray(self.values[name], dtype=float), shape)

    def _cones(self, v) -> tuple[list, list]:
        """Trust region, step slacks, Zeng's induced slack, min-rate hulls, acceleration."""
        spec, vec = self.spec, self._vec
        p, T, G = spec.params, spec.n_slots, len(spec.start)
        vv = (p.hover_induced_velocity_mps * p.slot_s) ** 2
        induced_rhs = (
            self._param("ind_c", (T, G))
            + cp.multiply(self._param("ind_y", (T, G)), v.y)
            + (2.0 / vv) * (cp.multiply(v.sx0, v.ddx) + cp.multiply(v.sy0, v.ddy))
        )
        n = T * G
        soc_t = [
            self._param("rho", ()) * np.ones(n),
            vec(v.step),
            vec(v.step2) + 1.0,
            vec(v.step3 + v.step),
            vec(v.inv_y + v.y),
            vec(induced_rhs) + 1.0,
        ]
        soc_x = [
            cp.vstack([vec(v.dx), vec(v.dy)]),
            cp.vstack([vec(v.sx0 + v.ddx), vec(v.sy0 + v.ddy)]),
            cp.vstack([2.0 * vec(v.step), vec(v.step2) - 1.0]),
            cp.vstack([2.0 * vec(v.step2), vec(v.step3 - v.step)]),
            cp.vstack([2.0 * np.ones(n), vec(v.inv_y - v.y)]),
            cp.vstack([2.0 * vec(v.inv_y), vec(induced_rhs) - 1.0]),
        ]
        if spec.rate_mode != "off" and any(len(h) for h in spec.hulls):
            cap = self._param("hull_r", (T, G))
            hull_t, hull_x = hull_cones(cap, v.ux + v.dx, v.uy + v.dy, list(spec.hulls))
            soc_t += hull_t
            soc_x += hull_x
        accel_t, accel_x = accel_cones(v.sx0 + v.ddx, v.sy0 + v.ddy, p.max_step_change_m)
        return soc_t + accel_t, soc_x + accel_x

    def _linear_constraints(self, v) -> list:
        """Speed cap, area, and the keep-out rows that can bind (threats, separation halves):
        ``n^T delta[t, g] >= c`` at flat (F-order) indices ``idx = g T + t``."""
        cons = speed_and_area(v.step, v.ux + v.dx, v.uy + v.dy, self.spec.params)
        idx, nx, ny, c = self.values["rows"]
        if len(idx):
            vec = self._vec
            cons.append(cp.multiply(nx, vec(v.dx)[idx]) + cp.multiply(ny, vec(v.dy)[idx]) >= c)
        return cons

    def _objective(self, v):
        """The block's minorant of its part of F (module docstring), scaled: rate bound
        minus lambda-weighted propulsion (blade and parasite in the step slacks, induced
        through y), plus ``obj_c`` so that it is 0 at ``delta = 0``."""
        p, T, G = self.spec.params, self.spec.n_slots, len(self.spec.start)
        rate = -cp.sum(
            cp.multiply(self._param("rate_b", (T, G)), v.sq)
            + 2.0
            * (
                cp.multiply(self._param("rate_gx", (T, G)), v.dx)
                + cp.multiply(self._param("rate_gy", (T, G)), v.dy)
            )
        )
        prop = (
            blade_power_w(v.step2 / p.slot_s**2, p)
            + p.induced_power_w * v.y
            + (parasite_coefficient(p) / p.slot_s**3) * v.step3
        )
        lam_w = self._param("lam_w", T)
        return rate - lam_w @ cp.sum(prop, axis=1) + self._param("obj_c", ())

    def solve(self, values: dict) -> dict:
        """Build the problem at ``values`` and solve it; never raises."""
        t0 = time.perf_counter()
        try:
            self._build(values)
            self.problem.solve(solver=cp.CLARABEL)
            status = self.problem.status
        except cp.SolverError as exc:
            status = f"solver_error: {exc}"[:200]
        out = {
            "status": status,
            "wall_s": time.perf_counter() - t0,
            "solver_s": getattr(self.problem.solver_stats, "solve_time", None),
        }
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.dx.value is not None:
            out["value"] = float(self.problem.value)
            out["delta"] = np.stack([self.dx.value, self.dy.value], axis=-1)
        return out


def build_block(spec: BlockSpec) -> BlockProblem:
    """The pool's ``build``: a block's subproblem (built anew at each solve's values)."""
    return BlockProblem(spec)


def solve_block(block: BlockProblem, values: dict) -> dict:
    """The pool's ``solve``: re-solve a block with new parameter values."""
    return block.solve(values)


# --- the parameters of every block at an iterate, vectorised over the fleet ---------------------


def block_ranges(n_uavs: int, block_uavs: int) -> list[np.ndarray]:
    """UAV indices of each block: contiguous runs of ``block_uavs``."""
    return [np.arange(s, min(s + block_uavs, n_uavs)) for s in range(0, n_uavs, block_uavs)]


def keep_out_rows(d: np.ndarray, limit2: np.ndarray, rho: float):
    """Unit-normal keep-out rows ``n^T delta >= c`` from offsets ``d = u - g`` (n, 2) m and
    squared limits (n,): ``keep_out_offset`` divided by ``|d|``. Returns (nx, ny, c, binds):
    ``binds`` marks the rows a step of length <= rho can violate (the others are dropped)."""
    dist = np.linalg.norm(d, axis=1)
    c = keep_out_offset(dist * dist, limit2, rho) / np.maximum(dist, 1e-12)
    return d[:, 0] / np.maximum(dist, 1e-12), d[:, 1] / np.maximum(dist, 1e-12), c, c > -rho


def separation_pairs(u: np.ndarray, reach_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices ``t M + m`` of the UAV-slot pairs (i, j), i != j, of one slot within
    ``reach_m``, both orders: (rows, cols). u (T, M, 2) m."""
    T, M = u.shape[:2]
    if M < 2:
        return np.zeros(0, int), np.zeros(0, int)
    flat = u.reshape(-1, 2)
    width = float(np.ptp(flat[:, 0])) + 2.0 * reach_m + 1.0
    shifted = flat + np.stack([np.repeat(np.arange(T), M) * width, np.zeros(T * M)], axis=1)
    pairs = cKDTree(shifted).query_pairs(reach_m, output_type="ndarray")  # same slot only
    return np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])


def fleet_rows(fleet: Fleet, u: np.ndarray, rho: float, threats: bool = True):
    """Every keep-out row that can bind at the iterate u (T, M, 2): threats (unless
    ``threats`` is False), and the halves of the separation rows of the pairs within
    ``d_min + margin + 2 rho``. Returns (t, m, nx, ny, c), flat arrays."""
    T, M = u.shape[:2]
    p = fleet.params
    tm = np.stack(np.meshgrid(np.arange(T), np.arange(M), indexing="ij"), -1).reshape(-1, 2)
    parts = []
    for g, r in zip(fleet.threats if threats else [], fleet.threat_radii_m, strict=False):
        nx, ny, c, binds = keep_out_rows(u.reshape(-1, 2) - g, np.full(T * M, r * r), rho)
        parts.append((tm[binds, 0], tm[binds, 1], nx[binds], ny[binds], c[binds]))
    rows, cols = separation_pairs(u, p.d_min_m + DIST_MARGIN_M + 2.0 * rho)
    flat = u.reshape(-1, 2)
    nx, ny, c, _ = keep_out_rows(flat[rows] - flat[cols], np.full(len(rows), p.d_min_m**2), rho)
    half = 0.5 * c  # the two halves of a pair sum to its whole-fleet row
    binds = half > -rho
    parts.append((tm[rows[binds], 0], tm[rows[binds], 1], nx[binds], ny[binds], half[binds]))
    return tuple(np.concatenate([part[k] for part in parts]) for k in range(5))


def hull_distances(fleet: Fleet, u: np.ndarray) -> np.ndarray:
    """(T, M) distance from each UAV to its farthest hull vertex (0 without users), m."""
    owner = np.concatenate([np.full(len(h), m) for m, h in enumerate(fleet.hulls)])
    idx = np.concatenate(fleet.hulls).astype(int)
    dist = np.linalg.norm(u[:, owner] - fleet.users[idx][None], axis=-1)
    return per_uav_max(dist, owner, np.bincount(owner, minlength=fleet.M))


def block_parameters(fleet: Fleet, cur: Iterate, rho: float, settings, blocks):
    """Every block's values at ``cur`` (module docstring), vectorised over the fleet's
    values: a list of (values, unit) per block, ``unit`` turning a block's value into bit/J."""
    p, T, M = fleet.params, fleet.T, fleet.M
    pos, pw = cur.positions, cur.tx_power_w
    u, steps = pos[1:], np.diff(pos, axis=0)
    row_t, row_m, row_nx, row_ny, row_c = fleet_rows(fleet, u, rho)
    _, _, rates, total = fixed_association_ee(fleet, pos, pw)
    weight = 1.0 / (T * total)  # 1/W
    lam = RATE_SCALE * rates.sum(axis=1) / total  # Mbit/J
    r0, a, b, d = rate_bound_terms(fleet, u, pw, rho)
    step0 = np.linalg.norm(steps, axis=-1)
    y0 = induced_factor(step0, p)
    prop0 = propulsion_power_w(step0 / p.slot_s, p)  # (T, M) W, the slacks' value at delta = 0
    fleet_values = {
        "rho": rho,
        "ux": u[..., 0],
        "uy": u[..., 1],
        "sx0": steps[..., 0],
        "sy0": steps[..., 1],
        "ind_c": -y0 * y0 + step0**2 / (p.hover_induced_velocity_mps * p.slot_s) ** 2,
        "ind_y": 2.0 * y0,
        "rate_b": RATE_SCALE * weight[:, None] * (b @ fleet.onehot),
        "rate_gx": RATE_SCALE * weight[:, None] * ((a * d[..., 0]) @ fleet.onehot),
        "rate_gy": RATE_SCALE * weight[:, None] * ((a * d[..., 1]) @ fleet.onehot),
    }
    if settings.rate_constraints != "off":
        cap = min_rate_radius(fleet, pw)
        if settings.rate_constraints == "keep":
            cap = np.maximum(cap, hull_distances(fleet, u))
        fleet_values["hull_r"] = cap
    out = []
    for idx in blocks:
        scale = OBJECTIVE_SCALE * M / len(idx)  # a block's value on the fleet's scale
        vals = {k: (v[:, idx] if np.ndim(v) == 2 else v) for k, v in fleet_values.items()}
        for k in ("rate_b", "rate_gx", "rate_gy"):
            vals[k] = scale * vals[k]
        vals["lam_w"] = scale * weight * lam
        vals["obj_c"] = float(vals["lam_w"] @ prop0[:, idx].sum(axis=1))
        if not any(len(fleet.hulls[m]) for m in idx):
            vals.pop("hull_r", None)
        mine = (row_m >= idx[0]) & (row_m <= idx[-1])
        flat_idx = (row_m[mine] - idx[0]) * T + row_t[mine]  # F order of (T, G)
        vals["rows"] = (flat_idx, row_nx[mine], row_ny[mine], row_c[mine])
        out.append((vals, scale * RATE_SCALE))
    return out


# --- the loop -----------------------------------------------------------------------------------


def block_specs(fleet: Fleet, blocks, settings) -> list[BlockSpec]:
    """One :class:`BlockSpec` per block."""
    return [
        BlockSpec(
            params=fleet.params,
            start=fleet.start[idx],
            hulls=tuple(fleet.users[fleet.hulls[m]] for m in idx),
            n_slots=fleet.T,
            rate_mode=settings.rate_constraints,
        )
        for idx in blocks
    ]


def _status_summary(statuses: list[str]) -> str:
    names, counts = np.unique(statuses, return_counts=True)
    return ", ".join(f"{n} x{c}" for n, c in zip(names, counts, strict=True))


def sca_step(fleet: Fleet, cur: Iterate, blocks, results, settings):
    """The SCA's combined step: every solved block's displacement, then the exact power
    block. Returns (positions, tx_power_w, power_ok)."""
    new_pos = cur.positions.copy()
    for idx, r in zip(blocks, results, strict=True):
        if "delta" in r:
            new_pos[1:, idx] += r["delta"]
    mode = settings.rate_constraints
    new_pw, power_ok = power_block(fleet, new_pos, cur.tx_power_w, mode, settings.dinkelbach_iters)
    return new_pos, new_pw, power_ok


@dataclass(frozen=True)
class Decomposition:
    """What a decomposed method supplies to the shared loop (:func:`solve_decomposed`)."""

    label: str
    """Progress-bar label."""
    build: Callable
    """Pool ``build``: block spec -> block state (module-level, picklable)."""
    solve: Callable
    """Pool ``solve``: (state, values) -> result dict with ``status``, ``solver_s`` and,
    when solved, ``value`` (scaled predicted gain)."""
    specs: Callable
    """(fleet, blocks, settings) -> one block spec per block."""
    values: Callable
    """(fleet, iterate, rho, settings, blocks) -> per block (values, unit of its value)."""
    step: Callable
    """(fleet, iterate, blocks, results, settings) -> (positions, tx_power_w, power_ok)."""
    hard_rates: Callable
    """settings -> whether R_min binds on every user-slot of the fixed association."""


SCA_BLOCKS = Decomposition(
    "sca blocks",
    build_block,
    solve_block,
    block_specs,
    block_parameters,
    sca_step,
    lambda settings: settings.rate_constraints == "hard",
)


def solve_blocks(problem: Problem, settings, seed: int) -> Solution:
    """The decomposed SCA (module docstring); deterministic, ``seed`` is not used."""
    return solve_decomposed(
        problem,
        settings,
        SCA_BLOCKS,
        settings.max_iters,
        settings.tol,
        settings.trust_region_m,
    )


def solve_decomposed(
    problem: Problem,
    settings,
    dec: Decomposition,
    iterations: int,
    tol: float,
    rho: float,
) -> Solution:
    """The shared loop: warm start (``settings.warm_start``), then block solves on a
    :class:`SubproblemPool` (``settings.block_uavs``, ``workers``, ``executor``), the
    combined step and the acceptance test, until an accepted step gains less than ``tol``
    (relative) or ``iterations`` are spent; a rejected step halves the trust region."""
    recorder = AnytimeRecorder(problem.scenario)  # the curve: one point per iteration
    fleet = Fleet.from_problem(problem)
    mode = "hard" if dec.hard_rates(settings) else "keep"
    cur, warm_metrics = warm_iterate(problem, fleet, settings.warm_start, mode)
    cur_viol, evals = int(warm_metrics.rate_violations), 1
    recorder.offer(float(warm_metrics.ee), cur.eval_feasible, evals)
    blocks = block_ranges(fleet.M, settings.block_uavs)
    t0 = time.perf_counter()
    specs = dec.specs(fleet, blocks, settings)
    pool = SubproblemPool(dec.build, dec.solve, specs, settings.workers, settings.executor)
    build_s = time.perf_counter() - t0
    log, status = [], "max_iters"
    bar = progress_bar(iterations, dec.label, "iterations")
    with pool:
        for _ in range(iterations):
            rec, new, failure = _iteration(
                problem, fleet, pool, blocks, cur, cur_viol, rho, settings, dec
            )
            log.append(rec)
            bar.update()
            evals += rec.get("ee_eval") is not None
            offer_iteration(recorder, rec["accepted"], rec.get("ee_eval"), new, evals)
            if failure is not None:
                status = failure
                break
            if not rec["accepted"]:
                rho *= 0.5
                continue
            gain = (new.ee - cur.ee) / cur.ee
            was_feasible = cur.feasible
            cur, cur_viol = new, rec["eval_rate_violations"]
            if was_feasible and gain < tol:  # a step out of infeasibility goes on
                status = "converged"
                break
    bar.close()
    solution = _solution(cur, log, status, build_s, warm_metrics, blocks, pool)
    solution.stats["anytime"] = recorder.to_dict()
    return solution


def _iteration(
    problem, fleet, pool, blocks, cur: Iterate, cur_viol: int, rho: float, settings, dec
):
    """One iteration: every block's solve, the combined step, the acceptance test
    (``cur_viol``: the evaluator's rate violations at ``cur``). Returns the log entry, the
    new iterate (None if none) and a failure (None unless the run must stop)."""
    params = dec.values(fleet, cur, rho, settings, blocks)
    rec = {"trust_region_m": rho, "ee_at_iterate": cur.ee, "accepted": False}
    t0 = time.perf_counter()
    results = pool.solve([vals for vals, _ in params])
    rec["solve_wall_s"] = time.perf_counter() - t0
    rec["block_status"] = [r["status"] for r in results]
    rec["block_solver_s"] = [r["solver_s"] for r in results]
    rec["block_kept_start"] = [bool(r.get("kept_start")) for r in results]
    rec["predicted_gain"] = sum(
        r["value"] / unit for r, (_, unit) in zip(results, params, strict=True) if "value" in r
    )
    if not any("value" in r for r in results):
        return rec, None, f"failed: every block ({_status_summary(rec['block_status'])})"
    if all(rec["block_kept_start"]):
        return rec, None, "stalled: every block kept its start (its solver stopped short)"
    new_pos, new_pw, power_ok = dec.step(fleet, cur, blocks, results, settings)
    ee_new, _, rates, _ = fixed_association_ee(fleet, new_pos, new_pw)
    metrics = ub.evaluate(problem.scenario, ub.Plan(positions=new_pos, tx_power_w=new_pw))
    fixed_viol = int((rates < fleet.params.r_min_bps).sum())
    rec.update(
        ee_fixed=ee_new,
        ee_eval=float(metrics.ee),
        eval_rate_violations=int(metrics.rate_violations),
    )
    mode = "hard" if dec.hard_rates(settings) else "keep"
    feasible = _feasible(metrics, fixed_viol, mode)
    rec["accepted"] = bool(
        improves(ee_new, cur) and power_ok and feasible and int(metrics.rate_violations) <= cur_viol
    )
    failure = None if power_ok else "failed: power block infeasible (R_min above P_max)"
    return rec, Iterate(new_pos, new_pw, ee_new, feasible, 0.0, bool(metrics.feasible)), failure


def _solution(best: Iterate, log, status, build_s, warm_metrics, blocks, pool) -> Solution:
    """The last accepted iterate as the plan; every block's status per iteration as stats."""
    statuses = [s for rec in log for s in rec["block_status"]]
    names, counts = np.unique(statuses, return_counts=True) if statuses else ([], [])
    accepted_gain = [rec["predicted_gain"] for rec in log if rec["accepted"]]
    stats = {
        "status": status,
        "iterations": len(log),
        "decomposition": {
            "block_uavs": len(blocks[0]),
            "n_blocks": len(blocks),
            "workers": pool.workers,
            "executor": pool.executor,
            "status_counts": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
        },
        "blocks": [
            {
                k: rec.get(k)
                for k in ("block_status", "block_solver_s", "block_kept_start", "trust_region_m")
            }
            for rec in log
        ],
        "warnings": [
            f"iteration {i}, block {b}: {s}"
            for i, rec in enumerate(log)
            for b, s in enumerate(rec["block_status"])
            if s != cp.OPTIMAL
        ],
        "build_s": build_s,
        "evaluator_calls": sum(rec.get("ee_eval") is not None for rec in log) + 1,
        "predicted_gain_nonneg": bool(all(g >= -1e-6 * max(best.ee, 1.0) for g in accepted_gain)),
        "ee_warm_fixed": log[0]["ee_at_iterate"] if log else best.ee,
        "ee_warm_eval": float(warm_metrics.ee),
        "ee_fixed": best.ee,
        "loop": {k: [rec.get(k) for rec in log] for k in ITERATION_KEYS},
    }
    ops = {
        "sca_iterations": len(log),
        "clarabel_solves": len(statuses),
        "evaluator_evals": stats["evaluator_calls"],
    }
    curves = {
        "ee_fixed": stats["loop"]["ee_fixed"],
        "predicted_gain": stats["loop"]["predicted_gain"],
    }
    plan = ub.Plan(positions=best.positions, tx_power_w=best.tx_power_w)
    return Solution(plan, stats, curves, offline_s=build_s, op_counts=ops)


ITERATION_KEYS = (
    "trust_region_m",
    "ee_at_iterate",
    "predicted_gain",
    "ee_fixed",
    "ee_eval",
    "eval_rate_violations",
    "solve_wall_s",
    "accepted",
)
"""Per-iteration columns of ``stats["loop"]``."""
