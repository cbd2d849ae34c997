"""The SCA in one realised world (SPEC 10-11): the whole-horizon solver of the
``clairvoyant`` closed-loop controller.

``baselines/sca.py`` maximises the plan EE of the calm scenario: fixed users, every user
on, one threat set, every UAV up, still air. Here the same successive convex
approximation (the same bounds, cones, trust region, power block and acceptance test)
runs in a :class:`~uavbench.sim.World` that is known in advance, slot by slot:

* users: slot t's positions ``users_m[t]`` and activity; an inactive user has rate 0,
  takes no bandwidth and counts in no N_m (SPEC 10), so it leaves the rate bounds, the
  power block and the minimum-rate hulls of that slot;
* association: fixed per slot, the evaluator's strongest signal of the warm start in the
  world (a failed UAV is nobody's, SPEC 11), so the fixed-association EE of the warm
  start is the evaluator's;
* threats: every keep-out disc in force in slot t (pop-up, moving, growing) gets a
  linearised row in slot t only; the discs of one slot are packed into "lanes" (lane l of
  slot t: its l-th disc in force), so the subproblem holds max_t (discs in force) rows
  per UAV-slot. A (slot, UAV, disc) that the evaluator excuses at the iterate
  (:func:`uavbench.evaluator.unavoidable_threat_pairs`: no plan from the iterate's
  q_(e-1) keeps out) has no row, as it costs the plan nothing; every other one is a hard
  row, or, when the warm start has an avoidable violation, a soft row under the exact
  penalty of ``sca.SLACK_PENALTY`` with the avoidable keep-out depth judging progress (as
  the SCA's recovery, docs/model.md);
* fleet: a failed UAV is held where it is from its failure slot on (as the closed loop
  lands it), draws no power and is out of the separation and threat rows;
* wind: the steps in the propulsion, speed and acceleration terms are air moves,
  ground move - w_t dt (SPEC 10; the evaluator's airspeed), so the plan can be flown by
  commanding them.

A step is accepted when the evaluator, in the world, finds the plan valid and feasible
but for unavoidable violations (SPEC 11) and its fixed-association EE did not drop.
:func:`solve_in_world` returns the best of the SCA's result and its warm start by the
evaluator's (feasible, EE). Loops run over slots, UAVs and lanes when the model is
built or linearised, never over users.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

import uavbench as ub
from uavbench.anytime import AnytimeRecorder
from uavbench.baselines.sca import (
    RATE_SCALE,
    SLACK_PENALTY,  # noqa: F401  (documented above)
    Iterate,
    Iteration,
    PositionSubproblem,
    SCASettings,
    _solution,
    induced_factor,
    keep_out_offset,
    progresses,
    trust_region_loop,
)
from uavbench.baselines.sca_model import RATE_MARGIN, min_rate_radius, path_loss_curvature
from uavbench.channel import gain_from_sq_distance, path_loss_derivatives, rate_bps
from uavbench.closedloop import plan_key
from uavbench.energy import blade_power_w, parasite_coefficient, propulsion_power_w
from uavbench.evaluator import DIST_TOL_M, unavoidable_threat_pairs
from uavbench.geometry import hull_vertices
from uavbench.methods import Problem
from uavbench.params import SystemParams
from uavbench.sim import World

# --- the world's data under a fixed per-slot association ----------------------------------------


@dataclass(frozen=True, eq=False)
class WorldFleet:
    """The fixed-association data of one problem in one world (module docstring).

    users (T, K, 2) m; served (T, K) bool: active and assigned to a live UAV;
    assignment (T, K); counts (T, M) N_m of served users; onehot (T, K, M) float, the
    served association; alive (T, M); wind_step_m (T, 2) w_t dt; hulls: per UAV the
    users ever a hull vertex of its served users, with ``hull_mask`` (T, n_m) where they
    are one; lanes (module docstring): lane_disc (L, T) disc index, lane_live (L, T).
    ``threats`` is empty: the discs are the lanes'.
    """

    params: SystemParams
    users: np.ndarray
    served: np.ndarray
    assignment: np.ndarray
    counts: np.ndarray
    onehot: np.ndarray
    alive: np.ndarray
    wind_step_m: np.ndarray
    hulls: tuple[np.ndarray, ...]
    hull_mask: tuple[np.ndarray, ...]
    lane_disc: np.ndarray
    lane_live: np.ndarray
    world: World
    scenario: object
    start: np.ndarray
    T: int
    M: int
    threats: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    threat_radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def transmitting(self) -> np.ndarray:
        """(T, M) UAVs up with a served user (their power counts in C_m)."""
        return (self.counts > 0) & self.alive


def world_arrays(scenario, world: World, n_uavs: int):
    """(users (T, K, 2), active (T, K), alive (T, M), wind step (T, 2) m) of ``world``."""
    p, t = scenario.params, world.n_slots
    users = (
        world.users_m
        if world.users_m is not None
        else np.broadcast_to(scenario.users, (t,) + scenario.users.shape)
    )
    active = np.ones((t, scenario.n_users), bool) if world.active is None else world.active
    alive = np.ones((t, n_uavs), bool) if world.alive_uavs is None else world.alive_uavs
    wind = np.zeros((t, 2)) if world.wind_mps is None else world.wind_mps * p.slot_s
    return np.asarray(users, dtype=np.float64), active, alive, wind


def lanes(world: World) -> tuple[np.ndarray, np.ndarray]:
    """(lane_disc (L, T), lane_live (L, T)): lane l of slot t is its l-th disc in force."""
    live = world.threat_live(np.arange(1, world.n_slots + 1))  # (T, N')
    count = live.sum(axis=1)
    n_lanes = int(count.max()) if count.size else 0
    order = np.argsort(~live, axis=1, kind="stable")[:, :n_lanes]  # live discs first
    return order.T.copy(), np.arange(n_lanes)[:, None] < count[None, :]


def world_fleet(problem: Problem, world: World, warm: ub.Plan) -> WorldFleet:
    """The :class:`WorldFleet` with the association of ``warm`` in ``world``."""
    sc, m = problem.scenario, problem.n_uavs
    users, active, alive, wind = world_arrays(sc, world, m)
    assoc = np.asarray(ub.evaluate(sc, warm, world).association, dtype=np.intp)  # (T, K)
    served = active & np.take_along_axis(alive, assoc, axis=1)
    onehot = np.eye(m)[assoc] * served[..., None]
    hulls, masks = [], []
    for j in range(m):  # setup: per slot and UAV, the hull of its served users
        per_slot = [
            hull_vertices(users[t], np.flatnonzero(onehot[t, :, j])) for t in range(len(users))
        ]
        ever = np.unique(np.concatenate(per_slot)).astype(np.intp)
        hulls.append(ever)
        masks.append(np.stack([np.isin(ever, v) for v in per_slot]))
    lane_disc, lane_live = lanes(world)
    return WorldFleet(
        params=sc.params,
        users=users,
        served=served,
        assignment=assoc,
        counts=onehot.sum(axis=1).round().astype(np.int64),
        onehot=onehot,
        alive=alive,
        wind_step_m=wind,
        hulls=tuple(hulls),
        hull_mask=tuple(masks),
        lane_disc=lane_disc,
        lane_live=lane_live,
        world=world,
        scenario=sc,
        start=np.asarray(problem.start, dtype=np.float64),
        T=world.n_slots,
        M=m,
    )


def _per_user(f: WorldFleet, values: np.ndarray) -> np.ndarray:
    """(T, K, ...) each user's serving UAV's entry of ``values`` (T, M, ...)."""
    idx = f.assignment.reshape(f.assignment.shape + (1,) * (values.ndim - 2))
    return np.take_along_axis(values, idx, axis=1)


def _served_terms(f: WorldFleet, pos: np.ndarray):
    """(diff u - q (T, K, 2) m, N_m of each user (T, K) >= 1) for slot positions (T, M, 2)."""
    n_user = np.maximum(_per_user(f, f.counts), 1)
    return _per_user(f, pos) - f.users, n_user


def world_ee(f: WorldFleet, positions: np.ndarray, tx_power_w: np.ndarray):
    """Exact plan EE in the world under the fixed association (SPEC 3-4, 10-11): (ee,
    ee_per_slot (T,), rates (T, K) bit/s, total power (T,) W); the evaluator's whenever
    its strongest-signal association is ``f.assignment``."""
    p = f.params
    diff, n_user = _served_terms(f, positions[1:])
    gain = gain_from_sq_distance((diff * diff).sum(axis=-1), p)
    rates = rate_bps(gain, _per_user(f, tx_power_w) / n_user, p.bandwidth_hz / n_user, p)
    rates = np.where(f.served, rates, 0.0)
    air = np.diff(positions, axis=0) - f.wind_step_m[:, None]
    prop = np.where(f.alive, propulsion_power_w(np.linalg.norm(air, axis=-1) / p.slot_s, p), 0.0)
    total = (prop + np.where(f.transmitting, tx_power_w, 0.0)).sum(axis=1)
    ee_slot = np.divide(rates.sum(axis=1), total, out=np.zeros(f.T), where=total > 0)
    return float(ee_slot.mean()), ee_slot, rates, total


def world_rate_terms(f: WorldFleet, pos: np.ndarray, tx_power_w: np.ndarray, trust_m: float):
    """``sca_model.rate_bound_terms`` per slot: (r0, a, b (T, K), diff (T, K, 2)), 0 for a
    user not served."""
    p = f.params
    diff, n_user = _served_terms(f, pos)
    s0 = (diff * diff).sum(axis=-1)
    psi, dpsi, _ = path_loss_derivatives(s0, p)
    gamma = _per_user(f, tx_power_w) / (n_user * p.noise_w)
    bw = np.where(f.served, p.bandwidth_hz / n_user, 0.0)
    r0 = bw * np.log2(1.0 + gamma / psi)
    slope = bw / math.log(2.0) * gamma / (psi * (psi + gamma))
    a = slope * dpsi
    b = a + slope * 0.5 * path_loss_curvature(p) * (2.0 * np.sqrt(s0) + trust_m) ** 2
    return r0, a, b, diff


def per_uav(f: WorldFleet, values: np.ndarray) -> np.ndarray:
    """(T, M) sum of ``values`` (T, K) over each UAV's served users."""
    return np.einsum("tk,tkm->tm", values, f.onehot)


