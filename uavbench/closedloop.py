"""The closed-loop track (SPEC 10): controllers fly the fleet through a disturbed world.

A :class:`Controller` sees what a UAV knows at a decision (:class:`Observation`: its
measured position, its own last command, the users and the threats in force) and
returns a :class:`Command`: an air velocity and a transmit power per UAV.
:func:`rollout` flies it through the scenario's :class:`~uavbench.sim.World` (drawn
from the seed: for one seed every method meets the same wind, noise and users) and
returns the *realised* trajectory as a :class:`~uavbench.plan.Plan`, which the shared
evaluator scores in that world (:func:`run_closed_loop`).

Timing (SPEC 10 decision delay). The state after slot t is q_t. The decision made
before take-off, from q_0, flies from slot 1. With a delay of d slots the processor
is busy for d slots per decision: decision j >= 1 is computed from q_(jd) and takes
effect at slot jd + d; meanwhile every UAV holds its last command (air velocity and
power). d = max(1, ceil(flops / (rate x slot_s))) with the flops of the pre-flight
decision and the scenario's ``compute`` rate; without ``compute`` d = 1, which is the
open-loop setting: each decision is ready for the next slot. The delay is a function
of counted operations, never of wall time, so runs are reproducible. With d > 1 the
fleet, still on the ground, then decides once more from q_0 knowing that this command
is held for slots 1 .. 2d - 1 (until decision 1 takes effect); that decision's FLOPs do
not change d. A decision whose command would take effect after slot T is not made.
Every :class:`Observation` says where its command takes effect (``effect_slot``) and
for how many slots it is held (``hold_slots``): the controllers aim their command at
that stretch of their plan (latency compensation, as a flight computer that knows its
own delay would); with d = 1 both are the nominal ``slot`` and 1, and the commands are
those of a controller without delay, bit for bit.

Commands are saturated, as a flight controller and a transmitter would: the air
speed at V_max (and the air-velocity change at a_max dt when the scenario sets one,
:func:`uavbench.sim.fly`), the power to [0, P_max]. A command that is not finite or
has the wrong shape is a :class:`ControllerError`.

Controllers (one per method family; ``controller:`` in a closed-loop experiment):

* ``replay`` (:class:`ReplayController`): the offline plan's moves as air velocities,
  no feedback (hover, loiter and the NLP's offline plan in the profiles' sweeps);
* ``track`` (:class:`TrackController`): the offline plan's waypoints, followed from
  the measured position with a proportional correction;
* ``replan``: the method's own feedback form, ``MethodSpec.controller``: GPSO / OPSO
  re-optimise every slot from the measured state, MATD3 / MADDPG act on their
  (noisy) observation, the NLP and the SCA re-solve a receding horizon
  (:class:`MpcController`);
* ``clairvoyant`` (:class:`ClairvoyantController`): a reference, not a competitor. Before
  slot 1 it is handed the realised world the rollout flies (every slot's users and
  activity, threats, fleet and wind: it sees the future), solves the whole horizon in
  it (the SCA of ``baselines/sca_world.py``, from the best of the method's offline plan,
  loiter and hover as flown there) and flies that plan open loop, the known wind taken
  off its commands. The cost of not knowing the future is a replanner's gap to it
  (:func:`clairvoyant_controller`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from .anytime import FIELDS, check_curve, single_point, timing_protocol
from .channel import gain_from_sq_distance
from .disturbances import NO_DISTURBANCES
from .evaluator import DIST_TOL_M, Metrics, evaluate
from .geometry import keep_out_depth_m
from .methods import check_memory, make_problem
from .plan import Plan
from .plancache import solve_once
from .progress import progress_bar, quiet
from .registry import get_method
from .scenario import Threat, without_disturbances
from .settings import as_dict
from .sim import World, fly, make_world
from .trajectories import warm_plan

FLOP_PER_LINK = 60
"""FLOPs of one (UAV, user) link evaluation in the evaluator's rate chain (SPEC 2-3),
counted by hand with a transcendental function as 10 FLOPs: squared distance 5,
P_LoS 6 + sqrt, atan, exp (30), excess loss and gain 6, received power and
association 2, rate and its log2 per user (< 11 per link at M >= 1). The unit in which
a solver's operation count (links evaluated) becomes FLOPs for the decision delay."""

