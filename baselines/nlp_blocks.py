"""``nlp`` with ``block_uavs > 0``: the NLP decomposed into independent IPOPT subproblems of
a few UAVs each under the fixed association, for city-scale fleets.

The whole-horizon NLP (``baselines/nlp.py``) holds every link of every user-slot in one
CasADi graph and every pair of UAVs in its constraints, so ``methods.check_memory``
refuses city problems. The decomposition runs the loop of ``baselines/sca_blocks.py``
(its module docstring has the derivation) with an exact block model instead of the
SCA's convex minorant:

* Block b maximises, over its UAVs' displacements ``delta`` (T, G, 2) m and powers
  ``pn`` (T, G) (P / P_max), its part of the per-slot Dinkelbach model
  ``(1/T) sum_t (N_bt - lambda_t D_bt) / D_t`` with the exact rates of its users
  (SPEC 2-3, the evaluator's functions in casadi arithmetic) and the exact propulsion
  (SPEC 4, smoothed speed ``sqrt(v^2 + eps^2)`` as in the NLP), by IPOPT;
* constraints: the trust region ``|delta| <= rho``; speed and acceleration (with the
  NLP's margins); the area; the exact keep-out of every threat row a step of rho can
  reach; the halves of the linearised separation rows of the pairs in reach (so blocks
  stay separated without seeing each other); R_min on the hull users of each UAV
  where the iterate meets it, and no lower rate where it does not (the SCA's ``keep``);
* the combined step (every solved block's positions and powers) is accepted or the
  trust region halves, by the same test as the SCA's decomposition. A block whose IPOPT
  run stops short (the ``max_iter`` cap) at a point that violates its constraints or
  lowers its model keeps its UAVs where they are for that iteration (``kept_start``).

The association stays the deployment's for the whole run (the whole-horizon NLP's
re-association rounds would change each block's users). ``stats["blocks"]`` records
IPOPT's return status of every block in every iteration; ``stats["anytime"]`` has a point
per iteration (docs/usage.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from uavbench.baselines.nlp import ACCEL_MARGIN_M, EE_SCALE_BIT_PER_J, MARGIN_M, user_rate
from uavbench.baselines.sca import Fleet, Iterate, fixed_association_ee
from uavbench.baselines.sca_blocks import Decomposition, fleet_rows, solve_decomposed
from uavbench.energy import propulsion_power_w
from uavbench.mathops import casadi_ops
from uavbench.methods import Problem, Solution
from uavbench.params import SystemParams

BLOCK_TOL = 1e-6
"""The decomposition stops when an accepted iteration raises the fixed-association EE by
less than this, relative."""
CONSTR_VIOL_TOL = 1e-9
"""IPOPT's ``constr_viol_tol`` for the blocks (its default 1e-4, of constraints normalised
to 1, would let a UAV 2.5 cm into a 500 m keep-out: past the 1 mm margin)."""
FEASIBILITY_TOL = 1e-6
"""A block's IPOPT iterate is used only when its largest constraint violation (of
constraints normalised to 1) is at most this and its model value rose; otherwise the
block keeps its UAVs in place for the iteration (``kept_start``)."""


@dataclass(frozen=True, eq=False)
class NLPBlockSpec:
    """What a block's NLP is built from (picklable, sent to its worker once).

    start (G, 2) m; users (K_b, 2) m, the users of the block's UAVs; owner (K_b,) their
    UAV within the block; counts (G,) N_m; hull (H,) indices into ``users`` of the
    hull vertices of every UAV's users.
    """

    params: SystemParams
    start: np.ndarray
    users: np.ndarray
    owner: np.ndarray
    counts: np.ndarray
    hull: np.ndarray
    threats: np.ndarray
    keep_out_m: np.ndarray
    n_slots: int
    eps_speed: float
    ipopt: dict
    rate_constraints: bool


def build_nlp_block(spec: NLPBlockSpec) -> NLPBlockSpec:
    """The pool's ``build``: a block's NLP is built anew at each solve's values (its keep-out
    rows change), so the state is the spec."""
    return spec


def solve_nlp_block(spec: NLPBlockSpec, values: dict) -> dict:
    """The pool's ``solve``: build the block's NLP at ``values`` and run IPOPT from
    ``delta = 0`` and the iterate's powers; never raises."""
    t0 = time.perf_counter()
    p, T, G = spec.params, spec.n_slots, len(spec.start)
    opti = ca.Opti()
    dx, dy, pn = opti.variable(T, G), opti.variable(T, G), opti.variable(T, G)
    px, py = ca.DM(values["ux"]) + dx, ca.DM(values["uy"]) + dy
    obj, rate = _objective(spec, values, px, py, pn)
    if spec.rate_constraints and len(spec.hull):  # keep: R_min, or no lower than now
        floor = ca.vec(ca.DM(np.maximum(values["rate_floor"], 1.0)))  # (T, H) bit/s
        opti.subject_to(ca.vec(rate[:, spec.hull.tolist()]) / floor >= 1.0)
    rho = values["rho"]
    opti.subject_to(ca.vec(dx * dx + dy * dy) / rho**2 <= 1.0)
    _dynamics(spec, opti, px, py)
    x0, x1, y0, y1 = p.area_m
    opti.subject_to(opti.bounded(x0 + MARGIN_M, ca.vec(px), x1 - MARGIN_M))
    opti.subject_to(opti.bounded(y0 + MARGIN_M, ca.vec(py), y1 - MARGIN_M))
    for (cx, cy), r, idx in zip(spec.threats, spec.keep_out_m, values["threat_idx"], strict=True):
        if len(idx):
            d2 = (ca.vec(px)[idx.tolist()] - cx) ** 2 + (ca.vec(py)[idx.tolist()] - cy) ** 2
            opti.subject_to(d2 / (r + MARGIN_M) ** 2 >= 1.0)
    idx, nx, ny, c = values["rows"]
    if len(idx):
        lhs = ca.DM(nx) * ca.vec(dx)[idx.tolist()] + ca.DM(ny) * ca.vec(dy)[idx.tolist()]
        opti.subject_to(lhs >= ca.DM(c))
    has_users = ca.DM(np.broadcast_to(spec.counts > 0, (T, G)).astype(float))
    opti.subject_to(opti.bounded(0.0, ca.vec(pn), ca.vec(has_users)))
    opti.minimize(-obj)
    opti.set_initial(pn, values["pn0"])
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", **spec.ipopt})
    build_s = time.perf_counter() - t0
    out = {"build_s": build_s}
    try:
        opti.solve()
        read = opti.value
    except RuntimeError:  # IPOPT did not succeed: its last iterate, if any, is judged anyway
        read = opti.debug.value
    stats = opti.stats()
    out["status"] = str(stats.get("return_status", "unknown"))
    out["solver_s"] = time.perf_counter() - t0 - build_s
    out["ipopt_iterations"] = int(stats.get("iter_count", 0))
    try:
        d = np.stack([np.asarray(read(dx)).reshape(T, G), np.asarray(read(dy)).reshape(T, G)], -1)
        power = np.asarray(read(pn)).reshape(T, G)
        gain = float(read(obj)) - float(values["obj_at_start"])
        g = np.asarray(read(opti.g)).ravel()
        lbg, ubg = np.asarray(read(opti.lbg)).ravel(), np.asarray(read(opti.ubg)).ravel()
    except RuntimeError:
        return out
    viol = np.concatenate([[0.0], lbg - g, g - ubg])
    out["primal_infeasibility"] = float(np.nanmax(np.where(np.isfinite(viol), viol, 0.0)))
    usable = np.all(np.isfinite(d)) and np.all(np.isfinite(power))
    if usable and gain > 0.0 and out["primal_infeasibility"] <= FEASIBILITY_TOL:
        out.update(delta=d, pn=power, value=gain)
    else:  # IPOPT stopped short (iteration cap): the block keeps its UAVs where they are
        out.update(delta=np.zeros_like(d), pn=values["pn0"], value=0.0, kept_start=True)
    return out