def per_uav_max(f: WorldFleet, values: np.ndarray) -> np.ndarray:
    """(T, M) largest of ``values`` (T, K) over each UAV's served users; 0 with none."""
    out = np.zeros(f.T * f.M)
    flat = (f.assignment + f.M * np.arange(f.T)[:, None])[f.served]
    np.maximum.at(out, flat, values[f.served])
    return out.reshape(f.T, f.M)


def world_power_block(f: WorldFleet, positions, tx_power_w, mode: str, iters: int):
    """``sca_model.power_block`` per slot's served users and live UAVs: the best powers
    (T, M) W for fixed positions (exact Dinkelbach per slot), and False when ``mode`` is
    hard and some R_min cannot be met at P_max."""
    p = f.params
    diff, n_user = _served_terms(f, positions[1:])
    psi = path_loss_derivatives((diff * diff).sum(axis=-1), p)[0]
    s = np.where(f.served, 1.0 / (psi * n_user * p.noise_w), 0.0)
    bw = p.bandwidth_hz / n_user / math.log(2.0)
    air = np.diff(positions, axis=0) - f.wind_step_m[:, None]
    speed = np.linalg.norm(air, axis=-1) / p.slot_s
    prop = np.where(f.alive, propulsion_power_w(speed, p), 0.0).sum(axis=1)
    on = f.transmitting
    hi = np.where(on, p.p_max_w, 0.0)
    with np.errstate(over="ignore"):
        need = np.expm1(math.log(2.0) * p.r_min_bps * f.counts / p.bandwidth_hz)
    p_req = (1.0 + 2.0 * RATE_MARGIN) * per_uav_max(f, psi) * f.counts * p.noise_w * need
    ok = True
    if mode == "off":
        lo = np.zeros_like(hi)
    elif mode == "keep":
        lo = np.minimum(p_req, tx_power_w)
    else:
        ok = bool((p_req <= hi).all())
        lo = np.minimum(p_req, hi)

    def ee(pw):
        num = (bw * np.log1p(_per_user(f, pw) * s)).sum(axis=1)
        den = np.where(on, pw, 0.0).sum(axis=1) + prop
        return np.divide(num, den, out=np.zeros(f.T), where=den > 0)

    pw = np.clip(tx_power_w, lo, hi)
    lam = ee(pw)
    for _ in range(iters):
        lo_b, hi_b = lo.copy(), hi.copy()
        for _ in range(50):  # argmax f_m(P) - lam P: bisect f_m'(P) = lam
            mid = 0.5 * (lo_b + hi_b)
            up = per_uav(f, bw * s / (1.0 + _per_user(f, mid) * s)) > lam[:, None]
            lo_b, hi_b = np.where(up, mid, lo_b), np.where(up, hi_b, mid)
        cand = np.where(on, 0.5 * (lo_b + hi_b), 0.0)
        pw = np.where((ee(cand) > lam)[:, None], cand, pw)
        new = ee(pw)
        if np.all(new - lam <= 1e-12 * np.abs(lam)):
            break
        lam = new
    return np.where(f.alive, pw, 0.0), ok


