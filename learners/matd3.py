"""MATD3 (paper Algorithm 3) with MADDPG as its preset, in one file.

Read top to bottom: the configuration (paper defaults), the networks, the
agent with its update written out. The training loop, checkpoints and rollouts
live in :mod:`uavbench.learners.train`; the registered methods and their budgets
in :mod:`uavbench.learners.specs`.

Implementation details (the paper's where it gives them, ours where it does not):

1. Decentralised actors: UAV m's actor sees only its own observation
   (``observation="own"``: its normalised position) and outputs
   ``sigmoid`` -> [speed fraction, heading fraction, power fraction] in [0, 1]^3.
   The M actors are one stacked weight tensor per layer (``torch.baddbmm``),
   so acting and updating never loop over agents.
2. Centralised critics see all observations and all actions (M D + 3 M
   inputs; 20 for M = 4 with the paper's observation). The team reward (eq. 22)
   is the same for every agent, so MATD3 uses one shared pair of twin critics
   (the paper's operation count, 4 critic passes per update, says the same);
   MADDPG keeps the original one critic per agent. ``critic_per_agent`` and
   ``twin_critics`` are independent switches.
3. TD target with target policy smoothing: ``y = r + gamma Q'(x', clip(mu'(o')
   + clip(eps, -c, c), 0, 1))``, ``eps ~ N(0, target_noise^2)``; with twin
   critics ``Q'`` is the minimum of the two target critics (clipped double Q).
   The end of an episode is a time-limit truncation and bootstraps (there is
   no terminal state in the task), unless ``time_limit`` is ``terminal``: an
   observation with a clock (``local``, t / T) makes slot T's state one that no
   stored transition starts from, so the last slot's target does not bootstrap.
4. Delayed actor update every ``policy_delay`` critic updates: agent i
   ascends ``Q(x, a_1, .., mu_i(o_i), .., a_M)`` with the other agents' actions
   from the replay sample (MADDPG's gradient); with twin critics the first one
   is used. All M actor losses are one batched critic pass.
5. Soft (Polyak) updates of every target network with ``tau`` after each
   actor update (TD3: targets move on the delayed step only).
6. Exploration: ``a = clip(mu(o) + N(0, sigma_e^2), 0, 1)`` with
   ``sigma_e = 0.4 * 0.995^episode``; uniform replay of 20 000 transitions; one
   update per environment step once ``learning_starts`` steps are stored. The heading
   fraction is clipped like the other components (the paper's sigmoid output), not
   wrapped, although 0 and 1 are the same direction: exploration and target smoothing
   do not cross that seam.
7. Initialisation as ``torch.nn.Linear`` (uniform +- 1/sqrt(fan_in)), drawn
   from the agent's own ``torch.Generator``; no global RNG is touched.

8. Residual actions (``action="residual"``, ``matd3-strong``): the actor's output
   layer starts at zero (weights and biases), so the first policy outputs 0.5 in every
   component, which is the loiter circle at P_max (:mod:`uavbench.env`); the generator
   draws the layer as usual first, so the other layers are those of the direct variant.
   ``residual_penalty`` adds ``lambda * M * mean((mu - 0.5)^2)`` to the actor loss.

Choices the paper leaves open (``paper`` budget):

* batch size 128: between TD3's original 100 and its later 256; the update is
  compute-bound, and 128 keeps a paper-budget MATD3 run near 6 min on one core
  (256 roughly doubles it);
* policy delay 2 (TD3's);
* target smoothing noise 0.1 clipped at +- 0.25: TD3's 0.2 and 0.5 are fractions
  of ``max_action``, the half-range of its [-1, 1] actions; our actions span
  [0, 1], whose half-range is 0.5;
* warm-up of 1000 steps (10 episodes, 2.5 % of the budget) before the first
  update, acting with the noisy policy as Algorithm 3 does (not uniformly);
* time-limit truncation bootstraps (detail 3); the optimiser is Adam with
  torch's defaults otherwise (betas 0.9 / 0.999, eps 1e-8, no weight decay,
  no gradient clipping).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from uavbench.env import ACTION_DIM
from uavbench.learners.matd3_checks import (
    check_critic_options,
    check_env_options,
    check_hidden_widths,
    check_train_layouts,
    check_train_sources,
)
from uavbench.settings import (
    SettingsError,
    as_dict,
    check_bools,
    check_choice,
    check_ints,
    check_numbers,
)


@dataclass(frozen=True)
class MATD3Config:
    """Every setting of one MATD3 / MADDPG run; defaults are the paper's (``paper`` budget)."""

    episodes: int = 400
    """Training episodes (paper: 400); each is the scenario's T slots (paper: 100)."""
    gamma: float = 0.95
    """Discount factor (the paper calls it alpha)."""
    tau: float = 0.005
    """Soft target-update rate."""
    actor_hidden: tuple[int, ...] = (256, 256, 256)
    """Actor hidden layer widths, ReLU (paper: 3 x 256); the output is a sigmoid."""
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    """Critic hidden layer widths, ReLU (paper: 3 x 256)."""
    actor_lr: float = 1e-5
    """Adam learning rate of the actors (paper: 1e-5)."""
    critic_lr: float = 1e-5
    """Adam learning rate of the critics (paper: 1e-5)."""
    buffer_size: int = 20_000
    """Replay capacity in transitions (paper: 20 000)."""
    batch_size: int = 128
    """Transitions per update (not in the paper; see the module docstring)."""
    learning_starts: int = 1000
    """Environment steps before the first update (not in the paper); each stores B
    transitions (B = 1 + len(train_layouts))."""
    random_warmup: bool = False
    """Act uniformly at random (instead of with the noisy policy) before ``learning_starts``."""
    exploration_noise: float = 0.4
    """Std of the Gaussian exploration noise at episode 0, in action units (paper: 0.4)."""
    noise_decay: float = 0.995
    """Factor applied to the exploration std after every episode (paper: 0.995)."""
    twin_critics: bool = True
    """Clipped double Q (TD3 trick 1). False for MADDPG."""
    critic_per_agent: bool = False
    """One centralised critic (pair) per agent (MADDPG) instead of one shared by the team."""
    policy_delay: int = 2
    """Critic updates per actor and target update (TD3 trick 2; not in the paper). 1 for MADDPG."""
    target_noise: float = 0.1
    """Std of the target policy smoothing noise (TD3 trick 3; not in the paper). 0 for MADDPG."""
    noise_clip: float = 0.25
    """The smoothing noise is clipped to +- this (not in the paper)."""
    init: str = "takm"
    """Start positions: takm | ckm | preplace | random (see :mod:`uavbench.env`)."""
    observation: str = "own"
    """Actor input: own (the paper's own position) | rich (observation ablation) | local
    (``matd3-strong``: what one UAV knows on board; :mod:`uavbench.env`)."""
    action: str = "direct"
    """Action parametrisation: direct (the paper's speed, heading and power fractions) |
    residual (a correction around the loiter circle at v*; needs init takm or ckm)."""
    residual_scale: float = 0.25
    """Residual actions: the largest correction per axis, a fraction of V_max dt."""
    power_residual: float = 0.25
    """Residual actions: the power spans [(1 - power_residual) P_max, P_max] (P_max from
    the action 0.5 up)."""
    shield: bool = False
    """The environment's safety shield (:mod:`uavbench.env`): each commanded move is
    shortened to the part that stays outside every keep-out disc and inside the area, in
    training and in rollouts alike. False = the paper's environment."""
    residual_penalty: float = 0.0
    """Added to each actor's loss: this times the mean of (mu - 0.5)^2, the squared
    residual (an action prior that keeps the policy near the loiter base unless the
    critic's gradient says otherwise; 0 = none)."""
    time_limit: str = "bootstrap"
    """The last slot's TD target: bootstrap (the end of an episode is a time-limit
    truncation: right for an observation without a clock, the paper's own and rich) |
    terminal (no bootstrap: right for the local observation, whose clock t / T makes
    slot T's state one that no stored transition starts from, so Q there is untrained;
    ``matd3-strong``)."""
    reward_scaling: bool = False
    """Learn from ``clip((r - mu) / sigma, -10, 10)``, mu and sigma the mean and std of the
    rewards stored before the first update (then fixed): an affine map that keeps the
    optimal policy, but lets the critic resolve EE differences of a fraction of a per
    cent (the reward's EE term varies by ~1e-3 between good plans)."""
    train_layouts: tuple[int, ...] = ()
    """User seeds of extra training layouts: every episode plays the training scenario's
    own layout and one per seed at once (a batch of B = 1 + len episodes, one update per
    batched step). Empty = the paper's single layout."""
    torch_threads: int = 1
    """torch intra-op threads; weights differ between 1 and 2 threads, so it is part of the run."""
    train_scenario: str | None = None
    """None = train on the problem's scenario; a scenario name or path = train there (with the
    problem's M) and roll out on the problem's scenario without retraining."""
    train_generator_seed: int | None = None
    """Train (with the problem's M) on the generated problem's training instance from this
    seed in [2**62, 2**63) (:func:`uavbench.generator.training_instance`); None: don't."""
    train_disturbances: dict | None = None
    """A ``disturbances:`` section (as in a scenario file, :mod:`uavbench.disturbances`)
    to train under: every training episode draws a fresh world from it (wind, GPS noise,
    walking and switching users, a pop-up threat), the way a learner earns robustness.
    None = train in the undisturbed world."""
    checkpoint_dir: str | None = None
    """Checkpoint / policy cache folder; None = ``$UAVBENCH_CHECKPOINT_DIR`` if set, else the
    problem's ``work_dir`` (``run-all`` sets ``<store>/policies``), else none.
    A finished checkpoint of the same (train scenario, M, config, seed) is reused."""
    checkpoint_every: int = 10
    """Episodes between checkpoints (one is always written at the end)."""
    anytime_every: int | None = None
    """Episodes between the greedy evaluations of the anytime curve (and one at the end;
    :mod:`uavbench.learners.train`); None = max(1, episodes // 20), 0 = none. The weights
    do not depend on it (it is left out of the policy cache key)."""
    progress: bool = True
    """Progress on stderr (:mod:`uavbench.progress`)."""
    share_actor: bool = False
    """One actor for every UAV (parameter sharing): the actor count stays 1 as M grows
    (large fleets; the paper has one actor per UAV)."""
    critic: str = "joint"
    """Critic input: joint (the paper: every observation and action, M (D + A) inputs) |
    mean_field (the UAV's own observation and action plus the fleet's mean observation
    and mean action, 2 (D + A) inputs whatever M; one shared critic evaluated per UAV)."""
    max_link_evals: float = 1e11
    """Refuse, before any work, a training of more than episodes x T x M x K link
    evaluations (the environment scores every slot; city-sized problems,
    :func:`uavbench.methods.check_work`)."""
    device: str = "auto"
    """Where networks, replay buffer and updates live: auto (CUDA when torch sees a GPU,
    else the CPU) | cpu | cuda (an error without a GPU)."""

    method_name: ClassVar[str] = "matd3"

    def __post_init__(self) -> None:
        check_hidden_widths(self)
        check_env_options(self)
        check_train_layouts(self)
        check_critic_options(self)
        check_train_sources(self)
        check_ints(
            self,
            "episodes",
            "buffer_size",
            "batch_size",
            "learning_starts",
            "policy_delay",
            "torch_threads",
            "checkpoint_every",
        )
        if self.anytime_every is not None:
            check_ints(self, "anytime_every", minimum=0)
        check_numbers(self, "tau", low=0.0, high=1.0, low_open=True)
        check_numbers(self, "max_link_evals", low=0.0, low_open=True)
        check_numbers(self, "gamma", "noise_decay", low=0.0, high=1.0)
        if self.gamma == 1.0:
            raise SettingsError("matd3: gamma must be < 1 (the task has no terminal state)")
        check_numbers(
            self,
            "actor_lr",
            "critic_lr",
            "exploration_noise",
            "target_noise",
            "noise_clip",
            low=0.0,
        )
        check_bools(
            self,
            "random_warmup",
            "twin_critics",
            "critic_per_agent",
            "progress",
            "reward_scaling",
            "shield",
        )
        check_choice(self, "device", DEVICES)
        if self.device == "cuda" and not torch.cuda.is_available():
            raise SettingsError(
                "matd3: device 'cuda' asked for, but torch sees no CUDA GPU "
                "(torch.cuda.is_available() is False); use device=auto or cpu"
            )

    @property
    def torch_device(self) -> torch.device:
        """The resolved device: ``auto`` is CUDA when available, else the CPU."""
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)

    @property
    def clustering(self) -> str:
        """The deployment the problem is built on: CKM for ``init="ckm"``, else TAKM (for
        ``preplace`` and ``random`` it only fixes the fleet size)."""
        return "ckm" if self.init == "ckm" else "takm"

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return as_dict(self)


