"""The acceleration limit of SPEC 10: the projection every decoder uses, the evaluator's
motion metrics by hand, scenario validation, and every method honouring a_max."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench.geometry import decode_actions, limit_move
from uavbench.scenario import ScenarioError

STEP, CHANGE = 3.0, 0.45


def _allowed(points, prev):
    return (np.linalg.norm(points, axis=-1) <= STEP) & (
        np.linalg.norm(points - prev, axis=-1) <= CHANGE
    )


coord = st.floats(-6.0, 6.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(mx=coord, my=coord, angle=st.floats(0, 2 * math.pi), speed=st.floats(0.0, 1.0))
def test_limit_move_is_the_projection(mx, my, angle, speed):
    """The result is allowed and no allowed point of a fine grid is nearer to the command."""
    prev = STEP * speed * np.array([math.cos(angle), math.sin(angle)])
    move = np.array([mx, my])
    out = limit_move(move, prev, STEP, CHANGE)
    assert _allowed(out, prev) or np.linalg.norm(out - prev) <= CHANGE + 1e-9
    assert np.linalg.norm(out) <= STEP + 1e-9
    g = np.linspace(-CHANGE, CHANGE, 181)
    grid = prev + np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    grid = grid[_allowed(grid, prev)]
    best = np.linalg.norm(grid - move, axis=1).min()
    assert np.linalg.norm(out - move) <= best + 1e-9 + 2 * CHANGE / 180


def test_limit_move_from_rest_is_quiet_and_exact():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = limit_move(np.array([[3.0, 0.0]]), np.zeros((1, 2)), STEP, CHANGE)
    np.testing.assert_allclose(out, [[CHANGE - 1e-9, 0.0]], atol=1e-12)


def test_limit_move_keeps_an_allowed_move():
    prev, move = np.array([1.0, 0.0]), np.array([1.2, 0.3])
    np.testing.assert_array_equal(limit_move(move, prev, STEP, CHANGE), move)


def test_decode_with_limit_changes_velocity_by_at_most_a_dt():
    rng = np.random.default_rng(0)
    prev_m = rng.uniform(0, 100, (50, 3, 2))
    prev_move = limit_move(rng.uniform(-3, 3, (50, 3, 2)), np.zeros((50, 3, 2)), STEP, 10.0)
    pos, _ = decode_actions(
        rng.uniform(size=(50, 3)),
        rng.uniform(size=(50, 3)),
        None,
        prev_m,
        STEP,
        2.0,
        prev_move_m=prev_move,
        max_step_change_m=CHANGE,
    )
    move = pos - prev_m
    assert (np.linalg.norm(move - prev_move, axis=-1) <= CHANGE).all()
    assert (np.linalg.norm(move, axis=-1) <= STEP).all()


def _accel_scenario(a_max):
    return ub.load_scenario("tiny", overrides={"system": {"a_max_mps2": a_max}})


def test_motion_metrics_by_hand():
    """One UAV flies 2 m east, then 2 m west (a U-turn): the velocity changes by 4 m per
    slot, |dv| / dt = 4 / 0.3 / 0.3 m/s^2; the turn is 180 degrees."""
    sc = _accel_scenario(5.0)
    p = sc.params
    dt = p.slot_s
    dep = ub.deploy(sc)
    start = dep.start
    step = np.zeros((p.n_slots, dep.n_uavs, 2))
    step[0, 0] = [2.0, 0.0]
    step[1, 0] = [-2.0, 0.0]
    pos = np.concatenate([start[None], start + np.cumsum(step, axis=0)])
    plan = ub.Plan(positions=pos, tx_power_w=np.full((p.n_slots, dep.n_uavs), p.p_max_w))
    met = ub.evaluate(sc, plan)
    # slot 2: change 4 m > a_max dt^2 = 0.45 m; slot 3: from -2 m to 0, change 2 m
    assert met.accel_violations == 2
    assert met.max_accel_mps2 == pytest.approx(4.0 / dt**2)
    assert met.max_heading_change_deg == pytest.approx(180.0)
    assert not met.valid and not met.feasible
    free = ub.evaluate(ub.load_scenario("tiny"), plan)
    assert free.accel_violations == 0  # no a_max: the paper's model
    assert free.max_accel_mps2 == pytest.approx(4.0 / dt**2)


@pytest.mark.parametrize("bad", [-1.0, 0.0, "fast", float("nan")])
def test_a_max_must_be_positive(bad):
    with pytest.raises(ScenarioError, match="a_max_mps2"):
        _accel_scenario(bad)


def test_a_max_null_is_the_paper_model():
    assert _accel_scenario(None).params.a_max_mps2 is None


def test_paper_accel_is_paper_with_a_limit():
    paper, accel = ub.load_scenario("paper"), ub.load_scenario("paper-accel")
    np.testing.assert_array_equal(paper.users, accel.users)
    assert accel.params.a_max_mps2 == 5.0
    assert paper.params.a_max_mps2 is None
    assert accel.params.max_step_change_m == pytest.approx(5.0 * 0.3**2)


@pytest.mark.parametrize("name", ub.methods())
def test_every_method_honours_a_max(name):
    """A tight limit (0.5 m/s^2, 4.5 cm of velocity change per slot) on tiny: no method's
    plan has an acceleration violation."""
    sc = _accel_scenario(0.5)
    res = ub.run_method(name, sc, seed=0, budget="quick")
    assert res.metrics.accel_violations == 0, (name, res.metrics.max_accel_mps2)
    assert res.metrics.max_accel_mps2 <= 0.5 + 1e-6