def excused_pairs(f: WorldFleet, positions: np.ndarray):
    """(inside, trapped) (T, M, N') of ``positions`` in the world, as the evaluator
    counts them (SPEC 11)."""
    wind = f.world.wind_mps
    inside, trapped = unavoidable_threat_pairs(f.scenario, positions[None], f.world, wind)
    return inside[0], trapped[0]


def avoidable_depth_m(f: WorldFleet, positions: np.ndarray) -> float:
    """Summed depth of the avoidable keep-out violations (inside, not excused) of slots
    1..T, m x slots: what a recovery drives to 0."""
    inside, trapped = excused_pairs(f, positions)
    d = np.linalg.norm(positions[1:, :, None, :] - f.world.threat_centers_m, axis=-1)
    depth = np.maximum(f.world.keep_out_m - DIST_TOL_M - d, 0.0)
    return float(np.where(inside & ~trapped, depth, 0.0).sum())


# --- the position subproblem in the world -------------------------------------------------------


class WorldSubproblem(PositionSubproblem):
    """``sca.PositionSubproblem`` on a :class:`WorldFleet` (module docstring): air steps
    (wind), per-slot minimum-rate hulls, one keep-out row per lane and UAV-slot with
    parameter normals ``lnx``, ``lny`` and offsets ``lc`` (a row that cannot bind is
    written ``dx >= -(2 rho + 1)``), failed UAVs held still and out of the objective."""

    def _variables(self):
        v = super()._variables()
        w = self.fleet.wind_step_m
        if w.any():  # the step terms are air moves: ground move - w_t dt
            ones = np.ones((1, self.fleet.M))
            v.sx0, v.sy0 = v.sx0 - w[:, :1] @ ones, v.sy0 - w[:, 1:] @ ones
        return v

    def _cones(self, v):
        mode, self.rate_mode = self.rate_mode, "off"  # the calm hulls are left out
        try:
            soc_t, soc_x = super()._cones(v)
        finally:
            self.rate_mode = mode
        if mode == "off":
            return soc_t, soc_x
        f, T = self.fleet, self.fleet.T
        px, py = v.ux + v.dx, v.uy + v.dy
        for m, idx in enumerate(f.hulls):  # |u_m[t] - q_k[t]| <= cap[t, k]
            if len(idx) == 0:
                continue
            ones = np.ones((1, len(idx)))
            q = f.users[:, idx]  # (T, n, 2)
            soc_t.append(v.vec(self._param(f"hull_r{m}", (T, len(idx)))))
            gx = cp.reshape(px[:, m], (T, 1), order="F") @ ones - q[..., 0]
            gy = cp.reshape(py[:, m], (T, 1), order="F") @ ones - q[..., 1]
            soc_x.append(cp.vstack([v.vec(gx), v.vec(gy)]))
        return soc_t, soc_x

    def _linear_constraints(self, v) -> list:
        f, T, M = self.fleet, self.fleet.T, self.fleet.M
        cons = super()._linear_constraints(v)  # speed, area, separation (no calm threats)
        keep_out = f.world.keep_out_m
        for lane in range(len(f.lane_disc)):
            row = cp.multiply(self._param(f"lnx{lane}", (T, M)), v.dx) + cp.multiply(
                self._param(f"lny{lane}", (T, M)), v.dy
            )
            if self.soft_threats:
                s = cp.Variable((T, M), nonneg=True, name=f"lane_s{lane}")
                self.slacks.append(s)
                row = row + float(keep_out[f.lane_disc[lane]].max()) * s
            cons.append(row >= self._param(f"lc{lane}", (T, M)))
        dead = (~f.alive).astype(float)
        if dead.any():  # SPEC 11: a failed UAV stays where it is (the loop lands it)
            cons += [cp.multiply(dead, v.ddx) == 0, cp.multiply(dead, v.ddy) == 0]
        return cons

    def _objective(self, v):
        f, p, T = self.fleet, self.fleet.params, self.fleet.T
        prop_var = (
            blade_power_w(v.step2 / p.slot_s**2, p)
            + p.induced_power_w * v.y
            + (parasite_coefficient(p) / p.slot_s**3) * v.step3
        )
        prop_var = cp.multiply(f.alive.astype(float), prop_var)  # a failed UAV draws none
        return (
            2.0 * self._param("qt_y", T, nonneg=True) @ v.root
            - self._param("qt_y2", T, nonneg=True) @ cp.sum(prop_var, axis=1)
        ) / T

    def set_iterate(self, positions: np.ndarray, tx_power_w: np.ndarray, rho: float) -> None:
        """Linearise at the iterate (``sca.PositionSubproblem.set_iterate`` per slot)."""
        f, p, par = self.fleet, self.fleet.params, self.par
        u = positions[1:]
        air = np.diff(positions, axis=0) - f.wind_step_m[:, None]
        par["rho"].value = rho
        par["ux"].value, par["uy"].value = u[..., 0], u[..., 1]
        step0 = np.linalg.norm(air, axis=-1)
        y0 = induced_factor(step0, p)
        par["ind_c"].value = -y0 * y0 + step0**2 / (p.hover_induced_velocity_mps * p.slot_s) ** 2
        par["ind_y"].value = 2.0 * y0
        _, _, rates, total = world_ee(f, positions, tx_power_w)
        num = RATE_SCALE * rates.sum(axis=1)
        qt_y = np.divide(np.sqrt(num), total, out=np.zeros(f.T), where=total > 0)
        par["qt_y"].value, par["qt_y2"].value = qt_y, qt_y * qt_y
        const_power = np.where(f.transmitting, tx_power_w, 0.0).sum(axis=1)
        par["obj_c"].value = -float((qt_y * qt_y * const_power).sum()) / f.T
        r0, a, b, d = world_rate_terms(f, u, tx_power_w, rho)
        par["num_c"].value = RATE_SCALE * r0.sum(axis=1)
        par["num_b"].value = RATE_SCALE * per_uav(f, b)
        par["num_gx"].value = RATE_SCALE * per_uav(f, a * d[..., 0])
        par["num_gy"].value = RATE_SCALE * per_uav(f, a * d[..., 1])
        self._set_rows(positions, rho)
        if self.rate_mode != "off":
            self._set_hulls(u, tx_power_w, rho)

    def _set_rows(self, positions: np.ndarray, rho: float) -> None:
        """The lanes' keep-out rows and the separation rows at the iterate."""
        f, p, par = self.fleet, self.fleet.params, self.par
        u = positions[1:]
        free = -(2.0 * rho + 1.0)  # no step in the trust region reaches it
        _, trapped = excused_pairs(f, positions)  # (T, M, N')
        slot = np.arange(f.T)
        for lane, disc in enumerate(f.lane_disc):
            d = u - f.world.threat_centers_m[disc][:, None, :]  # (T, M, 2)
            r2 = (f.world.keep_out_m[disc] ** 2)[:, None]
            c = keep_out_offset((d * d).sum(axis=-1), r2, rho)
            excused = trapped[slot[:, None], np.arange(f.M)[None], disc[:, None]]
            binds = f.lane_live[lane][:, None] & f.alive & ~excused
            par[f"lnx{lane}"].value = np.where(binds, d[..., 0], 1.0)
            par[f"lny{lane}"].value = np.where(binds, d[..., 1], 0.0)
            par[f"lc{lane}"].value = np.where(binds, c, free)
        for i, j in self.pairs:
            d2 = ((u[:, i] - u[:, j]) ** 2).sum(axis=-1)
            c = keep_out_offset(d2, p.d_min_m**2, rho)
            both = f.alive[:, i] & f.alive[:, j]
            par[f"sep_c{i}_{j}"].value = np.where(both, c, -2.0 * np.sqrt(d2) * rho - 1.0)

    def _set_hulls(self, u: np.ndarray, tx_power_w: np.ndarray, rho: float) -> None:
        """Minimum-rate caps per slot and hull vertex (``keep``: no farther than the
        iterate's farthest vertex); a user that is no vertex in a slot gets a cap no step
        reaches."""
        f = self.fleet
        cap = min_rate_radius(f, tx_power_w)  # (T, M), per slot's N_m
        for m, idx in enumerate(f.hulls):
            if len(idx) == 0:
                continue
            mask = f.hull_mask[m]
            dist = np.linalg.norm(u[:, m, None] - f.users[:, idx], axis=-1)  # (T, n)
            own = cap[:, m, None]
            if self.rate_mode == "keep":
                far = np.where(mask, dist, 0.0).max(axis=1, keepdims=True)
                own = np.maximum(own, far)
            self.par[f"hull_r{m}"].value = np.where(mask, own, dist + rho + 1.0)