DEVICES = ("auto", "cpu", "cuda")
SCALE_DEFAULTS = {
    "share_actor": False,
    "critic": "joint",
    "action": "direct",
    "residual_penalty": 0.0,
    "reward_scaling": False,
    "train_layouts": [],
    "shield": False,
    "time_limit": "bootstrap",
}
"""The options added after the paper's architecture (large fleets, ``matd3-strong``) at
their defaults; left out of the policy cache key there, so caches written before the
options existed stay valid."""

MADDPG_PRESET = {
    "twin_critics": False,
    "critic_per_agent": True,
    "policy_delay": 1,
    "target_noise": 0.0,
}
"""MADDPG = MATD3 with TD3's three tricks off and the original per-agent critics."""


# --------------------------------------------------------------------------- networks


class StackedMLP(nn.Module):
    """n independent MLPs evaluated together, one ``baddbmm`` per layer.

    ``forward(x (n, S, in)) -> (n, S, out)``: ReLU between layers, sigmoid on the
    output when ``sigmoid_out``. ``rows`` (a slice) evaluates only the MLPs
    ``range(n)[rows]``, x then has one row block per selected MLP (e.g. each
    actor's first twin critic); slices are views, nothing is copied.
    """

    def __init__(
        self, n: int, sizes: tuple[int, ...], sigmoid_out: bool, generator: torch.Generator
    ) -> None:
        super().__init__()
        self.n = n
        self.sizes = tuple(sizes)
        self.sigmoid_out = sigmoid_out
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # torch.nn.Linear's default initialisation
            dev = generator.device
            w = torch.empty(n, fan_in, fan_out, device=dev).uniform_(
                -bound, bound, generator=generator
            )
            b = torch.empty(n, 1, fan_out, device=dev).uniform_(-bound, bound, generator=generator)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))
        # The (w, b) pairs as a plain list: indexing the ParameterLists took a third of a
        # 2 x 64 network's forward. The same Parameters (deepcopy maps them to the copy's).
        self.layers = list(zip(self.weights, self.biases, strict=True))

    def forward(self, x: torch.Tensor, rows: slice | None = None) -> torch.Tensor:
        last = len(self.layers) - 1
        for k, (w, b) in enumerate(self.layers):
            if rows is not None:
                w, b = w[rows], b[rows]
            x = torch.baddbmm(b, x, w)
            if k < last:
                x = torch.relu_(x)  # baddbmm's backward does not need its output
        return torch.sigmoid(x) if self.sigmoid_out else x

    def params_per_net(self) -> int:
        """Parameters of one of the n MLPs."""
        return sum(p.numel() for p in self.parameters()) // self.n


