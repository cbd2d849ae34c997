"""PettingZoo ``ParallelEnv`` adapter of :class:`~uavbench.env.BatchedUAVEnv` (``ub.parallel_env``).

The only module of the package that imports PettingZoo and Gymnasium; the
environment itself (:mod:`uavbench.env`) is numpy only.

Outside libraries. The agents are named ``uav_0 .. uav_{M-1}``. AgileRL groups agents
by the name before the last ``_``, so all UAVs share one network there (the homogeneous
setting); for one network per UAV, name them without the separator:
``ub.parallel_env("paper", agent_names="uav{i}")``. Centralised critics get the global
state from :meth:`UAVParallelEnv.state` (every agent's observation, concatenated) and
its :attr:`~UAVParallelEnv.state_space`; ``render_mode="rgb_array"`` draws the map.

Scoring an episode outside (SPEC 10). Under disturbances every reset draws the
episode's world from a world seed; each agent's reset info holds it (``world_seed``,
None in a calm scenario) and :meth:`UAVParallelEnv.plan` carries it, so
``ub.evaluate(scenario, env.plan())`` scores the flown episode in its own world, and
``env.plan().save(path)`` keeps it for ``python -m uavbench evaluate``.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from .env import ACTION_DIM, INFO_KEYS, BatchedUAVEnv
from .plan import Plan
from .scenario import Scenario


class UAVParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` over :class:`BatchedUAVEnv` with B = 1.

    Agents ``uav_0 .. uav_{M-1}``; every agent gets the same eq. 22 reward and
    an info dict with the slot's fleet ``positions`` (M, 2), ``tx_power_w``
    (M,), ``speeds_mps`` (M,), ``ee``, ``coverage``, ``collision``,
    ``threat``, ``bounds``, ``safety``, ``rate_violations``, ``reward`` and
    ``slot``. Truncation after T slots; there are no terminations.
    """

    metadata = {"name": "uavbench_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        scenario: Scenario | str,
        seed: int | None = None,
        render_mode: str | None = None,
        agent_names: str = "uav_{i}",
        **options,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if "{i}" not in agent_names:
            raise ValueError(f"agent_names must contain '{{i}}', got {agent_names!r}")
        self.env = BatchedUAVEnv(scenario, n_envs=1, seed=seed, **options)
        self.render_mode = render_mode
        self.possible_agents = [agent_names.format(i=i) for i in range(self.env.n_uavs)]
        self.agents: list[str] = []
        obs_space = gymnasium.spaces.Box(
            self.env.observation_low, self.env.observation_high, dtype=np.float32
        )
        self.observation_spaces = {
            a: gymnasium.spaces.Box(obs_space.low, obs_space.high, dtype=np.float32)
            for a in self.possible_agents
        }
        self.action_spaces = {
            a: gymnasium.spaces.Box(0.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
            for a in self.possible_agents
        }
        m = self.env.n_uavs
        self.state_space = gymnasium.spaces.Box(
            np.tile(obs_space.low, m), np.tile(obs_space.high, m), dtype=np.float32
        )
        self._obs: np.ndarray | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box (D,) float32 of one agent (the same object on every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box [0, 1]^3 float32: speed, heading and power fractions."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``options`` is accepted and ignored.

        ``seed`` re-seeds the environment's generator. ``init="random"`` draws its starts
        from it, and a disturbed scenario its episode's world (wind, GPS errors, user
        paths and activity): with ``takm``, ``ckm`` or ``preplace`` every episode starts
        from the same deterministic positions, whatever the seed. Each agent's info holds its
        ``position`` and ``start`` (m), the ``slot`` (0) and the episode's ``world_seed``
        (:attr:`world_seed`)."""
        obs = self.env.reset(seed=seed)[0]
        self._obs = obs
        self.agents = list(self.possible_agents)
        pos = self.env.pos[0]
        world_seed = self.world_seed
        infos = {
            a: {
                "position": pos[i].copy(),
                "start": pos[i].copy(),
                "slot": 0,
                "world_seed": world_seed,
            }
            for i, a in enumerate(self.agents)
        }
        return ({a: obs[i] for i, a in enumerate(self.agents)}, infos)

    def state(self) -> np.ndarray:
        """The global state (float32, :attr:`state_space`): every agent's observation in
        agent order, concatenated."""
        if self._obs is None:
            raise RuntimeError("call reset() before state()")
        return np.asarray(self._obs, dtype=np.float32).reshape(-1)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an (H, W, 3) uint8 map of the users, threats and the UAVs' paths
        so far; None without a render mode."""
        if self.render_mode is None:
            return None
        # lazy: matplotlib (~0.4 s) and the report package are needed only to render
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from .report.figures import draw_threats

        sc = self.env.scenario
        fig = Figure(figsize=(4, 4), dpi=80)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.scatter(sc.users[:, 0], sc.users[:, 1], s=2, c="0.6")
        draw_threats(ax, sc)
        path = self.env.positions_history[:, 0]  # (t+1, M, 2)
        for m in range(self.env.n_uavs):
            ax.plot(path[:, m, 0], path[:, m, 1], lw=1)
            ax.plot(*path[-1, m], marker="^", ms=6, color="k")
        x0, x1, y0, y1 = sc.params.area_m
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(f"slot {self.env.t}", fontsize=8)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def step(self, actions: dict):
        """One slot; ``actions`` maps every live agent to its [0, 1]^3 action."""
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        missing = set(self.agents) - set(actions)
        if missing:
            raise ValueError(f"missing actions for {sorted(missing)}")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for unknown agents {sorted(unknown)}; agents: {self.agents}")
        a = np.stack([np.asarray(actions[ag], dtype=np.float64) for ag in self.agents])[None]
        obs, reward, done, info = self.env.step(a)
        self._obs = obs[0]
        r = float(reward[0])
        info0 = {
            k: (
                v[0].item()
                if isinstance(v, np.ndarray) and v.ndim == 1
                else v[0]
                if isinstance(v, np.ndarray)
                else v
            )
            for k, v in info.items()
            if k in INFO_KEYS
        }
        truncated = bool(done[0])
        agents = self.agents
        out = (
            {a: obs[0, i] for i, a in enumerate(agents)},
            {a: r for a in agents},
            {a: False for a in agents},
            {a: truncated for a in agents},
            {
                a: {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info0.items()}
                for a in agents
            },
        )
        if truncated:
            self.agents = []
        return out

    @property
    def world_seed(self) -> int | None:
        """The world seed of the current episode (SPEC 10): ``uavbench.sim.make_world(
        scenario, M, world_seed)`` draws the world it flies; None in a calm scenario or
        before the first reset."""
        seeds = self.env.world_seeds
        return None if seeds is None else seeds[0]

    def plan(self) -> Plan:
        """The :class:`Plan` of the current (or just finished) episode, with its
        ``world_seed``: ``ub.evaluate(scenario, env.plan())`` scores it in its world."""
        return self.env.plan(0)

    def close(self) -> None:
        """Nothing to release."""


def parallel_env(scenario: Scenario | str, seed: int | None = None, **options) -> UAVParallelEnv:
    """PettingZoo ParallelEnv on the shared evaluator (``ub.parallel_env``).

    options: ``render_mode`` (None | rgb_array), ``agent_names`` (default ``uav_{i}``;
    ``uav{i}`` gives AgileRL one network per UAV), ``deployment``, ``n_uavs``, ``init``
    (takm | ckm | preplace | random), ``observation`` (own | rich | local),
    ``density_grid``, ``action`` (direct | residual), ``residual_scale``,
    ``power_residual``, ``shield``, ``start`` -- see :class:`~uavbench.env.BatchedUAVEnv`.
    """
    return UAVParallelEnv(scenario, seed=seed, **options)