def _objective(spec: NLPBlockSpec, values, px, py, pn):
    """The block's part of the per-slot Dinkelbach model, scaled (module docstring), and
    the (T, K_b) rates of its users, bit/s."""
    p, T = spec.params, spec.n_slots
    comm, prop = _powers(spec, px, py, pn)
    owner = spec.owner.tolist()
    n_user = ca.DM(np.broadcast_to(spec.counts[spec.owner], (T, len(spec.owner))).astype(float))
    qx = ca.DM(np.broadcast_to(spec.users[:, 0], (T, len(spec.owner))).copy())
    qy = ca.DM(np.broadcast_to(spec.users[:, 1], (T, len(spec.owner))).copy())
    rate = user_rate(px[:, owner], py[:, owner], pn[:, owner], qx, qy, n_user, p)  # (T, K_b)
    weight, lam_w = ca.DM(values["weight"]), ca.DM(values["lam_w"])
    value = ca.dot(weight, ca.sum2(rate)) - ca.dot(lam_w, ca.sum2(comm + prop))
    return values["scale"] * value, rate


def _powers(spec: NLPBlockSpec, px, py, pn):
    """(T, G) transmit power (0 for a UAV without users) and propulsion, W."""
    p, T, G = spec.params, spec.n_slots, len(spec.start)
    start = ca.DM(spec.start.T)  # (2, G) -> rows
    sx = px - ca.vertcat(start[0, :], px[: T - 1, :])
    sy = py - ca.vertcat(start[1, :], py[: T - 1, :])
    speed = ca.sqrt((sx * sx + sy * sy) / p.slot_s**2 + spec.eps_speed**2)
    comm = p.p_max_w * pn * ca.DM(np.broadcast_to(spec.counts > 0, (T, G)).astype(float))
    return comm, propulsion_power_w(speed, p, casadi_ops())


