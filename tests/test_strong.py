"""``matd3-strong``'s parts: the residual action around loiter, the local observation, the
multi-layout batch, the zero-initialised residual actor, their settings and cache keys; and
the NLP's multi-start."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench.baselines.heuristics import loiter_plan
from uavbench.env import BatchedUAVEnv
from uavbench.evaluator import evaluate, score_slots
from uavbench.methods import make_problem, run_method
from uavbench.registry import get_method
from uavbench.scenario import with_user_seed
from uavbench.settings import SettingsError


def _play(env: BatchedUAVEnv, actions) -> list:
    env.reset()
    infos = []
    for a in actions:
        infos.append(env.step(a)[3])
    return infos


def test_zero_residual_flies_the_loiter_circle_at_p_max(paper):
    problem = make_problem(paper, n_uavs=4)
    env = BatchedUAVEnv(paper, deployment=problem.deployment, action="residual")
    _play(env, [np.full((1, 4, 3), 0.5)] * paper.params.n_slots)
    want = loiter_plan(problem)[0]
    np.testing.assert_allclose(env.plan(0).positions, want.positions, atol=1e-9)
    np.testing.assert_array_equal(env.plan(0).tx_power_w, want.tx_power_w)
    assert evaluate(paper, env.plan(0)).ee == pytest.approx(evaluate(paper, want).ee, rel=1e-12)


def test_residual_fractions_by_hand(tiny):
    env = BatchedUAVEnv(tiny, action="residual", residual_scale=0.5, power_residual=0.4)
    env.reset()
    m = env.n_uavs
    step = tiny.params.max_step_m
    base = env._base[0, 0]  # (M, 2) the loiter chord of slot 1
    a = np.full((1, m, 3), 0.5)
    a[0, 0] = [1.0, 0.5, 0.0]  # UAV 0: + half a step in x, the lowest power
    speed, heading, power = env.fractions(a, 0)
    move0 = base[0] + np.array([0.5 * step, 0.0])
    length = min(np.linalg.norm(move0), step)
    assert speed[0, 0] == pytest.approx(length / step)
    assert heading[0, 0] == pytest.approx(np.mod(np.arctan2(move0[1], move0[0]) / (2 * np.pi), 1))
    assert power[0, 0] == pytest.approx(0.6) and power[0, 1] == pytest.approx(1.0)
    a[0, 1, 2] = 0.25  # halfway down the power residual
    assert env.fractions(a, 0)[2][0, 1] == pytest.approx(0.8)


def test_direct_fractions_are_the_actions(tiny):
    env = BatchedUAVEnv(tiny)
    a = np.random.default_rng(0).uniform(size=(1, env.n_uavs, 3))
    for got, want in zip(env.fractions(a, 0), (a[..., 0], a[..., 1], a[..., 2]), strict=True):
        np.testing.assert_array_equal(got, want)


def test_local_observation_by_hand(two_users):
    """One UAV, no threat: position, direction and distance to the centroid, the no-threat
    defaults, the last action and the clock."""
    env = BatchedUAVEnv(two_users, observation="local")
    obs = env.reset()
    assert obs.shape == (1, 1, 12)
    x0, x1, y0, y1 = two_users.params.area_m
    c = env.deployment.centroids[0]
    pos = c + np.array([30.0, -40.0])
    o = env.observation_of(pos[None, None], np.array([[[0.1, 0.2, 0.3]]]), 25)[0, 0]
    np.testing.assert_allclose(
        o[:2], [(pos[0] - x0) / (x1 - x0), (pos[1] - y0) / (y1 - y0)], rtol=1e-6
    )
    np.testing.assert_allclose(o[2:4], [-0.6, 0.8], rtol=1e-6)
    assert o[4] == pytest.approx(50.0 / max(x1 - x0, y1 - y0), rel=1e-6)
    np.testing.assert_array_equal(o[5:8], [1.0, 0.0, 0.0])  # no threat
    np.testing.assert_allclose(o[8:11], [0.1, 0.2, 0.3], rtol=1e-6)
    assert o[11] == pytest.approx(25 / two_users.params.n_slots)
    np.testing.assert_array_equal(obs[0, 0, 2:5], [0.0, 0.0, 0.0])  # at the centroid
    np.testing.assert_array_equal(obs[0, 0, 8:], [0.5, 0.5, 0.5, 0.0])


def test_local_threat_features_by_hand(paper):
    env = BatchedUAVEnv(paper, n_uavs=4, observation="local")
    env.reset()
    centre, keep_out = paper.threat_centers_m[0], paper.keep_out_radii_m[0]
    pos = centre + np.array([0.0, keep_out + 20.0])  # 20 m north of threat 0's edge
    o = env.observation_of(np.broadcast_to(pos, (1, 4, 2)))[0, 0]
    assert o[5] == pytest.approx(20.0 / 4000.0, rel=1e-5)
    np.testing.assert_allclose(o[6:8], [0.0, 1.0], atol=1e-6)
    assert (o >= env.observation_low).all() and (o <= env.observation_high).all()


def test_local_observation_sees_a_pop_up_threat_once_it_is_in_force(paper):
    """The nearest keep-out of the local observation is taken over the threats in force:
    the closed-loop controller passes the slot's (a pop-up threat among them), and the
    environment's own observation under a pop-up world uses the next slot's."""
    from uavbench.scenario import with_disturbances

    env = BatchedUAVEnv(paper, n_uavs=4, observation="local")
    env.reset()
    pos = env.pos.copy()
    near = pos[0, 0] + np.array([0.0, 60.0])  # 60 m north of UAV 0, radius 10 m + d_safe
    keep = 10.0 + paper.params.d_safe_m
    in_force = (np.vstack([paper.threat_centers_m, near]), np.append(paper.keep_out_radii_m, keep))
    plain, seen = env.observation_of(pos), env.observation_of(pos, threats=in_force)
    assert seen[0, 0, 5] == pytest.approx((60.0 - keep) / 4000.0, rel=1e-5)
    np.testing.assert_allclose(seen[0, 0, 6:8], [0.0, -1.0], atol=1e-6)  # away from it: south
    np.testing.assert_array_equal(plain[0, 1:], seen[0, 1:])  # the others: as before
    scenario_threats = (paper.threat_centers_m, paper.keep_out_radii_m)
    np.testing.assert_array_equal(plain, env.observation_of(pos, threats=scenario_threats))

    popup = {"popup_threat": {"center": near.tolist(), "radius_m": 10, "slot": 2}}
    windy = with_disturbances(paper, popup)
    env = BatchedUAVEnv(windy, n_uavs=4, observation="local", seed=0)
    first = env.reset()  # deciding slot 1: the threat is not there yet
    hover = np.zeros((1, 4, 3))
    np.testing.assert_array_equal(first[0, 0, 5:8], plain[0, 0, 5:8])
    second, *_ = env.step(hover)  # deciding slot 2: it is
    assert second[0, 0, 5] == pytest.approx((60.0 - keep) / 4000.0, rel=1e-5)


def test_layouts_play_each_layout_like_its_own_env(paper):
    """A batch of two layouts scores each episode exactly as a one-layout environment of
    that layout does (its users, its deployment, its loiter base)."""
    other = with_user_seed(paper, 2)
    both = BatchedUAVEnv(
        paper, n_envs=2, n_uavs=4, layouts=[paper, other], action="residual", observation="local"
    )
    alone = [
        BatchedUAVEnv(sc, n_uavs=4, action="residual", observation="local") for sc in (paper, other)
    ]
    rng = np.random.default_rng(3)
    acts = [rng.uniform(size=(2, 4, 3)) for _ in range(6)]
    obs = both.reset()
    singles = [e.reset() for e in alone]
    for i in range(2):
        np.testing.assert_array_equal(obs[i], singles[i][0])
    for a in acts:
        obs, rew, _, _ = both.step(a)
        for i, env in enumerate(alone):
            o, r, _, _ = env.step(a[i : i + 1])
            np.testing.assert_array_equal(obs[i], o[0])
            assert rew[i] == r[0]


def test_layouts_must_differ_only_in_their_users(paper, tiny):
    with pytest.raises(ValueError, match="differs from"):
        BatchedUAVEnv(paper, n_envs=2, n_uavs=4, layouts=[paper, tiny])
    with pytest.raises(ValueError, match="layouts for n_envs"):
        BatchedUAVEnv(paper, n_envs=3, n_uavs=4, layouts=[paper, with_user_seed(paper, 2)])


def test_user_seed_layout_is_the_file_with_that_seed(paper):
    assert with_user_seed(paper, 4).hash == ub.load_scenario("paper", user_seed=4).hash


@pytest.mark.parametrize(
    "config, match",
    [
        ({"action": "residual", "init": "random"}, "init must be takm or ckm"),
        ({"action": "sideways"}, "action"),
        ({"train_layouts": [1, -2]}, "train_layouts"),
        ({"train_layouts": [2], "train_disturbances": {"gps": {"sigma_m": 1}}}, "combined"),
        ({"residual_penalty": -1.0}, "residual_penalty"),
        ({"observation": "global"}, "observation"),
    ],
)
def test_bad_strong_settings_are_one_line_errors(config, match):
    with pytest.raises(SettingsError, match=match):
        get_method("matd3").resolve_budget("quick", config)


def test_paper_cache_keys_are_unchanged(tiny):
    """The new options at their defaults leave the keys of existing policy caches alone
    (the literals are the keys before the options existed)."""
    from uavbench.learners.matd3 import MATD3Config
    from uavbench.learners.train import cache_key

    assert cache_key("matd3", tiny, 2, MATD3Config(), 0) == "1c82c0f6d78e4f9f"
    assert cache_key("maddpg", tiny, 2, MATD3Config(), 3) == "afa29898a1900135"
    cfg = MATD3Config(episodes=3, actor_lr=1e-4)
    assert cache_key("matd3", tiny, 2, cfg, 0) == "80a3e6b55ad6fc4a"
    strong = get_method("matd3-strong").resolve_budget("paper")
    other = get_method("matd3-strong").resolve_budget("paper", {"residual_scale": 0.1})
    assert cache_key("matd3", tiny, 2, strong, 0) != cache_key("matd3", tiny, 2, other, 0)
    direct = MATD3Config(residual_scale=0.1)  # a residual size without residual actions
    assert cache_key("matd3", tiny, 2, direct, 0) == cache_key("matd3", tiny, 2, MATD3Config(), 0)


def test_strong_actor_starts_at_the_zero_residual(paper):
    from uavbench.learners.matd3 import MATD3Agent

    cfg = get_method("matd3-strong").resolve_budget("paper")
    agent = MATD3Agent(cfg, 4, 12, seed=0)
    obs = torch.rand(5, 4, 12)
    assert torch.equal(agent.act(obs), torch.full((5, 4, 3), 0.5))


def test_residual_penalty_pulls_the_actor_to_the_base():
    """With a huge penalty the actor step moves mu towards 0.5 whatever the critic says."""
    from uavbench.learners.buffer import Batch
    from uavbench.learners.matd3 import MATD3Agent, MATD3Config

    def drift(penalty):
        cfg = MATD3Config(
            actor_hidden=(16,),
            critic_hidden=(16,),
            batch_size=32,
            policy_delay=1,
            actor_lr=1e-2,
            residual_penalty=penalty,
            device="cpu",
        )
        agent = MATD3Agent(cfg, 2, 3, seed=1)
        g = torch.Generator().manual_seed(0)
        obs = torch.rand(32, 2, 3, generator=g)
        batch = Batch(
            obs,
            torch.rand(32, 2, 3, generator=g),
            torch.rand(32, generator=g),
            obs,
            torch.zeros(32),
        )
        for _ in range(50):
            agent.update(batch)
        return float((agent.act(obs) - 0.5).abs().mean())

    assert drift(1e4) < 0.5 * drift(0.0)


def test_strong_trains_on_several_layouts_and_flies_in_closed_loop(tiny, tmp_path):
    """The strong variant end to end on tiny: training on two layouts at once (the curves
    average them), a feasible-shaped plan, and the same plan in a calm closed loop."""
    cfg = {
        "episodes": 2,
        "learning_starts": 20,
        "batch_size": 16,
        "progress": False,
        "train_layouts": [5],
    }
    res = run_method("matd3-strong", tiny, seed=0, config=cfg, work_dir=tmp_path)
    assert len(res.curves["ee"]) == 2 and res.stats["env_steps"] == 2 * tiny.params.n_slots
    from uavbench.closedloop import run_closed_loop

    loop = run_closed_loop(
        "matd3-strong", tiny, seed=0, controller="replan", config=cfg, work_dir=tmp_path
    )
    assert loop.stats["policy_source"] == "cache"
    np.testing.assert_allclose(loop.plan.positions, res.plan.positions, atol=1e-6)
    np.testing.assert_allclose(loop.plan.tx_power_w, res.plan.tx_power_w, atol=1e-9)


def test_layout_batch_scores_with_the_evaluator(paper):
    """The batch's per-slot world is each episode's users: score_slots with them equals
    scoring each layout on its own."""
    other = with_user_seed(paper, 3)
    env = BatchedUAVEnv(paper, n_envs=2, n_uavs=4, layouts=[paper, other])
    env.reset()
    prev = env.pos.copy()
    pos = prev + 1.0
    power = np.full((2, 4), paper.params.p_max_w)
    both = score_slots(paper, pos, prev, power, env._slot_world(0))
    for i, sc in enumerate((paper, other)):
        one = score_slots(sc, pos[i : i + 1], prev[i : i + 1], power[i : i + 1])
        assert both.ee[i] == one.ee[0] and both.coverage[i] == one.coverage[0]


def test_nlp_multi_start_keeps_the_best_start(tiny):
    one = run_method("nlp", tiny, budget="quick", config={"max_iter": 15})
    two = run_method("nlp", tiny, budget="quick", config={"max_iter": 15, "n_starts": 2})
    assert two.metrics.ee >= one.metrics.ee
    assert [r["start"] for r in two.stats["rounds"]] == [0, 1]
    assert two.stats["rounds"][0]["objective"] == one.stats["rounds"][0]["objective"]


def test_pettingzoo_api_with_local_observation_and_residual_actions(tiny):
    from pettingzoo.test import parallel_api_test

    env = ub.parallel_env(tiny, seed=0, observation="local", action="residual")
    parallel_api_test(env, num_cycles=200)


def test_safe_step_fraction_by_hand():
    from uavbench.geometry import safe_step_fraction

    area = (-100.0, 100.0, -100.0, 100.0)
    start, east = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    disc = (np.array([[8.0, 0.0]]), np.array([3.0]))
    assert safe_step_fraction(start, east, *disc, area) == pytest.approx(0.5)  # enters at x = 5
    assert safe_step_fraction(start, east, [[8.0, 5.0]], [3.0], area) == 1.0  # passes by
    assert safe_step_fraction(start, -east, *disc, area) == 1.0  # flies away
    assert safe_step_fraction([95.0, 0.0], east, np.zeros((0, 2)), [], area) == pytest.approx(0.5)
    inside = np.array([7.0, 0.0])  # 1 m inside the disc: deeper is refused, out is kept
    assert safe_step_fraction(inside, east * 0.1, *disc, area) == 0.0
    assert safe_step_fraction(inside, -east * 0.1, *disc, area) == 1.0


@given(
    start=st.tuples(st.floats(-90, 90), st.floats(-90, 90)),
    move=st.tuples(st.floats(-30, 30), st.floats(-30, 30)),
)
@settings(max_examples=200, deadline=None)
def test_shielded_segment_stays_safe(start, move):
    """From a safe start every point of the shortened move is outside both discs and in
    the area."""
    from uavbench.geometry import inside_area, outside_threats, safe_step_fraction

    area = (-100.0, 100.0, -100.0, 100.0)
    centres, radii = np.array([[0.0, 0.0], [40.0, 30.0]]), np.array([20.0, 10.0])
    p, m = np.array(start), np.array(move)
    assume(outside_threats(p, centres, radii).all())
    s = safe_step_fraction(p, m, centres, radii, area)
    assert 0.0 <= s <= 1.0
    points = p + np.linspace(0.0, float(s), 50)[:, None] * m
    assert outside_threats(points, centres, radii, 1e-6).all()
    assert inside_area(points, area, 1e-6).all()


def test_shield_of_a_subnormal_move_is_whole_and_silent():
    """A move of 1e-310 m overflows (room / move) to inf: the step is kept whole, and no
    RuntimeWarning reaches the user."""
    import warnings

    from uavbench.geometry import safe_step_fraction

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = safe_step_fraction(
            np.zeros(2),
            np.array([1e-310, -1e-310]),
            np.array([[50.0, 0.0]]),
            np.array([10.0]),
            (-100.0, 100.0, -100.0, 100.0),
        )
    assert s == 1.0


def test_shield_keeps_a_uav_flying_at_a_threat_out_of_it(paper):
    """Direct actions that fly the UAV nearest a keep-out edge (2.45 m away) straight at
    that threat's centre: unsafe slots without the shield, none with it (the move stops
    at the edge)."""
    problem = make_problem(paper, n_uavs=4)
    start = problem.deployment.start
    centres = paper.threat_centers_m
    gap = np.linalg.norm(start[:, None] - centres, axis=-1) - paper.keep_out_radii_m
    uav, threat = np.unravel_index(gap.argmin(), gap.shape)
    to_threat = centres[threat] - start[uav]
    a = np.full((1, 4, 3), 0.5)
    a[0, :, 0] = 0.0  # the others hover
    a[0, uav] = [1.0, np.mod(np.arctan2(to_threat[1], to_threat[0]) / (2 * np.pi), 1.0), 1.0]
    for shield, unsafe in ((False, True), (True, False)):
        env = BatchedUAVEnv(paper, deployment=problem.deployment, shield=shield)
        infos = _play(env, [a] * 10)
        assert any(i["threat"][0] for i in infos) is unsafe
    edge = np.linalg.norm(env.plan(0).positions[-1, uav] - centres[threat])
    assert edge == pytest.approx(paper.keep_out_radii_m[threat], abs=1e-6)


def test_shielded_zero_residual_is_still_loiter(paper):
    """Loiter is safe, so the shield leaves the zero residual's plan bit for bit alone."""
    problem = make_problem(paper, n_uavs=4)
    plain = BatchedUAVEnv(paper, deployment=problem.deployment, action="residual")
    shielded = BatchedUAVEnv(paper, deployment=problem.deployment, action="residual", shield=True)
    zero = [np.full((1, 4, 3), 0.5)] * paper.params.n_slots
    _play(plain, zero)
    _play(shielded, zero)
    np.testing.assert_array_equal(shielded.plan(0).positions, plain.plan(0).positions)


