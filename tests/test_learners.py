"""MATD3 / MADDPG: budgets, determinism, learning, resume, policy reuse, every init."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("pettingzoo")

import uavbench as ub  # noqa: E402
from uavbench.learners import specs, train  # noqa: E402
from uavbench.learners.buffer import Batch, ReplayBuffer  # noqa: E402
from uavbench.learners.matd3 import MADDPG_PRESET, MATD3Agent, MATD3Config  # noqa: E402

SMALL = dict(
    episodes=6,
    actor_hidden=(32, 32),
    critic_hidden=(32, 32),
    batch_size=32,
    learning_starts=32,
    progress=False,
)
"""A tiny config: 6 episodes of the tiny scenario's 20 slots, 2 x 32 networks."""


@pytest.fixture(scope="module")
def fast_tiny():
    """tiny with V_max = 30 m/s: the untrained policy's ~15 m/s costs twice the minimum
    propulsion power, so a short training has something clear to learn (slow down)."""
    return ub.load_scenario("tiny", overrides={"system": {"v_max_mps": 30}})


def _weights(agent: MATD3Agent) -> list[torch.Tensor]:
    return [
        t.detach().clone()
        for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
        for t in net.parameters()
    ]


def _without_sps(curves: dict) -> dict:
    return {k: v for k, v in curves.items() if k != "sps"}


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize("spec", [specs.MATD3, specs.MADDPG])
def test_budgets_are_config_fields(spec):
    fields = {f.name for f in dataclasses.fields(MATD3Config)}
    assert set(spec.budgets) >= {"quick", "paper", "handtuned"}
    for name, budget in spec.budgets.items():
        assert set(budget) <= fields, f"{spec.name}/{name}: {set(budget) - fields}"
        MATD3Config(**budget)  # every budget is a valid config


def test_paper_budget_is_the_paper():
    p = MATD3Config(**specs.MATD3.budgets["paper"])
    assert (p.episodes, p.gamma, p.tau, p.buffer_size) == (400, 0.95, 0.005, 20_000)
    assert p.actor_hidden == p.critic_hidden == (256, 256, 256)
    assert (p.actor_lr, p.critic_lr) == (1e-5, 1e-5)
    assert (p.exploration_noise, p.noise_decay) == (0.4, 0.995)
    assert p.twin_critics and not p.critic_per_agent and p.policy_delay == 2
    assert p.torch_threads == 1 and p.init == "takm" and p.train_scenario is None
    d = MATD3Config(**specs.MADDPG.budgets["paper"])
    assert dataclasses.replace(p, **MADDPG_PRESET) == d, "MADDPG must be MATD3 + its preset"
    assert not d.twin_critics and d.critic_per_agent and d.policy_delay == 1
    assert d.target_noise == 0


def test_unknown_or_bad_settings_are_errors(tiny):
    with pytest.raises(ValueError, match="unknown setting"):
        ub.run_method("matd3", tiny, budget="quick", config={"learning_rate": 1e-3})
    with pytest.raises(ValueError, match="init"):
        MATD3Config(init="kmeans")
    with pytest.raises(ValueError, match="batch_size"):
        MATD3Config(batch_size=0)


# --------------------------------------------------------------------------- networks


def test_stacked_actors_equal_separate_networks():
    cfg = MATD3Config(actor_hidden=(8, 8), critic_hidden=(8,))
    agent = MATD3Agent(cfg, n_agents=3, obs_dim=2, seed=0)
    obs = torch.rand(5, 3, 2)
    out = agent.act(obs)
    assert out.shape == (5, 3, 3) and (out >= 0).all() and (out <= 1).all()
    for m in range(3):  # agent m's own MLP, layer by layer
        x = obs[:, m]
        ws, bs = agent.actor.weights, agent.actor.biases
        for k in range(len(ws)):
            x = x @ ws[k][m] + bs[k][m]
            x = torch.relu(x) if k < len(ws) - 1 else torch.sigmoid(x)
        torch.testing.assert_close(out[:, m], x)