def _dynamics(spec: NLPBlockSpec, opti, px, py) -> None:
    """Speed (1 mm below V_max dt) and acceleration (the NLP's margin) constraints."""
    p, T = spec.params, spec.n_slots
    start = ca.DM(spec.start.T)
    sx = px - ca.vertcat(start[0, :], px[: T - 1, :])
    sy = py - ca.vertcat(start[1, :], py[: T - 1, :])
    opti.subject_to(ca.vec(sx * sx + sy * sy) / (p.max_step_m - MARGIN_M) ** 2 <= 1.0)
    if p.max_step_change_m is not None and T > 1:
        ax, ay = sx[1:, :] - sx[: T - 1, :], sy[1:, :] - sy[: T - 1, :]
        limit = p.max_step_change_m - ACCEL_MARGIN_M
        opti.subject_to(ca.vec(ax * ax + ay * ay) / limit**2 <= 1.0)


# --- the fleet side: specs, values, the combined step -------------------------------------------


def nlp_block_specs(fleet: Fleet, blocks, settings) -> list[NLPBlockSpec]:
    """One :class:`NLPBlockSpec` per block."""
    specs = []
    for idx in blocks:
        members = np.flatnonzero((fleet.assignment >= idx[0]) & (fleet.assignment <= idx[-1]))
        hull_users = np.concatenate([fleet.hulls[m] for m in idx]).astype(int)
        specs.append(
            NLPBlockSpec(
                params=fleet.params,
                start=fleet.start[idx],
                users=fleet.users[members],
                owner=fleet.assignment[members] - idx[0],
                counts=fleet.counts[idx],
                hull=np.searchsorted(members, np.sort(hull_users)),
                threats=fleet.threats,
                keep_out_m=np.asarray(fleet.threat_radii_m, dtype=float),
                n_slots=fleet.T,
                eps_speed=settings.eps_speed,
                ipopt={
                    "max_iter": settings.max_iter,
                    "tol": float(settings.tol),
                    "max_wall_time": float(settings.max_wall_s),
                    "constr_viol_tol": CONSTR_VIOL_TOL,
                },
                rate_constraints=settings.rate_constraints,
            )
        )
    return specs


