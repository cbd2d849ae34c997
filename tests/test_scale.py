"""City-sized problems: the city scenarios, the fast deployment search, the chunked
evaluator's memory and numbers, and the methods' up-front refusals."""

from __future__ import annotations

import dataclasses
import importlib
import tracemalloc

import numpy as np
import pytest

import uavbench as ub
from uavbench import evaluator
from uavbench.methods import Dims, SettingsError, check_memory
from uavbench.registry import get_method

deploy_mod = importlib.import_module("uavbench.deploy")  # ub.deploy is the function


@pytest.fixture(scope="module")
def city():
    return ub.load_scenario("city-20k")


def test_city_scenarios_load(city):
    assert city.n_users == 20_000 and len(city.threats) == 5
    assert city.params.area_m == (0.0, 10_000.0, 0.0, 10_000.0)
    assert city.deploy.fleet_search == "bisect"
    big = ub.load_scenario("city-100k")
    assert big.n_users == 100_000 and len(big.threats) == 5


def test_kdtree_nearest_matches_the_matrix(monkeypatch):
    rng = np.random.default_rng(0)
    pts, cents = rng.uniform(0, 1e4, (5000, 2)), rng.uniform(0, 1e4, (40, 2))
    monkeypatch.setattr(deploy_mod, "KDTREE_PAIRS", 10**12)
    want = deploy_mod._nearest(pts, cents)
    monkeypatch.setattr(deploy_mod, "KDTREE_PAIRS", 0)
    got = deploy_mod._nearest(pts, cents)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_kdtree_takm_is_the_same_clustering(monkeypatch, paper):
    want = deploy_mod.takm(paper, 4, seed=0)
    monkeypatch.setattr(deploy_mod, "KDTREE_PAIRS", 0)
    got = deploy_mod.takm(paper, 4, seed=0)
    np.testing.assert_array_equal(got.centroids, want.centroids)
    np.testing.assert_array_equal(got.labels, want.labels)
    assert got.sse == want.sse and got.iterations == want.iterations


def test_bounded_nearest_is_the_same_takm_clustering(monkeypatch, paper):
    """Hamerly's bounds skip points but give the plain k-d tree's clustering bit for bit
    (a 12 000-user scenario, above the k-d tree threshold at M = 200)."""
    big = ub.load_scenario(
        "paper", overrides={"users": {"uniform": {"count": 12_000}}, "deploy": {"restarts": 1}}
    )
    assert big.n_users * 200 > deploy_mod.KDTREE_PAIRS
    want_calls = []

    def plain(points, m):
        want_calls.append(m)
        return lambda c: deploy_mod._nearest(points, c)

    got = deploy_mod.takm(big, 200, seed=3)
    monkeypatch.setattr(deploy_mod, "_assigner", plain)
    want = deploy_mod.takm(big, 200, seed=3)
    assert want_calls  # the reference really ran the plain k-d tree
    np.testing.assert_array_equal(got.centroids, want.centroids)
    np.testing.assert_array_equal(got.labels, want.labels)
    assert got.sse == want.sse and got.iterations == want.iterations > 5


def test_bounded_nearest_skips_points_once_the_centroids_settle(monkeypatch):
    """After centimetre moves of 150 centroids, Hamerly's bounds settle almost every one of
    20 000 points: few go back to the k-d tree, and the labels are the plain ones."""
    rng = np.random.default_rng(1)
    pts, cents = rng.uniform(0, 1e4, (20_000, 2)), rng.uniform(0, 1e4, (150, 2))
    nearest = deploy_mod._BoundedNearest(pts)
    nearest(cents)
    queried = []

    class CountingTree(deploy_mod.cKDTree):
        def query(self, x, *args, **kwargs):
            queried.append(len(x))
            return super().query(x, *args, **kwargs)

    monkeypatch.setattr(deploy_mod, "cKDTree", CountingTree)
    moved = cents + rng.normal(0, 0.01, cents.shape)  # centimetre moves
    labels, d2 = nearest(moved)
    assert sum(queried) < 0.05 * len(pts), queried
    monkeypatch.undo()
    want = deploy_mod._nearest(pts, moved)
    np.testing.assert_array_equal(labels, want[0])
    np.testing.assert_array_equal(d2, want[1])


def test_kmeans_pp_draws_are_rng_choice():
    """The written-out draw equals Generator.choice with p, seed for seed."""
    rng_points = np.random.default_rng(7)
    pts = rng_points.uniform(0, 1e3, (3000, 2))
    for seed in range(5):
        got = deploy_mod._kmeans_pp(pts, 12, np.random.default_rng(seed))
        rng = np.random.default_rng(seed)
        want = [pts[rng.integers(len(pts))]]
        d2 = ((pts - want[0]) ** 2).sum(1)
        for _ in range(11):
            want.append(pts[rng.choice(len(pts), p=d2 / d2.sum())])
            d2 = np.minimum(d2, ((pts - want[-1]) ** 2).sum(1))
        np.testing.assert_array_equal(got, np.array(want))


