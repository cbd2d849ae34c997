"""The training loop shared by MATD3 and MADDPG: logging, checkpoints, rollouts.

* :func:`train` runs Algorithm 3's outer loop on a :class:`~uavbench.env.BatchedUAVEnv` (B = 1,
  as in the paper), one update per environment step after the warm-up, and logs one row per
  episode (:data:`CURVE_KEYS`).
* Checkpoints are written atomically (temp file + ``os.replace``) every ``checkpoint_every``
  episodes and at the end, and hold everything a resume needs: the agent (actors, critics,
  targets, Adam states, its torch generator), the replay buffer, the episode counter (the
  noise schedule is ``0.4 * 0.995^episode``), the numpy generator of the exploration noise,
  the environment's generator and the curves so far. They load with ``torch.load(...,
  weights_only=True)``: only tensors and plain Python types. A run interrupted anywhere
  resumes from its last checkpoint and ends with the same weights, curves and plan as an
  uninterrupted run.
* The checkpoint file name is a cache key: (algorithm, train scenario hash, M, every config
  field that changes the result, seed). A job whose key has a finished checkpoint loads the
  policy instead of training it, so a rollout on an unseen user layout
  (``train_scenario="paper"``) reuses the ``paper`` job's policy. Two jobs of one key
  running at once both train and write identical files (last one wins). The checkpoint keeps the
  training's wall time (``train_wall_s``, summed over resumes); the stats say how much came
  before this call (``train_wall_s_earlier``), so the report charges a job that loaded a
  policy with the training it cost.
* :func:`rollout` runs the trained actors without noise and returns the
  :class:`~uavbench.plan.Plan` that the evaluator scores.
* Anytime curve (:mod:`uavbench.anytime`; docs/usage.md): every ``anytime_every``
  episodes and after the last, :class:`AnytimeProbe` scores the :func:`rollout` of the
  current actors on the problem (the final plan's rollout), off the training's clocks and
  generators (the weights do not change). The checkpoint keeps the curve, so a resumed
  training ends with the uninterrupted one's points and a cached policy brings its own.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from uavbench.anytime import FIELDS, best_so_far
from uavbench.atomic import atomic_open
from uavbench.deploy import Deployment
from uavbench.env import ACTION_DIM, BatchedUAVEnv
from uavbench.evaluator import evaluate, metrics_from_steps
from uavbench.generator import training_instance
from uavbench.learners.buffer import Batch, ReplayBuffer
from uavbench.learners.matd3 import SCALE_DEFAULTS, MATD3Agent, MATD3Config
from uavbench.methods import Problem, Solution, check_work
from uavbench.plan import Plan
from uavbench.progress import progress_bar
from uavbench.scenario import (
    Scenario,
    build_scenario,
    load_scenario,
    with_disturbances,
    with_user_seed,
    without_disturbances,
)

CHECKPOINT_VERSION = 1
CURVE_KEYS = (
    "episode",
    "return",
    "ee",
    "coverage",
    "safety_violation_pct",
    "collision_pct",
    "threat_pct",
    "bounds_pct",
    "rate_violation_pct",
    "actor_loss",
    "critic_loss",
    "noise_std",
    "sps",
)
"""Per-episode training log (Solution.curves): mean EE in bit/J, coverage in [0, 1],
violation percentages of the episode's T slots (rate: of its K T user-slots), mean losses
of the episode's updates (None before the first), exploration std, env steps per second."""
RESULT_IRRELEVANT = (
    "progress",
    "checkpoint_dir",
    "checkpoint_every",
    "train_scenario",
    "train_generator_seed",
    "train_disturbances",
    "device",
    "max_link_evals",
    "anytime_every",
)
"""Config fields that do not change a training run's result (left out of the cache key).
``train_scenario``, ``train_generator_seed`` and ``train_disturbances`` enter it through
the training scenario's hash. ``device`` enters the key resolved, and only when it is not
the CPU, so that CPU caches written before the setting existed stay valid."""


