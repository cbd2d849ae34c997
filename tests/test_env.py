"""The multi-agent environment: PettingZoo's own tests, eq. 22 rewards, literal actions."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

import uavbench as ub  # noqa: E402
from uavbench.env import (  # noqa: E402
    INFO_KEYS,
    INITS,
    BatchedUAVEnv,
    plan_from_episode,
    preplace_positions,
    start_positions,
)


def _safety(scenario, positions):
    """Evaluator safety flags of (N, M, 2) positions (scored as hovering slots)."""
    pos = np.asarray(positions, dtype=float)
    s = ub.slot_metrics(scenario, pos, pos, np.ones(pos.shape[:2]))
    return s.collision | s.threat | s.bounds


@pytest.mark.parametrize("observation", ["own", "rich"])
@pytest.mark.parametrize("init", INITS)
def test_pettingzoo_api(tiny, init, observation):
    env = ub.parallel_env(tiny, seed=0, init=init, observation=observation)
    parallel_api_test(env, num_cycles=1000)


@pytest.mark.parametrize("observation", ["own", "rich"])
def test_pettingzoo_seed(tiny, observation):
    # random starts draw from the env's generator, so the seed matters here
    parallel_seed_test(
        lambda: ub.parallel_env(tiny, seed=0, init="random", observation=observation)
    )


def test_actions_for_missing_or_unknown_agents_are_refused(tiny):
    env = ub.parallel_env(tiny, seed=0)
    env.reset(seed=0)
    act = {a: np.full(3, 0.5, np.float32) for a in env.agents}
    with pytest.raises(ValueError, match=r"missing actions for \['uav_1'\]"):
        env.step({"uav_0": act["uav_0"]})
    with pytest.raises(ValueError, match=r"actions for unknown agents \['uav_9'\]"):
        env.step({**act, "uav_9": act["uav_0"]})


def test_agents_spaces_and_truncation(tiny):
    env = ub.parallel_env(tiny, seed=0)
    assert env.possible_agents == ["uav_0", "uav_1"]
    obs, infos = env.reset(seed=3)
    assert set(obs) == set(env.possible_agents) and set(infos) == set(env.possible_agents)
    space = env.action_space("uav_0")
    assert space.shape == (3,) and space.dtype == np.float32
    assert (space.low == 0).all() and (space.high == 1).all()
    t = tiny.params.n_slots
    for k in range(t):
        assert env.agents, f"agents left after {k} of {t} slots"
        out = env.step({a: np.full(3, 0.5, np.float32) for a in env.agents})
        assert not any(out[2].values()), "the task has no terminations"
        assert all(out[3].values()) == (k == t - 1), f"truncation at slot {k + 1} of {t}"
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step({})


def test_reward_is_eq22_and_info_carries_the_slot(tiny):
    env = ub.parallel_env(tiny, seed=1, init="random")
    obs, _ = env.reset(seed=1)
    start = env.env.pos[0].copy()
    rng = np.random.default_rng(0)
    positions, powers, rewards = [start], [], []
    p = tiny.params
    while env.agents:
        actions = {a: rng.uniform(size=3).astype(np.float32) for a in env.agents}
        obs, rew, _, _, info = env.step(actions)
        i0 = info["uav_0"]
        assert all(r == rew["uav_0"] for r in rew.values()), "reward differs between agents"
        for a in env.possible_agents:
            np.testing.assert_array_equal(info[a]["positions"], i0["positions"])
        expect = ub.reward_eq22(
            i0["ee"], i0["coverage"], i0["collision"] or i0["threat"] or i0["bounds"], p
        )
        assert rew["uav_0"] == pytest.approx(float(expect), rel=1e-12, abs=1e-12), (
            f"slot {i0['slot']}: reward {rew['uav_0']} != eq. 22 {expect}"
        )
        for m, a in enumerate(env.possible_agents):
            np.testing.assert_allclose(i0["tx_power_w"][m], float(actions[a][2]) * p.p_max_w)
            np.testing.assert_allclose(
                i0["speeds_mps"][m], float(actions[a][0]) * p.v_max_mps, rtol=1e-9, atol=1e-9
            )
        assert set(i0) == set(INFO_KEYS), sorted(i0)
        positions.append(i0["positions"])
        powers.append(i0["tx_power_w"])
        rewards.append(rew["uav_0"])
    plan = plan_from_episode(positions, powers)
    np.testing.assert_array_equal(plan.positions, env.plan().positions)
    np.testing.assert_array_equal(plan.tx_power_w, env.plan().tx_power_w)
    metrics = ub.evaluate(tiny, plan)
    np.testing.assert_allclose(metrics.reward_per_slot, rewards, rtol=1e-12, atol=1e-12)
    assert metrics.dynamics_violations == 0, "actions in [0, 1] must give a valid plan"


def test_action_semantics(tiny):
    env = BatchedUAVEnv(tiny, n_envs=1)
    env.reset()
    start = env.pos.copy()
    p = tiny.params
    # UAV 0: full speed east at full power; UAV 1: a quarter of V_max north (heading 1/4 turn)
    a = np.array([[[1.0, 0.0, 1.0], [0.25, 0.25, 0.0]]])
    _, _, _, info = env.step(a)
    np.testing.assert_allclose(env.pos[0, 0] - start[0, 0], [p.max_step_m, 0.0], atol=1e-12)
    np.testing.assert_allclose(env.pos[0, 1] - start[0, 1], [0.0, 0.25 * p.max_step_m], atol=1e-12)
    np.testing.assert_allclose(info["tx_power_w"][0], [p.p_max_w, 0.0])


def test_no_silent_repair_uav_may_leave_the_area(two_users):
    # one UAV at (500, 900) of a 1 km area; flying north at V_max leaves the area
    env = BatchedUAVEnv(two_users, start=[[500.0, 990.0]])
    env.reset()
    flags = []
    for _ in range(two_users.params.n_slots):
        _, _, _, info = env.step(np.array([[[1.0, 0.25, 1.0]]]))
        flags.append(bool(info["bounds"][0]))
    assert env.pos[0, 0, 1] > 1000.0, f"UAV was held inside the area: y = {env.pos[0, 0, 1]}"
    assert any(flags), "leaving the area must raise the bounds flag"


@pytest.mark.parametrize("bad", [np.nan, -0.01, 1.01, np.inf])
def test_bad_actions_raise(tiny, bad):
    env = ub.parallel_env(tiny, seed=0)
    env.reset()
    actions = {a: np.full(3, 0.5, np.float32) for a in env.agents}
    actions["uav_1"] = np.array([0.5, bad, 0.5], dtype=np.float32)
    with pytest.raises(ValueError, match="finite|\\[0, 1\\]"):
        env.step(actions)
    benv = BatchedUAVEnv(tiny)
    benv.reset()
    with pytest.raises(ValueError):
        benv.step(np.full((1, 2, 3), bad))
    with pytest.raises(ValueError, match="shape"):
        benv.step(np.full((1, 2, 2), 0.5))


def test_missing_agent_action_raises(tiny):
    env = ub.parallel_env(tiny, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="missing"):
        env.step({"uav_0": np.full(3, 0.5, np.float32)})


@pytest.mark.parametrize("observation", ["own", "rich"])
def test_observations_stay_in_their_space(tiny, observation):
    env = ub.parallel_env(tiny, seed=2, init="random", observation=observation)
    space = env.observation_space("uav_0")
    rng = np.random.default_rng(1)
    for episode in range(3):
        obs, _ = env.reset()
        while env.agents:
            for a, o in obs.items():
                assert o.dtype == np.float32 and space.contains(o), (
                    f"episode {episode}: {a} observation {o} outside {space}"
                )
            # extreme actions: full speed, so the UAVs reach the bounds' corners
            obs, *_ = env.step(
                {a: np.array([1.0, rng.uniform(), 1.0], np.float32) for a in env.agents}
            )


def test_own_observation_is_normalised_position(tiny):
    env = BatchedUAVEnv(tiny)
    obs = env.reset()
    x0, x1, y0, y1 = tiny.params.area_m
    np.testing.assert_allclose(obs[0], (env.pos[0] - [x0, y0]) / [x1 - x0, y1 - y0], rtol=1e-6)


def test_rich_observation_layout(tiny):
    env = BatchedUAVEnv(tiny, observation="rich", density_grid=3)
    obs = env.reset()[0]
    m, n = env.n_uavs, len(tiny.threats)
    assert obs.shape == (m, 2 * m + 3 * n + 9 + 1)
    own = obs[:, :2]
    np.testing.assert_allclose(obs[0, 2:4], own[1] - own[0], atol=1e-6)  # other UAV, relative
    thr = obs[0, 4:7]
    c = np.array(tiny.threats[0].center) / 1000.0
    np.testing.assert_allclose(thr[:2], c - own[0], atol=1e-6)
    assert thr[2] == pytest.approx((tiny.threats[0].radius_m + tiny.params.d_safe_m) / 1000.0)
    density = obs[0, 7:16]
    assert density.sum() == pytest.approx(1.0) and (obs[1, 7:16] == density).all()
    assert obs[:, -1].sum() == pytest.approx(1.0), "nearest-user shares must sum to 1"


def test_batched_env_equals_single_envs(tiny):
    rng = np.random.default_rng(5)
    b = 3
    batched = BatchedUAVEnv(tiny, n_envs=b, observation="rich")
    singles = [BatchedUAVEnv(tiny, n_envs=1, observation="rich") for _ in range(b)]
    obs = batched.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(env.reset()[0], obs[i])
    for _ in range(tiny.params.n_slots):
        a = rng.uniform(size=(b, 2, 3))
        obs, rew, done, _ = batched.step(a)
        for i, env in enumerate(singles):
            o, r, d, _ = env.step(a[i : i + 1])
            np.testing.assert_allclose(obs[i], o[0], rtol=1e-6)
            np.testing.assert_allclose(rew[i], r[0], rtol=1e-12)
    assert done.all()
    for i, env in enumerate(singles):
        np.testing.assert_allclose(batched.plan(i).positions, env.plan().positions)


def test_init_variants(tiny, paper):
    p = tiny.params
    dep = ub.deploy(tiny, seed=0)
    np.testing.assert_array_equal(start_positions(tiny, "takm", 2)[0], dep.start)
    ckm = ub.deploy(tiny, seed=0, clustering="ckm")
    np.testing.assert_array_equal(start_positions(tiny, "ckm", 2)[0], ckm.start)
    # preplace: clustering-free and safe, the same for another user layout
    for sc in (tiny, paper):
        m = 2 if sc is tiny else 4
        pre = preplace_positions(sc, m)
        assert not _safety(sc, pre[None]).any(), f"{sc.name}: unsafe pre-placement {pre}"
    other_users = ub.load_scenario("tiny", user_seed=11)
    np.testing.assert_array_equal(preplace_positions(tiny, 2), preplace_positions(other_users, 2))
    # random: fresh, safe and seeded
    env = BatchedUAVEnv(tiny, init="random", seed=4)
    starts = [env.reset()[0] for _ in range(5)]
    assert len({s.tobytes() for s in starts}) == 5, "random starts repeat"
    again = BatchedUAVEnv(tiny, init="random", seed=4)
    np.testing.assert_array_equal(again.reset()[0], starts[0])
    many = start_positions(tiny, "random", 2, np.random.default_rng(0), n=200)
    assert not _safety(tiny, many).any(), "a random start violates safety"
    assert many.min() >= 0 and many.max() <= 1000 and p.d_min_m > 0


def test_fleet_size_defaults_to_the_deployment(paper):
    env = ub.parallel_env(paper, seed=0)
    assert len(env.possible_agents) == ub.deploy(paper, seed=0).n_uavs == 4
    assert len(ub.parallel_env(paper, n_uavs=5).possible_agents) == 5


def test_step_before_reset_and_unknown_options(tiny):
    env = BatchedUAVEnv(tiny)
    with pytest.raises(RuntimeError):
        env.step(np.full((1, 2, 3), 0.5))
    with pytest.raises(ValueError, match="init"):
        BatchedUAVEnv(tiny, init="kmeans")
    with pytest.raises(ValueError, match="observation"):
        BatchedUAVEnv(tiny, observation="image")
    with pytest.raises(TypeError):
        ub.parallel_env(tiny, colour="red")