# --- the loop -----------------------------------------------------------------------------------


def hold_failed(f: WorldFleet, positions: np.ndarray) -> np.ndarray:
    """``positions`` (T+1, M, 2) with every failed UAV held, from its failure slot on, at
    its position before it (as the closed loop lands it, SPEC 11)."""
    up = np.vstack([np.ones((1, f.M), bool), f.alive])  # q_0 .. q_T
    last = np.maximum.accumulate(np.where(up, np.arange(f.T + 1)[:, None], 0), axis=0)
    return np.take_along_axis(positions, last[..., None], axis=0)


def _feasible(metrics, fixed_viol: int, mode: str, recovering: bool) -> bool:
    """``sca._feasible`` in the world: unavoidable threat slots (SPEC 11) are no
    violation; ``recovering`` leaves the threats to the avoidable depth."""
    rate_ok = mode != "hard" or fixed_viol == 0
    if recovering:
        safe = metrics.collision_slots == 0 and metrics.bounds_slots == 0
    else:
        safe = metrics.safety_violation_slots == metrics.unavoidable_slots
    return bool(metrics.dynamics_violations == 0 and safe and rate_ok)


def world_iterate(f: WorldFleet, plan: ub.Plan, mode: str, recovering: bool):
    """The :class:`~baselines.sca.Iterate` of ``plan`` in the world, and its metrics."""
    ee, _, rates, _ = world_ee(f, plan.positions, plan.tx_power_w)
    metrics = ub.evaluate(f.scenario, plan, f.world)
    viol = int((rates < f.params.r_min_bps)[f.served].sum())
    depth = avoidable_depth_m(f, plan.positions) if recovering else 0.0
    feasible, ok = _feasible(metrics, viol, mode, recovering), bool(metrics.feasible)
    return Iterate(plan.positions.copy(), plan.tx_power_w.copy(), ee, feasible, depth, ok), metrics