CONTROLLERS = ("replay", "track", "replan", "clairvoyant")
CLAIRVOYANT_MIN_ITERS = 50
"""The clairvoyant's world SCA runs at least this many iterations (the ``paper`` budget's),
with ``tol`` at most 1e-6: a reference stopped after a ``quick`` budget's 3 iterations would
measure the budget, not the knowledge of the future (a recovery out of a spreading threat
takes about 10)."""


class ControllerError(RuntimeError):
    """A controller returned a command that cannot be flown (NaN, wrong shape)."""


@dataclass(frozen=True, eq=False)
class Observation:
    """What the fleet knows when it decides for ``slot`` (1..T), from the state q_(slot-1)."""

    slot: int
    positions_m: np.ndarray
    """(M, 2) measured positions (true position + GPS error), m."""
    last_air_move_m: np.ndarray | None
    """(M, 2) the air move flown in the last slot (its own last command), m; None at t = 0."""
    users_m: np.ndarray
    """(K, 2) user positions at q_(slot-1)'s time, m (with a sensing radius, SPEC 11, only
    the K' users in sight, in the scenario's order: :func:`sensed`)."""
    active: np.ndarray | None
    """(K,) users switched on (None: all)."""
    threat_centers_m: np.ndarray
    """(N, 2) threats in force in ``slot`` (with a sensing radius, those in sight), m."""
    keep_out_m: np.ndarray
    """(N,) their keep-out radii r + d_safe, m."""
    effect_slot: int = 0
    """The slot from which this decision's command is flown (``slot`` + d - 1 after
    take-off with delay d; 0 = ``slot``)."""
    hold_slots: int = 1
    """How many slots the command is then held: d, or 2d - 1 for the pre-flight
    decision that is made again once d is known (the module docstring)."""
    alive_uavs: np.ndarray | None = None
    """(M,) bool, the UAVs up in ``slot`` (SPEC 11: a failed UAV's commands are ignored
    from its failure slot on); None: every UAV."""

    @property
    def flown_from(self) -> int:
        """The slot from which the command is flown: ``effect_slot``, or ``slot``."""
        return self.effect_slot or self.slot


@dataclass(frozen=True, eq=False)
class Command:
    """One decision: air velocity (M, 2) m/s and transmit power (M,) W per UAV."""

    air_velocity_mps: np.ndarray
    tx_power_w: np.ndarray


class Controller(Protocol):
    """``reset(obs)`` once before take-off, then ``act(obs) -> Command`` per decision;
    ``last_flops`` is the FLOPs of the last ``act`` (for the decision delay)."""

    last_flops: float

    def reset(self, obs: Observation) -> None: ...

    def act(self, obs: Observation) -> Command: ...


# --------------------------------------------------------------------------- controllers


@dataclass
class TrackController:
    """Waypoint tracking: the plan's move of slot s plus ``gain`` x the error between the
    plan's waypoint q_(s-1) and the measured position (gain 1 aims straight at q_s; the
    default 0.5 halves how much GPS noise reaches the commands). s is the slot the
    command is flown from; a command held h slots is the plan's mean move over them."""

    plan: Plan
    slot_s: float
    gain: float = 0.5
    last_flops: float = 0.0

    def reset(self, obs: Observation) -> None:
        pass

    def act(self, obs: Observation) -> Command:
        s = min(obs.flown_from, self.plan.n_slots)
        end = min(s - 1 + obs.hold_slots, self.plan.n_slots)
        move = (self.plan.positions[end] - self.plan.positions[s - 1]) / (end - s + 1)
        if self.gain:
            move = move + self.gain * (self.plan.positions[s - 1] - obs.positions_m)
            self.last_flops = 6.0 * len(move)
        return Command(move / self.slot_s, self.plan.tx_power_w[s - 1].copy())


@dataclass
class ReplayController(TrackController):
    """An offline plan flown open loop: slot s commands the plan's move of slot s (a
    tracker without feedback, 0 FLOPs)."""

    gain: float = 0.0