def test_strong_uses_the_shield_and_the_paper_does_not():
    assert get_method("matd3-strong").resolve_budget("paper").shield is True
    assert get_method("matd3").resolve_budget("paper").shield is False


def test_shield_knows_a_pop_up_threat_from_its_slot(paper):
    """A pop-up threat 40 m east of a UAV flying east: without the shield the UAV flies
    into its margin, with it the UAV stops at the edge; a threat that pops up only later
    does not stop it (the shield knows the threats in force)."""
    problem = make_problem(paper, n_uavs=4)
    start = problem.deployment.start
    popup = {"center": [float(start[0, 0]) + 40.0, float(start[0, 1])], "radius_m": 5, "slot": 3}
    world = ub.load_scenario("paper", overrides={"disturbances": {"popup_threat": popup}})
    a = np.full((1, 4, 3), 0.5)
    a[0, :, 0] = 0.0  # the others hover
    a[0, 0] = [1.0, 0.0, 1.0]  # UAV 0 east at V_max
    for shield, unsafe in ((False, True), (True, False)):
        env = BatchedUAVEnv(world, deployment=problem.deployment, shield=shield, seed=0)
        infos = _play(env, [a] * 12)
        assert any(i["threat"][0] for i in infos) is unsafe
    x = env.plan(0).positions[:, 0, 0] - start[0, 0]
    keep_out = 5 + paper.params.d_safe_m
    assert x[-1] == pytest.approx(40.0 - keep_out, abs=1e-6)  # stopped at the edge
    later = {**popup, "center": [float(start[0, 0]) + 10.0, float(start[0, 1])], "slot": 50}
    world = ub.load_scenario("paper", overrides={"disturbances": {"popup_threat": later}})
    env = BatchedUAVEnv(world, deployment=problem.deployment, shield=True, seed=0)
    _play(env, [a] * 12)  # the threat is not in force before slot 50: the UAV flies on
    assert env.plan(0).positions[-1, 0, 0] - start[0, 0] == pytest.approx(36.0)