@pytest.mark.parametrize(
    "pattern, want",
    [
        ("monotone", 37),
        ("non-monotone", None),  # any serving M whose M - 1 fails
    ],
)
def test_bisect_fleet_search(pattern, want):
    tried = []

    def serves(m):
        tried.append(m)
        return m >= 37 if pattern == "monotone" else (m >= 37 or m in (20, 21))

    found = deploy_mod._bisect_fleet(serves, 10, 200)
    assert serves(found) and not serves(found - 1)
    if want is not None:
        assert found == want
    assert len(set(tried)) < 20  # O(log M) clusterings, not 27


def test_bisect_fleet_search_fails_at_the_cap():
    assert deploy_mod._bisect_fleet(lambda m: False, 3, 12) is None


def test_bisect_and_linear_agree_on_paper(paper):
    linear = ub.deploy(paper, seed=0)
    bisect = ub.deploy(
        ub.load_scenario("paper", overrides={"deploy": {"fleet_search": "bisect"}}), seed=0
    )
    assert linear.n_uavs == bisect.n_uavs == 4
    np.testing.assert_array_equal(linear.centroids, bisect.centroids)


def test_bad_fleet_search_is_one_line():
    with pytest.raises(ub.scenario.ScenarioError, match="fleet_search must be linear or bisect"):
        ub.load_scenario("tiny", overrides={"deploy": {"fleet_search": "binary"}})


def test_user_chunked_evaluator_is_bit_for_bit(monkeypatch, paper):
    plan = ub.run_method("loiter", paper).plan
    world = ub.sim.make_world(
        ub.load_scenario("paper", overrides={"disturbances": {"activity": {}, "mobility": {}}}),
        plan.n_uavs,
        seed=1,
    )
    want = ub.evaluate(paper, plan), ub.evaluate(paper, plan, world)
    monkeypatch.setattr(evaluator, "MAX_LINKS_AT_ONCE", 1000)
    got = ub.evaluate(paper, plan), ub.evaluate(paper, plan, world)
    for a, b in zip(want, got, strict=True):
        for f in dataclasses.fields(a):
            assert np.array_equal(np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name)))


def test_evaluator_memory_is_chunked_not_t_m_k():
    """T x M x K = 20 x 64 x 100 000 links (1 GB as float64) are scored with a peak far
    below that: chunks of slots and, inside a slot, of users."""
    sc = ub.load_scenario("city-100k", overrides={"uavs": {"count": 64}, "episode": {"slots": 20}})
    rng = np.random.default_rng(0)
    start = rng.uniform(1000, 9000, (64, 2))
    plan = ub.Plan(np.broadcast_to(start, (21, 64, 2)).copy(), np.full((20, 64), 0.1))
    tracemalloc.start()
    met = ub.evaluate(sc, plan)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    full = 20 * 64 * 100_000 * 8
    assert peak < full / 4, (peak, full)
    assert met.rates_bps.shape == (20, 100_000)


@pytest.mark.parametrize("method", ["nlp", "sca"])
def test_whole_horizon_solvers_refuse_city_scale_in_one_line(method):
    dims = Dims(n_uavs=129, n_users=20_000, n_slots=100, n_threats=5, kmeans_iterations=50)
    with pytest.raises(SettingsError, match="GiB") as info:
        check_memory(get_method(method), dims, available=24 * 2**30)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("method", ["nlp", "sca"])
def test_memory_estimate_admits_the_decomposition_at_city_scale(method):
    """The whole-horizon form refuses city-20k naming block_uavs; the decomposition fits."""
    dims = Dims(n_uavs=129, n_users=20_000, n_slots=100, n_threats=5, kmeans_iterations=50)
    spec = get_method(method)
    with pytest.raises(SettingsError, match="block_uavs"):
        check_memory(spec, dims, available=24 * 2**30, settings=spec.resolve_budget("paper"))
    check_memory(spec, dims, available=24 * 2**30, settings=spec.resolve_budget({"block_uavs": 8}))


def test_cli_refuses_nlp_on_city_20k(tmp_path, capsys):
    from uavbench.cli import main

    code = main(["run", "nlp", "--scenario", "city-20k", "--n-uavs", "8", "--out", str(tmp_path)])
    err = capsys.readouterr()
    assert code != 0
    text = err.err + err.out
    assert "GiB" in text


@pytest.mark.parametrize(
    "method, config, match",
    [
        ("gpso", {}, "N_p x I x T x M x K"),
        ("matd3", {"episodes": 10_000}, "episodes x T x M x K"),
    ],
)
def test_budget_refusals_name_their_limit(city, method, config, match):
    """The paper budget of PSO on city-20k would take 2.6e13 link evaluations; a learner's
    training is bounded the same way."""
    small = ub.load_scenario("city-20k", overrides={"uavs": {"count": 8}})
    budget = "paper" if method == "gpso" else "quick"
    with pytest.raises(SettingsError, match=match) as info:
        ub.run_method(method, small, budget=budget, config=config)
    assert "\n" not in str(info.value) and "max_link_evals" in str(info.value)