@dataclass
class ClairvoyantController(ReplayController):
    """A plan solved before take-off in the world it will fly (:func:`clairvoyant_controller`),
    flown open loop: slot s commands the plan's ground move less the wind ``w_s dt`` it
    knows (``wind_step_m`` (T, 2) m; None: still air), so the realised plan is the plan.
    ``stats`` and ``curves`` are its world solve's; ``anytime_points`` its world SCA's
    curve, from the start of :func:`clairvoyant_controller` (empty: no solve)."""

    wind_step_m: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    curves: dict | None = None
    anytime_points: list = field(default_factory=list)

    def act(self, obs: Observation) -> Command:
        cmd = super().act(obs)
        if self.wind_step_m is None:
            return cmd
        s = min(obs.flown_from, self.plan.n_slots)
        end = min(s - 1 + obs.hold_slots, self.plan.n_slots)
        wind = self.wind_step_m[s - 1 : end].mean(axis=0)
        return Command(cmd.air_velocity_mps - wind / self.slot_s, cmd.tx_power_w)


@dataclass
class MpcController:
    """Receding-horizon re-solves of a whole-horizon method (NLP, SCA).

    Every ``every`` slots, whenever the threats in force change (a pop-up threat; a
    moving or growing one, SPEC 11, changes centre or radius every slot), whenever a UAV
    fails (``alive_uavs``, SPEC 11) and in every slot in which a live UAV is measured
    inside a keep-out (the solvers then recover: docs/model.md, closed-loop track), it
    solves a ``horizon``-slot problem for the live UAVs from their measured positions,
    with the users and threats of the moment (held fixed over the horizon: no
    prediction) and the association of the strongest signal at P_max among them, so the
    survivors take over a failed UAV's users, warm-started from the rest of the previous
    solution (padded with hovering); between re-solves it flies that solution's moves,
    and commands a failed UAV to stay, silent. Under a decision delay the command is the
    solution's mean move over the slots it is held, from the slot it takes effect
    (:class:`Observation`). ``solve_times_s`` records every solve; ``flops_of(op_counts,
    links)`` counts a solve's FLOPs. ``anytime_points`` has one anytime point per solve
    (:mod:`uavbench.anytime`): the solves' wall and CPU s so far, their evaluator calls so
    far (the last point of each solve's own curve; 0 without one), no finished plan yet.
    """

    solve: object
    problem: object
    settings: object
    seed: int
    horizon: int
    every: int
    flops_of: object
    last_flops: float = 0.0
    solve_times_s: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    anytime_points: list = field(default_factory=list)
    _plan: Plan | None = None
    _solved_at: int = 0
    _threats: tuple | None = None  # (centres, keep-out radii) the last solve knew
    _fleet: np.ndarray | None = None  # the UAVs the last solve planned for (live then)

    def reset(self, obs: Observation) -> None:
        self._plan, self._solved_at, self._threats, self._fleet = None, 0, None, None
        self.solve_times_s, self.statuses, self.anytime_points = [], [], []

    def act(self, obs: Observation) -> Command:
        self.last_flops, m = 0.0, len(obs.positions_m)
        move, power = np.zeros((m, 2)), np.zeros(m)  # a failed UAV: stay, silent
        if not len(live_uavs(obs)):  # every UAV down: nothing to plan
            return Command(move, power)
        due = self._plan is None or obs.slot - self._solved_at >= self.every
        if due or self._threats_changed(obs) or self._fleet_changed(obs) or self._inside(obs):
            self._resolve(obs)
        i = min(obs.flown_from - self._solved_at, self.horizon - 1)
        end = min(i + obs.hold_slots, self.horizon)
        move[self._fleet] = (self._plan.positions[end] - self._plan.positions[i]) / (end - i)
        power[self._fleet] = self._plan.tx_power_w[i:end].mean(axis=0)
        p = self.problem.scenario.params
        return Command(move / p.slot_s, power)

    def _fleet_changed(self, obs: Observation) -> bool:  # a UAV it planned for is down
        return self._fleet is not None and not np.array_equal(self._fleet, live_uavs(obs))

    def _resolve(self, obs: Observation) -> None:
        warm = self._warm_start(obs)
        self._fleet = live_uavs(obs)
        sub = receding_problem(self.problem, obs, self.horizon, warm)
        t0, cpu0 = time.perf_counter(), time.process_time()
        with quiet():
            solution = self.solve(sub, self.settings, self.seed)
        self.solve_times_s.append(time.perf_counter() - t0)
        self._anytime_point(time.process_time() - cpu0, solution.stats.get("anytime"))
        status = str(solution.stats.get("status", "ok"))
        if solution.stats.get("chosen") == "warm_start":  # the solve found nothing better
            status += " (kept its warm start)"
        self.statuses.append(status)
        links = self.horizon * sub.n_uavs * sub.scenario.n_users
        self.last_flops = float(self.flops_of(solution.op_counts, links))
        self._plan, self._solved_at = solution.plan, obs.slot
        self._threats = (obs.threat_centers_m.copy(), obs.keep_out_m.copy())

    def _anytime_point(self, cpu_s: float, curve: dict | None) -> None:
        """The point of the solve just made (``cpu_s`` its CPU s, ``curve`` its own)."""
        wall, cpu, evals = self.anytime_points[-1][:3] if self.anytime_points else (0, 0, 0)
        solve_evals = int(curve["points"][-1][2]) if curve and curve.get("points") else 0
        point = [wall + self.solve_times_s[-1], cpu + cpu_s, evals + solve_evals, None]
        self.anytime_points.append(point)

    def _threats_changed(self, obs: Observation) -> bool:
        """The threats in force differ from the last solve's (number, centres or radii)."""
        if self._threats is None:
            return True
        centres, keep_out = self._threats
        same = np.array_equal(centres, obs.threat_centers_m)
        return not (same and np.array_equal(keep_out, obs.keep_out_m))

    @staticmethod
    def _inside(obs: Observation) -> bool:
        """A live UAV is measured inside a keep-out (beyond the evaluator's tolerance)."""
        positions = obs.positions_m[live_uavs(obs)]
        depth = keep_out_depth_m(positions, obs.threat_centers_m, obs.keep_out_m, DIST_TOL_M)
        return bool(depth.any())

    def _warm_start(self, obs: Observation) -> Plan | None:
        """The rest of the last solution for the live UAVs from their measured positions,
        padded by hovering at its last power (all hovering once it is used up)."""
        if self._plan is None:
            return None
        used = obs.slot - self._solved_at
        keep = np.searchsorted(self._fleet, live_uavs(obs))  # the survivors' columns
        moves = np.diff(self._plan.positions, axis=0)[used:, keep]
        power = self._plan.tx_power_w[used:, keep]
        pad = self.horizon - len(moves)
        moves = np.concatenate([moves, np.zeros((pad,) + moves.shape[1:])])
        last_power = self._plan.tx_power_w[-1:, keep]
        power = np.concatenate([power, np.repeat(last_power, pad, axis=0)])
        start = obs.positions_m[live_uavs(obs)][None]
        return Plan(np.concatenate([start, start + np.cumsum(moves, axis=0)]), power)