@pytest.mark.parametrize("preset", [{}, MADDPG_PRESET])
def test_update_shapes_delay_and_targets(preset):
    cfg = MATD3Config(actor_hidden=(16,), critic_hidden=(16,), batch_size=8, **preset)
    agent = MATD3Agent(cfg, n_agents=3, obs_dim=2, seed=0)
    n_critics = (3 if cfg.critic_per_agent else 1) * (2 if cfg.twin_critics else 1)
    assert agent.critic.n == n_critics
    buf = ReplayBuffer(50, 3, 2, 3)
    g = torch.Generator().manual_seed(0)
    buf.add(
        torch.rand(20, 3, 2, generator=g),
        torch.rand(20, 3, 3, generator=g),
        torch.rand(20, generator=g),
        torch.rand(20, 3, 2, generator=g),
        torch.zeros(20),
    )
    before = _weights(agent)
    first = agent.update(buf.sample(8, agent.generator))
    if cfg.policy_delay == 2:
        assert first["actor_loss"] is None, "TD3: no actor update on the first critic step"
        torch.testing.assert_close(
            _weights(agent)[2 * len(agent.actor.weights) :], before[2 * len(agent.actor.weights) :]
        )  # targets unchanged
    second = agent.update(buf.sample(8, agent.generator))
    assert second["actor_loss"] is not None and np.isfinite(second["critic_loss"])
    after = _weights(agent)
    assert all(not torch.equal(a, b) for a, b in zip(before, after, strict=True)), (
        "every network (actors, critics, targets) must move after an actor step"
    )


def test_actor_gradient_uses_only_its_own_action():
    """Agent i's actor loss must not reach agent j's actor (the others' actions come from
    the replay sample)."""
    cfg = MATD3Config(
        actor_hidden=(8,), critic_hidden=(8,), batch_size=4, policy_delay=1, target_noise=0.0
    )
    agent = MATD3Agent(cfg, n_agents=2, obs_dim=2, seed=1)
    batch = Batch(
        torch.rand(4, 2, 2), torch.rand(4, 2, 3), torch.rand(4), torch.rand(4, 2, 2), torch.zeros(4)
    )
    mu = agent.actor(batch.obs.transpose(0, 1))  # (M, S, A), with gradients
    joint = agent.joint_actions(mu, batch.actions)  # what update() feeds the critic
    torch.testing.assert_close(joint[0, :, 1], batch.actions[:, 1])
    torch.testing.assert_close(joint[0, :, 0], mu[0])
    torch.testing.assert_close(joint[1, :, 0], batch.actions[:, 0])
    for i in range(2):  # agent i's joint action depends on mu_i only
        (grad,) = torch.autograd.grad(joint[i].sum(), mu, retain_graph=True)
        assert grad[i].abs().sum() > 0
        assert torch.count_nonzero(grad[1 - i]) == 0, f"agent {i}'s loss reaches agent {1 - i}"
    calls = []

    def recorded(m, a):
        calls.append(m.shape)
        return MATD3Agent.joint_actions(agent, m, a)

    agent.joint_actions = recorded
    assert agent.update(batch)["actor_loss"] is not None
    assert calls == [(2, 4, 3)]  # the actor step builds its joint action here


def test_replay_buffer_ring_and_state():
    buf = ReplayBuffer(4, 1, 2, 3)
    for i in range(6):
        buf.add(
            torch.full((1, 1, 2), float(i)),
            torch.zeros(1, 1, 3),
            torch.tensor([float(i)]),
            torch.zeros(1, 1, 2),
            torch.zeros(1),
        )
    assert len(buf) == 4 and sorted(buf.rewards.tolist()) == [2.0, 3.0, 4.0, 5.0]
    other = ReplayBuffer(4, 1, 2, 3)
    other.load_state_dict(buf.state_dict())
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    b1, b2 = buf.sample(16, g1), other.sample(16, g2)
    assert isinstance(b1, Batch) and b1.obs.shape == (16, 1, 2)
    for x, y in zip(b1, b2, strict=True):
        torch.testing.assert_close(x, y)


def test_replay_buffer_rows_that_wrap_the_ring():
    """Batches of 3 into a ring of 5: contiguous writes until a batch wraps, then modulo."""
    buf = ReplayBuffer(5, 1, 1, 1)
    for start in (0, 3, 6):
        x = np.arange(start, start + 3, dtype=np.float64)
        buf.add(x[:, None, None], x[:, None, None], x, x[:, None, None], np.zeros(3))
    # rows 0-2 <- 0, 1, 2; rows 3, 4, 0 <- 3, 4, 5; rows 1, 2, 3 <- 6, 7, 8
    assert buf.rewards.tolist() == [5.0, 6.0, 7.0, 8.0, 4.0]
    assert buf.obs[:, 0, 0].tolist() == buf.next_obs[:, 0, 0].tolist() == buf.rewards.tolist()
    assert buf.rewards.dtype == torch.float32 and (buf.pos, len(buf)) == (4, 5)