def world_iteration(f: WorldFleet, sub: WorldSubproblem, cur: Iterate, rho: float, settings):
    """``sca.sca_iteration`` in the world: linearise, solve, power block, judge in the
    world. Returns (the :class:`~baselines.sca.Iteration`, the new iterate or None, a
    failure message or None)."""
    sub.set_iterate(cur.positions, cur.tx_power_w, rho)
    res = sub.solve()
    rec = Iteration(res["status"], res["wall_s"], res["solver_s"], rho, cur.ee, res.get("value"))
    if "delta" not in res:
        return rec, None, f"failed: {res['status']}"
    new_pos = cur.positions.copy()
    new_pos[1:] += res["delta"]
    new_pos = hold_failed(f, new_pos)  # exactly, not to solver tolerance
    rec.ee_position_step = world_ee(f, new_pos, cur.tx_power_w)[0]
    mode = settings.rate_constraints
    new_pw, power_ok = world_power_block(
        f, new_pos, cur.tx_power_w, mode, settings.dinkelbach_iters
    )
    new, metrics = world_iterate(f, ub.Plan(new_pos, new_pw), mode, sub.soft_threats)
    rec.ee_fixed, rec.ee_eval = new.ee, float(metrics.ee)
    rec.accepted = bool(progresses(new.ee, new.depth_m, cur) and power_ok and new.feasible)
    failure = None if power_ok else "failed: power block infeasible (R_min above P_max)"
    return rec, new, failure


