"""GPSO and OPSO: the paper's particle-swarm benchmark, a per-slot receding horizon.

At every slot t = 1..T a fresh pyswarms ``GlobalBestPSO`` swarm decides the next
move of every UAV from where the fleet is now (SPEC 5), and the best particle
becomes ``positions[t]`` and ``tx_power_w[t-1]`` of the plan.

* Decision of one particle, every entry in [0, 1] (the pyswarms bounds):
  ``[speed_frac (M), heading_frac (M)]`` for GPSO, plus ``[power_frac (M)]`` for
  OPSO. UAV m flies ``speed_frac * V_max * delta_t`` metres in direction
  ``2 pi heading_frac`` and transmits ``power_frac * P_max`` (GPSO: always P_max).
  The speed limit and the power range of SPEC 6 hold by construction. Threats,
  collisions and leaving the area do not: the safety penalty of the reward prices
  them, as in the paper, and the swarm's decision is used as is (no clipping).
* Cost: minus the slot reward of paper eq. 22 (SPEC 7), for the whole swarm in one
  vectorised call per PSO iteration (:class:`SlotObjective`, optionally split over
  threads). It is the shared evaluator's number bit for bit, computed by the exact
  fast kernel of :mod:`baselines.pso_kernel`: within one slot every particle keeps
  each UAV within V_max * delta_t (3 m) of where it is, so bounds on the channel gain
  over those discs settle almost every user's association (SPEC 3) without computing
  it, and only the serving UAV's gain is computed for each (particle, user) pair
  (N x K gains instead of N x M x K). :data:`KERNEL` = ``full`` scores with the
  evaluator's ``score_slots`` instead; the plans are the same, bit for bit
  (``tests/test_pso.py``; docs/performance.md has the speed).
* Budgets: the paper's N_p = 250 particles, I = 400 iterations per slot,
  w = 0.7, c1 = c2 = 1.5; ``quick`` is 20 x 15.

Decisions the paper leaves open:

* Initial swarm. "Particles start from the current positions": every decision is
  a move of at most V_max * delta_t (3 m) from where the fleet is, so every
  particle starts there; what remains to choose is the move. Particle 0 is the
  hover decision (speed 0, P_max), so without an acceleration limit a slot's reward
  is never below that of staying put (with one, ``decode_actions`` projects the hover
  move onto the moves the limit allows, and staying put may not be among them);
  particle 1 repeats the previous slot's best decision (the warm
  start of a receding horizon; random at t = 1); the others are uniform over the
  decision box, from a local ``np.random.Generator``.
* Boundary handling ``nearest``. pyswarms' default ``periodic`` wraps a particle
  that overshoots 1 back to near 0, so full speed and full power, the usual optima
  here, are almost never reached; ``nearest`` clips to the face and reaches them
  exactly. Heading 0 and heading 1 are the same direction, so clipping there only
  costs the swarm a detour across the box.
* Velocity clamp ``+-velocity_clamp`` per entry and iteration (0.5: half the box).
  It stops particles from bouncing between opposite faces, and with a clamp
  pyswarms draws the initial velocities from the symmetric range (without one
  they are drawn from [0, 1], all positive).
* Randomness. pyswarms draws from the global ``np.random``. A run seeds it from
  the method seed inside a context that restores the caller's state afterwards
  (:func:`seeded_global_numpy`; a lock serialises runs in concurrent threads), so
  one seed gives one plan and nothing outside the run is disturbed.
* Logging. pyswarms' ``Reporter`` runs ``logging.config.dictConfig`` on import
  and in every constructor (five per optimiser): that replaces the root logger's
  handlers with its own (stderr at INFO) and opens ``report.log`` in the working
  directory. While pyswarms is imported and an optimiser is built, ``dictConfig``
  is a no-op here (:func:`pyswarms_logging_off`), so neither happens; ``optimize``
  runs with ``verbose=False`` (no progress bar).

Anytime curve (:mod:`uavbench.anytime`; docs/usage.md): no complete plan exists before
the last slot's swarm ends, so the curve has a point per iteration count i of
:func:`iteration_ladder` (1, 2, 4, ..., I): the plan of every slot's best decision after i
iterations (pyswarms' ``pbest_pos[pbest_cost.argmin()]``), decoded slot by slot from its
own positions, at the set-up time plus every slot's time to iteration i; ``evals`` counts
particle evaluations. The run notes only those decisions and clock readings; the plans
are built and scored after it. Later slots started from the full-budget decisions, so the
plan at i approximates a run with ``iterations=i``; the one at i = I is the returned plan.
"""