@dataclass
class TrainResult:
    """What :func:`train` returns."""

    agent: MATD3Agent
    curves: dict[str, list]
    stats: dict


@dataclass
class _Loop:
    """The mutable state of a training run (everything a checkpoint holds)."""

    agent: MATD3Agent
    buffer: ReplayBuffer
    noise_rng: np.random.Generator
    env: BatchedUAVEnv
    curves: dict[str, list]
    episode: int = 0
    env_steps: int = 0
    train_wall_s: float = 0.0
    train_cpu_s: float = 0.0
    anytime: dict | None = None
    """The anytime curve so far: ``key`` (of the evaluated problem) and ``points``."""
    reward_scale: tuple[float, float] | None = None
    """(mean, std) of ``reward_scaling``, fixed at the first update; None before."""


@dataclass
class AnytimeProbe:
    """A training's greedy evaluations (module doc): the :func:`rollout` (``seed``) on
    ``scenario`` from ``deployment``, scored, after every ``every``-th episode and the last."""

    scenario: Scenario
    deployment: Deployment | None
    seed: int
    every: int
    seconds: float = 0.0
    """Wall s of this call's evaluations (``anytime_scoring_s``: on no clock)."""

    @property
    def key(self) -> str:
        """16 hex digits naming the evaluated problem (scenario, start, seed)."""
        h = hashlib.sha256(f"{self.scenario.hash}|{self.seed}".encode())
        if self.deployment is not None:  # its start: the centroids (the residual's base)
            h.update(np.ascontiguousarray(self.deployment.start, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]

    def offer(self, loop: _Loop, cfg: MATD3Config) -> None:
        """After a due episode, a point for the current actors at the training's wall / CPU s
        and environment steps so far (the rollout and its scoring on neither clock)."""
        if loop.episode % self.every and loop.episode != cfg.episodes:
            return
        t0 = time.perf_counter()
        plan = rollout(loop.agent, self.scenario, cfg, self.seed, deployment=self.deployment)
        met = evaluate(self.scenario, plan[0][0])
        points = loop.anytime["points"]
        best = best_so_far(points[-1][3] if points else None, float(met.ee), bool(met.feasible))
        points.append([loop.train_wall_s, loop.train_cpu_s, loop.env_steps, best])
        self.seconds += time.perf_counter() - t0


def anytime_probe(problem: Problem, cfg: MATD3Config, seed: int) -> AnytimeProbe | None:
    """The evaluations of a problem's training, on its undisturbed scenario from its deployment,
    every ``cfg.anytime_every`` episodes (None: max(1, episodes // 20)); None for 0."""
    every = max(1, cfg.episodes // 20) if cfg.anytime_every is None else cfg.anytime_every
    calm = without_disturbances(problem.scenario)
    return AnytimeProbe(calm, problem.deployment, seed, every) if every else None


def _adopt_curve(loop: _Loop, probe: AnytimeProbe | None, episodes: int) -> dict:
    """Before training goes on, a checkpoint's curve of another problem (or none) gives way
    to an empty one of ``probe``'s (None without one). Returns the stats' ``anytime``
    (a finished policy's curve, when it is ``probe``'s problem's)."""
    key = None if probe is None else probe.key
    if loop.episode < episodes and (loop.anytime or {}).get("key") != key:
        loop.anytime = None if key is None else {"key": key, "points": []}
    curve = loop.anytime
    if key is None or not curve or curve["key"] != key or not curve["points"]:
        return {}
    return {"anytime": {"fields": list(FIELDS), "points": [list(p) for p in curve["points"]]}}


def cache_key(algo: str, scenario: Scenario, n_uavs: int, cfg: MATD3Config, seed: int) -> str:
    """16 hex digits identifying a training run's result."""
    fields = {k: v for k, v in cfg.to_dict().items() if k not in RESULT_IRRELEVANT}
    if fields["action"] == "direct":  # the residual sizes play no part
        fields.pop("residual_scale")
        fields.pop("power_residual")
    for name, default in SCALE_DEFAULTS.items():  # keys of caches older than the options
        if fields.get(name) == default:
            fields.pop(name)
    if cfg.torch_device.type != "cpu":  # another device gives other weights
        fields["device"] = cfg.torch_device.type
    blob = json.dumps(
        {
            "algo": algo,
            "scenario": scenario.hash,
            "n_uavs": n_uavs,
            "config": fields,
            "seed": seed,
            "version": CHECKPOINT_VERSION,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def checkpoint_path(
    cfg: MATD3Config,
    algo: str,
    scenario: Scenario,
    n_uavs: int,
    seed: int,
    default_dir: Path | None = None,
) -> Path | None:
    """Where the run's checkpoint lives, or None when checkpoints are off.

    The folder is ``cfg.checkpoint_dir``, else ``$UAVBENCH_CHECKPOINT_DIR``, else
    ``default_dir`` (the runner's ``<store>/policies``, via ``Problem.work_dir``).
    """
    folder = cfg.checkpoint_dir or os.environ.get("UAVBENCH_CHECKPOINT_DIR") or default_dir
    if not folder:
        return None
    key = cache_key(algo, scenario, n_uavs, cfg, seed)
    return Path(folder) / f"{algo}-{scenario.name}-m{n_uavs}-s{seed}-{key}.pt"


def save_checkpoint(path: Path, loop: _Loop, cfg: MATD3Config, finished: bool) -> None:
    """Write the loop state atomically (temp file in the same folder + ``os.replace``)."""
    state = {
        "version": CHECKPOINT_VERSION,
        "config": cfg.to_dict(),
        "finished": finished,
        "episode": loop.episode,
        "env_steps": loop.env_steps,
        "train_wall_s": loop.train_wall_s,
        "train_cpu_s": loop.train_cpu_s,
        "anytime": loop.anytime,
        "noise_std": _noise_std(cfg, loop.episode),
        "agent": loop.agent.state_dict(),
        "buffer": loop.buffer.state_dict(),
        "noise_rng": loop.noise_rng.bit_generator.state,
        "env_rng": loop.env.get_rng_state(),
        "curves": loop.curves,
        "reward_scale": list(loop.reward_scale) if loop.reward_scale else None,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as fh:
        torch.save(state, fh)


def load_checkpoint(path: Path) -> dict:
    """A checkpoint written by :func:`save_checkpoint` (tensors and plain types only)."""
    return torch.load(path, weights_only=True, map_location="cpu")  # load_state_dict moves it


def _restore(loop: _Loop, state: dict) -> None:
    loop.agent.load_state_dict(state["agent"])
    loop.buffer.load_state_dict(state["buffer"])
    loop.noise_rng.bit_generator.state = state["noise_rng"]
    loop.env.set_rng_state(state["env_rng"])
    loop.curves = {k: list(v) for k, v in state["curves"].items()}
    loop.episode = int(state["episode"])
    loop.env_steps = int(state["env_steps"])
    loop.train_wall_s = float(state["train_wall_s"])
    # checkpoints older than the CPU clock: one thread, CPU ~ wall
    loop.train_cpu_s = float(state.get("train_cpu_s", loop.train_wall_s))
    loop.anytime = state.get("anytime")
    scale = state.get("reward_scale")
    loop.reward_scale = tuple(scale) if scale else None


def _noise_std(cfg: MATD3Config, episode: int) -> float:
    """Exploration std of an episode: ``exploration_noise * noise_decay ** episode``."""
    return cfg.exploration_noise * cfg.noise_decay**episode


class _Threads:
    """Context: torch intra-op threads set to n, restored on exit."""

    def __init__(self, n: int) -> None:
        self.n, self.old = n, torch.get_num_threads()

    def __enter__(self):
        torch.set_num_threads(self.n)

    def __exit__(self, *exc):
        torch.set_num_threads(self.old)


def train(
    scenario: Scenario,
    cfg: MATD3Config,
    seed: int = 0,
    n_uavs: int | None = None,
    start: np.ndarray | None = None,
    checkpoint: Path | str | None = None,
    algo: str = "matd3",
    callback: Callable[[int, dict], None] | None = None,
    deployment: Deployment | None = None,
    anytime: AnytimeProbe | None = None,
) -> TrainResult:
    """Train MATD3 / MADDPG on ``scenario`` for ``cfg.episodes`` episodes.

    deployment: the fleet's deployment (M and the ``takm`` / ``ckm`` starts;
    default: the environment's, with ``n_uavs``); start: optional fixed (M, 2)
    start overriding ``cfg.init``; checkpoint: file to resume from and write
    to (None = no checkpoints); callback(episode, row) after each episode (an
    exception there stops training as an interruption would). ``seed`` fixes
    the agent's torch generator, the exploration noise and the environment's
    generator (``random`` starts). With ``cfg.train_layouts`` every episode plays the
    scenario's layout and one per extra user seed at once (:func:`training_env`).
    anytime: the greedy evaluations of the anytime curve (None = none).
    """
    env = training_env(scenario, cfg, seed, n_uavs, start, deployment)
    ckpt = Path(checkpoint) if checkpoint else None
    with _Threads(cfg.torch_threads):
        return _train(env, cfg, seed, ckpt, algo, callback, anytime)


def env_options(cfg: MATD3Config) -> dict:
    """The environment arguments a config fixes (observation and action parametrisation)."""
    names = ("init", "observation", "action", "residual_scale", "power_residual", "shield")
    return {name: getattr(cfg, name) for name in names}


def training_env(
    scenario: Scenario,
    cfg: MATD3Config,
    seed: int,
    n_uavs: int | None = None,
    start: np.ndarray | None = None,
    deployment: Deployment | None = None,
) -> BatchedUAVEnv:
    """The training environment: B = 1 (the paper), or with ``cfg.train_layouts`` the
    scenario's own layout plus one per user seed (:func:`uavbench.scenario.with_user_seed`),
    each from its own deployment with the same M."""
    layouts = None
    if cfg.train_layouts:
        layouts = [scenario] + [with_user_seed(scenario, s) for s in cfg.train_layouts]
    return BatchedUAVEnv(
        scenario,
        n_envs=len(layouts) if layouts else 1,
        deployment=deployment,
        n_uavs=n_uavs,
        seed=[seed, 1],
        start=start,
        layouts=layouts,
        **env_options(cfg),
    )


def _train(
    env: BatchedUAVEnv, cfg: MATD3Config, seed: int, ckpt: Path | None, algo: str, callback, probe
) -> TrainResult:
    """Algorithm 3's outer loop: episodes of :func:`_episode`, checkpoints, progress."""
    m, d = env.n_uavs, env.obs_dim
    agent = MATD3Agent(cfg, m, d, ACTION_DIM, seed=seed)
    buffer = ReplayBuffer(cfg.buffer_size, m, d, ACTION_DIM, device=agent.device)
    noise_rng, curves = np.random.default_rng([seed, 0]), {k: [] for k in CURVE_KEYS}
    loop = _Loop(agent=agent, buffer=buffer, noise_rng=noise_rng, env=env, curves=curves)
    source = "trained"
    if ckpt is not None and ckpt.exists():
        state = load_checkpoint(ckpt)
        _restore(loop, state)
        source = "cache" if state["finished"] else "resumed"
    earlier_s = loop.train_wall_s  # training done before this call (0 for a fresh policy)
    _adopt_curve(loop, probe, cfg.episodes)
    bar = progress_bar(cfg.episodes, f"{algo} training", "episodes", loop.episode, cfg.progress)
    while loop.episode < cfg.episodes:
        row = _episode(loop, cfg)
        for k in CURVE_KEYS:
            loop.curves[k].append(row[k])
        loop.episode += 1
        finished = loop.episode == cfg.episodes
        if probe is not None:
            probe.offer(loop, cfg)
        if ckpt is not None and (finished or loop.episode % cfg.checkpoint_every == 0):
            save_checkpoint(ckpt, loop, cfg, finished)
        bar.update(1)
        bar.set_postfix(ret=f"{row['return']:.2f}", ee=f"{row['ee'] / 1e6:.3f} Mbit/J")
        if callback is not None:
            callback(loop.episode - 1, row)
    bar.close()
    stats = {
        "episodes": loop.episode,
        "env_steps": loop.env_steps,
        "updates": loop.agent.n_updates,
        "train_wall_s": loop.train_wall_s,
        "train_wall_s_earlier": earlier_s,
        "policy_source": source,
        "final_noise_std": _noise_std(cfg, loop.episode),
        "checkpoint": str(ckpt) if ckpt is not None else None,
        "anytime_scoring_s": 0.0 if probe is None else probe.seconds,
        **_adopt_curve(loop, probe, cfg.episodes),
    }
    return TrainResult(agent=loop.agent, curves=loop.curves, stats=stats)


def _episode(loop: _Loop, cfg: MATD3Config) -> dict:
    """One training episode: act with exploration noise, store, update once per step after
    the warm-up. Returns the episode's row of :data:`CURVE_KEYS`, its metrics aggregated by
    the evaluator from the environment's per-slot scores."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    agent, buffer, rng, env = loop.agent, loop.buffer, loop.noise_rng, loop.env
    sigma = _noise_std(cfg, loop.episode)
    obs = env.reset()
    term = np.zeros(env.n_envs)
    last_term = np.ones(env.n_envs) if cfg.time_limit == "terminal" else term
    steps, closs, aloss = [], [], []
    for slot in range(1, env.n_slots + 1):
        if cfg.random_warmup and loop.env_steps < cfg.learning_starts:
            action = rng.uniform(size=(env.n_envs, env.n_uavs, ACTION_DIM))
        else:
            mu = agent.act_numpy(obs)
            action = np.clip(mu + rng.normal(0.0, sigma, size=mu.shape), 0.0, 1.0)
        next_obs, reward, _, info = env.step(action)
        buffer.add(obs, action, reward, next_obs, last_term if slot == env.n_slots else term)
        obs = next_obs
        steps.append(info["slot_metrics"])
        loop.env_steps += 1
        if loop.env_steps >= cfg.learning_starts:
            batch = buffer.sample(cfg.batch_size, agent.generator)
            if cfg.reward_scaling:
                batch = _scaled(loop, batch)
            losses = agent.update(batch)
            closs.append(losses["critic_loss"])
            if losses["actor_loss"] is not None:
                aloss.append(losses["actor_loss"])
    wall = time.perf_counter() - t0
    loop.train_wall_s += wall
    loop.train_cpu_s += time.process_time() - cpu0
    positions = env.positions_history.swapaxes(0, 1)
    # every episode of the batch has the scenario's threats: episode 0's world gives them
    batch = metrics_from_steps(env.scenario, steps, positions, env.wind_history, env.world(0))
    t = env.n_slots
    rows = [_metric_row(batch[i], t) for i in range(env.n_envs)]  # one per layout
    return {
        "episode": loop.episode,
        **{k: float(np.mean([r[k] for r in rows])) for k in rows[0]},
        "actor_loss": float(np.mean(aloss)) if aloss else None,
        "critic_loss": float(np.mean(closs)) if closs else None,
        "noise_std": sigma,
        "sps": t / wall,
    }


def _scaled(loop: _Loop, batch: Batch) -> Batch:
    """``batch`` with ``reward_scaling``'s rewards (the config field's docstring)."""
    if loop.reward_scale is None:
        stored = loop.buffer.rewards[: loop.buffer.size]
        std = float(stored.std()) if len(stored) > 1 else 0.0  # one reward has no spread
        loop.reward_scale = (float(stored.mean()), max(std, 1e-8))
    mean, std = loop.reward_scale
    return batch._replace(rewards=((batch.rewards - mean) / std).clamp(-10.0, 10.0))


def _metric_row(met, t: int) -> dict:
    """The evaluator's metrics of one training episode as :data:`CURVE_KEYS` entries."""
    return {
        "return": float(met.reward_per_slot.sum()),
        "ee": float(met.ee),
        "coverage": float(met.coverage),
        "safety_violation_pct": float(met.safety_violation_pct),
        "collision_pct": 100.0 * met.collision_slots / t,
        "threat_pct": 100.0 * met.threat_slots / t,
        "bounds_pct": 100.0 * met.bounds_slots / t,
        "rate_violation_pct": float(met.rate_violation_pct),
    }


def rollout(
    agent: MATD3Agent,
    scenario: Scenario,
    cfg: MATD3Config,
    seed: int = 0,
    start: np.ndarray | None = None,
    n_envs: int = 1,
    deployment: Deployment | None = None,
) -> tuple[list[Plan], dict]:
    """Noise-free rollouts of the actors on ``scenario`` (any user layout or threat set
    with the same M and observation size), from ``deployment`` (default: the
    environment's with the agent's M) or a fixed ``start``.

    Returns ``n_envs`` plans (``random`` starts differ per episode; seed fixes
    them) and timings: ``wall_s`` of the whole rollout and ``actor_s`` of the
    actor forwards alone.
    """
    env = BatchedUAVEnv(
        scenario,
        n_envs=n_envs,
        deployment=deployment,
        n_uavs=None if deployment else agent.n_agents,
        seed=[seed, 2],
        start=start,
        **env_options(cfg),
    )
    _check_fits(agent, env, " (different number of threats or UAVs?)")
    with _Threads(cfg.torch_threads):
        t0 = time.perf_counter()
        obs = env.reset()
        actor_s = 0.0
        for _ in range(scenario.params.n_slots):
            t1 = time.perf_counter()
            action = agent.act_numpy(obs)
            actor_s += time.perf_counter() - t1
            obs, *_ = env.step(action)
        wall = time.perf_counter() - t0
    return [env.plan(i) for i in range(n_envs)], {"wall_s": wall, "actor_s": actor_s}


def _check_fits(agent: MATD3Agent, env: BatchedUAVEnv, hint: str = "") -> None:
    """A ValueError unless the policy takes the problem's M and observation size."""
    if env.n_uavs != agent.n_agents or env.obs_dim != agent.obs_dim:
        raise ValueError(
            f"the policy takes {agent.n_agents} UAVs with {agent.obs_dim}-dim "
            f"observations, this problem gives {env.n_uavs} with {env.obs_dim}{hint}"
        )


def op_counts(agent: MATD3Agent, cfg: MATD3Config) -> dict:
    """FLOPs (``torch.utils.flop_counter``) of one fleet decision and of one update, and the
    network sizes. Counted with the run's ``torch_threads`` (the counts depend on shapes
    alone; at the process's default threads, the counting mode's ops are several times
    slower on a busy machine)."""
    with _Threads(cfg.torch_threads):
        return _op_counts(agent, cfg)


def _op_counts(agent: MATD3Agent, cfg: MATD3Config) -> dict:
    m, d, a = agent.n_agents, agent.obs_dim, agent.act_dim
    with FlopCounterMode(display=False) as counter:
        agent.act(torch.zeros(1, m, d, device=agent.device))
    decision = counter.get_total_flops()
    probe = MATD3Agent(cfg, m, d, a, seed=0)  # a throwaway agent: counting must not train
    s = cfg.batch_size
    dev = agent.device
    values = torch.Generator().manual_seed(0)  # counting draws nothing from the global RNG
    batch = Batch(
        *(
            torch.rand(*shape, generator=values).to(dev)
            for shape in ((s, m, d), (s, m, a), (s,), (s, m, d))
        ),
        torch.zeros(s, device=dev),
    )
    per_update = []
    for _ in range(max(2, cfg.policy_delay)):  # a critic-only step and an actor step
        with FlopCounterMode(display=False) as counter:
            probe.update(batch)
        per_update.append(counter.get_total_flops())
    mean_update = float(np.mean(per_update))
    return {
        "actor_flops_per_decision": decision,
        "actor_flops_per_uav_decision": decision // m,
        "update_flops_mean": mean_update,
        "actor_params_per_uav": agent.actor.params_per_net(),
        "critic_params_per_critic": agent.critic.params_per_net(),
        "n_critics": agent.critic.n,
        "n_actors": agent.actor.n,
        "actor_layers": [d, *cfg.actor_hidden, a],
        "critic_layers": list(agent.critic.sizes),
        "episodes": cfg.episodes,
    }


def training_problem(problem: Problem, cfg: MATD3Config) -> tuple[Scenario, Deployment | None]:
    """Where a policy is trained: the training instance of ``cfg.train_generator_seed``
    or ``cfg.train_scenario`` (each with its own deployment), or the problem's scenario
    (from the problem's deployment), without disturbances, then under
    ``cfg.train_disturbances`` when given."""
    if cfg.train_generator_seed is not None:
        raw = training_instance(problem.scenario.config, cfg.train_generator_seed)
        train_sc, train_dep = without_disturbances(build_scenario(raw)), None
    elif cfg.train_scenario is None:
        train_sc, train_dep = without_disturbances(problem.scenario), problem.deployment
    else:
        train_sc, train_dep = load_scenario(cfg.train_scenario), None
    if cfg.train_disturbances is not None:
        train_sc = with_disturbances(train_sc, cfg.train_disturbances)
    return train_sc, train_dep


def trained_agent(problem: Problem, cfg: MATD3Config, seed: int, algo: str):
    """Train (or load from the cache) the policy of a problem; (result, training scenario,
    offline wall time s)."""
    train_sc, train_dep = training_problem(problem, cfg)
    m = problem.n_uavs
    links = cfg.episodes * train_sc.params.n_slots * m * train_sc.n_users
    check_work(algo, links, cfg.max_link_evals, "episodes x T x M x K")
    ckpt = checkpoint_path(cfg, algo, train_sc, m, seed, default_dir=problem.work_dir)
    probe = anytime_probe(problem, cfg, seed)
    t0 = time.perf_counter()
    result = train(train_sc, cfg, seed, m, None, ckpt, algo, None, train_dep, probe)
    return result, train_sc, time.perf_counter() - t0 - result.stats["anytime_scoring_s"]


def _learner_stats(result: TrainResult, cfg: MATD3Config, algo: str, seed: int, train_sc) -> dict:
    return {
        **result.stats,
        "status": "ok",
        "algo": algo,
        "seed": seed,
        "torch_threads": cfg.torch_threads,
        "train_scenario": train_sc.name,
        "train_scenario_hash": train_sc.hash,
        "init": cfg.init,
    }


def solve_problem(problem: Problem, cfg: MATD3Config, seed: int, algo: str = "matd3") -> Solution:
    """The MethodSpec ``solve`` of MATD3 / MADDPG: train (or load) a policy, roll it out.

    Training runs where :func:`training_problem` says; the rollout is always on the
    problem's scenario from the problem's deployment (the ``init`` variant decides the
    start), as are the anytime curve's (:func:`anytime_probe`).
    """
    sc = problem.scenario
    result, train_sc, wall_offline = trained_agent(problem, cfg, seed, algo)
    plans, timing = rollout(result.agent, sc, cfg, seed=seed, deployment=problem.deployment)
    t = sc.params.n_slots
    ops = op_counts(result.agent, cfg)
    ops["offline_flops_est"] = (
        result.stats["updates"] * ops["update_flops_mean"]
        + result.stats["env_steps"] * ops["actor_flops_per_decision"]
    )
    ops["online_flops"] = t * ops["actor_flops_per_decision"]
    stats = {
        **_learner_stats(result, cfg, algo, seed, train_sc),
        "actor_per_slot_s": timing["actor_s"] / t,
    }
    return Solution(plans[0], stats, result.curves, wall_offline, timing["wall_s"], ops)


@dataclass
class PolicyController:
    """MATD3 / MADDPG in closed loop (:mod:`uavbench.closedloop`): each UAV's actor acts on
    the observation of its *measured* position, and its action becomes an air velocity
    (``speed_frac * V_max`` along ``heading_frac * 2 pi``) and a power; ``last_flops``
    is the fleet decision's FLOPs (``torch.utils.flop_counter``). ``start_m`` is where the
    ``init`` variant starts the fleet; ``curves`` and ``stats`` are the training's.
    ``anytime_points``: the training's anytime points (:mod:`uavbench.anytime`) without
    their EE (that of an open-loop rollout, not of the flight); only for a policy trained
    wholly in this call, whose points fall within the closed-loop run's time."""

    agent: MATD3Agent
    env: BatchedUAVEnv
    cfg: MATD3Config
    flops: float
    start_m: np.ndarray
    curves: dict | None = None
    stats: dict | None = None
    last_flops: float = 0.0
    last_action: np.ndarray | None = None
    """(M, 3) the actor's last output (the ``local`` observation's own last action)."""
    anytime_points: list | None = None

    def reset(self, obs) -> None:
        self.last_action = None

    def act(self, obs):
        from uavbench.closedloop import Command

        env, p = self.env, self.env.params
        t = obs.slot - 1  # slots played
        last = self.last_action if t > 0 else None
        if last is None:
            last = np.full((self.start_m.shape[0], ACTION_DIM), 0.5)
        in_force = (obs.threat_centers_m, obs.keep_out_m)  # a pop-up threat once it is there
        seen = env.observation_of(obs.positions_m[None], last[None], t, in_force)
        seen = np.clip(seen, env.observation_low, env.observation_high)
        with _Threads(self.cfg.torch_threads):
            a = self.agent.act_numpy(seen).astype(np.float64)  # (1, M, 3)
        threats = (obs.threat_centers_m, obs.keep_out_m, None)  # those in force in the slot
        speed_frac, heading_frac, power_frac = env.fractions(a, t, obs.positions_m[None], threats)
        speed, heading = speed_frac[0] * p.v_max_mps, heading_frac[0] * (2.0 * np.pi)
        velocity = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)
        self.last_flops = self.flops
        self.last_action = a[0]
        return Command(velocity, power_frac[0] * p.p_max_w)


def policy_controller(problem: Problem, cfg: MATD3Config, seed: int, algo: str) -> PolicyController:
    """The ``replan`` controller of a learner: the trained (or cached) policy."""
    result, train_sc, wall_offline = trained_agent(problem, cfg, seed, algo)
    dep, options = problem.deployment, env_options(cfg)
    env = BatchedUAVEnv(problem.scenario, deployment=dep, seed=[seed, 2], **options)
    _check_fits(result.agent, env)
    env.reset()
    start = env.pos[0].copy()
    ops = op_counts(result.agent, cfg)
    stats = {**_learner_stats(result, cfg, algo, seed, train_sc), "wall_train_s": wall_offline}
    curve = stats.pop("anytime", None)  # the loop's curve is the flight's: kept apart
    stats["train_anytime"] = curve
    flops = float(ops["actor_flops_per_decision"])
    ctrl = PolicyController(result.agent, env, cfg, flops, start, result.curves, stats)
    if curve and not stats["train_wall_s_earlier"]:  # trained in this call: on its clock
        ctrl.anytime_points = [[*p[:3], None] for p in curve["points"]]
    return ctrl
