"""The registered learners: MATD3 and MADDPG as :class:`~uavbench.methods.MethodSpec` s.

Budgets are field values of :class:`~uavbench.learners.matd3.MATD3Config` (whose
defaults are the paper's); MADDPG's are MATD3's with :data:`MADDPG_PRESET` on top.

The ``tuned`` budget changes: actor / critic lr 1e-4 / 1e-3 (TD3-like; 1e-5
barely moves 3 x 256 networks in ~40 000 updates), 2000 uniformly random
warm-up steps (a wider first fill of the buffer), and exploration decay 0.99
per episode (the paper's 0.995 still has std 0.054 in the last episode; in a
100-episode trial on ``paper`` a faster decay gave a better noise-free policy,
EE 4.79e6 vs 4.68e6 bit/J).
"""

from __future__ import annotations

from uavbench.learners.matd3 import MADDPG_PRESET, MATD3Config
from uavbench.learners.train import policy_controller, solve_problem
from uavbench.methods import Dims, MethodSpec, deployment_ops

PAPER: dict = {}
"""The paper's settings: :class:`MATD3Config` defaults."""
QUICK = {
    "episodes": 30,
    "actor_hidden": [64, 64],
    "critic_hidden": [64, 64],
    "batch_size": 64,
    "learning_starts": 64,
    "actor_lr": 1e-4,
    "critic_lr": 1e-3,
}
"""Smoke runs: 30 episodes, small nets, the ``tuned`` learning rates so that 30 episodes
learn something (about 8 s on the paper scenario on one core)."""
TUNED = {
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
    budgets={"quick": QUICK, "paper": PAPER, "tuned": TUNED},
    description="MATD3 (paper Alg. 3): decentralised actors, shared twin centralised critics",
    op_formula=learner_formula(4),
    paper_ops_key="matd3",
    controller=_controller("matd3"),
)
MADDPG = MethodSpec(
    name="maddpg",
    solve=_solve("maddpg"),
    settings_type=MATD3Config,
    budgets={name: {**b, **MADDPG_PRESET} for name, b in MATD3.budgets.items()},
    description="MADDPG: MATD3 without twin critics, policy delay and target smoothing",
    op_formula=learner_formula(2),
    paper_ops_key="maddpg",
    controller=_controller("maddpg"),
)