from __future__ import annotations

import contextlib
import functools
import logging.config
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from uavbench.anytime import FIELDS, best_so_far
from uavbench.baselines.pso_kernel import swarm_rewards
from uavbench.closedloop import FLOP_PER_LINK, Command
from uavbench.evaluator import DIST_TOL_M, POWER_TOL_W, evaluate, score_slots
from uavbench.geometry import decode_actions, keep_out_depth_m
from uavbench.methods import (
    LINK_EVALS_LIMIT,
    Dims,
    MethodSpec,
    Problem,
    Solution,
    check_work,
    deployment_ops,
)
from uavbench.plan import Plan
from uavbench.progress import progress_bar
from uavbench.settings import CLUSTERINGS, check_choice, check_ints, check_numbers
from uavbench.sim import SlotWorld
from uavbench.spaces import Choice, Uniform

BOUNDARY_STRATEGY = "nearest"
MAX_PART_LINKS = 1 << 18
"""Most links (particle x UAV x user) scored in one evaluator call. On the paper
scenario, parts of 64..125 particles (100k..200k links) were fastest on one core,
whole swarms of 250 (400k links) about 20 % slower."""
KERNELS = ("fast", "full")
KERNEL = "fast"
"""How :class:`SlotObjective` scores a swarm unless told: ``fast``, the exact kernel of
:mod:`baselines.pso_kernel` (the channel only where the association can change), or
``full``, the evaluator's ``score_slots`` on every link. Both give the same bits; ``full``
is kept for the tests and the benchmark that compare them."""
BAD_COST = 1e6
"""Stand-in for a non-finite cost (never seen: the evaluator is finite on finite
input); counted in the stats as ``nonfinite_costs``."""
DEPTH_PENALTY = 10.0
"""Closed loop, a UAV measured inside a keep-out (SPEC 11 recovery): cost per metre of
keep-out depth of the particle's fleet (reward units; eq. 22's flat safety term gives
every move out of the disc the same price, so the swarm would not fly out). 3 m of
depth are 30, above any EE, coverage or safety difference of one slot."""


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class PSOSettings:
    """Every setting of one GPSO / OPSO run; defaults are the paper's (``paper`` budget)."""

    method_name: ClassVar[str] = "pso"
    n_particles: int = 250
    """Swarm size N_p per slot (paper: 250)."""
    iterations: int = 400
    """PSO iterations per slot (paper: 400)."""
    w: float = 0.7
    """Inertia weight (paper: 0.7)."""
    c1: float = 1.5
    """Cognitive weight (paper: 1.5)."""
    c2: float = 1.5
    """Social weight (paper: 1.5)."""
    velocity_clamp: float | None = 0.5
    """Largest |velocity| per entry and iteration, as a fraction of [0, 1]; None = off."""
    threads: int = 2
    """Threads that score the swarm (results do not depend on it)."""
    max_link_evals: float = LINK_EVALS_LIMIT
    """Refuse, before any work, an episode of more than N_p x I x T x M x K link
    evaluations (city-sized problems; :func:`uavbench.methods.check_work`)."""
    clustering: str = "takm"
    """Deployment the swarm starts from: takm | ckm."""

    def __post_init__(self) -> None:
        check_ints(self, "n_particles", "iterations", "threads")
        check_numbers(self, "max_link_evals", low=0.0, low_open=True)
        check_numbers(self, "w", "c1", "c2", low=0.0)
        if self.velocity_clamp is not None:
            check_numbers(self, "velocity_clamp", low=0.0, low_open=True)
        check_choice(self, "clustering", CLUSTERINGS)