def live_uavs(obs: Observation) -> np.ndarray:
    """Indices of the UAVs up in the observation's slot (every UAV when none failed)."""
    alive = obs.alive_uavs
    return np.arange(len(obs.positions_m)) if alive is None else np.flatnonzero(alive)


def receding_problem(problem, obs: Observation, horizon: int, warm_start: Plan | None):
    """The ``horizon``-slot problem seen from ``obs``: the live UAVs (:func:`live_uavs`)
    from their measured positions, the active users and the threats in force,
    association by strongest signal at P_max among them; ``warm_start`` is of those UAVs."""
    sc, p = problem.scenario, problem.scenario.params
    users = obs.users_m if obs.active is None else obs.users_m[obs.active]
    if len(users) == 0:
        users = obs.users_m[:1]  # nobody to serve: keep the problem well formed
    radii = obs.keep_out_m - p.d_safe_m
    threats = tuple(
        Threat(center=(float(c[0]), float(c[1])), radius_m=float(r))
        for c, r in zip(obs.threat_centers_m, radii, strict=True)
    )
    sub_sc = replace(
        sc,
        users=users,
        threats=threats,
        params=replace(p, n_slots=horizon),
        disturbances=NO_DISTURBANCES,
    )
    start = np.asarray(obs.positions_m, dtype=np.float64)[live := live_uavs(obs)]
    d2 = ((start[:, None, :] - users[None]) ** 2).sum(-1)  # (M', K')
    assignment = gain_from_sq_distance(d2, p).argmax(axis=0)
    dep = problem.deployment
    dep = replace(
        dep,
        n_uavs=len(live),
        centroids=start,
        start=start,
        launch=dep.launch[live],
        threat_distance_m=dep.threat_distance_m[live],
        assignment=assignment,
        cluster_sizes=np.bincount(assignment, minlength=len(start)),
    )
    return replace(problem, scenario=sub_sc, deployment=dep, warm_start=warm_start)