def _frozen_copy(net: StackedMLP) -> StackedMLP:
    target = copy.deepcopy(net)
    for p in target.parameters():
        p.requires_grad_(False)
    return target


# --------------------------------------------------------------------------- agent


def _fused_adam(device: torch.device) -> bool:
    """Fused Adam (one kernel per step) on CUDA, and on the CPU from torch 2.4, where it
    arrived; older torch (>= 2.2 is supported) runs the default Adam on the CPU, the same
    algorithm with other rounding."""
    return device.type == "cuda" or torch.__version__ >= "2.4"


def _adam_step(opt: torch.optim.Adam, params: list[nn.Parameter]) -> None:
    """``opt.step()`` for an Adam over ``params`` (its one parameter group), with the
    gradients in place.

    A fused Adam whose state exists (from the second step on) calls its two kernels
    directly, ``_foreach_add_`` on the step counts and ``_fused_adam_``: the calls and
    arguments of ``opt.step()``, so the same numbers (tests/test_learners.py), without its
    per-call Python (step hooks, which the agent never registers, profiling, state checks,
    regrouping by device): about two thirds of the step's time at 2 x 64 networks. Any
    other case (first step, unfused Adam) is ``opt.step()``.
    """
    group = opt.param_groups[0]
    states = [opt.state[p] for p in params]
    if (
        not group["fused"]
        or group["amsgrad"]
        or group.get("decoupled_weight_decay")
        or not all(states)
        or any(p.grad is None for p in params)
    ):
        opt.step()
        return
    steps = [st["step"] for st in states]
    beta1, beta2 = group["betas"]
    with torch.no_grad():
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            params,
            [p.grad for p in params],
            [st["exp_avg"] for st in states],
            [st["exp_avg_sq"] for st in states],
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=group["maximize"],
            grad_scale=None,
            found_inf=None,
        )