# --------------------------------------------------------------------------- pyswarms set-up

_LOGGING_PATCH_LOCK = threading.Lock()
_GLOBAL_NUMPY_LOCK = threading.Lock()


@contextlib.contextmanager
def pyswarms_logging_off():
    """Make ``logging.config.dictConfig`` a no-op for the block (see the module doc).

    pyswarms' Reporter calls it with a configuration that replaces the root
    logger's handlers and opens ``report.log`` in the working directory.
    """
    with _LOGGING_PATCH_LOCK:
        saved = logging.config.dictConfig
        logging.config.dictConfig = lambda config: None
        try:
            yield
        finally:
            logging.config.dictConfig = saved


@functools.cache
def _global_best_pso():
    """pyswarms' GlobalBestPSO class, imported without its logging side effects."""
    with pyswarms_logging_off():
        from pyswarms.single.global_best import GlobalBestPSO
    return GlobalBestPSO


@contextlib.contextmanager
def seeded_global_numpy(seed_seq: np.random.SeedSequence):
    """Seed the global ``np.random`` (pyswarms' only randomness) for the block, then
    restore the caller's state."""
    with _GLOBAL_NUMPY_LOCK:
        saved = np.random.get_state()  # noqa: NPY002 - pyswarms needs the legacy global state
        np.random.seed(seed_seq.generate_state(4))  # noqa: NPY002
        try:
            yield
        finally:
            np.random.set_state(saved)  # noqa: NPY002


# --------------------------------------------------------------------------- the objective