# --------------------------------------------------------------------------- the loop


def decision_delay(flops: float, compute, slot_s: float) -> int:
    """d = max(1, ceil(flops / (rate x slot_s))) slots; 1 without a ``compute`` rate."""
    if compute is None:
        return 1
    return max(1, math.ceil(flops / (compute.flops_per_s * slot_s)))


def observe(
    scenario,
    world: World,
    positions: np.ndarray,
    t: int,
    last_move,
    delay: int = 1,
    hold: int | None = None,
) -> Observation:
    """The :class:`Observation` of state q_t (deciding for slot t + 1), whose command is
    flown from slot t + ``delay`` for ``hold`` slots (default ``delay``). A failure of
    slot t + 1 or earlier is known (``alive_uavs``); with a sensing radius (SPEC 11) only
    what :func:`sensed` leaves is seen."""
    measured = positions[t] if world.gps_noise_m is None else positions[t] + world.gps_noise_m[t]
    centers, keep_out = world.threats_at(t + 1)
    users = scenario.users if t == 0 else world.users_at(scenario, t)
    active = world.active_at(max(t, 1))
    alive = None if world.alive_uavs is None else world.alive_uavs[min(t, world.n_slots - 1)]
    sensing = scenario.disturbances.sensing
    if sensing is not None:
        seers = measured if alive is None else measured[alive]
        d_safe = scenario.params.d_safe_m
        view = sensed(sensing.radius_m, d_safe, seers, measured, users, active, centers, keep_out)
        users, active, centers, keep_out = view
    return Observation(
        slot=t + 1,
        positions_m=measured,
        last_air_move_m=last_move,
        users_m=users,
        active=active,
        threat_centers_m=centers,
        keep_out_m=keep_out,
        effect_slot=t + delay,
        hold_slots=delay if hold is None else hold,
        alive_uavs=alive,
    )


def sensed(radius_m, d_safe_m, seers_m, measured_m, users_m, active, centers_m, keep_out_m):
    """What a fleet with sensing radius rho sees (SPEC 11): the users within ``radius_m``
    (horizontal) of a live UAV's measured position ``seers_m`` (M', 2), with their
    activity, and the threats whose zone (keep-out less ``d_safe_m``) comes within rho of
    one. Returns (users (K', 2), active (K',) or None, centres, keep-out radii). When no
    user is in sight the view holds one inactive placeholder user below the first live
    UAV (below UAV 0 when none is up), so every controller gets a well-formed problem
    without learning where any user is."""
    seers = np.asarray(seers_m, dtype=np.float64)
    near = np.linalg.norm(users_m[:, None, :] - seers[None], axis=-1) <= radius_m  # (K, M')
    seen = near.any(axis=1)
    if seen.any():
        users, active = users_m[seen], None if active is None else active[seen]
    else:
        users, active = (seers if len(seers) else measured_m)[:1].copy(), np.zeros(1, bool)
    gap = np.linalg.norm(centers_m[:, None, :] - seers[None], axis=-1)  # (N, M')
    close = (gap <= (keep_out_m - d_safe_m + radius_m)[:, None]).any(axis=1)
    return users, active, centers_m[close], keep_out_m[close]


def check_command(cmd, n_uavs: int, p_max_w: float) -> tuple[np.ndarray, np.ndarray]:
    """The command's air velocity (M, 2) and power (M,) clipped to [0, P_max];
    :class:`ControllerError` for a wrong type or shape or a non-finite value."""
    if not isinstance(cmd, Command):
        raise ControllerError(f"a controller must return a Command, got {type(cmd).__name__}")
    vel = np.asarray(cmd.air_velocity_mps, dtype=np.float64)
    power = np.asarray(cmd.tx_power_w, dtype=np.float64)
    if vel.shape != (n_uavs, 2) or power.shape != (n_uavs,):
        raise ControllerError(
            f"command shapes must be ({n_uavs}, 2) and ({n_uavs},), got {vel.shape}, {power.shape}"
        )
    if not (np.isfinite(vel).all() and np.isfinite(power).all()):
        raise ControllerError("the controller returned a NaN or infinite command")
    return vel, np.clip(power, 0.0, p_max_w)


