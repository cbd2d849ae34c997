"""Speed of the learners on the paper scenario (M = 4, K = 400, T = 100).

Prints, for the paper networks (actor and critic 3 x 256, batch as in the
``paper`` budget):

* environment steps/s of :class:`uavbench.env.BatchedUAVEnv` (B = 1 as in
  training, and B = 64 for batched rollouts), random actions;
* one fleet decision: the M stacked actors (``baddbmm``) against a Python
  loop over M separate ``nn.Sequential`` actors;
* updates/s of MATD3 and MADDPG on a filled replay buffer;
* the wall time of one paper-budget training (400 episodes x 100 slots),
  estimated from a few episodes of the real loop, or measured with ``--full``
  (run it once: it takes minutes). Targets: MATD3 < 8 min, MADDPG < 12 min.

With ``--quick-budget`` it prints instead the wall and CPU time of whole ``quick``-budget
trainings (30 episodes x 100 slots, 2 x 64 networks, one torch thread: the learner job of
``python -m uavbench run-all``) of matd3, maddpg and matd3-strong, medians of ``--repeat``.

    nice python benchmarks/bench_learners.py [--threads 2] [--episodes 3] [--full] [--quick]
    nice python benchmarks/bench_learners.py --quick-budget [--repeat 3]

The machine is shared: torch's threads spin at barriers, so with more threads
than free cores the numbers collapse. Compare ``--threads 1`` and ``2``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn

import uavbench as ub
from uavbench.env import BatchedUAVEnv
from uavbench.learners import specs, train
from uavbench.learners.buffer import ReplayBuffer
from uavbench.learners.matd3 import MATD3Agent, MATD3Config

TARGET_MIN = {"matd3": 8.0, "maddpg": 12.0}


def env_steps_per_s(sc, n_envs: int, observation: str, n_steps: int) -> float:
    env = BatchedUAVEnv(sc, n_envs=n_envs, observation=observation, seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(size=(n_steps, n_envs, env.n_uavs, 3))
    env.reset()
    t0 = time.perf_counter()
    for k in range(n_steps):
        if env.t == env.n_slots:
            env.reset()
        env.step(actions[k])
    return n_steps * n_envs / (time.perf_counter() - t0)


def decision_us(agent: MATD3Agent, hidden, repeat: int = 2000) -> tuple[float, float]:
    """(stacked, per-agent loop) wall time of one fleet decision, microseconds."""
    m, d = agent.n_agents, agent.obs_dim
    obs = torch.rand(1, m, d).to(agent.device)
    sizes = (d, *hidden, 3)
    loop_nets = []
    for _ in range(m):
        layers = []
        for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            layers += [nn.Linear(a, b), nn.ReLU() if k < len(sizes) - 2 else nn.Sigmoid()]
        loop_nets.append(nn.Sequential(*layers).to(agent.device))

    def stacked():
        agent.act(obs)

    @torch.no_grad()
    def looped():
        torch.stack([net(obs[:, i]) for i, net in enumerate(loop_nets)], dim=1)

    out = []
    for fn in (stacked, looped):
        for _ in range(50):
            fn()
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        out.append((time.perf_counter() - t0) / repeat * 1e6)
    return out[0], out[1]


def updates_per_s(cfg: MATD3Config, m: int, d: int, n: int = 200, warmup: int = 20) -> float:
    agent = MATD3Agent(cfg, m, d, seed=0)
    buf = ReplayBuffer(cfg.buffer_size, m, d, 3, device=agent.device)
    g = torch.Generator().manual_seed(0)
    k = 5000
    buf.add(
        torch.rand(k, m, d, generator=g),
        torch.rand(k, m, 3, generator=g),
        torch.rand(k, generator=g),
        torch.rand(k, m, d, generator=g),
        torch.zeros(k),
    )
    for _ in range(warmup):
        agent.update(buf.sample(cfg.batch_size, agent.generator))
    _sync(agent.device)
    t0 = time.perf_counter()
    for _ in range(n):
        agent.update(buf.sample(cfg.batch_size, agent.generator))
    _sync(agent.device)
    return n / (time.perf_counter() - t0)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def estimate_training_min(
    sc, cfg: MATD3Config, episodes: int, algo: str, env_steps: int = 500
) -> tuple[float, float]:
    """Paper-budget wall estimate from ``episodes`` episodes with an update in every step
    (the first episode is the warm-up and is not timed).

    Returns (estimated minutes, measured s per step with an update)."""
    probe = MATD3Config(
        **{
            **cfg.to_dict(),
            "episodes": episodes + 1,
            "learning_starts": sc.params.n_slots,
            "progress": False,
        }
    )
    times = []
    train.train(
        sc,
        probe,
        seed=0,
        algo=algo,
        callback=lambda ep, row: times.append(sc.params.n_slots / row["sps"]),
    )
    per_step = float(np.mean(times[1:])) / sc.params.n_slots  # episode 0 has the warm-up
    no_update = 1.0 / env_steps_per_s(sc, 1, cfg.observation, env_steps)
    steps = cfg.episodes * sc.params.n_slots
    total = steps * per_step - cfg.learning_starts * max(per_step - no_update, 0.0)
    return total / 60.0, per_step


def quick_budget_training(sc, algo: str) -> tuple[float, float, int]:
    """(wall s, CPU s, updates) of one ``quick``-budget training of ``algo`` on ``sc``, as
    run-all trains it (no checkpoints, no rollout)."""
    spec = {"matd3": specs.MATD3, "maddpg": specs.MADDPG, "matd3-strong": specs.MATD3_STRONG}
    cfg = spec[algo].resolve_budget("quick", {"progress": False})
    learner = "maddpg" if algo == "maddpg" else "matd3"
    c0, w0 = time.process_time(), time.perf_counter()
    result = train.train(sc, cfg, seed=0, algo=learner)
    return time.perf_counter() - w0, time.process_time() - c0, result.stats["updates"]


def print_quick_budget(sc, repeat: int) -> None:
    """The ``--quick-budget`` table: medians over ``repeat`` trainings per learner."""
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # its one-off torch._dynamo import
    print(
        f"\nquick-budget training (30 episodes x {sc.params.n_slots} slots, 2 x 64 networks, "
        f"1 torch thread), median of {repeat}"
    )
    for algo in ("matd3", "maddpg", "matd3-strong"):
        runs = [quick_budget_training(sc, algo) for _ in range(repeat)]
        wall, cpu = (float(np.median([r[i] for r in runs])) for i in (0, 1))
        print(
            f"  {algo:12s}: {wall:6.2f} s wall, {cpu:6.2f} s CPU, {runs[0][2]} updates, "
            f"{wall / (30 * sc.params.n_slots) * 1e3:.2f} ms per step"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    ap.add_argument(
        "--episodes", type=int, default=3, help="episodes of the real loop used for the estimate"
    )
    ap.add_argument("--algo", nargs="+", default=["matd3", "maddpg"], choices=["matd3", "maddpg"])
    ap.add_argument(
        "--device",
        default="auto",
        choices=["auto", "cpu", "cuda"],
        help="where networks, buffer and updates live (cuda: an error without a GPU)",
    )
    ap.add_argument(
        "--full",
        action="store_true",
        help="run one whole paper-budget training of the first --algo",
    )
    ap.add_argument("--quick", action="store_true", help="a tenth of the repeats (noisier)")
    ap.add_argument(
        "--quick-budget",
        action="store_true",
        help="only time whole quick-budget trainings of matd3, maddpg and matd3-strong",
    )
    ap.add_argument("--repeat", type=int, default=3, help="trainings per learner (--quick-budget)")
    args = ap.parse_args()
    share = 10 if args.quick else 1

    torch.set_num_threads(args.threads)
    sc = ub.load_scenario("paper")
    m = ub.deploy(sc, seed=0).n_uavs
    print(
        f"paper scenario: M = {m}, K = {sc.n_users}, T = {sc.params.n_slots}; "
        f"torch {torch.__version__}, {args.threads} thread(s)"
    )
    if args.quick_budget:
        print_quick_budget(sc, args.repeat)
        return

    print("\nenvironment (random actions)")
    for n_envs, obs, n in ((1, "own", 3000), (1, "rich", 3000), (64, "own", 100)):
        n //= share
        print(
            f"  B = {n_envs:3d}, obs {obs:4s}: {env_steps_per_s(sc, n_envs, obs, n):10.0f} "
            "slot-steps/s"
        )

    registered = {"matd3": specs.MATD3, "maddpg": specs.MADDPG}
    paper_cfg = {
        a: registered[a].resolve_budget(
            "paper", {"torch_threads": args.threads, "progress": False, "device": args.device}
        )
        for a in args.algo
    }
    cfg0 = paper_cfg[args.algo[0]]
    agent = MATD3Agent(cfg0, m, 2, seed=0)
    stacked, looped = decision_us(agent, cfg0.actor_hidden, repeat=2000 // share)
    print(
        f"\nfleet decision, M = {m} actors {cfg0.actor_hidden}: stacked {stacked:.0f} us, "
        f"loop over agents {looped:.0f} us ({looped / stacked:.1f}x)"
    )

    print(f"\nupdates (batch {cfg0.batch_size}, paper networks, device {cfg0.torch_device})")
    for algo in args.algo:
        cfg = paper_cfg[algo]
        flops = train.op_counts(MATD3Agent(cfg, m, 2, seed=0), cfg)["update_flops_mean"]
        ups = updates_per_s(cfg, m, 2, n=200 // share, warmup=20 // share)
        print(
            f"  {algo:6s}: {ups:7.1f} updates/s ({1e3 / ups:.2f} ms, {flops / 1e9:.2f} GFLOP, "
            f"{flops * ups / 1e9:.0f} GFLOP/s)"
        )

    print(
        f"\npaper-budget training (400 episodes x {sc.params.n_slots} slots), estimated from "
        f"{args.episodes} episodes"
    )
    for algo in args.algo:
        minutes, per_step = estimate_training_min(
            sc, paper_cfg[algo], args.episodes, algo, env_steps=500 // share
        )
        verdict = "ok" if minutes < TARGET_MIN[algo] else "over target"
        print(
            f"  {algo:6s}: {per_step * 1e3:.2f} ms per step with update -> {minutes:.1f} min "
            f"(target < {TARGET_MIN[algo]:.0f} min: {verdict})"
        )

    if args.full:
        algo = args.algo[0]
        cfg = paper_cfg[algo]
        print(f"\nfull paper-budget training of {algo} ...", flush=True)
        t0 = time.perf_counter()
        result = train.train(sc, cfg, seed=0, algo=algo)
        wall = time.perf_counter() - t0
        plan = train.rollout(result.agent, sc, cfg, seed=0)[0][0]
        met = ub.evaluate(sc, plan)
        c = result.curves
        print(
            f"  {algo}: {wall / 60:.1f} min for {result.stats['episodes']} episodes, "
            f"{result.stats['env_steps']} steps, {result.stats['updates']} updates"
        )
        for ep in sorted({0, 99, 199, 299, len(c["episode"]) - 1}):
            print(
                f"    episode {c['episode'][ep]:3d}: return {c['return'][ep]:8.2f}, "
                f"EE {c['ee'][ep]:.3e}, coverage {c['coverage'][ep]:.3f}, safety "
                f"{c['safety_violation_pct'][ep]:5.1f} %"
            )
        print(
            f"  noise-free rollout: EE {met.ee:.3e} bit/J, coverage {met.coverage:.3f}, "
            f"safety-violation slots {met.safety_violation_slots}, mean reward "
            f"{met.mean_reward:.3f}"
        )


if __name__ == "__main__":
    main()
