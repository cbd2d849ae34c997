"""The registered learners: MATD3 and MADDPG as :class:`~uavbench.methods.MethodSpec` s.

Budgets are field values of :class:`~uavbench.learners.matd3.MATD3Config` (whose
defaults are the paper's); MADDPG's are MATD3's with :data:`MADDPG_PRESET` on top.

The ``handtuned`` budget (set by hand before ``python -m uavbench tune`` existed; a
``tuned`` budget is what ``tune`` writes to a store) changes: actor / critic lr
1e-4 / 1e-3 (TD3-like; 1e-5 barely moves 3 x 256 networks in ~40 000 updates), 2000 uniformly random
warm-up steps (a wider first fill of the buffer), and exploration decay 0.99
per episode (the paper's 0.995 still has std 0.054 in the last episode; in a
100-episode trial on ``paper`` a faster decay gave a better noise-free policy,
EE 4.79e6 vs 4.68e6 bit/J).
"""

from __future__ import annotations

from uavbench.learners.matd3 import MADDPG_PRESET, MATD3Config
from uavbench.learners.train import policy_controller, solve_problem
from uavbench.methods import Dims, MethodSpec, deployment_ops
from uavbench.spaces import Choice, LogUniform, Uniform

PAPER: dict = {}
"""The paper's settings: :class:`MATD3Config` defaults."""
SMOKE = {
    "episodes": 30,
    "actor_hidden": [64, 64],
    "critic_hidden": [64, 64],
    "batch_size": 64,
    "learning_starts": 64,
    "anytime_every": 5,
}
"""The size of a smoke run, shared by every learner's ``quick`` budget. Its anytime curve
has a point every 5 episodes, where the default (episodes // 20) gives one per episode:
each point is a greedy rollout, scored, which at that rate costs a smoke training much."""
QUICK = {**SMOKE, "actor_lr": 1e-4, "critic_lr": 1e-3}
"""Smoke runs: 30 episodes, small nets, the ``handtuned`` learning rates so that 30 episodes
learn something (about 8 s on the paper scenario on one core)."""
HANDTUNED = {
    # 1e-5 moves 3 x 256 networks too little in ~40 000 updates: TD3-like rates.
    "actor_lr": 1e-4,
    "critic_lr": 1e-3,
    # A wider first fill of the buffer: 20 episodes of uniform random actions.
    "learning_starts": 2000,
    "random_warmup": True,
    # Exploit sooner: std 0.4 -> 0.054 by episode 200 and 0.007 by episode 400.
    "noise_decay": 0.99,
}
"""Changes to ``paper``, each with its reason (module docstring)."""


def _solve(algo: str):
    def solve(problem, settings: MATD3Config, seed: int):
        return solve_problem(problem, settings, seed, algo=algo)

    solve.__name__ = f"solve_{algo}"
    return solve


def _controller(algo: str):
    def controller(problem, settings: MATD3Config, seed: int):
        return policy_controller(problem, settings, seed, algo)

    return controller


def learner_space(base: MATD3Config) -> dict:
    """Tunable learner settings: learning rates, batch, exploration noise and its decay,
    network widths (actor and critic alike), warm-up."""
    widths = [list(base.actor_hidden), [64, 64], [128, 128], [256, 256], [256, 256, 256]]
    shapes = []
    for w in widths:
        if w not in shapes:
            shapes.append(w)
    nets = [{"actor_hidden": w, "critic_hidden": w} for w in shapes]
    if list(base.critic_hidden) != list(base.actor_hidden):
        nets.insert(
            0, {"actor_hidden": list(base.actor_hidden), "critic_hidden": list(base.critic_hidden)}
        )
    return {
        "actor_lr": LogUniform(1e-5, 1e-3),
        "critic_lr": LogUniform(1e-5, 3e-3),
        "batch_size": Choice(tuple(sorted({64, 128, 256, base.batch_size}))),
        "exploration_noise": Uniform(0.05, 0.5),
        "noise_decay": Uniform(0.98, 0.999),
        "nets": Choice(tuple(nets)),
        "learning_starts": Choice(tuple(sorted({64, 500, 1000, 2000, base.learning_starts}))),
    }


def _layer_products(sizes: list[int]) -> int:
    """sum_i N_i N_(i+1) over consecutive layer sizes."""
    return int(sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True)))


def learner_formula(critic_passes: int):
    """The paper's count O(MKI) + O(M^3) + O(L T (2M sum Na_i Na_(i+1) + c sum Nc_j Nc_(j+1)))
    + O(L T M K) for c critic passes per update (MATD3 4, MADDPG 2), evaluated with a run's
    layer sizes and episodes L; online is one episode of actor passes, T M sum Na Na."""

    def formula(op_counts: dict, dims: Dims) -> dict:
        m, t = dims.n_uavs, dims.n_slots
        na = _layer_products(op_counts["actor_layers"])
        nc = _layer_products(op_counts["critic_layers"])
        episodes = op_counts["episodes"]
        offline = (
            deployment_ops(dims)
            + episodes * t * (2 * m * na + critic_passes * nc)
            + episodes * t * m * dims.n_users
        )
        return {"offline": offline, "online": t * m * na}

    return formula


