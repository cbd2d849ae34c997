"""Multi-agent environment on the shared evaluator (SPEC 5 and 7; paper section IV).

:class:`BatchedUAVEnv` runs B independent episodes as arrays (numpy only):
``step(actions (B, M, 3)) -> obs (B, M, D), reward (B,), done (B,), info``.
Every slot is scored by the evaluator's slot function, so the reward is
exactly eq. 22 of the evaluator and the recorded episode is a
:class:`~uavbench.plan.Plan` the evaluator re-scores to the same numbers.
:mod:`uavbench.pettingzoo_env` wraps it (B = 1) as a PettingZoo ``ParallelEnv``
(``ub.parallel_env``).

Action of each UAV, ``[speed fraction, heading fraction, power fraction]`` in
[0, 1]^3: the UAV moves ``speed_frac * V_max * slot_s`` metres in direction
``heading_frac * 2 pi`` (counter-clockwise from +x), then the slot is scored
with ``P_m = power_frac * P_max`` (SPEC 5: move, then score). When the scenario
sets an acceleration limit (SPEC 10), the commanded move is projected onto the
moves that the speed and acceleration limits allow after the previous one
(:func:`uavbench.geometry.limit_move`; the first move is free). Actions are
applied literally, never repaired: a UAV may fly out of the area or into a
threat and get the eq. 22 safety penalty. NaN, infinite or out-of-range
actions are a ``ValueError``.

Observations (float32):

* ``"own"`` (paper): the UAV's own position normalised by the area,
  ``((x - x_min) / (x_max - x_min), (y - y_min) / (y_max - y_min))``; D = 2.
* ``"rich"`` (observation ablation): own position (2); the other UAVs'
  positions relative to this one, in UAV order, normalised per axis by the
  area extent (2 (M-1)); per threat, its centre relative to this UAV
  normalised the same way and ``(r_n + d_safe)`` divided by the larger area
  extent (3 N); the fraction of all users in each cell of a G x G grid over the
  area, row-major from (x_min, y_min), x fastest (G^2, the same for every
  UAV; it changes with the user layout); the fraction of users horizontally
  nearest to this UAV (1). D = 2M + 3N + G^2 + 1. Its threats and users are the
  scenario's (the block has a fixed size): under disturbances it sees neither a pop-up
  threat nor the users' walks and activity.
* ``"local"`` (``matd3-strong``): what one UAV can know on board, whatever M: own
  position (2, as ``own``); the unit direction to its cluster's centroid (2; zero at
  the centroid) and the distance to it divided by the larger area extent (1); the
  signed distance to the nearest keep-out edge (``|q - c_n| - r_n - d_safe``, negative
  inside) divided by the larger extent (1) and the unit direction away from that
  threat's centre (2; over the threats in force: the map known before take-off, and a
  pop-up threat from its slot on, in training and in the closed loop); its own last action
  (3; 0.5 each before the first slot, the zero residual); the time ``t / T`` (1). D = 12.

Actions (``action``):

* ``"direct"`` (paper): the fractions above, applied as they are.
* ``"residual"`` (``matd3-strong``): a correction around the ``loiter`` heuristic
  (:func:`uavbench.trajectories.loiter_plan` on the episode's deployment).
  The move is ``b_t + residual_scale * max_step * (2 a_xy - 1)``, where ``b_t`` is the
  loiter circle's chord for slot t and ``a_xy`` are the first two components. A move
  longer than ``max_step`` is shortened to ``max_step``. The power is ``P_max (1 -
  power_residual max(0, 1 - 2 a_p))``: P_max (the loiter's) from a_p = 0.5 up, down to
  ``(1 - power_residual) P_max`` at a_p = 0. The action 0.5 in every component
  therefore flies the loiter circle exactly, so exploration starts from a good policy
  (and ``matd3-strong``'s actor starts there: its output layer is zero-initialised).
  The residual is resolved into the fractions of ``"direct"``, which go through the
  same decoding (and acceleration limit).

Safety shield (``shield``, ``matd3-strong``): each UAV's commanded move is shortened to
the largest fraction s in [0, 1] of itself that keeps the segment from the current
position outside every keep-out disc (r_n + d_safe) and inside the area
(:func:`uavbench.geometry.safe_step_fraction`); the heading is kept. From a safe start
every slot's position is then safe, whatever the actor outputs, so exploration cannot
enter a threat. It knows the threats in force in the slot it commands (a pop-up threat
from its slot on: here the episode's world, in the closed loop the observation), acts
on the commanded (air) move from the UAV's position (the true one here, the
GPS-measured one in the closed loop, :class:`uavbench.learners.train.PolicyController`;
wind is not foreseen), and comes before the acceleration limit, which may still bend
the move. It does not
separate UAVs from each other. Off (the paper's environment) by default.

User layouts (``layouts``): B scenarios that differ only in their users (same area,
threats, parameters and K; e.g. several user seeds of one scenario, see
:func:`uavbench.scenario.with_user_seed`), one per episode of the batch. Each has its
own deployment with the same M, and so its own starts, centroids and loiter base.
A policy then trains on several layouts at once. Layouts cannot be combined with
disturbances (their users come from the scenario's world).

Observation bounds are exact: no UAV can travel farther than
``T * V_max * slot_s`` from a start inside the area.

Disturbances (SPEC 10). When the scenario has a ``disturbances:`` section
(:mod:`uavbench.disturbances`), every episode of the batch draws its own world
(:func:`uavbench.sim.make_world` with a world seed drawn from the environment's
generator, so every ``reset``, seeded or not, draws fresh worlds): the
action's move is an *air* move, the wind adds ``w_t * slot_s``, users walk and switch
on and off, a pop-up threat counts from its slot, and the observation is built from
the GPS-measured positions (scoring uses the true ones). The acceleration limit then
applies to the air moves. The bounds widen by the reach of the wind (mean + 6 gust
std) and 6 GPS std, and an observation beyond them is clipped. A decision delay
(``compute``) is a property of a controller's operation count and applies in
:func:`uavbench.closedloop.rollout`, not here: the environment applies each action in
its slot. The episodes' world seeds are :attr:`BatchedUAVEnv.world_seeds` (each
agent's reset info ``world_seed`` in the PettingZoo adapter) and travel on
:meth:`BatchedUAVEnv.plan` (``Plan.world_seed``): ``make_world(scenario, M, seed)``
draws the identical world, so ``ub.evaluate(scenario, env.plan())`` scores the episode
in the world it flew, to the env's own numbers.

Initial positions (``init``; the starts and worlds are built in :mod:`uavbench.env_world`):

* ``takm``: the TAKM deployment (SPEC 8): the ``deployment`` given to the
  environment (a method passes its problem's), else ``ub.deploy(scenario, seed=0)``;
* ``ckm``: likewise with ``clustering="ckm"``;
* ``preplace``: clustering-free pre-placement, see :func:`preplace_positions`
  (cell centres of an even grid over the area, moved to the nearest safe
  point when inside a buffered threat; independent of the users);
* ``random``: a fresh uniform random safe start for every episode, from the
  environment's seeded generator (:func:`random_safe_positions`).

Episodes are T = ``scenario.params.n_slots`` slots long and end by
truncation (there is no terminal state). ``done`` is True after slot T; a
further ``step`` without ``reset`` is an error.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from .deploy import Deployment

# the starts and INITS live in env_world; the "as" aliases re-export them from here
from .env_world import INITS as INITS
from .env_world import (
    WorldStack,
    draw_worlds,
    episode_world,
    fixed_start,
    layout_deployments,
    slot_world,
)
from .env_world import default_deployment as default_deployment
from .env_world import preplace_positions as preplace_positions
from .env_world import random_safe_positions as random_safe_positions
from .env_world import start_positions as start_positions
from .evaluator import score_slots
from .geometry import decode_actions, safe_step_fraction
from .plan import Plan
from .problems import Problem
from .scenario import Scenario, load_scenario
from .sim import SlotWorld, World
from .trajectories import loiter_plan

OBSERVATIONS = ("own", "rich", "local")
ACTIONS = ("direct", "residual")
ACTION_DIM = 3
INFO_KEYS = (
    "positions",
    "tx_power_w",
    "speeds_mps",
    "ee",
    "coverage",
    "collision",
    "threat",
    "bounds",
    "safety",
    "rate_violations",
    "reward",
    "slot",
)
"""The per-slot info entries the PettingZoo adapter hands every agent."""


# --------------------------------------------------------------------------- batched env


def _check_options(action: str, init: str, observation: str, n_envs, density_grid) -> None:
    """``ValueError`` for an unknown ``action``, ``init`` or ``observation``, a residual
    action without a deployment to loiter around, or n_envs or density_grid below 1."""
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
    if action == "residual" and init not in ("takm", "ckm"):
        raise ValueError(f"action 'residual' loiters around the deployment: init {init!r}")
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
    if int(n_envs) < 1 or int(density_grid) < 1:
        raise ValueError(f"n_envs and density_grid must be >= 1, got {n_envs}, {density_grid}")


class BatchedUAVEnv:
    """B parallel episodes of the UAV fleet, as arrays (see the module docstring).

    scenario: a :class:`~uavbench.scenario.Scenario` (or a shipped name);
    n_envs: B; deployment: the fleet's :class:`~uavbench.deploy.Deployment` (a
    method passes its problem's; default :func:`default_deployment`, computed
    once here), which fixes M and the ``takm`` / ``ckm`` starts; n_uavs: M when
    no deployment is given (default: the scenario's rule); init: one of
    :data:`INITS`; observation: one of :data:`OBSERVATIONS` (``own``, ``rich``,
    ``local``); density_grid: G of the rich observation; seed: seed of the generator
    that draws ``random`` starts and, with disturbances, each episode's world; start:
    optional fixed (M, 2) or (B, M, 2) start that overrides ``init``; action:
    ``"direct"`` or ``"residual"`` with its ``residual_scale`` and ``power_residual``;
    shield: the safety shield (module docstring); layouts: B scenarios, one user layout
    per episode (``scenario`` is then ``layouts[0]`` and ``deployment`` that of the
    first; ``init`` takm or ckm, each layout starting from its own deployment).
    """

    def __init__(
        self,
        scenario: Scenario | str,
        n_envs: int = 1,
        deployment: Deployment | None = None,
        n_uavs: int | None = None,
        init: str = "takm",
        observation: str = "own",
        density_grid: int = 4,
        seed: int | None = None,
        start: np.ndarray | None = None,
        action: str = "direct",
        residual_scale: float = 0.25,
        power_residual: float = 0.25,
        layouts: Sequence[Scenario] | None = None,
        shield: bool = False,
    ) -> None:
        if isinstance(scenario, str):
            scenario = load_scenario(scenario)
        _check_options(action, init, observation, n_envs, density_grid)
        if deployment is None:
            deployment = default_deployment(scenario, init, n_uavs)
        elif n_uavs is not None and n_uavs != deployment.n_uavs:
            raise ValueError(f"n_uavs = {n_uavs} but the deployment has M = {deployment.n_uavs}")
        self.scenario = scenario
        self.deployment = deployment
        self.params = p = scenario.params
        self.n_envs = int(n_envs)
        self.n_uavs = deployment.n_uavs
        self.deployments = layout_deployments(layouts, init, scenario, deployment, self.n_envs)
        self.layouts = list(layouts) if layouts else None
        self.init = init
        self.action = action
        self.residual_scale = float(residual_scale)
        self.power_residual = float(power_residual)
        self.shield = bool(shield)
        self.observation = observation
        self.density_grid = int(density_grid)
        self.n_slots = p.n_slots
        self.rng = np.random.default_rng(seed)
        self._fixed_start = fixed_start(start, self.n_envs, self.n_uavs)
        self._init_normalisation()
        self.disturbed = scenario.disturbances.any
        if self.layouts and self.disturbed:
            raise ValueError("user layouts cannot be combined with disturbances")
        self._centroids = np.stack([d.centroids for d in self.deployments])  # (B or 1, M, 2)
        self._base = self._base_moves() if action == "residual" else None  # (T, B|1, M, 2)
        self._last_action = np.full((self.n_envs, self.n_uavs, ACTION_DIM), 0.5)
        self._worlds: WorldStack | None = None
        self._world_seeds: tuple[int, ...] | None = None
        self.obs_dim = len(self.observation_low)
        self.t = 0
        self.pos = np.zeros((self.n_envs, self.n_uavs, 2))
        self._traj = np.zeros((self.n_slots + 1, self.n_envs, self.n_uavs, 2))
        self._power = np.zeros((self.n_slots, self.n_envs, self.n_uavs))
        self._started = False

    def _init_normalisation(self) -> None:
        """The observations' constants: the area's corner and extent (m), the other UAVs'
        indices, the normalised threats, each layout's users and the user density."""
        p, scenario = self.params, self.scenario
        x0, x1, y0, y1 = p.area_m
        self._lo = np.array([x0, y0])
        self._extent = np.array([x1 - x0, y1 - y0])
        self._others = np.array(
            [[j for j in range(self.n_uavs) if j != i] for i in range(self.n_uavs)], dtype=np.int64
        ).reshape(self.n_uavs, self.n_uavs - 1)
        self._threat_c = (scenario.threat_centers_m - self._lo) / self._extent  # (N, 2)
        self._threat_r = (scenario.threat_radii_m + p.d_safe_m) / self._extent.max()
        # (B, K, 2) with layouts, else None
        self._users = np.stack([sc.users for sc in self.layouts]) if self.layouts else None
        self._density = self._user_density()

    # ------------------------------------------------------------------ spaces

    @functools.cached_property
    def observation_low(self) -> np.ndarray:
        """(D,) lower bound of one UAV's observation."""
        return self._bounds()[0]

    @functools.cached_property
    def observation_high(self) -> np.ndarray:
        """(D,) upper bound of one UAV's observation."""
        return self._bounds()[1]

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        reach = p.n_slots * (p.v_max_mps + self._wind_reach_mps()) * p.slot_s / self._extent
        reach = reach + self._gps_reach_m() / self._extent + 1e-4  # (2,) normalised
        lo, hi = [-reach], [1.0 + reach]
        if self.observation == "local":
            span = float(np.hypot(*(1.0 + 2.0 * reach)))  # any two points the UAV can see
            lo += [-np.ones(2), [0.0], [-span], -np.ones(2), np.zeros(ACTION_DIM), [0.0]]
            hi += [np.ones(2), [span], [span], np.ones(2), np.ones(ACTION_DIM), [1.0]]
        if self.observation == "rich":
            m = self.n_uavs
            lo += [np.tile(-1.0 - 2 * reach, m - 1)]
            hi += [np.tile(1.0 + 2 * reach, m - 1)]
            for c, r in zip(self._threat_c, self._threat_r, strict=True):
                lo += [c - 1.0 - reach, [r]]
                hi += [c + reach, [r]]
            g2 = self.density_grid**2
            lo += [np.zeros(g2 + 1)]
            hi += [np.ones(g2 + 1)]
        low = np.concatenate([np.ravel(x) for x in lo]).astype(np.float32)
        high = np.concatenate([np.ravel(x) for x in hi]).astype(np.float32)
        return low, high

    def _wind_reach_mps(self) -> float:
        wind = self.scenario.disturbances.wind
        if wind is None:
            return 0.0
        return float(np.hypot(*wind.mean_mps)) + 6.0 * np.sqrt(2.0) * wind.gust_sigma_mps

    def _gps_reach_m(self) -> float:
        gps = self.scenario.disturbances.gps
        return 0.0 if gps is None else 6.0 * np.sqrt(2.0) * gps.sigma_m

    def _user_density(self) -> np.ndarray:
        """(G^2,) or, with layouts, (B, G^2) fraction of users per cell, row-major from
        (x_min, y_min), x fastest."""
        g = self.density_grid
        users = self.scenario.users if self._users is None else self._users
        cell = np.floor((users - self._lo) / self._extent * g).astype(np.int64)
        cell = np.clip(cell, 0, g - 1)
        flat = cell[..., 1] * g + cell[..., 0]
        if flat.ndim == 1:
            return np.bincount(flat, minlength=g * g) / len(flat)
        return np.stack([np.bincount(f, minlength=g * g) / len(f) for f in flat])

    def _base_moves(self) -> np.ndarray:
        """(T, B or 1, M, 2) the loiter circle's chord of each slot, m (residual actions)."""
        scenarios = self.layouts or [self.scenario]
        moves = [
            np.diff(loiter_plan(Problem(sc, dep))[0].positions, axis=0)
            for sc, dep in zip(scenarios, self.deployments, strict=True)
        ]
        return np.stack(moves, axis=1)

    # ------------------------------------------------------------------ episode

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start B new episodes; returns obs (B, M, D) float32.

        ``seed`` re-seeds the generator: ``random`` starts and, with disturbances, each
        episode's world (wind, GPS errors, user paths and activity) draw from it, the
        world through a world seed (:attr:`world_seeds`).
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        if self._fixed_start is not None:
            self.pos = self._fixed_start.copy()
        elif self.layouts:
            self.pos = np.stack([d.start for d in self.deployments]).astype(np.float64)
        else:
            self.pos = start_positions(
                self.scenario, self.init, self.n_uavs, self.rng, self.n_envs, self.deployment
            )
        self.t = 0
        self._traj[0] = self.pos
        self._air_move = None
        self._last_action = np.full((self.n_envs, self.n_uavs, ACTION_DIM), 0.5)
        if self.disturbed:  # one world per episode, seeded from the generator
            self._world_seeds, self._worlds = draw_worlds(
                self.scenario, self.n_uavs, self.rng, self.n_envs
            )
        self._started = True
        return self.observe()

    @property
    def world_seeds(self) -> tuple[int, ...] | None:
        """(B,) world seeds of the current episodes, one per episode (SPEC 10):
        ``make_world(scenario, M, seed)`` draws the world episode i flies; None without
        disturbances or before the first ``reset``."""
        return self._world_seeds if self.disturbed else None

    def world(self, i: int = 0) -> World | None:
        """The :class:`~uavbench.sim.World` of episode ``i`` (read-only views of the batch's
        arrays, the same numbers as ``make_world(scenario, M, world_seeds[i])``); None
        without disturbances or before the first ``reset``."""
        if self.world_seeds is None:
            return None
        return episode_world(self._worlds, i, self._world_seeds[i])

    def _slot_world(self, t: int) -> SlotWorld | None:
        """The batch's world in slot t + 1 (index t), or None without disturbances (with
        layouts: each episode's users)."""
        if self._users is not None:
            return SlotWorld(users_m=self._users)
        if self._worlds is None or not self.disturbed:
            return None
        return slot_world(self._worlds, t, self.n_envs)

    def step(self, actions: np.ndarray):
        """Apply actions (B, M, 3) in [0, 1] to one slot (SPEC 5: move, then score).

        Returns ``obs`` (B, M, D) float32, ``reward`` (B,) eq. 22, ``done`` (B,)
        bool (True after slot T), and ``info``: a dict of arrays with leading
        axis B -- ``positions`` (B, M, 2) m, ``tx_power_w`` (B, M) W,
        ``speeds_mps`` (B, M), ``ee`` bit/J, ``coverage``, ``collision``,
        ``threat``, ``bounds``, ``safety`` (bool), ``rate_violations`` (users
        below R_min), ``reward`` (B,), ``slot`` (int, 1..T), and ``slot_metrics``,
        the evaluator's :class:`~uavbench.evaluator.SlotMetrics` of the B slots.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.t >= self.n_slots:
            raise RuntimeError(f"the episode ended after {self.n_slots} slots; call reset()")
        a = self.check_actions(actions)
        p = self.params
        prev = self.pos
        last_move = self._traj[self.t] - self._traj[self.t - 1] if self.t > 0 else None
        world = self._slot_world(self.t)
        if self.disturbed:
            last_move = self._air_move
        threats = None
        if world is not None and world.threat_centers_m is not None:  # a pop-up threat
            threats = (world.threat_centers_m, world.keep_out_m, world.threat_active[:, None])
        speed, heading, power_frac = self.fractions(a, self.t, prev, threats)
        pos, power = decode_actions(
            speed,
            heading,
            power_frac,
            prev,
            p.max_step_m,
            p.p_max_w,
            last_move,
            p.max_step_change_m,
        )
        self._last_action = a.copy()
        if self.disturbed:
            self._air_move = pos - prev
            if world.wind_mps is not None:
                pos = pos + world.wind_mps[:, None, :] * p.slot_s
        s = score_slots(self.scenario, pos, prev, power, world)
        self.pos = pos
        self._power[self.t] = power
        self.t += 1
        self._traj[self.t] = pos
        info = {
            "positions": pos.copy(),
            "tx_power_w": power,
            "speeds_mps": s.speeds_mps,
            "ee": s.ee,
            "coverage": s.coverage,
            "collision": s.collision,
            "threat": s.threat,
            "bounds": s.bounds,
            "safety": s.safety,
            "rate_violations": s.n_active - s.n_covered,
            "reward": s.reward,
            "slot": self.t,
            "slot_metrics": s,
        }
        done = np.full(self.n_envs, self.t >= self.n_slots)
        return self.observe(), s.reward, done, info

    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions as float64 (B, M, 3); ``ValueError`` for a wrong shape, NaN or a value
        outside [0, 1] (never clipped)."""
        a = np.asarray(actions, dtype=np.float64)
        want = (self.n_envs, self.n_uavs, ACTION_DIM)
        if a.shape != want:
            raise ValueError(f"actions must have shape {want} (B, M, 3), got {a.shape}")
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"action is not finite at (env, uav, component) {tuple(bad)}")
        if (a < 0.0).any() or (a > 1.0).any():
            bad = tuple(np.argwhere((a < 0.0) | (a > 1.0))[0])
            raise ValueError(
                f"actions must lie in [0, 1] (speed, heading, power fractions); got {a[bad]!r} "
                f"at (env, uav, component) {bad}"
            )
        return a

    def fractions(self, actions: np.ndarray, slot_index: int, positions_m=None, threats=None):
        """The (speed, heading, power) fractions, each (B, M), that ``actions`` (B, M, 3)
        command in slot ``slot_index + 1``: the actions themselves (``direct``) or the
        loiter chord plus the residual (``residual``, see the module docstring); with the
        shield, the speed shortened so that the move from ``positions_m`` (B, M, 2) m
        (default: the current positions) stays safe from ``threats`` = (centres (N, 2),
        keep-out radii (N,), in force (B, M, N) bool or None) (default: the scenario's
        threats, all in force)."""
        a = actions
        max_step = self.params.max_step_m
        if self.action == "direct":
            speed, heading, power = a[..., 0], a[..., 1], a[..., 2]
        else:
            move = self._base[slot_index] + self.residual_scale * max_step * (
                2.0 * a[..., :2] - 1.0
            )
            length = np.linalg.norm(move, axis=-1)
            speed = np.minimum(length / max_step, 1.0)
            heading = np.mod(np.arctan2(move[..., 1], move[..., 0]) / (2.0 * np.pi), 1.0)
            power = 1.0 - self.power_residual * np.maximum(1.0 - 2.0 * a[..., 2], 0.0)
        if self.shield:
            speed = speed * self._shield(speed, heading, positions_m, threats)
        return speed, heading, power

    def _shield(self, speed, heading, positions_m, threats) -> np.ndarray:
        """(B, M) the safe fraction of each commanded move (module docstring)."""
        pos = self.pos if positions_m is None else np.asarray(positions_m, dtype=np.float64)
        angle = heading * (2.0 * np.pi)
        step = speed * self.params.max_step_m
        move = np.stack([step * np.cos(angle), step * np.sin(angle)], axis=-1)
        sc = self.scenario
        centres, keep_out, active = threats or (sc.threat_centers_m, sc.keep_out_radii_m, None)
        return safe_step_fraction(pos, move, centres, keep_out, self.params.area_m, active)

    def observe(self) -> np.ndarray:
        """Observations (B, M, D) float32 of the current positions (GPS-measured when the
        scenario has a ``gps`` disturbance, clipped to the bounds when disturbed)."""
        pos = self.pos
        if self._worlds is not None and self._worlds["gps_noise_m"] is not None:
            pos = pos + self._worlds["gps_noise_m"][self.t]
        threats = None
        if self._worlds is not None and self.disturbed:  # the threats in force next slot
            threats = self._worlds["world"].threats_at(self.t + 1)
        obs = self.observation_of(pos, threats=threats)
        if self.disturbed:
            obs = np.clip(obs, self.observation_low, self.observation_high)
        return obs

    def observation_of(
        self,
        positions_m: np.ndarray,
        last_action: np.ndarray | None = None,
        slot_index: int | None = None,
        threats: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Observations (B, M, D) float32 of fleet positions (B, M, 2) m, as the UAVs would
        see them there (the closed-loop track feeds measured positions). ``local`` also
        takes the last action (B, M, 3), the slots played ``t`` (default: the
        environment's own) and the threats in force, (centres (N, 2) m, keep-out radii
        (N,) m) (default: the scenario's), so that its nearest keep-out can be a pop-up
        threat. ``rich`` has one block per scenario threat (a fixed size): a pop-up threat
        is not in it, and its user density and shares are the scenario's users."""
        pos = np.asarray(positions_m, dtype=np.float64)
        own = (pos - self._lo) / self._extent  # (B, M, 2)
        if self.observation == "own":
            return own.astype(np.float32)
        if self.observation == "local":
            last = self._last_action if last_action is None else last_action
            t = self.t if slot_index is None else slot_index
            return self._local(pos, own, last, t, threats)
        b, m = pos.shape[0], self.n_uavs
        rel = (pos[:, None, :, :] - pos[:, :, None, :]) / self._extent  # (B, M, M, 2)
        others = rel[:, np.arange(m)[:, None], self._others].reshape(b, m, -1)
        threat_rel = self._threat_c[None, None] - own[:, :, None, :]  # (B, M, N, 2)
        radii = np.broadcast_to(self._threat_r[:, None], threat_rel.shape[:-1] + (1,))
        threats = np.concatenate([threat_rel, radii], axis=-1).reshape(b, m, -1)
        density = np.broadcast_to(
            self._density.reshape(-1, 1, self._density.shape[-1]), (b, m, self._density.shape[-1])
        )
        users = self.scenario.users[None] if self._users is None else self._users
        d2 = ((pos[:, :, None, :] - users[:, None]) ** 2).sum(-1)
        nearest = d2.argmin(axis=1)  # (B, K)
        flat = nearest + m * np.arange(b)[:, None]
        share = np.bincount(flat.ravel(), minlength=b * m).reshape(b, m, 1) / d2.shape[-1]
        parts = [own, others, threats, density, share]
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def _local(self, pos, own, last_action, t: int, threats=None) -> np.ndarray:
        """The ``local`` observation (module docstring), (B, M, 12) float32; ``threats``:
        (centres, keep-out radii) in force (default: the scenario's)."""
        scale = self._extent.max()
        to_centroid = self._centroids - pos  # (B, M, 2)
        dist = np.linalg.norm(to_centroid, axis=-1, keepdims=True)
        direction = np.divide(to_centroid, dist, out=np.zeros_like(to_centroid), where=dist > 0)
        parts = [own, direction, dist / scale]
        sc = self.scenario
        centres, keep_out = threats or (sc.threat_centers_m, sc.keep_out_radii_m)
        if len(centres):
            away = pos[:, :, None, :] - centres  # (B, M, N, 2)
            gap = np.linalg.norm(away, axis=-1)  # (B, M, N)
            margin = gap - keep_out
            n = margin.argmin(axis=-1)[..., None]
            near_gap = np.take_along_axis(gap, n, axis=-1)
            near_away = np.take_along_axis(away, n[..., None], axis=-2)[..., 0, :]
            unit = np.divide(near_away, near_gap, out=np.zeros_like(near_away), where=near_gap > 0)
            parts += [np.take_along_axis(margin, n, axis=-1) / scale, unit]
        else:  # no threat: as far as the area allows, no direction
            parts += [np.ones_like(dist), np.zeros_like(direction)]
        clock = np.full(dist.shape, t / self.n_slots)
        parts += [np.broadcast_to(last_action, pos.shape[:-1] + (ACTION_DIM,)), clock]
        return np.concatenate(parts, axis=-1).astype(np.float32)

    # ------------------------------------------------------------------ recording

    @property
    def positions_history(self) -> np.ndarray:
        """(t+1, B, M, 2) positions of the current episode so far, m."""
        return self._traj[: self.t + 1]

    @property
    def wind_history(self) -> np.ndarray | None:
        """(B, t, 2) wind of the current episode's slots so far, m/s; None in still air."""
        if self._worlds is None or not self.disturbed or self._worlds["wind_mps"] is None:
            return None
        return self._worlds["wind_mps"][: self.t].swapaxes(0, 1)

    @property
    def power_history(self) -> np.ndarray:
        """(t, B, M) transmit powers of the current episode so far, W."""
        return self._power[: self.t]

    def plan(self, i: int = 0) -> Plan:
        """The :class:`Plan` of episode ``i`` of the batch, over the slots played so far,
        with its world seed under disturbances (``Plan.world_seed``, SPEC 10), so that
        ``ub.evaluate(scenario, env.plan(i))`` scores it in the world it flew."""
        if self.t < 1:
            raise RuntimeError("no slot has been played yet")
        seeds = self.world_seeds
        return plan_from_episode(
            self._traj[: self.t + 1, i],
            self._power[: self.t, i],
            world_seed=None if seeds is None else seeds[i],
        )

    def get_rng_state(self) -> dict:
        """The generator's state as plain Python types (for checkpoints)."""
        return self.rng.bit_generator.state

    def set_rng_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_rng_state`."""
        self.rng.bit_generator.state = state


def plan_from_episode(
    positions: Sequence | np.ndarray,
    tx_power_w: Sequence | np.ndarray,
    world_seed: int | None = None,
) -> Plan:
    """A :class:`Plan` from an episode's recording.

    positions: T+1 fleet positions (M, 2) m, the start first (e.g. the start
    plus every step's ``info["positions"]``); tx_power_w: T fleet powers (M,) W;
    world_seed: the episode's world seed under disturbances (the reset info's
    ``world_seed``; SPEC 10).
    """
    pos = np.asarray([np.asarray(x, dtype=np.float64) for x in positions])
    pw = np.asarray([np.asarray(x, dtype=np.float64) for x in tx_power_w])
    return Plan(positions=pos, tx_power_w=pw, world_seed=world_seed)