def test_direct_adam_step_is_torch_adam():
    """matd3's ``_adam_step`` (fused Adam's kernels called directly) leaves the weights and
    the Adam state bit for bit where ``torch.optim.Adam.step`` does."""
    from uavbench.learners.matd3 import _adam_step

    cfg = MATD3Config(actor_hidden=(8,), critic_hidden=(8, 8), critic_lr=1e-2)
    a, b = (MATD3Agent(cfg, n_agents=2, obs_dim=2, seed=0) for _ in range(2))
    x = torch.rand(2, 16, 10, generator=torch.Generator().manual_seed(0))
    for step in range(4):
        for agent, direct in ((a, False), (b, True)):
            for p in agent.critic_params:
                p.grad = None
            (agent.critic(x) ** 2 * (step + 1)).mean().backward()
            if direct:
                _adam_step(agent.critic_opt, agent.critic_params)
            else:
                agent.critic_opt.step()
    for p, q in zip(a.critic_params, b.critic_params, strict=True):
        assert torch.equal(p, q)
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(a.critic_opt.state[p][key], b.critic_opt.state[q][key])


# --------------------------------------------------------------------------- training


def test_same_seed_same_curves_and_plan(tiny):
    cfg = MATD3Config(**SMALL)
    runs = [train.train(tiny, cfg, seed=3) for _ in range(2)]
    assert _without_sps(runs[0].curves) == _without_sps(runs[1].curves)
    plans = [train.rollout(r.agent, tiny, cfg, seed=3)[0][0] for r in runs]
    np.testing.assert_array_equal(plans[0].positions, plans[1].positions)
    np.testing.assert_array_equal(plans[0].tx_power_w, plans[1].tx_power_w)
    other = train.train(tiny, cfg, seed=4)
    assert _without_sps(other.curves) != _without_sps(runs[0].curves), "seed has no effect"
    lengths = {k: len(v) for k, v in runs[0].curves.items()}
    assert set(lengths.values()) == {cfg.episodes}, lengths
    assert set(runs[0].curves) == set(train.CURVE_KEYS)
    assert runs[0].stats["updates"] == cfg.episodes * tiny.params.n_slots - cfg.learning_starts + 1


@pytest.mark.parametrize("preset", [{}, MADDPG_PRESET], ids=["matd3", "maddpg"])
def test_short_training_beats_the_untrained_policy(fast_tiny, preset):
    cfg = MATD3Config(
        episodes=30,
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
        batch_size=64,
        learning_starts=200,
        actor_lr=1e-3,
        critic_lr=1e-3,
        progress=False,
        **preset,
    )
    seed = 0
    untrained = MATD3Agent(cfg, 2, 2, seed=seed)
    before = ub.evaluate(fast_tiny, train.rollout(untrained, fast_tiny, cfg, seed=seed)[0][0])
    result = train.train(fast_tiny, cfg, seed=seed)
    after = ub.evaluate(fast_tiny, train.rollout(result.agent, fast_tiny, cfg, seed=seed)[0][0])
    assert after.mean_reward > before.mean_reward + 1.0, (
        f"mean reward {before.mean_reward:.3f} untrained -> {after.mean_reward:.3f} trained"
    )
    assert after.ee > 1.3 * before.ee, f"EE {before.ee:.4g} -> {after.ee:.4g} bit/J"
    assert after.safety_violation_slots == 0


