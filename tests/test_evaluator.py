"""The shared evaluator against the reference loop, invariants and violation checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import hover
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench import reference
from uavbench.evaluator import SlotMetrics

FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_plan(scenario, rng, m, t=None, spread_m=400.0, step_m=None):
    p = scenario.params
    t = p.n_slots if t is None else t
    x0, x1, y0, y1 = p.area_m
    start = rng.uniform((x0, y0), (x1, y1), size=(m, 2))
    step = p.max_step_m if step_m is None else step_m
    angle = rng.uniform(0, 2 * np.pi, size=(t, m))
    frac = rng.uniform(0, 1, size=(t, m))
    moves = step * frac[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    positions = np.concatenate([start[None], start + np.cumsum(moves, axis=0)])
    power = rng.uniform(0, p.p_max_w, size=(t, m))
    return ub.Plan(positions=positions, tx_power_w=power)


def assert_slots_match_reference(scenario, plan) -> None:
    """Every SlotMetrics field of every slot of ``plan`` against the reference loop."""
    pos, prev = plan.positions[1:], plan.positions[:-1]
    slots = ub.slot_metrics(scenario, pos, prev, plan.tx_power_w)
    threats = [(t.center, t.radius_m) for t in scenario.threats]
    users = [tuple(u) for u in scenario.users]
    for t in range(plan.n_slots):
        ref = reference.slot(
            users,
            threats,
            scenario.params,
            [tuple(x) for x in pos[t]],
            [tuple(x) for x in prev[t]],
            list(plan.tx_power_w[t]),
        )
        for f in dataclasses.fields(SlotMetrics):
            got, want = getattr(slots, f.name)[t], ref[f.name]
            where = f"slot {t + 1}, {f.name}: evaluator {got!r}, reference {want!r}"
            if np.asarray(got).dtype.kind in "biu":
                np.testing.assert_array_equal(got, want, err_msg=where)
            else:
                np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12, err_msg=where)
    metrics = ub.evaluate(scenario, plan)
    np.testing.assert_array_equal(metrics.ee_per_slot, slots.ee)
    np.testing.assert_array_equal(metrics.rates_bps, slots.rates_bps)


@FAST
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 4))
def test_matches_reference_loop(tiny, seed, m):
    assert_slots_match_reference(tiny, random_plan(tiny, np.random.default_rng(seed), m, t=3))


DIST_OFFSETS_M = (-2e-6, -0.5e-6, 0.0, 0.5e-6, 2e-6)
"""Offsets from a distance limit: the tolerance is 1e-6 m, so +-2e-6 is a violation (or not)
on both sides, and +-0.5e-6 and 0 sit inside the tolerance band."""
POWER_OFFSETS_W = (-1e-9, 0.0, 0.5e-9, 2e-9)
"""Offsets from P_max (tolerance 1e-9 W)."""


def _unit(angle):
    return np.array([np.cos(angle), np.sin(angle)])


@st.composite
def edge_plans(draw, scenario, n_slots=3):
    """Plans whose UAVs sit on every limit of SPEC 6, just inside or just outside it.

    UAV 0 on the buffered edge of the threat, UAV 1 at d_min from UAV 0, UAV 2 on the
    area boundary, UAV 3 stepping V_max dt; each offset by one of DIST_OFFSETS_M; powers
    at P_max + POWER_OFFSETS_W or anywhere in [0, P_max].
    """
    p = scenario.params
    (center, radius), x0, x1, y0, y1 = (
        (scenario.threats[0].center, scenario.keep_out_radii_m[0]),
        *p.area_m,
    )
    angles = st.floats(0.0, 2 * np.pi, allow_nan=False)
    offsets = st.sampled_from(DIST_OFFSETS_M)
    pos = np.zeros((n_slots + 1, 4, 2))
    pos[0, 3] = draw(st.tuples(st.floats(100, 900), st.floats(100, 900)))
    for t in range(n_slots + 1):
        pos[t, 0] = np.asarray(center) + (radius + draw(offsets)) * _unit(draw(angles))
        pos[t, 1] = pos[t, 0] + (p.d_min_m + draw(offsets)) * _unit(draw(angles))
        along, out = draw(st.floats(100, 900)), draw(offsets)  # out > 0: outside the area
        pos[t, 2] = draw(
            st.sampled_from(
                [(x0 - out, along), (x1 + out, along), (along, y0 - out), (along, y1 + out)]
            )
        )
        if t:
            pos[t, 3] = pos[t - 1, 3] + (p.max_step_m + draw(offsets)) * _unit(draw(angles))
    power = np.array(
        [
            [
                p.p_max_w + draw(st.sampled_from(POWER_OFFSETS_W))
                if draw(st.booleans())
                else draw(st.floats(0.0, p.p_max_w))
                for _ in range(4)
            ]
            for _ in range(n_slots)
        ]
    )
    return ub.Plan(positions=pos, tx_power_w=power)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_matches_reference_at_every_limit(tiny, data):
    assert_slots_match_reference(tiny, data.draw(edge_plans(tiny)))


@pytest.mark.parametrize("offset", DIST_OFFSETS_M)
def test_each_distance_limit_by_hand(tiny, offset):
    """Violation exactly when the offset passes the 1e-6 m tolerance, for every check."""
    p, beyond = tiny.params, abs(offset) > 1e-6
    center, keep_out = np.asarray(tiny.threats[0].center), tiny.keep_out_radii_m[0]
    threat = hover(tiny, [center + (keep_out + offset) * _unit(0.7), [100.0, 100.0]])
    assert ub.evaluate(tiny, threat).threat_slots == (p.n_slots if offset < -1e-6 else 0)
    pair = hover(tiny, [[200.0, 200.0], [200.0 + p.d_min_m + offset, 200.0]])
    assert ub.evaluate(tiny, pair).collision_slots == (p.n_slots if offset < -1e-6 else 0)
    edge = hover(tiny, [[p.area_m[1] + offset, 500.0], [100.0, 100.0]])
    assert ub.evaluate(tiny, edge).bounds_slots == (p.n_slots if offset > 1e-6 else 0)
    pos = hover(tiny, [[200.0, 200.0], [800.0, 800.0]]).positions.copy()
    pos[1:, 0] += np.arange(1, p.n_slots + 1)[:, None] * (p.max_step_m + offset) * _unit(0.3)
    plan = ub.Plan(positions=pos, tx_power_w=np.full((p.n_slots, 2), p.p_max_w))
    assert ub.evaluate(tiny, plan).speed_violations == (p.n_slots if offset > 1e-6 else 0)
    assert beyond or ub.evaluate(tiny, plan).valid


@pytest.mark.parametrize("offset", POWER_OFFSETS_W)
def test_power_limit_by_hand(tiny, offset):
    p = tiny.params
    m = ub.evaluate(tiny, hover(tiny, [[200.0, 200.0], [800.0, 800.0]], p.p_max_w + offset))
    assert m.power_violations == (2 * p.n_slots if offset > 1e-9 else 0), m.power_violations


@FAST
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 5))
def test_permuting_uavs_changes_nothing(tiny, seed, m):
    rng = np.random.default_rng(seed)
    # distinct powers so that association has no ties that depend on the index
    plan = random_plan(tiny, rng, m, t=4)
    perm = rng.permutation(m)
    permuted = ub.Plan(positions=plan.positions[:, perm], tx_power_w=plan.tx_power_w[:, perm])
    a, b = ub.evaluate(tiny, plan), ub.evaluate(tiny, permuted)
    for name, value in a.summary().items():
        assert getattr(b, name) == pytest.approx(value, rel=1e-12), name
    np.testing.assert_allclose(a.ee_per_slot, b.ee_per_slot, rtol=1e-12)
    np.testing.assert_allclose(a.rates_bps, b.rates_bps, rtol=1e-12)
    np.testing.assert_array_equal(perm[b.association], a.association)


@FAST
@given(seed=st.integers(0, 2**31 - 1), b=st.integers(1, 6))
def test_batch_equals_single_calls(tiny, seed, b):
    rng = np.random.default_rng(seed)
    plans = [random_plan(tiny, rng, 2) for _ in range(b)]
    batch = ub.evaluate_batch(
        tiny, np.stack([p.positions for p in plans]), np.stack([p.tx_power_w for p in plans])
    )
    for i, plan in enumerate(plans):
        single = ub.evaluate(tiny, plan)
        assert batch[i].summary() == single.summary()
        np.testing.assert_array_equal(batch[i].rates_bps, single.rates_bps)


def test_chunking_does_not_change_results(paper, monkeypatch):
    rng = np.random.default_rng(0)
    plan = random_plan(paper, rng, 4)
    whole = ub.evaluate(paper, plan)
    import uavbench.evaluator as ev

    monkeypatch.setattr(ev, "CHUNK_LINKS", 1)  # one slot per chunk
    np.testing.assert_array_equal(ub.evaluate(paper, plan).ee_per_slot, whole.ee_per_slot)


@FAST
@given(seed=st.integers(0, 2**31 - 1))
def test_safe_plan_has_no_safety_slots(paper, seed):
    # hover at distinct safe grid points, at least d_min apart, inside the area
    from uavbench.geometry import safe_grid

    safe = safe_grid(paper.params.area_m, paper.threat_centers_m, paper.keep_out_radii_m, 50.0)
    rng = np.random.default_rng(seed)
    start = safe[rng.choice(len(safe), size=4, replace=False)]
    m = ub.evaluate(paper, hover(paper, start))
    assert m.safety_violation_slots == 0
    assert m.collision_slots == m.threat_slots == m.bounds_slots == 0
    assert m.valid


def test_deployment_hover_is_valid_and_covers(paper):
    dep = ub.deploy(paper)
    m = ub.evaluate(paper, hover(paper, dep.start))
    assert m.coverage == 1.0, m.coverage
    assert m.safety_violation_slots == 0 and m.rate_violations == 0


def test_each_violation_kind_is_counted(tiny):
    p = tiny.params
    # UAV 0 inside the threat at (500, 500), UAV 1 outside the area for one slot
    plan = hover(tiny, [[500.0, 500.0], [200.0, 200.0]])
    pos = plan.positions.copy()
    pos[5, 1] = [-5.0, 200.0]
    pos[6, 1] = [200.0, 200.0]
    m = ub.evaluate(tiny, ub.Plan(positions=pos, tx_power_w=plan.tx_power_w))
    assert m.threat_slots == p.n_slots
    assert m.bounds_slots == 1
    assert m.safety_violation_slots == p.n_slots
    assert m.speed_violations == 2  # 205 m out, 205 m back, limit 3 m
    assert not m.valid
    # collision: two UAVs 5 m apart
    m = ub.evaluate(tiny, hover(tiny, [[200.0, 200.0], [205.0, 200.0]]))
    assert m.collision_slots == p.n_slots and m.threat_slots == 0


def test_threat_boundary_tolerance(tiny):
    p = tiny.params
    edge = 150.0 + p.d_safe_m  # threat (500, 500), r = 150
    on_edge = ub.evaluate(tiny, hover(tiny, [[500.0 + edge, 500.0], [100.0, 100.0]]))
    assert on_edge.threat_slots == 0
    inside = ub.evaluate(tiny, hover(tiny, [[500.0 + edge - 1e-3, 500.0], [100.0, 100.0]]))
    assert inside.threat_slots == p.n_slots


def test_speed_limit_exactly_is_allowed(tiny):
    p = tiny.params
    plan = hover(tiny, [[200.0, 200.0], [800.0, 800.0]])
    pos = plan.positions.copy()
    pos[1:, 0, 0] += p.max_step_m * np.arange(1, p.n_slots + 1)
    m = ub.evaluate(tiny, ub.Plan(positions=pos, tx_power_w=plan.tx_power_w))
    assert m.speed_violations == 0
    np.testing.assert_allclose(m.speeds_mps[:, 0], p.v_max_mps)
    pos[1:, 0, 0] += 1e-3 * np.arange(1, p.n_slots + 1)
    m = ub.evaluate(tiny, ub.Plan(positions=pos, tx_power_w=plan.tx_power_w))
    assert m.speed_violations == p.n_slots and not m.valid


def test_power_above_pmax_is_scored_and_invalid(tiny):
    p = tiny.params
    m = ub.evaluate(tiny, hover(tiny, [[200.0, 200.0], [800.0, 800.0]], power_w=2 * p.p_max_w))
    assert m.power_violations == 2 * p.n_slots and not m.valid
    assert m.ee > 0


def test_idle_uav_transmits_nothing(two_users):
    # UAV 1 far away at low power serves nobody: its power does not count in C_m
    p = two_users.params
    plan = hover(two_users, [[500.0, 900.0], [50.0, 50.0]])
    power = plan.tx_power_w.copy()
    power[:, 1] = 0.5
    m = ub.evaluate(two_users, ub.Plan(positions=plan.positions, tx_power_w=power))
    assert (m.users_per_uav[:, 1] == 0).all()
    assert (m.comm_power_w[:, 1] == 0).all()
    np.testing.assert_allclose(m.total_power_w, 2 * 20.7101 + p.p_max_w)


def test_all_zero_power_ties_to_uav_zero(two_users):
    m = ub.evaluate(two_users, hover(two_users, [[0.0, 0.0], [500.0, 900.0]], power_w=0.0))
    assert (m.association == 0).all()
    assert (m.rates_bps == 0).all() and m.coverage == 0.0 and m.ee == 0.0


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 4),
    m=st.sampled_from([1, 2, 3, 4, 9, 129, 255, 256, 361]),
    k=st.integers(1, 6),
    levels=st.integers(1, 4),
    seed=st.integers(0, 2**16),
)
def test_association_argmax_is_numpy_argmax_ties_included(n, m, k, levels, seed):
    """The association's argmax over the UAV axis (evaluator.first_argmax_middle) gives
    numpy's argmax(axis=1): the same index, the lowest among ties; few distinct values
    make ties common, and M = 256 and 361 need wider weights than one byte."""
    from uavbench.evaluator import first_argmax_middle

    x = np.random.default_rng(seed).integers(0, levels, size=(n, m, k)).astype(float)
    got = first_argmax_middle(x)
    np.testing.assert_array_equal(got, x.argmax(axis=1))
    assert got.dtype == np.intp


def test_damaged_plan_files_are_plan_errors(tmp_path, tiny):
    """A truncated, empty or bit-flipped .npz, and an identity that is not a mapping,
    are one PlanError each (the CLI prints one line), never a zipfile traceback."""
    import zipfile

    from uavbench.plan import read_plan_identity

    plan = random_plan(tiny, np.random.default_rng(1), 2)
    good = tmp_path / "good.npz"
    plan.save(good)
    data = good.read_bytes()
    damaged = {"truncated": data[: len(data) // 2], "empty": b""}
    with zipfile.ZipFile(good) as z:  # flip bytes inside the stored positions array
        info = z.getinfo("positions.npy")
    offset = info.header_offset + 30 + len(info.filename) + 200
    damaged["bit-flipped"] = data[:offset] + bytes(16) + data[offset + 16 :]
    for name, content in damaged.items():
        path = tmp_path / f"{name}.npz"
        path.write_bytes(content)
        with pytest.raises(ub.PlanError, match="cannot read plan"):
            ub.Plan.load(path)
    odd = tmp_path / "odd.npz"
    np.savez(odd, positions=plan.positions, tx_power_w=plan.tx_power_w, identity="5")
    with pytest.raises(ub.PlanError, match="not a mapping"):
        read_plan_identity(odd)


def test_rate_violation_pct(two_users):
    # at r_min = 80 Mbit/s only the user below the UAV (96 Mbit/s) is covered
    sc = ub.load_scenario(
        "tiny",
        overrides={
            "users": {"hotspots": [], "trapped": {"count": 0}, "points": [[500, 900], [900, 900]]},
            "threats": [],
            "uavs": {"count": 1},
            "system": {"r_min_bps": 80e6},
        },
    )
    m = ub.evaluate(sc, hover(sc, [[500.0, 900.0]]))
    assert m.coverage == 0.5 and m.rate_violations == sc.params.n_slots
    assert m.rate_violation_pct == 50.0


@pytest.mark.parametrize(
    "positions, power, message",
    [
        (np.zeros((21, 2)), np.zeros((20, 2)), "positions must have shape"),
        (np.zeros((21, 2, 2)), np.zeros((21, 2)), "tx_power_w must have shape"),
        (np.zeros((1, 2, 2)), np.zeros((0, 2)), "T >= 1"),
        (np.full((21, 2, 2), np.nan), np.zeros((20, 2)), "NaN"),
        (np.zeros((21, 2, 2)), np.full((20, 2), np.inf), "NaN or infinite"),
        (np.zeros((21, 2, 2)), np.full((20, 2), -1.0), ">= 0 W"),
    ],
)
def test_bad_plans_are_clear_errors(positions, power, message):
    with pytest.raises(ub.PlanError, match=message):
        ub.Plan(positions=positions, tx_power_w=power)


def test_evaluate_rejects_non_plans(tiny):
    with pytest.raises(ub.PlanError, match="takes a uavbench.Plan"):
        ub.evaluate(tiny, {"positions": 1})


def test_slot_metrics_shapes_and_checks(tiny):
    pos = np.array([[[200.0, 200.0], [800.0, 800.0]]] * 3)
    s = ub.slot_metrics(tiny, pos, pos, np.ones((3, 2)))
    assert s.rates_bps.shape == (3, tiny.n_users) and s.reward.shape == (3,)
    with pytest.raises(ub.PlanError, match="tx_power_w must be"):
        ub.slot_metrics(tiny, pos, pos, np.ones((3, 3)))
    with pytest.raises(ub.PlanError, match="NaN"):
        ub.slot_metrics(tiny, pos * np.nan, pos, np.ones((3, 2)))


def test_plan_roundtrip(tmp_path, tiny):
    plan = random_plan(tiny, np.random.default_rng(1), 2)
    plan.save(tmp_path / "p.npz")
    back = ub.Plan.load(tmp_path / "p.npz")
    np.testing.assert_array_equal(back.positions, plan.positions)
    np.testing.assert_array_equal(back.tx_power_w, plan.tx_power_w)
    np.save(tmp_path / "bad.npy", np.zeros(3))
    with pytest.raises(ub.PlanError, match="cannot read plan"):
        ub.Plan.load(tmp_path / "bad.npy")
    np.savez(tmp_path / "half.npz", positions=plan.positions)
    with pytest.raises(ub.PlanError, match="lacks"):
        ub.Plan.load(tmp_path / "half.npz")