def solve_in_world(problem: Problem, world: World, settings: SCASettings, warm: ub.Plan):
    """The SCA over the whole horizon of ``world`` from ``warm`` (a plan as flown in it,
    starting at ``problem.start``): :func:`world_iteration` until converged or out of
    ``settings.max_iters``, a rejected step halving the trust region. Returns the
    :class:`~uavbench.methods.Solution` of the better of its result and ``warm`` by
    :func:`plan_key` (``stats["chosen"]`` says which); ``stats["anytime"]``: a point for
    the warm start, one per iteration and one for the choice (docs/usage.md)."""
    recorder = AnytimeRecorder(problem.scenario, world)
    mode = settings.rate_constraints
    f = world_fleet(problem, world, warm)
    recovering = avoidable_depth_m(f, warm.positions) > 0.0
    cur, warm_metrics = world_iterate(f, warm, mode, recovering)
    evals = 2  # the association's and the warm start's
    recorder.offer(float(warm_metrics.ee), cur.eval_feasible, evals)
    t0 = time.perf_counter()
    sub = WorldSubproblem(f, mode, soft_threats=recovering)
    build_s = time.perf_counter() - t0

    def step(at, rho: float):
        return world_iteration(f, sub, at, rho, settings)

    cur, log, status, evals = trust_region_loop(step, cur, settings, recorder, evals, "sca (world)")
    solution = _solution(f, sub, cur, log, status, build_s, warm_metrics)
    found = ub.evaluate(problem.scenario, solution.plan, world)
    if plan_key(found) < plan_key(warm_metrics):  # never worse than the plan it started from
        solution.plan = ub.Plan(warm.positions.copy(), warm.tx_power_w.copy())
        solution.stats["chosen"] = "warm_start"
    recorder.offer(float(found.ee), bool(found.feasible), evals + 1)
    solution.stats["anytime"] = recorder.to_dict()
    solution.stats["recovering"] = recovering
    solution.stats["lanes"] = len(f.lane_disc)
    return solution