@pytest.mark.parametrize("preset", [{}, MADDPG_PRESET], ids=["matd3", "maddpg"])
def test_resume_reproduces_the_uninterrupted_run(tiny, tmp_path, preset):
    cfg = MATD3Config(**{**SMALL, "checkpoint_every": 2, "init": "random"}, **preset)
    straight = train.train(tiny, cfg, seed=5)

    class Interrupt(Exception):
        pass

    def stop_at(episode, row):
        if episode == 2:  # after the 3rd episode; the last checkpoint holds 2: one is redone
            raise Interrupt

    ckpt = tmp_path / "run.pt"
    with pytest.raises(Interrupt):
        train.train(tiny, cfg, seed=5, checkpoint=ckpt, callback=stop_at)
    state = train.load_checkpoint(ckpt)  # weights_only=True
    assert state["episode"] == 2 and not state["finished"]
    resumed = train.train(tiny, cfg, seed=5, checkpoint=ckpt)
    assert resumed.stats["policy_source"] == "resumed"
    assert resumed.stats["train_wall_s_earlier"] == state["train_wall_s"] > 0
    assert resumed.stats["train_wall_s"] > state["train_wall_s"]
    for a, b in zip(_weights(straight.agent), _weights(resumed.agent), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert _without_sps(straight.curves) == _without_sps(resumed.curves)
    assert straight.stats["updates"] == resumed.stats["updates"]
    p1 = train.rollout(straight.agent, tiny, cfg, seed=5)[0][0]
    p2 = train.rollout(resumed.agent, tiny, cfg, seed=5)[0][0]
    np.testing.assert_array_equal(p1.positions, p2.positions)
    assert not list(tmp_path.glob("*.tmp")), "a temp checkpoint was left behind"


# --------------------------------------------------------------------------- pinned numerics

PINNED_CONFIGS = {
    "matd3": SMALL,
    "maddpg": {**SMALL, **MADDPG_PRESET},
    "matd3-strong": {**specs.STRONG_QUICK, **SMALL, "episodes": 3},
    "mean-field": {
        **SMALL,
        "episodes": 3,
        "critic": "mean_field",
        "share_actor": True,
        "random_warmup": True,
    },
}
"""Tiny trainings (on ``tiny``, seed 2) that between them take every branch of the
update: twin and single critics, per-agent and shared critics, policy delay 1 and 2,
target smoothing, the shared actor, residual actions and their penalty, reward scaling,
the terminal time limit, extra layouts (B = 4), the mean-field critic, random warm-up."""
PINNED_PLATFORM = ("2.13.0+cpu", "AVX2")
"""(torch version, CPU capability) the pinned values were computed on; elsewhere matmul
kernels may round differently, and the test is skipped."""
PINNED = {
    "matd3": ("16cb1cde7a54330d", 8511165.778406287),
    "maddpg": ("cc3f6cb2237d04a1", 8512499.074988853),
    "matd3-strong": ("e2fe4f5bdc5fb618", 8726505.975308685),
    "mean-field": ("17656657c5997692", 8623267.327417964),
}
"""(digest of the trained agent, curves and plan; the plan's EE in bit/J) of each of
:data:`PINNED_CONFIGS`, computed with the learners' code before their speed-ups (issue 30).
A change that alters a training's numbers changes these; a speed-up must not."""


def _digest(result: train.TrainResult, plan) -> str:
    """16 hex digits over every tensor of the agent's state (networks, targets, Adam
    moments and step counts, generator), the curves but ``sps`` and the plan's arrays."""
    h = hashlib.sha256()
    state = result.agent.state_dict()
    for name in ("actor", "critic", "actor_target", "critic_target"):
        for key, t in state[name].items():
            h.update(key.encode() + t.numpy().tobytes())
    for name in ("actor_opt", "critic_opt"):
        for _, moments in sorted(state[name]["state"].items()):
            for key in sorted(moments):
                h.update(key.encode() + moments[key].numpy().tobytes())
    h.update(state["generator"].numpy().tobytes())
    h.update(json.dumps(_without_sps(result.curves), sort_keys=True).encode())
    h.update(plan.positions.tobytes() + plan.tx_power_w.tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("name", sorted(PINNED_CONFIGS))
def test_training_is_bit_for_bit_the_pinned_one(tiny, name):
    """A change that only makes training faster keeps every bit of its result."""
    platform = (torch.__version__, torch.backends.cpu.get_cpu_capability())
    if platform != PINNED_PLATFORM:
        pytest.skip(f"pinned on torch {PINNED_PLATFORM}, this is {platform}")
    cfg = MATD3Config(**{**PINNED_CONFIGS[name], "progress": False, "device": "cpu"})
    result = train.train(tiny, cfg, seed=2)
    plan = train.rollout(result.agent, tiny, cfg, seed=2)[0][0]
    got = (_digest(result, plan), ub.evaluate(tiny, plan).ee)
    assert got == PINNED[name], f"{name}: {got!r} (digest, EE), pinned {PINNED[name]!r}"


# --------------------------------------------------------------------------- methods


@pytest.mark.parametrize("init", ["takm", "ckm", "preplace", "random"])
def test_every_init_through_run_method(tiny, init):
    res = ub.run_method("matd3", tiny, seed=0, budget="quick", config={"init": init, **SMALL})
    t, m = tiny.params.n_slots, 2
    assert res.plan.positions.shape == (t + 1, m, 2)
    assert res.metrics.valid, "policy actions in [0, 1] must give a valid plan"
    if init in ("takm", "ckm"):
        np.testing.assert_array_equal(
            res.plan.positions[0], ub.deploy(tiny, seed=0, clustering=init).start
        )
    stats = res.stats
    for key in (
        "wall_offline_s",
        "wall_online_s",
        "online_per_slot_s",
        "episodes",
        "env_steps",
        "updates",
        "torch_threads",
        "op_counts",
        "checkpoint",
    ):
        assert key in stats, f"stats lack {key}"
    assert stats["op_counts"]["actor_flops_per_decision"] > 0
    assert stats["init"] == init and stats["episodes"] == SMALL["episodes"]
    assert stats["env_steps"] == SMALL["episodes"] * t  # one step per slot and episode
    assert stats["updates"] <= stats["env_steps"]
    assert len(res.curves["episode"]) == SMALL["episodes"]


def test_maddpg_through_run_method(tiny):
    res = ub.run_method("maddpg", tiny, seed=1, budget="quick", config=SMALL)
    assert res.stats["op_counts"]["n_critics"] == 2  # one per agent, no twins
    assert res.metrics.valid


def test_policy_cache_and_unseen_layouts(tiny, tmp_path):
    cfg = {**SMALL, "checkpoint_dir": str(tmp_path), "train_scenario": "tiny"}
    first = ub.run_method("matd3", tiny, seed=0, budget="quick", config=cfg)
    assert first.stats["policy_source"] == "trained"
    assert len(list(tmp_path.glob("matd3-tiny-*.pt"))) == 1
    again = ub.run_method("matd3", tiny, seed=0, budget="quick", config=cfg)
    assert again.stats["policy_source"] == "cache", "a finished checkpoint must be reused"
    assert first.stats["train_wall_s_earlier"] == 0.0
    assert again.stats["train_wall_s_earlier"] == again.stats["train_wall_s"]
    assert again.stats["train_wall_s"] == first.stats["train_wall_s"]
    np.testing.assert_array_equal(first.plan.positions, again.plan.positions)
    # same policy on an unseen user layout: loaded, not retrained; starts at that layout's TAKM
    unseen = ub.load_scenario("tiny", user_seed=17)
    res = ub.run_method("matd3", unseen, seed=0, budget="quick", config=cfg)
    assert res.stats["policy_source"] == "cache" and res.stats["train_scenario"] == "tiny"
    np.testing.assert_array_equal(res.plan.positions[0], ub.deploy(unseen, seed=0).start)
    assert len(list(tmp_path.glob("*.pt"))) == 1
    # a different seed is a different policy
    other = ub.run_method("matd3", tiny, seed=1, budget="quick", config=cfg)
    assert other.stats["policy_source"] == "trained"


def test_paper_policy_on_threats_2_without_retraining(paper, tmp_path):
    cfg = {**SMALL, "episodes": 2, "checkpoint_dir": str(tmp_path), "train_scenario": "paper"}
    trained = ub.run_method("matd3", paper, seed=0, budget="quick", config=cfg)
    threats2 = ub.load_scenario("threats-2")
    res = ub.run_method(
        "matd3", threats2, seed=0, budget="quick", config=cfg, n_uavs=trained.stats["n_uavs"]
    )
    assert res.stats["policy_source"] == "cache"
    assert res.plan.n_slots == threats2.params.n_slots


def test_quick_budget_is_small():
    """The quick budget's work, by its settings (its speed is measured in
    benchmarks/bench_learners.py, never timed here; the steps and updates a budget gives
    are counted in test_every_init_through_run_method): 30 episodes, 2 x 64 networks, one
    torch thread, for both learners."""
    from uavbench.methods import get_method

    for name in ("matd3", "maddpg"):
        quick = get_method(name).resolve_budget("quick")
        assert quick.episodes == 30 and quick.torch_threads == 1
        assert quick.actor_hidden == (64, 64) and quick.critic_hidden == (64, 64)


# --------------------------------------------------------------------------- device


def test_device_auto_is_the_cpu_here_and_bit_for_bit(tiny):
    import torch

    from uavbench.learners.matd3 import MATD3Config
    from uavbench.learners.train import cache_key

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU: auto is CUDA")
    budget = {"episodes": 3, "learning_starts": 20, "batch_size": 16, "progress": False}
    auto = ub.run_method("matd3", tiny, seed=0, budget=budget)
    cpu = ub.run_method("matd3", tiny, seed=0, budget={**budget, "device": "cpu"})
    assert auto.metrics.ee == cpu.metrics.ee
    np.testing.assert_array_equal(auto.plan.positions, cpu.plan.positions)
    cfg = MATD3Config(device="auto")
    assert cfg.torch_device.type == "cpu"
    # the CPU cache key is the one written before the setting existed
    assert cache_key("matd3", tiny, 2, cfg, 0) == cache_key(
        "matd3", tiny, 2, MATD3Config(device="cpu"), 0
    )


def test_device_cuda_without_a_gpu_is_one_line_and_exit_2(tmp_path, capsys):
    import torch

    from uavbench.cli import main

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    argv = ["run", "matd3", "--scenario", "tiny", "--config", "device=cuda", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "torch sees no CUDA GPU" in err and err.count("\n") == 1
    assert (
        main(
            ["run", "matd3", "--scenario", "tiny", "--config", "device=tpu", "--out", str(tmp_path)]
        )
        == 2
    )
    assert "device must be one of auto, cpu, cuda" in capsys.readouterr().err


@pytest.mark.parametrize("time_limit, last", [("bootstrap", 0.0), ("terminal", 1.0)])
def test_time_limit_marks_the_last_slot(tiny, time_limit, last):
    """``terminal`` stores slot T's transition as terminal (no bootstrap); every other
    slot, and every slot with ``bootstrap``, is a plain step."""
    cfg = MATD3Config(**{**SMALL, "episodes": 2, "learning_starts": 10_000}, time_limit=time_limit)
    captured = []
    original = ReplayBuffer.add

    def spy(self, obs, actions, rewards, next_obs, terminations):
        captured.append(np.array(terminations, dtype=float))
        return original(self, obs, actions, rewards, next_obs, terminations)

    ReplayBuffer.add = spy
    try:
        train.train(tiny, cfg, seed=0)
    finally:
        ReplayBuffer.add = original
    flags = np.array(captured)[:, 0].reshape(2, tiny.params.n_slots)
    np.testing.assert_array_equal(flags[:, :-1], 0.0)
    np.testing.assert_array_equal(flags[:, -1], last)


def test_matd3_strong_does_not_bootstrap_past_its_clock():
    paper = specs.MATD3_STRONG.resolve_budget("paper")
    assert paper.observation == "local" and paper.time_limit == "terminal"
    assert specs.MATD3.resolve_budget("paper").time_limit == "bootstrap"


def test_time_limit_default_keeps_policy_cache_keys(tiny):
    """A setting added at its default leaves the cache key (and so every cached policy)
    as it was; ``terminal`` is a new key."""
    plain = MATD3Config(**SMALL)
    key = train.cache_key("matd3", tiny, 2, plain, 0)
    explicit = dataclasses.replace(plain, time_limit="bootstrap")
    assert train.cache_key("matd3", tiny, 2, explicit, 0) == key
    terminal = dataclasses.replace(plain, time_limit="terminal")
    assert train.cache_key("matd3", tiny, 2, terminal, 0) != key


def test_reward_scaling_from_a_single_reward_is_finite():
    loop = train._Loop(
        agent=None,
        buffer=ReplayBuffer(4, 1, 2, 3),
        noise_rng=np.random.default_rng(0),
        env=None,
        curves={},
    )
    loop.buffer.add(
        np.zeros((1, 1, 2)), np.zeros((1, 1, 3)), np.array([4.2]), np.zeros((1, 1, 2)), np.zeros(1)
    )
    batch = loop.buffer.sample(1, torch.Generator().manual_seed(0))
    scaled = train._scaled(loop, batch)
    assert torch.isfinite(scaled.rewards).all() and loop.reward_scale == (pytest.approx(4.2), 1e-8)


@pytest.mark.parametrize("init", ["preplace", "random"])
def test_layouts_need_a_deployment_start(tiny, init):
    from uavbench.env import BatchedUAVEnv
    from uavbench.settings import SettingsError

    with pytest.raises(SettingsError, match="takm or ckm"):
        MATD3Config(init=init, train_layouts=[2])
    layouts = [tiny, ub.load_scenario("tiny", user_seed=2)]
    with pytest.raises(ValueError, match="takm or ckm"):
        BatchedUAVEnv(tiny, n_envs=2, init=init, layouts=layouts)