MATD3 = MethodSpec(
    name="matd3",
    solve=_solve("matd3"),
    settings_type=MATD3Config,
    budgets={"quick": QUICK, "paper": PAPER, "handtuned": HANDTUNED},
    family="MARL",
    description=(
        "the paper's MATD3 (Alg. 3): decentralised actors on each UAV's own position, "
        "twin centralised critics, direct speed / heading / power actions"
    ),
    op_formula=learner_formula(4),
    paper_ops_key="matd3",
    controller=_controller("matd3"),
    search_space=learner_space,
)
STRONG_PAPER = {
    # What one UAV knows on board: position, its centroid, the nearest keep-out edge, its
    # last action and the clock (D = 12 whatever M; the paper's is the position alone).
    "observation": "local",
    # A residual around the loiter circle at v*, zero-initialised: the first policy is
    # the loiter heuristic, a strong floor (a random 3 x 256 actor starts far below it).
    "action": "residual",
    # At most +- 0.15 V_max dt (0.45 m) of correction per axis and slot, explored with
    # std 0.1 decaying by 0.99 per episode: the circle is near-optimal, large residuals
    # only lose energy.
    "residual_scale": 0.15,
    "exploration_noise": 0.1,
    "noise_decay": 0.99,
    # No power residual: the transmit power stays at P_max, the loiter's. The report's
    # power sweep (power_sweep.png) has the loiter plan's EE rising with the power up to
    # P_max, so a power residual only gives the actor a direction that loses.
    "power_residual": 0.0,
    # An action prior (lambda = 1 on the squared residual): the policy leaves the base
    # only where the critic's gradient outweighs it.
    "residual_penalty": 1.0,
    # The safety shield: a move that would enter a keep-out disc (or leave the area) stops
    # at its edge. The TAKM starts lie 0-2.4 m outside a keep-out edge, so without it a
    # residual of 0.45 m per slot crossed it in 6 of 15 five-seed rollouts (README).
    "shield": True,
    # Rewards standardised by the warm-up's mean and std: between good plans the eq. 22
    # reward differs by ~1e-3, below what an unscaled critic resolves.
    "reward_scaling": True,
    # A short horizon: EE is a per-slot mean, and an action acts mostly on its own slot
    # (speed -> propulsion) and the next few (position); 1 / (1 - gamma) = 2 slots.
    "gamma": 0.5,
    # One actor for every UAV: the local observation is relative to each UAV's own
    # cluster, so the UAVs can share what they learn (M times the data per actor).
    "share_actor": True,
    # Three more user layouts per episode (user seeds 2, 3, 5; none of them is an
    # unseen-users layout of the profiles), so the policy cannot memorise one layout.
    "train_layouts": [2, 3, 5],
    # Smaller networks: a correction of a 12-input observation needs no 3 x 256, and
    # 2 x 128 updates about 2.3 times faster on one core (40 000 updates either way).
    "actor_hidden": [128, 128],
    "critic_hidden": [128, 128],
    # The clock t / T is in the local observation, so the end of an episode is a state
    # of the task: the last slot's target does not bootstrap (Q at t = T is never trained).
    "time_limit": "terminal",
    # TD3-like learning rates (1e-5 barely moves the networks in 40 000 updates).
    "actor_lr": 1e-4,
    "critic_lr": 1e-3,
    # Four layouts fill a 20 000 buffer in 50 episodes: keep 250 episodes' worth.
    "buffer_size": 100_000,
}
"""``matd3-strong`` at the paper's 400 episodes of T = 100: each change to ``paper``
with its reason."""
STRONG_QUICK = {**STRONG_PAPER, **SMOKE}
"""Smoke runs of ``matd3-strong``: 30 episodes, small networks."""


MATD3_STRONG = MethodSpec(
    name="matd3-strong",
    solve=_solve("matd3"),
    settings_type=MATD3Config,
    budgets={"quick": STRONG_QUICK, "paper": STRONG_PAPER},
    family="MARL",
    description=(
        "MATD3 as a practitioner builds it: a residual policy around the loiter heuristic "
        "(a zero-initialised actor flies the loiter circle exactly and learns a small "
        "correction), a safety shield that shortens any move into a keep-out zone or out "
        "of the area, a local observation, one actor shared by the UAVs, several training "
        "user layouts"
    ),
    op_formula=learner_formula(4),
    paper_ops_key=None,
    controller=_controller("matd3"),
    search_space=learner_space,
)
MADDPG = MethodSpec(
    name="maddpg",
    solve=_solve("maddpg"),
    settings_type=MATD3Config,
    budgets={name: {**b, **MADDPG_PRESET} for name, b in MATD3.budgets.items()},
    family="MARL",
    description="MADDPG: MATD3 without twin critics, policy delay and target smoothing",
    op_formula=learner_formula(2),
    paper_ops_key="maddpg",
    controller=_controller("maddpg"),
    search_space=learner_space,
)
