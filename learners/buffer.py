"""Uniform replay buffer of joint transitions, with typed samples (SB3-style ``Batch``).

One transition is the whole fleet's slot: every agent's observation and action,
the shared eq. 22 reward, the next observations and a termination flag. The
buffer is a ring of preallocated float32 tensors; sampling is uniform over the
stored transitions and draws from a caller-owned ``torch.Generator``, so a
checkpoint of (buffer state, generator state) resumes the exact sample stream.
"""

from __future__ import annotations

from typing import NamedTuple

import torch


class Batch(NamedTuple):
    """S sampled transitions of M agents with D-dim observations and A-dim actions."""

    obs: torch.Tensor
    """(S, M, D) observations."""
    actions: torch.Tensor
    """(S, M, A) actions in [0, 1]."""
    rewards: torch.Tensor
    """(S,) team reward (eq. 22)."""
    next_obs: torch.Tensor
    """(S, M, D) observations after the slot."""
    terminations: torch.Tensor
    """(S,) 1.0 where the next state is terminal (no bootstrap). The UAV task has no
    terminal state: the end of an episode is a time-limit truncation and bootstraps."""


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions of shape (M, D) / (M, A)."""

    def __init__(
        self, capacity: int, n_agents: int, obs_dim: int, act_dim: int, device="cpu"
    ) -> None:
        self.capacity = int(capacity)
        self.device = torch.device(device)
        zeros = lambda *shape: torch.zeros(*shape, device=self.device)  # noqa: E731
        self.obs = zeros(self.capacity, n_agents, obs_dim)
        self.actions = zeros(self.capacity, n_agents, act_dim)
        self.rewards = zeros(self.capacity)
        self.next_obs = zeros(self.capacity, n_agents, obs_dim)
        self.terminations = zeros(self.capacity)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, actions, rewards, next_obs, terminations) -> None:
        """Store n transitions: obs (n, M, D), actions (n, M, A), rewards (n,), next_obs
        (n, M, D), terminations (n,); numpy arrays or tensors."""
        n = len(obs)
        columns = (
            (self.obs, obs),
            (self.actions, actions),
            (self.rewards, rewards),
            (self.next_obs, next_obs),
            (self.terminations, terminations),
        )
        if self.pos + n <= self.capacity:  # contiguous rows; copy_ converts to float32
            for store, x in columns:
                store[self.pos : self.pos + n].copy_(torch.as_tensor(x, device=self.device))
        else:  # the ring wraps
            idx = (self.pos + torch.arange(n, device=self.device)) % self.capacity
            for store, x in columns:
                store[idx] = torch.as_tensor(x, dtype=torch.float32, device=self.device)
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        idx = torch.randint(0, self.size, (batch_size,), generator=generator, device=self.device)
        return Batch(
            self.obs.index_select(0, idx),
            self.actions.index_select(0, idx),
            self.rewards.index_select(0, idx),
            self.next_obs.index_select(0, idx),
            self.terminations.index_select(0, idx),
        )

    def state_dict(self) -> dict:
        """Tensors and ints only (loadable with ``torch.load(..., weights_only=True)``)."""
        n = self.size
        return {
            "obs": self.obs[:n].clone(),
            "actions": self.actions[:n].clone(),
            "rewards": self.rewards[:n].clone(),
            "next_obs": self.next_obs[:n].clone(),
            "terminations": self.terminations[:n].clone(),
            "pos": self.pos,
            "size": n,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` into a buffer of the same capacity and shapes."""
        n = int(state["size"])
        for name in ("obs", "actions", "rewards", "next_obs", "terminations"):
            getattr(self, name)[:n] = state[name].to(self.device)
        self.pos = int(state["pos"])
        self.size = n