@dataclass
class Rollout:
    """A closed-loop episode: the realised plan, its world and where the decisions went."""

    plan: Plan
    world: World
    delay_slots: int
    decision_flops: float
    """FLOPs of the pre-flight decision (which fix the delay)."""
    n_decisions: int
    decide_s: list
    """Wall time of every decision, s (facts, never used for the delay)."""


def rollout(scenario, controller: Controller, start_m, seed: int, world=None) -> Rollout:
    """Fly ``controller`` from ``start_m`` (M, 2) through ``world`` (default: the
    scenario's world for ``seed``), with the decision timing of the module docstring. The
    realised plan carries the world's seed (``Plan.world_seed``; None for a calm world).
    A failed UAV (SPEC 11) lands where it is: from its failure slot on it stays at its
    last position and transmits nothing, whatever it is commanded."""
    p = scenario.params
    start = np.asarray(start_m, dtype=np.float64)
    m, t_slots = start.shape[0], p.n_slots
    world = make_world(scenario, m, seed) if world is None else world
    positions = np.empty((t_slots + 1, m, 2))
    positions[0] = start
    power = np.empty((t_slots, m))
    decide_s = []

    def decide(t, last_move, delay=1, hold=None):
        obs = observe(scenario, world, positions, t, last_move, delay, hold)
        t0 = time.perf_counter()
        cmd = check_command(controller.act(obs), m, p.p_max_w)
        decide_s.append(time.perf_counter() - t0)
        return cmd

    controller.reset(observe(scenario, world, positions, 0, None))
    command = decide(0, None)
    flops0 = float(controller.last_flops)
    delay = decision_delay(flops0, scenario.disturbances.compute, p.slot_s)
    if delay > 1:  # still on the ground: decide again, knowing the hold until decision 1
        command = decide(0, None, 1, 2 * delay - 1)
    pending: dict[int, tuple] = {}
    last_move = None
    bar = progress_bar(t_slots, "closed loop", "slots", delay_s=2.0)
    for s in range(1, t_slots + 1):
        if s > 1 and (s - 1) % delay == 0 and s - 1 + delay <= t_slots:
            pending[s - 1 + delay] = decide(s - 1, last_move, delay)
        command = pending.pop(s, command)
        wind = None if world.wind_mps is None else world.wind_mps[s - 1]
        positions[s], last_move = fly(positions[s - 1], command[0], wind, p, last_move)
        power[s - 1] = command[1]
        if world.alive_uavs is not None:  # SPEC 11: a failed UAV lands where it is
            down = ~world.alive_uavs[s - 1]
            positions[s, down], last_move[down], power[s - 1, down] = positions[s - 1, down], 0, 0
        bar.update()
    bar.close()
    plan = Plan(positions, power, world_seed=world.seed)  # the world it flew (SPEC 10)
    return Rollout(plan, world, delay, flops0, len(decide_s), decide_s)


@dataclass
class ClosedLoopResult:
    """:func:`run_closed_loop`'s answer, shaped like :class:`~uavbench.methods.Result`."""

    plan: Plan
    metrics: Metrics
    stats: dict
    curves: dict | None
    deployment: object
    dims: object
    world: World


def plan_key(metrics) -> tuple:
    """How two plans of one world are ranked: feasible first, then EE."""
    return (bool(metrics.feasible), float(metrics.ee))