def swarm_parts(n_particles: int, links_per_particle: int, threads: int) -> list[slice]:
    """Contiguous parts of a swarm, one evaluator call each: a multiple of ``threads``
    parts of at most about :data:`MAX_PART_LINKS` links (2 threads, paper: halves)."""
    per_thread = math.ceil(n_particles * links_per_particle / (threads * MAX_PART_LINKS))
    parts = min(n_particles, threads * max(1, per_thread))
    edges = [n_particles * i // parts for i in range(parts + 1)]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


class SlotObjective:
    """The PSO cost of one slot: minus the eq. 22 reward of every particle (SPEC 7).

    Called by pyswarms as ``objective(x, prev_m=...)`` with decisions x (N, D),
    D = 2M (GPSO) or 3M (OPSO), and ``prev_m`` (M, 2) m the fleet's current
    positions; returns the costs (N,). The swarm is scored by the exact fast kernel
    (:func:`~baselines.pso_kernel.swarm_rewards`) or, with ``kernel="full"``, the
    evaluator's ``score_slots`` (the same bits; default :data:`KERNEL`; the decoded
    input is finite and non-negative by construction, so the evaluator's checks are
    skipped) in the parts of :func:`swarm_parts`;
    with ``threads > 1`` the parts run in a thread pool (numpy's ufuncs release
    the GIL). Slots are independent in the evaluator, so the costs are identical
    for any split. Use as a context manager to shut the pool down.

    Counters: ``calls`` (vectorised calls), ``evals`` (particle evaluations),
    ``seconds`` (wall time inside the objective), ``nonfinite`` (cleaned costs).
    """

    def __init__(
        self,
        scenario,
        n_uavs: int,
        optimise_power: bool,
        threads: int = 1,
        kernel: str | None = None,
    ):
        self.kernel = KERNEL if kernel is None else kernel
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        self.scenario = scenario
        self.n_uavs = n_uavs
        self.optimise_power = optimise_power
        self.dimensions = (3 if optimise_power else 2) * n_uavs
        self.threads = threads
        self.step_max_m = scenario.params.v_max_mps * scenario.params.slot_s
        self.p_max_w = scenario.params.p_max_w
        self._pool = ThreadPoolExecutor(threads, "pso-objective") if threads > 1 else None
        self.world: SlotWorld | None = None
        """The slot's users, activity and threats as the closed-loop track observes them
        (a one-slot :class:`~uavbench.sim.SlotWorld`); None: the scenario's."""
        self.calls = self.evals = self.nonfinite = 0
        self.seconds = 0.0
        self.depth_penalty = 0.0
        """Cost per metre of the particles' keep-out depth (:data:`DEPTH_PENALTY` while
        a UAV is inside a keep-out in closed loop; else 0: the cost is eq. 22's)."""

    def __enter__(self) -> SlotObjective:
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown()

    def decode(
        self, x: np.ndarray, prev_m: np.ndarray, prev_move_m: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Decisions (N, D) in [0, 1] -> positions (N, M, 2) m and tx power (N, M) W; with
        an acceleration limit the moves are projected after ``prev_move_m`` (M, 2) m."""
        m = self.n_uavs
        power_frac = x[:, 2 * m :] if self.optimise_power else None
        return decode_actions(
            x[:, :m],
            x[:, m : 2 * m],
            power_frac,
            prev_m,
            self.step_max_m,
            self.p_max_w,
            prev_move_m,
            self.scenario.params.max_step_change_m,
        )

    def rewards(self, positions: np.ndarray, prev_m: np.ndarray, power: np.ndarray) -> np.ndarray:
        """Eq. 22 reward (N,) of N candidate slots: positions (N, M, 2) m, power (N, M) W."""
        prev = np.broadcast_to(prev_m, positions.shape)
        parts = swarm_parts(len(positions), self.n_uavs * self.scenario.n_users, self.threads)

        def score(part: slice) -> np.ndarray:
            n = part.stop - part.start
            world = None if self.world is None else self.world.broadcast(n)
            args = (self.scenario, positions[part], prev[part], power[part], world)
            if self.kernel == "fast":
                return swarm_rewards(*args)
            return score_slots(*args).reward

        if self._pool is None or len(parts) == 1:
            return np.concatenate([score(part) for part in parts])
        return np.concatenate(list(self._pool.map(score, parts)))

    def depth_m(self, positions: np.ndarray) -> np.ndarray:
        """(N,) summed keep-out depth of N fleets (N, M, 2) m in the threats of
        ``world`` (or the scenario's), m."""
        w, sc = self.world, self.scenario
        centres = sc.threat_centers_m if w is None else w.threat_centers_m
        keep_out = sc.keep_out_radii_m if w is None else w.keep_out_m
        return keep_out_depth_m(positions, centres, keep_out, DIST_TOL_M).sum(axis=-1)

    def __call__(
        self, x: np.ndarray, prev_m: np.ndarray, prev_move_m: np.ndarray | None = None
    ) -> np.ndarray:
        t0 = time.perf_counter()
        positions, power = self.decode(x, prev_m, prev_move_m)
        cost = -self.rewards(positions, prev_m, power)
        if self.depth_penalty:  # recovering: the deeper, the dearer
            cost = cost + self.depth_penalty * self.depth_m(positions)
        bad = ~np.isfinite(cost)
        if bad.any():  # never hand pyswarms a NaN: it would poison pbest / gbest
            self.nonfinite += int(bad.sum())
            cost[bad] = BAD_COST
        self.calls += 1
        self.evals += x.shape[0]
        self.seconds += time.perf_counter() - t0
        return cost


# --------------------------------------------------------------------------- one slot


def hover_decision(n_uavs: int, optimise_power: bool) -> np.ndarray:
    """(D,) decision that keeps every UAV in place (speed 0) at P_max."""
    parts = [np.zeros(2 * n_uavs)] + ([np.ones(n_uavs)] if optimise_power else [])
    return np.concatenate(parts)


def initial_swarm(
    rng: np.random.Generator,
    n_particles: int,
    n_uavs: int,
    optimise_power: bool,
    previous: np.ndarray | None,
) -> np.ndarray:
    """(N, D) initial decisions: hover at P_max, the previous slot's best (if any) and,
    for OPSO, that best's moves at P_max (so that the swarm starts from GPSO's kind of
    decision, every power at P_max), then uniform ones."""
    x = rng.uniform(size=(n_particles, (3 if optimise_power else 2) * n_uavs))
    x[0] = hover_decision(n_uavs, optimise_power)
    if previous is not None and n_particles > 1:
        x[1] = previous
        if optimise_power and n_particles > 2:
            x[2] = previous
            x[2, 2 * n_uavs :] = 1.0
    return x


@dataclass
class SlotResult:
    """Best decision of one slot and where its time went."""

    decision: np.ndarray
    """(D,) best decision in [0, 1]."""
    reward: float
    """Its eq. 22 reward."""
    wall_s: float
    """Building the optimiser plus ``optimize``, s."""
    objective_s: float
    """Of which inside the objective, s."""
    marks: list = field(default_factory=list)
    """(iteration i, best decision (D,) after i iterations, perf_counter s, process_time s)
    for each i of the ``ladder`` asked for (:class:`LadderProbe`)."""


class LadderProbe:
    """The objective as pyswarms calls it, costs unchanged; for every i in ``ladder`` it
    notes the best decision ``pbest_pos[pbest_cost.argmin()]`` and the clocks at the start
    of call i + 1 (after iteration i's personal bests), or as ``optimize`` returns."""

    def __init__(self, objective: SlotObjective, optimizer, ladder: tuple[int, ...]):
        self.objective, self.optimizer = objective, optimizer
        self.ladder, self.calls, self.marks = frozenset(ladder), 0, []

    def __call__(self, x: np.ndarray, **kwargs) -> np.ndarray:
        if self.calls in self.ladder:
            swarm = self.optimizer.swarm
            self._mark(self.calls, swarm.pbest_pos[swarm.pbest_cost.argmin()])
        self.calls += 1
        return self.objective(x, **kwargs)

    def finish(self, best: np.ndarray) -> None:
        """The best decision ``optimize`` returned, after its last iteration."""
        if self.calls in self.ladder:
            self._mark(self.calls, best)

    def _mark(self, iteration: int, best: np.ndarray) -> None:
        self.marks.append((iteration, best.copy(), time.perf_counter(), time.process_time()))


def optimise_slot(
    objective: SlotObjective,
    prev_m: np.ndarray,
    init_pos: np.ndarray,
    settings: PSOSettings,
    prev_move_m: np.ndarray | None = None,
    ladder: tuple[int, ...] = (),
) -> SlotResult:
    """Run one GlobalBestPSO from ``init_pos`` (N, D) for the slot leaving ``prev_m``
    (M, 2) m after the move ``prev_move_m`` (None in slot 1). Call inside
    :func:`seeded_global_numpy` for reproducible runs. ``ladder``: iteration counts
    whose best decision :attr:`SlotResult.marks` notes (the decisions are the same)."""
    t0 = time.perf_counter()
    in_objective = objective.seconds
    dims = objective.dimensions
    clamp = settings.velocity_clamp
    global_best_pso = _global_best_pso()
    with pyswarms_logging_off():
        optimizer = global_best_pso(
            n_particles=init_pos.shape[0],
            dimensions=dims,
            options={"w": settings.w, "c1": settings.c1, "c2": settings.c2},
            bounds=(np.zeros(dims), np.ones(dims)),
            bh_strategy=BOUNDARY_STRATEGY,
            velocity_clamp=None if clamp is None else (-clamp, clamp),
            init_pos=init_pos,
        )
    probe = LadderProbe(objective, optimizer, ladder)
    cost, best = optimizer.optimize(
        probe if ladder else objective,
        iters=settings.iterations,
        verbose=False,
        prev_m=prev_m,
        prev_move_m=prev_move_m,
    )
    probe.finish(best)
    return SlotResult(
        decision=best,
        reward=-float(cost),
        wall_s=time.perf_counter() - t0,
        objective_s=objective.seconds - in_objective,
        marks=probe.marks,
    )


# --------------------------------------------------------------------------- the episode


def _check_dynamics(positions: np.ndarray, power: np.ndarray, params) -> None:
    """The speed and power limits of SPEC 6 hold by construction; fail loudly if not."""
    step = np.linalg.norm(np.diff(positions, axis=0), axis=-1)
    limit = params.v_max_mps * params.slot_s + DIST_TOL_M
    if (step > limit).any() or (power > params.p_max_w + POWER_TOL_W).any() or (power < 0).any():
        raise RuntimeError(
            f"pso produced a dynamics violation: max step {step.max():.9g} m (limit {limit:.9g}),"
            f" power in [{power.min():.6g}, {power.max():.6g}] W (P_max {params.p_max_w:.6g})"
        )


def solve_pso(problem: Problem, settings: PSOSettings, seed: int, optimise_power: bool) -> Solution:
    """Plan the episode slot by slot; GPSO with ``optimise_power=False``, OPSO with True."""
    sc, p = problem.scenario, problem.scenario.params
    m, t_slots = problem.n_uavs, p.n_slots
    check_episode_work(problem, settings)
    positions = np.empty((t_slots + 1, m, 2))
    positions[0] = problem.start
    power = np.empty((t_slots, m))
    init_seq, swarm_seq = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(init_seq)
    swarm_s, previous, marks, setup = 0.0, None, [], (0.0, 0.0)
    ladder = iteration_ladder(settings.iterations)
    _global_best_pso()  # import pyswarms outside the timed loop
    t0, cpu0 = time.perf_counter(), time.process_time()
    with (
        SlotObjective(sc, m, optimise_power, settings.threads) as objective,
        seeded_global_numpy(swarm_seq),
    ):
        bar = progress_bar(t_slots, f"{'opso' if optimise_power else 'gpso'}", "slots")
        for t in range(t_slots):
            slot0 = (time.perf_counter(), time.process_time())
            init = initial_swarm(rng, settings.n_particles, m, optimise_power, previous)
            last_move = positions[t] - positions[t - 1] if t > 0 else None
            result = optimise_slot(objective, positions[t], init, settings, last_move, ladder)
            swarm_s += result.wall_s
            previous = result.decision
            new_pos, new_power = objective.decode(previous[None], positions[t], last_move)
            positions[t + 1], power[t] = new_pos[0], new_power[0]
            marks.append([(d, w - slot0[0], c - slot0[1]) for _, d, w, c in result.marks])
            if t == 0:
                setup = (slot0[0] - t0, slot0[1] - cpu0)  # before slot 1: in every point
            bar.update()
        bar.close()
    wall = time.perf_counter() - t0
    _check_dynamics(positions, power, p)
    scoring0 = time.perf_counter()  # the curve's decoding and scoring: not the method's time
    curve = ladder_curve(objective, problem, marks, ladder, setup, settings.n_particles)
    scoring_s = time.perf_counter() - scoring0
    links = objective.evals * m * sc.n_users
    stats = {
        "status": "ok",
        "iterations": settings.iterations,
        "n_particles": settings.n_particles,
        "objective_evals": objective.evals,
        "objective_calls": objective.calls,
        "time_in_objective_s": objective.seconds,
        "time_in_pyswarms_s": swarm_s - objective.seconds,
        "pyswarms_share": (swarm_s - objective.seconds) / swarm_s if swarm_s > 0 else 0.0,
        "threads": settings.threads,
        "nonfinite_costs": objective.nonfinite,
        "power_optimised": optimise_power,
        "anytime": curve,
        "anytime_iterations": list(ladder),
        "anytime_scoring_s": scoring_s,
    }
    ops = {"particle_evals": objective.evals, "link_evals": links}
    return Solution(
        Plan(positions=positions, tx_power_w=power), stats, online_s=wall, op_counts=ops
    )


def iteration_ladder(iterations: int) -> tuple[int, ...]:
    """The anytime curve's iteration counts (module doc): 1, 2, 4, ... below I, and I."""
    ladder = [1 << k for k in range(max(iterations, 1).bit_length()) if 1 << k < iterations]
    return (*ladder, iterations)


def ladder_plans(objective: SlotObjective, start_m: np.ndarray, marks: list) -> list[Plan]:
    """One plan per ladder rung: ``marks[t][r]`` = (decision, ...) of slot t at rung r,
    decoded slot by slot from the plan's own positions and moves (module doc)."""
    t_slots, plans = len(marks), []
    for rung in range(len(marks[0])):
        positions = np.empty((t_slots + 1, *start_m.shape))
        positions[0] = start_m
        power = np.empty((t_slots, start_m.shape[0]))
        for t in range(t_slots):
            last_move = positions[t] - positions[t - 1] if t > 0 else None
            pos, pw = objective.decode(marks[t][rung][0][None], positions[t], last_move)
            positions[t + 1], power[t] = pos[0], pw[0]
        plans.append(Plan(positions=positions, tx_power_w=power))
    return plans


def ladder_curve(objective, problem: Problem, marks: list, ladder: tuple, setup, n_p: int) -> dict:
    """The anytime curve (module doc) from each slot's ``marks`` and the ``setup`` (wall,
    CPU) s before slot 1, for swarms of ``n_p`` particles: plans scored after the run."""
    points, best = [], None
    for rung, plan in enumerate(ladder_plans(objective, problem.start, marks)):
        metrics = evaluate(problem.scenario, plan)
        best = best_so_far(best, float(metrics.ee), bool(metrics.feasible))
        wall = setup[0] + sum(slot[rung][1] for slot in marks)
        cpu = setup[1] + sum(slot[rung][2] for slot in marks)
        points.append([wall, cpu, n_p * ladder[rung] * len(marks), best])
    return {"fields": list(FIELDS), "points": points}


def check_episode_work(problem: Problem, settings: PSOSettings) -> None:
    """Refuse an episode beyond ``settings.max_link_evals`` link evaluations."""
    d = problem.dims
    links = settings.n_particles * settings.iterations * d.n_slots * d.n_uavs * d.n_users
    check_work("pso", links, settings.max_link_evals, "N_p x I x T x M x K")


def _solve_gpso(problem: Problem, settings: PSOSettings, seed: int) -> Solution:
    return solve_pso(problem, settings, seed, optimise_power=False)


def _solve_opso(problem: Problem, settings: PSOSettings, seed: int) -> Solution:
    return solve_pso(problem, settings, seed, optimise_power=True)


@dataclass
class ReplanController:
    """GPSO / OPSO in closed loop (the paper's description): every decision re-runs the
    slot's swarm from the measured positions, with the users, activity and threats the
    fleet knows then (no wind model: moves are planned in still air), on one thread.
    Under a decision delay the command is held ``obs.hold_slots`` slots, so it flies the
    chosen move over that many, at 1 / hold of its speed, instead of overshooting it
    hold times. The swarm plans from the measured q_(slot-1), not from where the fleet
    will be when the command takes effect (``obs.effect_slot``): it does not predict the
    flight of the command still being flown, as a certainty-equivalent controller that
    knows no motion model of its own would not. While a UAV is measured inside a keep-out
    the swarm's cost adds :data:`DEPTH_PENALTY` per metre of keep-out depth (a recovery,
    SPEC 11; docs/model.md), so it flies out. ``last_flops``: the decision's particle
    evaluations x (MK + M^2 + MN) x ``FLOP_PER_LINK``. ``anytime_points``: a point per
    decision, as an MPC's per solve (swarms' wall, CPU s and evaluations so far, no plan)."""

    scenario: object
    n_uavs: int
    settings: PSOSettings
    seed: int
    optimise_power: bool
    last_flops: float = 0.0
    anytime_points: list = field(default_factory=list)

    def reset(self, obs) -> None:
        self.anytime_points = []
        init_seq, self._swarm_seq = np.random.SeedSequence(self.seed).spawn(2)
        self._rng = np.random.default_rng(init_seq)
        self._previous = None
        self._objective = SlotObjective(self.scenario, self.n_uavs, self.optimise_power)
        _global_best_pso()

    def act(self, obs) -> Command:
        t0, cpu0 = time.perf_counter(), time.process_time()
        obj, m = self._objective, self.n_uavs
        n_threats = len(obs.keep_out_m)
        obj.world = SlotWorld(
            users_m=obs.users_m[None],
            active=None if obs.active is None else obs.active[None],
            threat_centers_m=obs.threat_centers_m,
            keep_out_m=obs.keep_out_m,
            threat_active=np.ones((1, n_threats), dtype=bool),
        )
        inside = obj.depth_m(obs.positions_m[None])[0] > 0.0
        obj.depth_penalty = DEPTH_PENALTY if inside else 0.0  # recovery (class docstring)
        init = initial_swarm(
            self._rng, self.settings.n_particles, m, self.optimise_power, self._previous
        )
        evals = obj.evals
        with seeded_global_numpy(self._swarm_seq.spawn(1)[0]):
            result = optimise_slot(obj, obs.positions_m, init, self.settings, obs.last_air_move_m)
        self._previous = result.decision
        new_pos, power = obj.decode(result.decision[None], obs.positions_m, obs.last_air_move_m)
        k = len(obs.users_m)
        links = (obj.evals - evals) * (m * k + m * m + m * n_threats)
        self.last_flops = float(links * FLOP_PER_LINK)
        move = new_pos[0] - obs.positions_m  # to the slot's best position, reached over
        hold_s = obs.hold_slots * self.scenario.params.slot_s  # the time it is held
        wall, cpu = self.anytime_points[-1][:2] if self.anytime_points else (0.0, 0.0)
        wall += time.perf_counter() - t0
        self.anytime_points.append([wall, cpu + time.process_time() - cpu0, obj.evals, None])
        return Command(move / hold_s, power[0])


def _replan(optimise_power: bool):
    def controller(problem: Problem, settings: PSOSettings, seed: int) -> ReplanController:
        check_episode_work(problem, settings)
        return ReplanController(problem.scenario, problem.n_uavs, settings, seed, optimise_power)

    return controller


def pso_formula(op_counts: dict, dims: Dims) -> dict:
    """The paper's PSO count O(MKI) + O(M^3) + O(I_PSO N_p (MK + M^2 + MN) T) of one run,
    with I_PSO N_p T the particle evaluations the run made."""
    m, k, n = dims.n_uavs, dims.n_users, dims.n_threats
    online = op_counts["particle_evals"] * (m * k + m * m + m * n)
    return {"offline": deployment_ops(dims), "online": online}


BUDGETS = {"quick": {"n_particles": 20, "iterations": 15, "threads": 1}, "paper": {}}
"""quick: 20 particles x 15 iterations on one thread; paper: the paper's settings
(:class:`PSOSettings` defaults)."""


def pso_space(base: PSOSettings) -> dict:
    """Tunable PSO settings: w, c1, c2 around the paper's values, and the swarm's shape
    (particles vs. iterations) at the base budget's evaluation count N_p x I."""
    evals = base.n_particles * base.iterations
    shapes = []
    for factor in (0.5, 1.0, 2.0, 4.0):
        n_p = max(2, round(base.n_particles * factor))
        shape = {"n_particles": n_p, "iterations": max(1, round(evals / n_p))}
        if shape not in shapes:
            shapes.append(shape)
    return {
        "w": Uniform(0.3, 0.9),
        "c1": Uniform(0.5, 2.5),
        "c2": Uniform(0.5, 2.5),
        "swarm": Choice(tuple(shapes)),
    }


GPSO = MethodSpec(
    name="gpso",
    solve=_solve_gpso,
    settings_type=PSOSettings,
    budgets=BUDGETS,
    search_space=pso_space,
    family="PSO",
    description=(
        "the paper's particle swarm, a fresh swarm every slot (receding horizon) over "
        "each UAV's speed and heading, power at P_max, cost the eq. 22 reward"
    ),
    op_formula=pso_formula,
    paper_ops_key="pso",
    controller=_replan(optimise_power=False),
)
OPSO = MethodSpec(
    name="opso",
    solve=_solve_opso,
    settings_type=PSOSettings,
    budgets=BUDGETS,
    search_space=pso_space,
    family="PSO",
    description="GPSO with each UAV's transmit power in the swarm's decision as well",
    op_formula=pso_formula,
    paper_ops_key="pso",
    controller=_replan(optimise_power=True),
)