class MATD3Agent:
    """M actors, their targets, the centralised critics and their targets, two Adams.

    n_agents M, obs_dim D, act_dim A = 3. ``seed`` seeds the agent's
    ``torch.Generator`` (initialisation, replay sampling, smoothing noise).
    """

    def __init__(
        self,
        cfg: MATD3Config,
        n_agents: int,
        obs_dim: int,
        act_dim: int = ACTION_DIM,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.n_agents, self.obs_dim, self.act_dim = n_agents, obs_dim, act_dim
        self.device = cfg.torch_device
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed))
        self.actor = StackedMLP(
            1 if cfg.share_actor else n_agents,
            (obs_dim, *cfg.actor_hidden, act_dim),
            True,
            self.generator,
        )
        if cfg.action == "residual":  # residual policy learning: start at the zero residual
            with torch.no_grad():
                self.actor.weights[-1].zero_()
                self.actor.biases[-1].zero_()
        self.n_heads = 2 if cfg.twin_critics else 1  # Q per critic group
        self.n_groups = n_agents if cfg.critic_per_agent else 1
        self.mean_field = cfg.critic == "mean_field"
        critic_in = (2 if self.mean_field else n_agents) * (obs_dim + act_dim)
        self.critic = StackedMLP(
            self.n_groups * self.n_heads, (critic_in, *cfg.critic_hidden, 1), False, self.generator
        )
        self.actor_target = _frozen_copy(self.actor)
        self.critic_target = _frozen_copy(self.critic)
        # Adam is elementwise: one optimiser over the stacked tensors = one Adam per network.
        fused = _fused_adam(self.device)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=fused)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=fused)
        # The critic each actor ascends: its own group's first head, or the shared first head.
        self.actor_critic_rows = (
            slice(0, None, self.n_heads) if cfg.critic_per_agent else slice(0, 1)
        )
        self.own_action = torch.eye(n_agents, device=self.device)[:, None, :, None]  # (M,1,M,1)
        self.actor_params = list(self.actor.parameters())
        self.critic_params = list(self.critic.parameters())
        self.target_pairs = [  # (target, online) of every soft update (detail 5)
            *zip(self.actor_target.parameters(), self.actor_params, strict=True),
            *zip(self.critic_target.parameters(), self.critic_params, strict=True),
        ]
        self.n_updates = 0

    def policy(self, net: StackedMLP, obs: torch.Tensor) -> torch.Tensor:
        """Actions (B, M, A) of actor stack ``net`` for observations (B, M, D): one MLP per
        UAV, or one shared MLP over all B M rows (``share_actor``)."""
        if net.n == 1 and self.n_agents > 1:
            b, m, d = obs.shape
            return net(obs.reshape(1, b * m, d)).view(b, m, -1)
        return net(obs.transpose(0, 1)).transpose(0, 1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic actions (B, M, A) in [0, 1] for observations (B, M, D)."""
        return self.policy(self.actor, obs)

    def act_numpy(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`act` for a numpy batch (B, M, D) on the agent's device; numpy back."""
        return self.act(torch.from_numpy(obs).to(self.device)).cpu().numpy()

    def update(self, batch) -> dict:
        """One critic update and, every ``policy_delay``-th call, one actor + target update.

        batch: :class:`learners.buffer.Batch` of S transitions. Returns the losses
        (``actor_loss`` is None on a critic-only step).
        """
        if self.mean_field:
            return self._update_mean_field(batch)
        cfg = self.cfg
        s = batch.rewards.shape[0]
        n_critics = self.n_groups * self.n_heads
        obs_all = batch.obs.flatten(1)  # (S, M D)

        # TD target with target policy smoothing (detail 3).
        with torch.no_grad():
            next_a = self.policy(self.actor_target, batch.next_obs).transpose(0, 1)  # (M, S, A)
            next_a = self._smoothed(next_a)
            next_x = torch.cat([batch.next_obs.flatten(1), next_a.transpose(0, 1).flatten(1)], 1)
            q_next = self.critic_target(next_x.expand(n_critics, s, -1))
            q_next = q_next.view(self.n_groups, self.n_heads, s).min(dim=1).values  # twin min
            y = batch.rewards + cfg.gamma * (1.0 - batch.terminations) * q_next  # (G, S)

        # Critic regression of every critic onto its group's target.
        x = torch.cat([obs_all, batch.actions.flatten(1)], 1)  # (S, X)
        q = self.critic(x.expand(n_critics, s, -1)).view(self.n_groups, self.n_heads, s)
        critic_loss = ((q - y[:, None, :]) ** 2).mean(dim=2).sum()
        self._critic_step(critic_loss)

        actor_loss = None
        if self.n_updates % cfg.policy_delay == 0:
            # Delayed actor update (detail 4): agent i replaces its own buffer action by mu_i(o_i).
            mu = self.policy(self.actor, batch.obs).transpose(0, 1)  # (M, S, A)
            joint = self.joint_actions(mu, batch.actions)  # (M, S, M, A)
            xi = torch.cat([obs_all.expand(self.n_agents, s, -1), joint.flatten(2)], 2)
            if not cfg.critic_per_agent:  # every actor's joint action through critic 0
                xi = xi.reshape(1, self.n_agents * s, -1)
            q_pi = self.critic(xi, rows=self.actor_critic_rows).view(self.n_agents, s)
            loss = -q_pi.mean(dim=1).sum()
            self._actor_step(loss, mu)
            actor_loss = loss.item() / self.n_agents

            self._soft_update()
        return {"critic_loss": critic_loss.item() / n_critics, "actor_loss": actor_loss}

    def joint_actions(self, mu: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The joint action each actor's loss sees (detail 4): for agent i, the replay
        sample's actions (S, M, A) with agent i's own replaced by mu_i (mu: (M, S, A)),
        so agent i's loss reaches no other actor. Returns (M, S, M, A)."""
        eye = self.own_action
        return mu[:, :, None, :] * eye + actions[None] * (1.0 - eye)

    def _smoothed(self, next_a: torch.Tensor) -> torch.Tensor:
        """Target policy smoothing (detail 3): clip(a + clip(eps, -c, c), 0, 1)."""
        cfg = self.cfg
        if cfg.target_noise <= 0:
            return next_a
        eps = (
            torch.randn(next_a.shape, generator=self.generator, device=self.device)
            * cfg.target_noise
        )
        return (next_a + eps.clamp(-cfg.noise_clip, cfg.noise_clip)).clamp(0.0, 1.0)

    def _critic_step(self, critic_loss: torch.Tensor) -> None:
        for p in self.critic_params:  # zero_grad(set_to_none=True)
            p.grad = None
        critic_loss.backward()
        _adam_step(self.critic_opt, self.critic_params)
        self.n_updates += 1

    def _actor_step(self, loss: torch.Tensor, mu: torch.Tensor) -> None:
        if self.cfg.residual_penalty > 0:  # the action prior, summed over agents like -Q
            loss = loss + self.cfg.residual_penalty * self.n_agents * ((mu - 0.5) ** 2).mean()
        for p in self.actor_params:
            p.grad = None
        loss.backward(inputs=self.actor_params)
        _adam_step(self.actor_opt, self.actor_params)

    def _soft_update(self) -> None:
        """Soft target updates (detail 5)."""
        tau = self.cfg.tau
        with torch.no_grad():
            for p_t, p in self.target_pairs:
                p_t.lerp_(p, tau)

    @staticmethod
    def _mean_field_input(obs: torch.Tensor, own_a: torch.Tensor, mean_a: torch.Tensor):
        """(1, S M, 2 (D + A)) rows [o_i, a_i, mean_j o_j, mean action] per transition and UAV."""
        s, m, _ = obs.shape
        mean_o = obs.mean(dim=1, keepdim=True).expand_as(obs)
        return torch.cat([obs, own_a, mean_o, mean_a], dim=2).reshape(1, s * m, -1)

    def _update_mean_field(self, batch) -> dict:
        """:meth:`update` with the mean-field critic (``critic="mean_field"``): one shared
        (twin) critic Q(o_i, a_i, mean o, mean a) per UAV, the team reward as every UAV's
        target; actor i ascends it with its own action mu_i(o_i) in both a_i and the mean."""
        cfg = self.cfg
        s, m = batch.rewards.shape[0], self.n_agents
        h = self.n_heads
        with torch.no_grad():
            next_a = self.policy(self.actor_target, batch.next_obs)  # (S, M, A)
            next_a = self._smoothed(next_a)
            mean_next = next_a.mean(dim=1, keepdim=True).expand_as(next_a)
            x_next = self._mean_field_input(batch.next_obs, next_a, mean_next)
            q_next = self.critic_target(x_next.expand(h, -1, -1)).view(h, s, m).min(dim=0).values
            y = batch.rewards[:, None] + cfg.gamma * (1.0 - batch.terminations)[:, None] * q_next
        mean_a = batch.actions.mean(dim=1, keepdim=True).expand_as(batch.actions)
        x = self._mean_field_input(batch.obs, batch.actions, mean_a)
        q = self.critic(x.expand(h, -1, -1)).view(h, s, m)
        critic_loss = ((q - y[None]) ** 2).mean(dim=(1, 2)).sum()
        self._critic_step(critic_loss)
        actor_loss = None
        if self.n_updates % cfg.policy_delay == 0:
            mu = self.policy(self.actor, batch.obs)  # (S, M, A)
            own_mean = batch.actions.mean(dim=1, keepdim=True) + (mu - batch.actions) / m
            q_pi = self.critic(self._mean_field_input(batch.obs, mu, own_mean), rows=slice(0, 1))
            loss = -q_pi.view(s, m).mean(dim=0).sum()
            self._actor_step(loss, mu)
            actor_loss = loss.item() / m
            self._soft_update()
        return {"critic_loss": critic_loss.item() / h, "actor_loss": actor_loss}

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict:
        """Every tensor and counter of the agent (``torch.load(weights_only=True)``-safe)."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "generator": self.generator.get_state(),
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.generator.set_state(state["generator"])
        self.n_updates = int(state["n_updates"])