def clairvoyant_controller(problem, world: World, sca_settings, seed: int, offline_plan=None):
    """The ``clairvoyant`` reference (module docstring) of ``problem`` in ``world``: the
    candidates ``offline_plan`` (when given), loiter and hover, each as
    :class:`ReplayController` flies it in ``world``, the best by (feasible, EE) as warm
    start of the world SCA (``sca_settings``), whose result is never worse than it. A calm
    world with an SCA offline plan: that plan (the offline solve is the whole-horizon
    solve of the calm world), bit for bit."""
    wall0, cpu0 = time.perf_counter(), time.process_time()  # the curve's clock
    sca = get_method("sca")  # its world solver (the core imports no method directly)
    sc, p = problem.scenario, problem.scenario.params
    wind = None if world.wind_mps is None else world.wind_mps * p.slot_s
    if world.is_static and offline_plan is not None and isinstance(sca_settings, sca.settings_type):
        stats = {"clairvoyant": {"chosen": "offline plan (calm world)", "solve_s": 0.0}}
        return ClairvoyantController(offline_plan, p.slot_s, wind_step_m=wind, stats=stats)
    named = ([("offline", offline_plan)] if offline_plan is not None else []) + [
        (w, warm_plan(replace(problem, warm_start=None), w)) for w in ("loiter", "hover")
    ]
    with quiet():
        flown = [
            rollout(sc, ReplayController(plan, p.slot_s), problem.start, seed, world).plan
            for _, plan in named
        ]
    keys = [plan_key(evaluate(sc, plan, world)) for plan in flown]
    best = max(range(len(keys)), key=lambda i: (keys[i], -i))  # ties: the earlier
    solver = replace(
        sca_settings,
        max_iters=max(sca_settings.max_iters, CLAIRVOYANT_MIN_ITERS),
        tol=min(sca_settings.tol, 1e-6),
    )
    t0, cpu1 = time.perf_counter(), time.process_time()
    with quiet():
        solution = sca.world_solver(problem, world, solver, flown[best])
    shift = (t0 - wall0, cpu1 - cpu0, len(keys))  # the candidates' time and evaluator calls
    curve = solution.stats.get("anytime") or {"points": []}
    points = [[w + shift[0], c + shift[1], e + shift[2], ee] for w, c, e, ee in curve["points"]]
    stats = {
        "clairvoyant": {
            "warm_start": named[best][0],
            "candidates": {name: list(k) for (name, _), k in zip(named, keys, strict=True)},
            "solve_s": time.perf_counter() - t0,
            **{k: solution.stats[k] for k in ("status", "chosen", "iterations", "recovering")},
        }
    }
    return ClairvoyantController(
        solution.plan,
        p.slot_s,
        wind_step_m=wind,
        stats=stats,
        curves=solution.curves,
        anytime_points=points,
    )


def make_controller(
    kind: str, spec, problem, settings, seed: int, offline_plan=None, world=None, sca_settings=None
):
    """The controller of ``kind`` (:data:`CONTROLLERS`) for a method; ``replay`` and
    ``track`` fly ``offline_plan`` (the method's open-loop plan); ``clairvoyant`` solves in
    ``world`` (the rollout's) with ``sca_settings`` (default: ``settings``)."""
    p = problem.scenario.params
    if kind == "clairvoyant":
        if world is None:
            raise ValueError("controller clairvoyant needs the world the rollout flies")
        solver = settings if sca_settings is None else sca_settings
        return clairvoyant_controller(problem, world, solver, seed, offline_plan)
    if kind == "replay":
        return ReplayController(offline_plan, p.slot_s)
    if kind == "track":
        return TrackController(offline_plan, p.slot_s)
    if kind == "replan":
        if spec.controller is None:
            raise ValueError(f"{spec.name} has no feedback form; use controller replay or track")
        return spec.controller(problem, settings, seed)
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {kind!r}")


def loop_anytime(ctrl, wall_s: float, cpu_s: float, metrics, offset=(0.0, 0.0)) -> dict:
    """A closed-loop run's anytime curve (:mod:`uavbench.anytime`): the controller's own
    points (``anytime_points``: an MPC's solves, which have no finished plan yet; the
    clairvoyant's world solve, after the offline solve, ``offset`` (wall s, CPU s)) and one
    at the end with the realised plan's EE (the best so far where an earlier plan, scored
    in the same world, was better); and the timing protocol."""
    points = [
        [w + offset[0], c + offset[1], e, b]
        for w, c, e, b in getattr(ctrl, "anytime_points", None) or []
    ]
    evals = points[-1][2] if points else 0
    end = single_point(wall_s, cpu_s, evals, metrics.ee, metrics.feasible)["points"][0]
    before = [p[3] for p in points if p[3] is not None]
    if before and (end[3] is None or end[3] < max(before)):
        end[3] = max(before)
    curve = {"fields": list(FIELDS), "points": points + [end]}
    check_curve(curve)
    return {"anytime": curve, "timing_protocol": timing_protocol()}