def nlp_block_values(fleet: Fleet, cur: Iterate, rho: float, settings, blocks):
    """Every block's values at ``cur``: per block (values, unit of its value in bit/J)."""
    p, T, M = fleet.params, fleet.T, fleet.M
    u = cur.positions[1:]
    _, _, rates, total = fixed_association_ee(fleet, cur.positions, cur.tx_power_w)
    weight = 1.0 / (T * total)
    lam = rates.sum(axis=1) / total  # bit/J
    row_t, row_m, row_nx, row_ny, row_c = fleet_rows(fleet, u, rho, threats=False)  # separation
    reach = [  # (T, M) entries a step of rho can bring inside each keep-out
        np.linalg.norm(u - g, axis=-1) <= r + MARGIN_M + rho
        for g, r in zip(fleet.threats, fleet.threat_radii_m, strict=True)
    ]
    floor = np.minimum(rates, p.r_min_bps) * (1.0 - 1e-6)  # keep: R_min, or no worse than now
    out = []
    for spec_idx in blocks:
        g0, G = spec_idx[0], len(spec_idx)
        scale = M / (G * EE_SCALE_BIT_PER_J)  # a block's value on the fleet's scale
        hull_users = np.sort(np.concatenate([fleet.hulls[m] for m in spec_idx]).astype(int))
        mine = (row_m >= g0) & (row_m <= spec_idx[-1])
        vals = {
            "rho": rho,
            "ux": u[:, spec_idx, 0],
            "uy": u[:, spec_idx, 1],
            "pn0": cur.tx_power_w[:, spec_idx] / p.p_max_w,
            "weight": weight,
            "lam_w": weight * lam,
            "scale": scale,
            "threat_idx": [
                np.flatnonzero(r[:, spec_idx].flatten(order="F")).astype(int) for r in reach
            ],
            "rows": (
                (row_m[mine] - g0) * T + row_t[mine],
                row_nx[mine],
                row_ny[mine],
                row_c[mine],
            ),
            "rate_floor": floor[:, hull_users],
        }
        share = np.isin(np.arange(M), spec_idx)
        vals["obj_at_start"] = scale * float(
            weight @ rates[:, np.isin(fleet.assignment, spec_idx)].sum(axis=1)
            - (weight * lam) @ _block_power(fleet, cur, share, settings.eps_speed)
        )
        out.append((vals, scale))
    return out


def _block_power(fleet: Fleet, cur: Iterate, share: np.ndarray, eps_speed: float) -> np.ndarray:
    """(T,) transmit plus propulsion power of the UAVs ``share`` marks, W (smoothed speed
    as the block model has it)."""
    p = fleet.params
    steps = np.diff(cur.positions, axis=0)[:, share]
    speed = np.sqrt((steps**2).sum(axis=-1) / p.slot_s**2 + eps_speed**2)
    comm = np.where(fleet.counts[share] > 0, cur.tx_power_w[:, share], 0.0)
    return (comm + propulsion_power_w(speed, p)).sum(axis=1)


def nlp_step(fleet: Fleet, cur: Iterate, blocks, results, settings):
    """The combined step: every solved block's positions and powers (clipped into
    [0, P_max]); the others stay. Returns (positions, tx_power_w, True)."""
    p = fleet.params
    pos, power = cur.positions.copy(), cur.tx_power_w.copy()
    for idx, r in zip(blocks, results, strict=True):
        if "delta" in r:
            pos[1:, idx] += r["delta"]
            power[:, idx] = np.clip(r["pn"] * p.p_max_w, 0.0, p.p_max_w)
    return pos, power, True


NLP_BLOCKS = Decomposition(
    "nlp blocks",
    build_nlp_block,
    solve_nlp_block,
    nlp_block_specs,
    nlp_block_values,
    nlp_step,
    lambda settings: False,
)


def solve_nlp_blocks(problem: Problem, settings, seed: int) -> Solution:
    """The decomposed NLP (module docstring); deterministic, ``seed`` is not used."""
    return solve_decomposed(
        problem,
        settings,
        NLP_BLOCKS,
        settings.block_iters,
        BLOCK_TOL,
        settings.trust_region_m,
    )
