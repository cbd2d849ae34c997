"""Certified EE upper bounds (uavbench/bounds.py): never below a plan they cover, exact-ish
where brute force knows the optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench import bounds
from uavbench.channel import gain_from_sq_distance
from uavbench.energy import min_propulsion_power_w


@pytest.fixture(scope="module")
def tiny_bounds(tiny):
    return bounds.ee_upper_bounds(tiny, ub.deploy(tiny))


def test_single_user_bound_by_hand(tiny):
    p = tiny.params
    g0 = float(gain_from_sq_distance(0.0, p))
    p_min = min_propulsion_power_w(p)
    powers = np.linspace(1e-6, p.p_max_w, 200_001)
    ratio = p.bandwidth_hz * np.log2(1 + g0 * powers / p.noise_w) / (powers + p_min)
    value = bounds.single_user_bound(tiny).value
    # rounded outwards by RATE_RTOL, with powers up to the evaluator's P_max + POWER_TOL_W
    assert value == pytest.approx(ratio.max(), rel=3 * bounds.RATE_RTOL), (value, ratio.max())
    assert value >= ratio.max()


def test_kinds_are_ordered(tiny_bounds):
    single, static, reach = (tiny_bounds[k].value for k in bounds.KINDS)
    assert reach <= static * (1 + 1e-12) <= single, (reach, static, single)


@pytest.mark.parametrize("name", ub.methods())
def test_bound_is_above_every_method_it_covers(tiny, tiny_bounds, name):
    res = ub.run_method(name, tiny, seed=0, budget="quick")
    for kind, bound in tiny_bounds.items():
        if bounds.covers(bound, res.plan, res.metrics):
            assert res.metrics.ee <= bound.value, f"{name} {res.metrics.ee:.6g} > {kind} bound"
    assert res.metrics.ee <= tiny_bounds["single-user"].value


def test_bound_is_above_random_feasible_plans(tiny, tiny_bounds):
    """Random walks from the deployment at powers above the floor: every feasible one is
    covered and below the reachable bound."""
    p, dep = tiny.params, ub.deploy(tiny)
    rng = np.random.default_rng(0)
    floor = tiny_bounds["reachable"].details["power_floor_w"]
    covered = 0
    for _ in range(40):
        moves = rng.uniform(0, p.max_step_m, (p.n_slots, dep.n_uavs, 1)) * _unit(
            rng.uniform(0, 2 * np.pi, (p.n_slots, dep.n_uavs))
        )
        pos = np.concatenate([dep.start[None], dep.start + np.cumsum(moves, axis=0)])
        power = rng.uniform(floor, p.p_max_w, (p.n_slots, dep.n_uavs))
        plan = ub.Plan(positions=pos, tx_power_w=power)
        met = ub.evaluate(tiny, plan)
        if bounds.covers(tiny_bounds["reachable"], plan, met):
            covered += 1
            assert met.ee <= tiny_bounds["reachable"].value
    assert covered >= 20, f"only {covered} of 40 random plans were feasible"


def _unit(angle):
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def test_covers_needs_feasibility_floor_and_start(tiny, tiny_bounds):
    res = ub.run_method("loiter", tiny)
    reach = tiny_bounds["reachable"]
    assert bounds.covers(reach, res.plan, res.metrics)
    quiet = ub.Plan(positions=res.plan.positions, tx_power_w=res.plan.tx_power_w * 0.01)
    assert not bounds.covers(reach, quiet, ub.evaluate(tiny, quiet))
    moved = ub.Plan(positions=res.plan.positions + 1.0, tx_power_w=res.plan.tx_power_w)
    assert not bounds.covers(reach, moved, ub.evaluate(tiny, moved))
    assert bounds.covers(tiny_bounds["single-user"], quiet, ub.evaluate(tiny, quiet))


def _micro(n_uavs: int, users: list, slots: int = 1):
    return ub.load_scenario(
        "tiny",
        overrides={
            "users": {"hotspots": [], "trapped": {"count": 0}, "points": users},
            "threats": [],
            "uavs": {"count": n_uavs},
            "episode": {"slots": slots},
        },
    )


@pytest.mark.parametrize(
    "users, n_uavs",
    [
        ([[480.0, 500.0], [520.0, 510.0], [500.0, 540.0]], 1),
        ([[200.0, 200.0], [230.0, 210.0], [800.0, 800.0], [790.0, 760.0], [500.0, 520.0]], 2),
    ],
)
def test_bound_against_brute_force_on_one_slot(users, n_uavs):
    """One slot, reach V_max dt = 3 m: a fine search over positions and powers finds the
    optimum; the bound is above it and close to it."""
    sc = _micro(n_uavs, users)
    dep = ub.deploy(sc)
    p = sc.params
    b = bounds.ee_upper_bound(sc, dep, "reachable")
    floor = b.details["power_floor_w"]
    r = np.linspace(0.0, p.max_step_m, 7)
    a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    offsets = np.concatenate([[[0.0, 0.0]], (r[1:, None, None] * _unit(a)[None]).reshape(-1, 2)])
    powers = np.linspace(floor, p.p_max_w, 48 if n_uavs == 1 else 12)
    best = -math.inf
    grids = np.meshgrid(
        *([np.arange(len(offsets))] * n_uavs + [np.arange(len(powers))] * n_uavs), indexing="ij"
    )
    idx = np.stack([g.ravel() for g in grids], axis=1)
    for chunk in np.array_split(idx, max(1, len(idx) // 20000)):
        pos = dep.start[None] + offsets[chunk[:, :n_uavs]]
        pw = powers[chunk[:, n_uavs:]]
        prev = np.broadcast_to(dep.start, pos.shape)
        s = ub.slot_metrics(sc, pos, prev, pw)
        ok = (s.n_covered == sc.n_users) & ~s.safety
        if ok.any():
            best = max(best, float(s.ee[ok].max()))
    assert np.isfinite(best)
    assert b.value >= best, (b.value, best)
    assert b.value <= best * 1.02, (
        f"bound {b.value:.6g} is {b.value / best - 1:.2%} above {best:.6g}"
    )


def test_bad_kind_is_an_error(tiny):
    with pytest.raises(ValueError, match="bound kind"):
        bounds.ee_upper_bound(tiny, ub.deploy(tiny), "exact")


@pytest.mark.slow
def test_paper_bound_is_above_every_quick_method_and_close(paper):
    """paper (K = 400, M = 4): the reachable bound, two processes, is above every covered
    quick plan and within 2 % of the best of them (a looser bound would be useless)."""
    found = bounds.ee_upper_bounds(paper, ub.deploy(paper), n_workers=2)
    reach = found["reachable"]
    best = 0.0
    for name in ub.methods():
        res = ub.run_method(name, paper, seed=0, budget="quick")
        if bounds.covers(reach, res.plan, res.metrics):
            assert res.metrics.ee <= reach.value, name
            best = max(best, res.metrics.ee)
    assert best > 0 and reach.value <= 1.02 * best, (reach.value, best)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), alt=st.sampled_from([100.0, 200.0, 300.0]))
def test_bound_is_sound_on_random_one_slot_problems(seed, alt):
    """Random users, fleet sizes and altitudes (100, 200, 300 m): the reachable bound is
    above the brute-force optimum over positions and powers, and within 2 % of it."""
    rng = np.random.default_rng(seed)
    n_uavs, k = int(rng.integers(1, 3)), int(rng.integers(2, 6))
    sc = ub.load_scenario(
        "tiny",
        overrides={
            "users": {
                "hotspots": [],
                "trapped": {"count": 0},
                "points": rng.uniform(300, 700, (k, 2)).round(1).tolist(),
            },
            "threats": [],
            "uavs": {"count": n_uavs},
            "episode": {"slots": 1},
            "altitude_m": alt,
        },
    )
    dep = ub.deploy(sc)
    p = sc.params
    b = bounds.ee_upper_bound(sc, dep, "reachable")
    r = np.linspace(0.0, p.max_step_m, 6)
    a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    offsets = np.concatenate([[[0.0, 0.0]], (r[1:, None, None] * _unit(a)[None]).reshape(-1, 2)])
    powers = np.linspace(b.details["power_floor_w"], p.p_max_w, 24 if n_uavs == 1 else 8)
    grids = np.meshgrid(
        *([np.arange(len(offsets))] * n_uavs + [np.arange(len(powers))] * n_uavs), indexing="ij"
    )
    idx = np.stack([g.ravel() for g in grids], axis=1)
    pos = dep.start[None] + offsets[idx[:, :n_uavs]]
    s = ub.slot_metrics(sc, pos, np.broadcast_to(dep.start, pos.shape), powers[idx[:, n_uavs:]])
    ok = (s.n_covered == sc.n_users) & ~s.safety
    assume(ok.any())  # some feasible configuration on the grid
    best = float(s.ee[ok].max())
    assert best <= b.value <= 1.02 * best, (alt, n_uavs, k, b.value, best)


def test_a_disturbed_world_is_refused(tiny):
    """Wind lets a ground move exceed V_max dt: the discs would not hold the UAVs."""
    from uavbench.scenario import with_disturbances

    windy = with_disturbances(tiny, {"wind": {"mean_mps": [3, 0]}})
    with pytest.raises(ValueError, match="static world only"):
        bounds.ee_upper_bounds(windy, ub.deploy(windy))
    assert bounds.single_user_bound(windy).value == bounds.single_user_bound(tiny).value


def test_the_store_key_names_the_bound_version(tiny, monkeypatch):
    """Bounds made by code with other values are not reused (BOUND_VERSION)."""
    from uavbench import references

    dep, st = ub.deploy(tiny), bounds.BoundSettings()
    key = references.bound_key(tiny, dep, st)
    monkeypatch.setattr(references, "BOUND_VERSION", bounds.BOUND_VERSION + 1)
    assert references.bound_key(tiny, dep, st) != key


def test_the_bound_covers_a_plan_at_the_evaluators_tolerances(tiny, tiny_bounds):
    """A feasible plan at P_max + POWER_TOL_W (valid for the evaluator) that starts
    START_ATOL_M off on both axes is covered, and below every bound."""
    from uavbench.evaluator import POWER_TOL_W, evaluate

    res = ub.run_method("loiter", tiny, seed=0)
    plan = ub.Plan(
        positions=res.plan.positions + bounds.START_ATOL_M,
        tx_power_w=np.full_like(res.plan.tx_power_w, tiny.params.p_max_w + POWER_TOL_W),
    )
    met = evaluate(tiny, plan)
    assert met.feasible and met.power_violations == 0
    for bound in tiny_bounds.values():
        assert bounds.covers(bound, plan, met)
        assert met.ee <= bound.value
