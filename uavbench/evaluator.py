"""The shared evaluator (SPEC sections 3-7): the only code that scores a plan.

Three layers, all vectorised over a leading batch axis, slots, UAVs and users:

* :func:`slot_metrics` scores N independent slots at once, after checking its
  input; :func:`score_slots` is the same without the checks, for callers whose
  input is valid by construction (the environment, the PSO objective).
* :func:`evaluate_batch` scores B whole plans (B, T+1, M, 2) by flattening
  them into B*T slots, processed in cache-sized chunks.
* :func:`evaluate` scores one :class:`~uavbench.plan.Plan`.

Decisions where SPEC.md is silent (also in docs/model.md):

* Association ties go to the lowest UAV index (``argmax``). When every UAV of
  a slot transmits 0 W all users tie and go to UAV 0, with rate 0.
* Violation tolerance is 1e-6 m for every distance check and 1e-9 W for the
  power ceiling. The start ``positions[0]`` is not a slot and is not checked.
* ``dynamics_violations`` counts UAV-slots that break the speed limit, UAV-slots
  whose power exceeds P_max and, when the scenario sets ``a_max_mps2``, UAV-slots
  over the acceleration limit (SPEC 10; under wind on the air velocity, see
  :func:`motion_metrics`). Negative or non-finite inputs are errors
  (:class:`~uavbench.plan.PlanError`), not violations: SPEC 6 lists P_m >= 0 as a
  dynamics check, but a negative power has no rate (log2 of 1 + a negative SNR).
* A plan may have any T >= 1 and M >= 1; the runner insists on the scenario's T.

The world (SPEC 10). A plan of a scenario with disturbances is scored in the world it
flew: the ``world`` given, else the world of the plan's ``world_seed`` (plans from the
environment and the closed loop carry it), else, when every seed gives the same score
(a pop-up threat, GPS errors or a compute rate only), the scenario's world of seed 0.
With wind, user mobility or activity and neither, :func:`scoring_world` refuses
(:class:`~uavbench.plan.PlanError`) rather than score the calm world in its place;
``world=uavbench.sim.static_world(scenario, M)`` asks for the calm world explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .channel import gain_from_sq_distance, rate_bps
from .energy import propulsion_power_w
from .failure import excused_rate_violations, live_collisions
from .geometry import inside_area, outside_threats, separated
from .plan import Plan, PlanError, check_plan_arrays, real_array
from .sim import SlotWorld, World, make_world, seeded_disturbances

_STATIC = SlotWorld()

DIST_TOL_M = 1e-6
POWER_TOL_W = 1e-9
CHUNK_LINKS = 1 << 16
"""Links (slot x UAV x user) per chunk in evaluate_batch; keeps buffers in cache."""
MAX_LINKS_AT_ONCE = 1 << 22
"""Most links one (N, M, K) block of :func:`_rates` holds (about 34 MB per float64 array):
larger blocks (a city-sized slot) are processed in chunks of users, which gives the same
numbers (every link and user is computed elementwise) with memory O(N M K_chunk + N K)."""


@dataclass(frozen=True, eq=False)
class SlotMetrics:
    """Metrics of N independent slots; every array has leading shape (N,).

    rates_bps (N, K); association (N, K) UAV index of each user;
    users_per_uav (N, M); speeds_mps, propulsion_w, comm_power_w (N, M);
    sum_rate_bps, total_power_w, ee, coverage, reward (N,);
    collision, threat, bounds, safety (N,) bool; n_covered (N,) users >= R_min;
    speed_violations, power_violations (N,) UAV counts; n_active (N,) users switched
    on (K without an activity disturbance, SPEC 10); worst_rate_bps (N,) lowest rate
    of an active user (inf when none is active).
    """

    rates_bps: np.ndarray
    association: np.ndarray
    users_per_uav: np.ndarray
    speeds_mps: np.ndarray
    propulsion_w: np.ndarray
    comm_power_w: np.ndarray
    sum_rate_bps: np.ndarray
    total_power_w: np.ndarray
    ee: np.ndarray
    coverage: np.ndarray
    collision: np.ndarray
    threat: np.ndarray
    bounds: np.ndarray
    safety: np.ndarray
    n_covered: np.ndarray
    speed_violations: np.ndarray
    power_violations: np.ndarray
    reward: np.ndarray
    n_active: np.ndarray
    worst_rate_bps: np.ndarray


def slot_metrics(scenario, positions_m, prev_positions_m, tx_power_w) -> SlotMetrics:
    """Score N slots (SPEC 3-7).

    positions_m, prev_positions_m: (N, M, 2) m, where the UAVs are in the
    slot and where they were one slot earlier; tx_power_w: (N, M) W.
    """
    pos = np.asarray(positions_m, dtype=np.float64)
    prev = np.asarray(prev_positions_m, dtype=np.float64)
    pw = np.asarray(tx_power_w, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2 or prev.shape != pos.shape:
        raise PlanError(
            f"positions and prev_positions must both be (N, M, 2), got {pos.shape}, {prev.shape}"
        )
    if pw.shape != pos.shape[:2]:
        raise PlanError(f"tx_power_w must be {pos.shape[:2]}, got {pw.shape}")
    check_plan_arrays(np.stack([prev, pos], axis=1), pw[:, None, :])
    return score_slots(scenario, pos, prev, pw)


def score_slots(
    scenario, pos: np.ndarray, prev: np.ndarray, pw: np.ndarray, world: SlotWorld | None = None
) -> SlotMetrics:
    """:func:`slot_metrics` without its input checks: the evaluator's fast path.

    pos, prev (N, M, 2) float64 m, pw (N, M) float64 W, finite and pw >= 0. For
    callers that build valid input by construction; anything else goes through
    :func:`slot_metrics`. ``world`` (:class:`~uavbench.sim.SlotWorld`, SPEC 10): the
    slots' user positions, active users, wind and threats; None is the static world
    of SPEC 1-9, scored by exactly the same operations as before the extensions.

    With activity, an inactive user is left out of its strongest UAV's user count (its
    ``association`` entry still names that UAV), takes no bandwidth, has rate 0
    and is left out of coverage (active users covered / active users; 1 when none is
    active) and R_min. With wind, ``speeds_mps`` is the airspeed |(q_t - q_(t-1)) / dt -
    w_t|: propulsion and the speed limit use it (SPEC 10). A failed UAV (``alive_uavs``,
    SPEC 11) is nobody's strongest signal, draws no power (propulsion and transmission 0)
    and is out of the separation, threat, area, speed and power checks; ``speeds_mps``
    still reports its motion.
    """
    w = world if world is not None else _STATIC
    rates, assoc, counts = _rates(scenario, pos, pw, w.users_m, w.active, w.alive_uavs)
    return score_from_rates(scenario, pos, prev, pw, w, rates, assoc, counts)


def score_from_rates(
    scenario,
    pos: np.ndarray,
    prev: np.ndarray,
    pw: np.ndarray,
    w: SlotWorld,
    rates: np.ndarray,
    assoc: np.ndarray,
    counts: np.ndarray,
) -> SlotMetrics:
    """The rest of :func:`score_slots` once the rates are known (SPEC 4, 6, 7): power, EE,
    coverage, violations and the eq. 22 reward of N slots. rates (N, K) bit/s, assoc
    (N, K), counts (N, M) as ``_rates`` gives them; ``w`` the slots' world (never None).
    The PSO's fast kernel (``baselines/pso_kernel.py``) computes the rates its own,
    exact, way and scores them here."""
    p = scenario.params
    alive = w.alive_uavs
    if w.wind_mps is None:
        speeds = np.linalg.norm(pos - prev, axis=-1) / p.slot_s
    else:
        speeds = np.linalg.norm((pos - prev) / p.slot_s - w.wind_mps[:, None, :], axis=-1)
    propulsion = propulsion_power_w(speeds, p)
    comm = np.where(counts > 0, pw, 0.0)
    if alive is not None:  # SPEC 11: a failed UAV draws no power
        propulsion = np.where(alive, propulsion, 0.0)
        comm = np.where(alive, comm, 0.0)
    total = (propulsion + comm).sum(axis=1)
    sum_rate = rates.sum(axis=1)
    if alive is None:
        ee = sum_rate / total
    else:  # with every UAV down a slot has no power and no rate: EE 0
        ee = np.divide(sum_rate, total, out=np.zeros(len(total)), where=total > 0)
    n_covered, n_active, coverage, worst = _coverage(rates, w.active, p.r_min_bps)

    collision, threat, bounds = _safety_flags(scenario, pos, w)
    safety = collision | threat | bounds
    step_limit = p.v_max_mps * p.slot_s + DIST_TOL_M
    over_speed = speeds * p.slot_s > step_limit
    over_power = pw > p.p_max_w + POWER_TOL_W
    if alive is not None:  # out of the speed and power checks from its failure on
        over_speed &= alive
        over_power &= alive
    speed_viol = over_speed.sum(axis=1)
    power_viol = over_power.sum(axis=1)
    reward = reward_eq22(ee, coverage, safety, p)
    return SlotMetrics(
        rates_bps=rates,
        association=assoc,
        users_per_uav=counts,
        speeds_mps=speeds,
        propulsion_w=propulsion,
        comm_power_w=comm,
        sum_rate_bps=sum_rate,
        total_power_w=total,
        ee=ee,
        coverage=coverage,
        collision=collision,
        threat=threat,
        bounds=bounds,
        safety=safety,
        n_covered=n_covered,
        speed_violations=speed_viol,
        power_violations=power_viol,
        reward=reward,
        n_active=n_active,
        worst_rate_bps=worst,
    )


def _coverage(rates: np.ndarray, active, r_min_bps: float):
    """Covered and active users, coverage and the worst active rate of N slots (SPEC 3;
    of the active users only with activity, SPEC 10), each (N,)."""
    n, k = rates.shape
    if active is None:
        n_covered = (rates >= r_min_bps).sum(axis=1)
        return n_covered, np.full(n, k), n_covered / k, rates.min(axis=1)
    n_covered = ((rates >= r_min_bps) & active).sum(axis=1)
    n_active = active.sum(axis=1)
    coverage = np.where(n_active > 0, n_covered / np.maximum(n_active, 1), 1.0)
    return n_covered, n_active, coverage, np.where(active, rates, np.inf).min(axis=1)


def _rates(scenario, pos: np.ndarray, pw: np.ndarray, users_m=None, active=None, alive=None):
    """Association and user rates of SPEC 3 for (N, M, 2) positions, (N, M) powers, with
    per-slot users (N, K, 2) and activity (N, K) when given (SPEC 10), and the live UAVs
    (N, M) when one fails (SPEC 11: a failed UAV is nobody's strongest signal).

    Returns rates (N, K) bit/s, association (N, K) int, users per UAV (N, M).
    """
    p = scenario.params
    if users_m is None:
        ux, uy = scenario.users[None, None, :, 0], scenario.users[None, None, :, 1]
    else:
        ux, uy = users_m[:, None, :, 0], users_m[:, None, :, 1]
    n, m, _ = pos.shape
    k = ux.shape[-1]
    per = max(1, MAX_LINKS_AT_ONCE // (n * m))
    pick = pw if alive is None else np.where(alive, pw, -1.0)  # a failed UAV receives < 0
    if per >= k:
        assoc, g_user = _strongest(pos, pick, ux, uy, p)
    else:  # a city-sized block: chunks of users, the same numbers
        parts = [
            _strongest(pos, pick, ux[..., a : a + per], uy[..., a : a + per], p)
            for a in range(0, k, per)
        ]
        assoc = np.concatenate([x[0] for x in parts], axis=1)
        g_user = np.concatenate([x[1] for x in parts], axis=1)
    flat = assoc + (m * np.arange(n))[:, None]
    if active is None:
        counts = np.bincount(flat.ravel(), minlength=n * m).reshape(n, m)
        n_user = np.take_along_axis(counts, assoc, axis=1)
    else:
        weights = active.ravel().astype(np.float64)
        counts = np.bincount(flat.ravel(), weights, n * m).astype(np.int64).reshape(n, m)
        n_user = np.maximum(np.take_along_axis(counts, assoc, axis=1), 1)
    if alive is not None:  # users land on a failed UAV only when every UAV is down: rate 0
        counts = np.where(alive, counts, 0)
        n_user = np.maximum(np.take_along_axis(counts, assoc, axis=1), 1)
        pw = np.where(alive, pw, 0.0)
    p_user = np.take_along_axis(pw, assoc, axis=1) / n_user
    rates = rate_bps(g_user, p_user, p.bandwidth_hz / n_user, p)
    if active is not None:
        rates = np.where(active, rates, 0.0)
    return rates, assoc, counts


def _strongest(pos: np.ndarray, pw: np.ndarray, ux, uy, p):
    """Association (N, K) and the serving UAV's gain (N, K) of users ``ux``, ``uy``
    (broadcastable to (N, 1, K)), SPEC 2-3; ties go to the lowest UAV index."""
    h2 = pos[:, :, 0, None] - ux  # (N, M, K)
    h2 *= h2
    dy = pos[:, :, 1, None] - uy
    dy *= dy
    h2 += dy
    gain = gain_from_sq_distance(h2, p)
    rx = np.multiply(gain, pw[:, :, None], out=h2)  # received power, reuses h2
    assoc = first_argmax_middle(rx)  # ties -> lowest index
    return assoc, np.take_along_axis(gain, assoc[:, None, :], axis=1)[:, 0, :]


def first_argmax_middle(x: np.ndarray) -> np.ndarray:
    """``x.argmax(axis=1)`` of a finite (N, M, K) array, the same indices (ties go to the
    lowest), about four times faster: numpy's argmax over a middle axis walks each
    length-M column alone, while ``max`` over it runs vectorised over K. So the column
    maxima come first; UAV m's tie flag carries the weight M - m, and the largest weight
    among the ties is the lowest index."""
    m = x.shape[1]
    weights = np.arange(m, 0, -1, dtype=np.min_scalar_type(m))[None, :, None]
    ties = np.equal(x, x.max(axis=1, keepdims=True)).view(np.uint8)
    weighted = np.multiply(ties, weights, dtype=weights.dtype)
    return m - weighted.max(axis=1).astype(np.intp)


def _safety_flags(scenario, pos: np.ndarray, world: SlotWorld | None = None):
    """Per-slot collision, threat and bounds flags (SPEC 6) for (N, M, 2) positions; the
    threats in force per slot when ``world`` has a pop-up threat (SPEC 10), and only the
    live UAVs when one fails (SPEC 11)."""
    p = scenario.params
    world = _STATIC if world is None else world
    alive = world.alive_uavs
    if alive is None:
        collision = ~separated(pos, p.d_min_m, DIST_TOL_M)
    else:
        collision = live_collisions(pos, alive, p.d_min_m, DIST_TOL_M)
    if world.threat_active is None:
        clear = outside_threats(
            pos, scenario.threat_centers_m, scenario.keep_out_radii_m, DIST_TOL_M
        )
    else:
        clear = outside_threats(
            pos, world.threat_centers_m, world.keep_out_m, DIST_TOL_M, world.threat_active[:, None]
        )
    inside = inside_area(pos, p.area_m, DIST_TOL_M)
    if alive is not None:
        clear, inside = clear | ~alive, inside | ~alive
    threat = ~clear.all(axis=1)
    bounds = ~inside.all(axis=1)
    return collision, threat, bounds


def reward_eq22(ee, coverage, safety, params) -> np.ndarray:
    """Slot reward of paper eq. (22), SPEC 7:
    ``zeta_e / E_max * EE - zeta_c * (1 - coverage) - zeta_saf * P_saf``."""
    return (
        params.zeta_e / params.e_max_bit_per_j * np.asarray(ee)
        - params.zeta_c * (1.0 - np.asarray(coverage))
        - params.zeta_saf * np.asarray(safety, dtype=np.float64)
    )


@dataclass(frozen=True, eq=False)
class Metrics:
    """Every reported metric of a plan (SPEC 4, 6, 7).

    From :func:`evaluate` the scalars are Python numbers and arrays have the
    shapes below; from :func:`evaluate_batch` every field gains a leading
    batch axis B, and ``metrics[i]`` gives the metrics of plan i.
    """

    ee: Any
    """Plan energy efficiency, mean of ee_per_slot, bit/J (eq. 16)."""
    ee_per_slot: np.ndarray
    """(T,) slot EE, bit/J."""
    rates_bps: np.ndarray
    """(T, K) user rates, bit/s."""
    association: np.ndarray
    """(T, K) serving UAV of each user."""
    users_per_uav: np.ndarray
    """(T, M) number of users served by each UAV."""
    coverage: Any
    """Mean over slots of the fraction of users with R_k >= R_min (with activity, SPEC
    10: of the slot's active users; 1 in a slot with none)."""
    coverage_per_slot: np.ndarray
    """(T,) covered fraction per slot (of the active users, with activity)."""
    safety_violation_slots: Any
    """Slots with any collision, threat or bounds violation."""
    collision_slots: Any
    """Slots with two UAVs closer than d_min."""
    threat_slots: Any
    """Slots with a UAV inside a threat radius plus d_safe."""
    bounds_slots: Any
    """Slots with a UAV outside the area."""
    safety_violation_pct: Any
    """safety_violation_slots as % of T."""
    unavoidable_slots: Any
    """Safety-violation slots whose only violations are unavoidable threat violations
    (SPEC 11: no plan from the state before the threat's event could have kept out;
    :func:`unavoidable_threat_pairs`); they do not make a plan infeasible."""
    rate_violations: Any
    """User-slots with R_k < R_min (active user-slots only, with activity)."""
    rate_violation_pct: Any
    """rate_violations as % of K*T (of the active user-slots, with activity)."""
    unavoidable_rate_violations: Any
    """Rate violations after a UAV failure that no plan could have avoided (SPEC 11: no
    live UAV could reach the user with R_min, :mod:`uavbench.failure`); counted in
    rate_violations, they do not make a plan infeasible."""
    speed_violations: Any
    """UAV-slots moving farther than V_max * delta_t."""
    power_violations: Any
    """UAV-slots transmitting more than P_max."""
    accel_violations: Any
    """UAV-slots t >= 2 whose velocity change exceeds a_max * delta_t (SPEC 10; 0 when the
    scenario sets no a_max)."""
    dynamics_violations: Any
    """speed_violations + power_violations + accel_violations; a valid plan has 0."""
    valid: Any
    """True when dynamics_violations == 0."""
    feasible: Any
    """True when the plan is valid, has no safety-violation slot but unavoidable ones
    and every user meets R_min in every slot but the unavoidable rate violations (SPEC 10,
    11): the plans a ranking compares."""
    worst_rate_bps: Any
    """Lowest user rate over all user-slots, bit/s (feasible plans: >= R_min)."""
    max_accel_mps2: Any
    """Largest |v_t - v_(t-1)| / delta_t over UAV-slots t >= 2, m/s^2 (0 when T = 1)."""
    max_heading_change_deg: Any
    """Largest turn between consecutive moves of one UAV, degrees (moves of at least
    1 mm; 0 when there are none)."""
    total_power_w: np.ndarray
    """(T,) fleet consumption sum_m C_m, W."""
    propulsion_power_w: np.ndarray
    """(T, M) propulsion power P(v), W."""
    comm_power_w: np.ndarray
    """(T, M) transmit power counted in C_m (0 for a UAV without users), W."""
    speeds_mps: np.ndarray
    """(T, M) speed of each move, m/s."""
    reward_per_slot: np.ndarray
    """(T,) eq. 22 reward."""
    mean_reward: Any
    """Mean of reward_per_slot."""

    def __getitem__(self, i: int) -> Metrics:
        """Metrics of plan i of a batch."""
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)[i]
            values[f.name] = v.item() if np.ndim(v) == 0 else v
        return Metrics(**values)

    def summary(self) -> dict[str, Any]:
        """The scalar metrics of one plan as a JSON-ready dict."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if np.ndim(v) == 0:
                out[f.name] = v.item() if isinstance(v, np.generic) else v
        return out


def scoring_world(
    scenario, n_uavs: int, world: World | None = None, world_seed: int | None = None
) -> World | None:
    """The world a plan of ``scenario`` with ``n_uavs`` UAVs is scored in (SPEC 10; module
    docstring): ``world`` when given; None (the static path of SPEC 1-9) when the
    scenario's world never changes; else the world of ``world_seed``
    (:func:`~uavbench.sim.make_world`), or of seed 0 when no seed changes the score.
    :class:`~uavbench.plan.PlanError`, one line, when wind, user mobility or activity
    make the score depend on a world that neither names."""
    if world is not None:
        return world
    if scenario.disturbances.world_is_static:
        return None
    seeded = seeded_disturbances(scenario)
    if world_seed is None and seeded:
        raise PlanError(
            f"scenario {scenario.name!r} has disturbances ({', '.join(seeded)}): pass world= "
            "(or a plan from env.plan(), which carries its world seed) to score the plan in "
            "the world it flew; world=uavbench.sim.static_world(scenario, M) scores the calm one"
        )
    return make_world(scenario, n_uavs, 0 if world_seed is None else world_seed)


def evaluate_batch(scenario, positions_m, tx_power_w, world: World | None = None) -> Metrics:
    """Score B plans: positions (B, T+1, M, 2) m, tx_power_w (B, T, M) W, all in the same
    ``world`` (:class:`~uavbench.sim.World`; None: the scenario's world when it is the
    same for every seed, else a :class:`~uavbench.plan.PlanError`, see
    :func:`scoring_world`; a static world: SPEC 1-9).

    Identical to B calls of :func:`evaluate`; the B*T slots are scored in
    chunks of about ``CHUNK_LINKS`` links.
    """
    pos = real_array(positions_m, "positions")
    pw = real_array(tx_power_w, "tx_power_w")
    check_plan_arrays(pos, pw)
    b, t1, m, _ = pos.shape
    t = t1 - 1
    cur = pos[:, 1:].reshape(b * t, m, 2)
    prev = pos[:, :-1].reshape(b * t, m, 2)
    flat_pw = pw.reshape(b * t, m)
    world = scoring_world(scenario, m, world)
    if world is not None and world.n_slots != t:
        raise PlanError(f"the world has {world.n_slots} slots, the plans have {t}")
    world = None if world is None or world.is_static else world
    step = max(1, CHUNK_LINKS // (m * scenario.users.shape[0]))
    parts = [
        score_slots(
            scenario,
            cur[s : s + step],
            prev[s : s + step],
            flat_pw[s : s + step],
            None if world is None else world.slots(np.arange(s, min(s + step, b * t)) % t),
        )
        for s in range(0, b * t, step)
    ]
    slots = {
        f.name: np.concatenate([getattr(x, f.name) for x in parts]) for f in fields(SlotMetrics)
    }
    wind = None if world is None else world.wind_mps
    excused = excused_slots(scenario, pos, world, wind)
    motion = motion_metrics(scenario, pos, wind, None if world is None else world.alive_uavs)
    rates = slots["rates_bps"].reshape(b, t, -1)
    excused_rates = _excused_rates(scenario, pos, world, rates, wind)
    return _aggregate(slots, b, t, scenario.users.shape[0], motion, excused, excused_rates)


def _excused_rates(scenario, pos, world: World | None, rates, wind):
    """(B,) unavoidable rate violations after a failure (:mod:`uavbench.failure`); None
    when no UAV fails."""
    if world is None or world.alive_uavs is None:
        return None
    return excused_rate_violations(
        scenario, pos, world, rates, wind, tol_m=DIST_TOL_M, power_tol_w=POWER_TOL_W
    )


def unavoidable_threat_pairs(scenario, positions_m: np.ndarray, world: World, wind_mps=None):
    """``(inside, trapped)``, each (B, T, M, N') bool: UAV m is inside disc n' in slot t,
    and no plan could have kept it out (SPEC 11): from q_(e-1), its position before the
    disc's event slot e, the farthest it can get by slot t is (t - e + 1) V_max dt plus
    the wind's |w_i| dt of slots e..t (an upper bound on its reach, so the count never
    excuses an avoidable violation), and even that leaves it inside:
    |q_(e-1) - c| + reach < r + d_safe - tol."""
    pos = np.asarray(positions_m, dtype=np.float64)  # (B, T+1, M, 2)
    p = scenario.params
    slots = np.arange(1, pos.shape[1])
    centers, keep_out, event = world.threat_centers_m, world.keep_out_m, world.event_slots
    live = world.threat_live(slots)  # (T, N')
    d_now = np.linalg.norm(pos[:, 1:, :, None, :] - centers, axis=-1)  # (B, T, M, N')
    inside = live[None, :, None, :] & (d_now < keep_out - DIST_TOL_M)
    before = pos[:, event - 1]  # (B, N', M, 2): q_(e-1) of each disc's event
    d_then = np.linalg.norm(before - centers[None, :, None, :], axis=-1)  # (B, N', M)
    reach = np.maximum(slots[:, None] - event[None, :] + 1, 0) * p.max_step_m  # (T, N')
    reach = np.broadcast_to(reach, (1, *reach.shape))
    if wind_mps is not None:
        gust = np.linalg.norm(np.asarray(wind_mps, dtype=np.float64), axis=-1) * p.slot_s
        gust = gust.reshape(-1, len(slots))  # (1 or B, T)
        run = np.concatenate([np.zeros((len(gust), 1)), np.cumsum(gust, axis=1)], axis=1)
        reach = reach + np.maximum(run[:, slots, None] - run[:, event - 1][:, None, :], 0.0)
    trapped = d_then.transpose(0, 2, 1)[:, None] + reach[:, :, None, :] < keep_out - DIST_TOL_M
    if world.alive_uavs is not None:  # a failed UAV is out of the threat check (SPEC 11)
        inside &= world.alive_uavs[None, :, :, None]
    return inside, trapped


def excused_slots(scenario, positions_m, world: World | None, wind_mps=None):
    """(B, T) bool: slots where every threat violation is unavoidable
    (:func:`unavoidable_threat_pairs`); None when the threats never change (a threat in
    force from slot 1 is avoided by not starting inside it)."""
    if world is None or not world.threats_change:
        return None
    inside, trapped = unavoidable_threat_pairs(scenario, positions_m, world, wind_mps)
    return ~(inside & ~trapped).any(axis=(2, 3))


def motion_metrics(
    scenario, positions_m: np.ndarray, wind_mps=None, alive=None
) -> dict[str, np.ndarray]:
    """Plan-level motion checks of B plans (B, T+1, M, 2) m: acceleration violations
    (SPEC 10), the largest acceleration and the largest turn, each (B,). With wind, (T, 2)
    for every plan or (B, T, 2) per plan, m/s, they apply to the air moves (ground move -
    w_t dt), which the UAV controls (docs/model.md, "The world"). ``alive`` (T, M) bool:
    a failed UAV is out of all three from its failure slot on (SPEC 11)."""
    pos = np.asarray(positions_m, dtype=np.float64)
    b = pos.shape[0]
    moves = np.diff(pos, axis=1)  # (B, T, M, 2)
    if wind_mps is not None:
        wind = np.asarray(wind_mps, dtype=np.float64)
        moves = moves - wind[..., None, :] * scenario.params.slot_s  # (T|B,T, 1, 2)
    if moves.shape[1] < 2:
        zero = np.zeros(b)
        return {
            "accel_violations": zero.astype(np.int64),
            "max_accel_mps2": zero,
            "max_heading_change_deg": zero,
        }
    change = np.linalg.norm(np.diff(moves, axis=1), axis=-1)  # (B, T-1, M), m
    if alive is not None:  # the change into slot t >= 2 is checked while the UAV is up
        change = np.where(alive[1:], change, 0.0)
    limit = scenario.params.max_step_change_m
    if limit is None:
        accel = np.zeros(b, dtype=np.int64)
    else:
        accel = (change > limit + DIST_TOL_M).sum(axis=(1, 2))
    a, c = moves[:, :-1], moves[:, 1:]
    turn = np.degrees(
        np.abs(np.arctan2(a[..., 0] * c[..., 1] - a[..., 1] * c[..., 0], (a * c).sum(axis=-1)))
    )
    moving = (np.linalg.norm(a, axis=-1) >= 1e-3) & (np.linalg.norm(c, axis=-1) >= 1e-3)
    if alive is not None:
        moving &= alive[1:]
    return {
        "accel_violations": accel,
        "max_accel_mps2": change.max(axis=(1, 2)) / scenario.params.slot_s**2,
        "max_heading_change_deg": np.where(moving, turn, 0.0).max(axis=(1, 2)),
    }


def metrics_from_steps(
    scenario, steps: list[SlotMetrics], positions_m: np.ndarray, wind_mps=None, world=None
) -> Metrics:
    """Metrics of B episodes from their T per-step :class:`SlotMetrics` of B slots each
    (the environment's ``info["slot_metrics"]``), their positions (B, T+1, M, 2) and,
    under wind, their wind (B, T, 2) m/s, with a leading batch axis B, as from
    :func:`evaluate_batch` of the recorded plans in their worlds; ``world``, one of theirs
    (they share the scenario's threats and failures), for the unavoidable violations and
    the failures of SPEC 11. Rate violations after a failure are excused only where that
    world's users and activity are every episode's (one episode, or neither walking nor
    switching); elsewhere none is (never an avoidable one)."""
    if not steps:
        raise ValueError("metrics_from_steps needs at least one step")
    b, k = steps[0].rates_bps.shape
    slots = {}
    for f in fields(SlotMetrics):
        stacked = np.stack([getattr(s, f.name) for s in steps], axis=1)  # (B, T, ...)
        slots[f.name] = stacked.reshape((b * len(steps),) + stacked.shape[2:])
    excused = excused_slots(scenario, positions_m, world, wind_mps)
    alive = None if world is None else world.alive_uavs
    motion = motion_metrics(scenario, positions_m, wind_mps, alive)
    shared = world is not None and (b == 1 or (world.users_m is None and world.active is None))
    rates = slots["rates_bps"].reshape(b, len(steps), k)
    excused_rates = _excused_rates(
        scenario, positions_m, world if shared else None, rates, wind_mps
    )
    return _aggregate(slots, b, len(steps), k, motion, excused, excused_rates)


def _aggregate(
    s: dict[str, np.ndarray], b: int, t: int, k: int, motion: dict, excused=None, rates_ok=None
) -> Metrics:
    """Per-plan metrics from the flat per-slot arrays of B plans of T slots; ``excused``
    (B, T) bool marks the slots whose threat violations are all unavoidable, ``rates_ok``
    (B,) counts the unavoidable rate violations (SPEC 11; None: none)."""

    def per_plan(name):
        arr = s[name]
        return arr.reshape((b, t) + arr.shape[1:])

    safety = per_plan("safety")
    if excused is None:
        unavoidable = np.zeros(b, dtype=np.int64)
    else:
        only_threat = per_plan("threat") & ~per_plan("collision") & ~per_plan("bounds")
        unavoidable = (safety & only_threat & excused).sum(axis=1)
    user_slots = per_plan("n_active").sum(axis=1)
    rate_viol = user_slots - per_plan("n_covered").sum(axis=1)
    rate_excused = np.zeros(b, dtype=np.int64) if rates_ok is None else rates_ok
    speed_viol = per_plan("speed_violations").sum(axis=1)
    power_viol = per_plan("power_violations").sum(axis=1)
    dyn = speed_viol + power_viol + motion["accel_violations"]
    safe_slots = safety.sum(axis=1)
    rates = per_plan("rates_bps")
    ee_slot = per_plan("ee")
    reward = per_plan("reward")
    return Metrics(
        ee=ee_slot.mean(axis=1),
        ee_per_slot=ee_slot,
        rates_bps=rates,
        association=per_plan("association"),
        users_per_uav=per_plan("users_per_uav"),
        coverage=per_plan("coverage").mean(axis=1),
        coverage_per_slot=per_plan("coverage"),
        safety_violation_slots=safe_slots,
        collision_slots=per_plan("collision").sum(axis=1),
        threat_slots=per_plan("threat").sum(axis=1),
        bounds_slots=per_plan("bounds").sum(axis=1),
        safety_violation_pct=100.0 * safety.mean(axis=1),
        unavoidable_slots=unavoidable,
        rate_violations=rate_viol,
        rate_violation_pct=100.0 * rate_viol / np.maximum(user_slots, 1),
        unavoidable_rate_violations=rate_excused,
        speed_violations=speed_viol,
        power_violations=power_viol,
        accel_violations=motion["accel_violations"],
        dynamics_violations=dyn,
        valid=dyn == 0,
        feasible=(dyn == 0) & (safe_slots == unavoidable) & (rate_viol == rate_excused),
        worst_rate_bps=per_plan("worst_rate_bps").min(axis=1),
        max_accel_mps2=motion["max_accel_mps2"],
        max_heading_change_deg=motion["max_heading_change_deg"],
        total_power_w=per_plan("total_power_w"),
        propulsion_power_w=per_plan("propulsion_w"),
        comm_power_w=per_plan("comm_power_w"),
        speeds_mps=per_plan("speeds_mps"),
        reward_per_slot=reward,
        mean_reward=reward.mean(axis=1),
    )


def evaluate(scenario, plan: Plan, world: World | None = None) -> Metrics:
    """Score one plan (SPEC 3-7) in the world it flew (SPEC 10): ``world`` when given, else
    that of ``plan.world_seed`` (:func:`scoring_world`). The single source of every
    reported metric."""
    if not isinstance(plan, Plan):
        raise PlanError(f"evaluate() takes a uavbench.Plan, got {type(plan).__name__}")
    world = scoring_world(scenario, plan.n_uavs, world, plan.world_seed)
    if world is not None and world.n_slots != plan.n_slots:
        raise PlanError(
            f"the world has {world.n_slots} slots, the plan {plan.n_slots} (a plan of a "
            "whole episode is scored; env.plan() before the episode's end is a part of one)"
        )
    return evaluate_batch(scenario, plan.positions[None], plan.tx_power_w[None], world)[0]