def run_closed_loop(
    name: str,
    scenario,
    seed: int = 0,
    controller: str = "replan",
    budget="quick",
    config: dict | None = None,
    n_uavs: int | None = None,
    work_dir=None,
) -> ClosedLoopResult:
    """Run method ``name`` in closed loop on ``scenario``'s world for ``seed`` and score
    the realised plan there. ``replay`` / ``track`` first solve the method open loop on
    the undisturbed scenario (what an offline planner knows), then fly that plan; with a
    ``work_dir`` that solve goes through the plan cache (:mod:`uavbench.plancache`), so a
    sweep over disturbance levels solves it once."""
    spec = get_method(name)
    settings = spec.resolve_budget(budget, config)
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if controller == "replan" and spec.controller is None:
        raise ValueError(f"{name} has no feedback form; use controller replay or track")
    problem = make_problem(
        scenario, clustering=settings.clustering, n_uavs=n_uavs, work_dir=work_dir
    )
    check_memory(spec, problem.dims, settings=settings)
    offline, curves, method_stats, solve_s = None, None, {}, 0.0
    cpu0 = time.process_time()
    if controller in ("replay", "track", "clairvoyant"):  # a loaded solve keeps its wall time
        calm = replace(problem, scenario=without_disturbances(scenario))
        solution, solve_s = solve_once(spec, calm, settings, seed)  # once for every level
        offline, curves, method_stats = solution.plan, solution.curves, dict(solution.stats)
        solve_s -= float(method_stats.get("anytime_scoring_s", 0.0))  # the curve's, not its
    world = sca_settings = None
    if controller == "clairvoyant":  # the rollout's world, handed over before slot 1
        world, sca = make_world(scenario, problem.n_uavs, seed), get_method("sca")
        own = isinstance(settings, sca.settings_type)  # else another method's plan, SCA's budget
        sca_settings = settings if own else sca.resolve_budget(budget)
    t0 = time.perf_counter()
    ctrl = make_controller(controller, spec, problem, settings, seed, offline, world, sca_settings)
    scoring_s = float(getattr(ctrl, "stats", {}).get("anytime_scoring_s", 0.0))  # a training's
    offline_s = solve_s + time.perf_counter() - t0 - scoring_s
    t1 = time.perf_counter()
    run = rollout(scenario, ctrl, getattr(ctrl, "start_m", problem.start), seed, world)
    online_s = time.perf_counter() - t1
    curves = getattr(ctrl, "curves", None) or curves
    stats = {
        **method_stats,
        **getattr(ctrl, "stats", {}),
        "status": method_stats.get("status", "ok"),
        "controller": controller,
        "delay_slots": run.delay_slots,
        "decision_flops": run.decision_flops,
        "decisions": run.n_decisions,
        "decide_mean_s": float(np.mean(run.decide_s)),
        "decide_max_s": float(np.max(run.decide_s)),
        "wall_total_s": offline_s + online_s,
        "wall_offline_s": offline_s,
        "wall_online_s": online_s,
        "online_per_slot_s": online_s / scenario.params.n_slots,
        "op_counts": {"decision_flops": run.decision_flops},
        "formula_ops": {},
        "paper_ops_key": None,
        "settings": as_dict(settings),
        "n_uavs": problem.n_uavs,
    }
    if isinstance(ctrl, MpcController):
        stats["mpc_solve_s"] = list(ctrl.solve_times_s)
        stats["mpc_statuses"] = list(ctrl.statuses)
    metrics = evaluate(scenario, run.plan, run.world)
    solved = (solve_s, method_stats.get("solve_cpu_s", solve_s))  # before the world solve
    stats.update(
        loop_anytime(ctrl, offline_s + online_s, time.process_time() - cpu0, metrics, solved)
    )
    return ClosedLoopResult(
        run.plan, metrics, stats, curves, problem.deployment, problem.dims, run.world
    )