def test_heuristics_run_on_city_20k():
    small = ub.load_scenario("city-20k", overrides={"uavs": {"count": 8}})
    res = ub.run_method("loiter", small)
    assert res.metrics.valid and res.plan.n_uavs == 8


@pytest.mark.slow
def test_algorithm2_fleet_of_city_20k(city):
    dep = ub.deploy(city, seed=0)
    assert dep.n_uavs == 129


# --------------------------------------------------------------------------- learners


@pytest.mark.parametrize("m", [4, 40])
def test_shared_actor_and_mean_field_critic_do_not_grow_with_m(m):
    from uavbench.learners.matd3 import MATD3Agent

    cfg = get_method("matd3").resolve_budget("quick", {"share_actor": True, "critic": "mean_field"})
    agent = MATD3Agent(cfg, n_agents=m, obs_dim=2, seed=0)
    assert agent.actor.n == 1 and agent.critic.sizes[0] == 2 * (2 + 3)
    import torch

    obs = torch.rand(5, m, 2)
    assert agent.act(obs).shape == (5, m, 3)
    from uavbench.learners.buffer import Batch

    batch = Batch(obs, torch.rand(5, m, 3), torch.rand(5), torch.rand(5, m, 2), torch.zeros(5))
    for _ in range(2):  # a critic step and an actor step
        losses = agent.update(batch)
    assert np.isfinite(losses["critic_loss"]) and np.isfinite(losses["actor_loss"])


def test_scale_options_keep_the_paper_cache_key(tiny):
    from uavbench.learners.train import cache_key

    spec = get_method("matd3")
    plain = spec.resolve_budget("quick")
    same = spec.resolve_budget("quick", {"share_actor": False, "critic": "joint"})
    shared = spec.resolve_budget("quick", {"share_actor": True})
    assert cache_key("matd3", tiny, 2, plain, 0) == cache_key("matd3", tiny, 2, same, 0)
    assert cache_key("matd3", tiny, 2, plain, 0) != cache_key("matd3", tiny, 2, shared, 0)


def test_shared_mean_field_learner_runs_and_reproduces(tiny):
    cfg = {"share_actor": True, "critic": "mean_field", "episodes": 3, "progress": False}
    a = ub.run_method("matd3", tiny, seed=1, config=cfg)
    b = ub.run_method("matd3", tiny, seed=1, config=cfg)
    np.testing.assert_array_equal(a.plan.positions, b.plan.positions)
    assert a.stats["op_counts"]["n_actors"] == 1


def test_mean_field_needs_a_shared_critic():
    with pytest.raises(SettingsError, match="critic_per_agent"):
        get_method("maddpg").resolve_budget("quick", {"critic": "mean_field"})


def test_city_jobs_spread_over_ray_like_the_local_pool(tmp_path):
    """city-20k jobs (M fixed at 8 so that a test can afford them): the heuristics, a
    small-budget GPSO and the NLP's up-front refusal give identical records on 2 local
    workers and on a local Ray instance with 2 workers."""
    pytest.importorskip("ray")
    from uavbench import store
    from uavbench.jobs import Job
    from uavbench.runner import plan_digest, record_fingerprint, run_jobs

    common = {"scenario": "city-20k", "scenario_label": "city-20k", "n_uavs": 8}
    jobs = [
        Job(experiment="scaling", method="hover", label="hover", **common),
        Job(experiment="scaling", method="loiter", label="loiter", **common),
        Job(
            experiment="scaling",
            method="gpso",
            label="gpso",
            budget={"n_particles": 2, "iterations": 1, "threads": 1},
            **common,
        ),
        Job(experiment="scaling", method="nlp", label="nlp", **common),
    ]
    quiet = {"n_workers": 2, "progress": False, "log": lambda *_: None}
    run_jobs(jobs, tmp_path / "local", **quiet)
    run_jobs(jobs, tmp_path / "ray", executor="ray", **quiet)
    local = {r.key: r for r in store.load_records(tmp_path / "local")}
    remote = {r.key: r for r in store.load_records(tmp_path / "ray")}
    assert set(local) == set(remote) and len(local) == 4
    for key, a in local.items():
        b = remote[key]
        assert a.status == b.status, key
        if not a.ok:  # the same refusal (the free memory it quotes may differ)
            assert a.error.split(" need about")[0] == b.error.split(" need about")[0], key
        if a.ok:
            assert record_fingerprint(a) == record_fingerprint(b), key
            assert plan_digest(a.path) == plan_digest(b.path)
    assert not local["scaling/nlp/city-20k/seed0"].ok
    assert "GiB" in local["scaling/nlp/city-20k/seed0"].error
