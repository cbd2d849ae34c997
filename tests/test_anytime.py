"""Anytime curves (uavbench/anytime.py): the recorder, its checks, the report's readers,
and the curve every run's record carries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavbench import anytime
from uavbench.anytime import (
    AnytimeRecorder,
    best_at,
    check_curve,
    performance_ratios,
    single_point,
    time_to,
)


class FakeClock:
    """perf_counter / process_time that advance only when told (no sleeps)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _curve(*points):
    return {"fields": list(anytime.FIELDS), "points": [list(p) for p in points]}


def test_the_recorder_keeps_the_best_feasible_ee_and_its_scoring_off_the_clock(tiny, monkeypatch):
    import uavbench.evaluator as evaluator
    from uavbench.methods import run_method

    clock = FakeClock()
    monkeypatch.setattr(anytime.time, "perf_counter", clock)
    monkeypatch.setattr(anytime.time, "process_time", clock)
    rec = AnytimeRecorder(tiny)
    clock.now = 1.0
    rec.offer(5.0, True, 10)
    clock.now = 2.0
    rec.offer(9.0, False, 20)  # infeasible: the best stays
    plan = run_method("loiter", tiny).plan
    real = evaluator.evaluate

    def slow_evaluate(*args):
        clock.now += 100.0  # the scoring takes 100 s: none of it may count
        return real(*args)

    monkeypatch.setattr(evaluator, "evaluate", slow_evaluate)
    clock.now = 3.0
    rec.offer_plan(plan, 30)
    clock.now += 1.0
    rec.offer(1.0, True, 31)
    want_ee = real(tiny, plan).ee
    assert rec.points == [
        [1.0, 1.0, 10, 5.0],
        [2.0, 2.0, 20, 5.0],
        [3.0, 3.0, 30, max(5.0, want_ee)],
        [4.0, 4.0, 31, max(5.0, want_ee)],
    ]
    check_curve(rec.to_dict())


@pytest.mark.parametrize(
    ("curve", "match"),
    [
        ({"fields": ["wall_s"], "points": [[0, 0, 0, None]]}, "fields"),
        (_curve(), "at least one point"),
        (_curve([0.0, 0.0, 0]), "is not"),
        (_curve([2.0, 0.0, 0, None], [1.0, 0.0, 0, None]), "back in time"),
        (_curve([1.0, 0.0, 5, None], [2.0, 0.0, 4, None]), "evaluator calls"),
        (_curve([1.0, 0.0, 0, 5.0], [2.0, 0.0, 0, 4.0]), "fell"),
        (_curve([1.0, 0.0, 0, 5.0], [2.0, 0.0, 0, None]), "fell"),
    ],
)
def test_a_bad_curve_is_refused_naming_the_problem(curve, match):
    with pytest.raises(ValueError, match=match):
        check_curve(curve)


def test_the_readers_by_hand():
    curve = _curve([1.0, 1.0, 1, None], [2.0, 2.0, 2, 5.0], [4.0, 4.0, 3, 7.0])
    assert best_at(curve, 0.5) is None and best_at(curve, 1.5) is None
    assert best_at(curve, 2.0) == 5.0 and best_at(curve, 100.0) == 7.0
    assert time_to(curve, 5.0) == 2.0 and time_to(curve, 6.0) == 4.0
    assert time_to(curve, 8.0) == math.inf
    assert single_point(3.0, 2.0, 0, 4.0, False)["points"] == [[3.0, 2.0, 0, None]]
    ratios = performance_ratios(
        {"a": np.array([1.0, 4.0, math.inf]), "b": np.array([2.0, 2.0, math.inf])}
    )
    np.testing.assert_allclose(ratios["a"], [1.0, 2.0, math.inf])
    np.testing.assert_allclose(ratios["b"], [2.0, 1.0, math.inf])


def test_every_run_carries_a_checked_curve_and_its_timing_protocol(tiny):
    from uavbench.closedloop import run_closed_loop
    from uavbench.methods import run_method

    res = run_method("loiter", tiny)
    (point,) = res.stats["anytime"]["points"]  # a heuristic: one point
    assert point[3] == pytest.approx(res.metrics.ee) and point[0] > 0
    assert res.stats["timing_protocol"]["machine"]["cores"] >= 1
    loop = run_closed_loop("loiter", tiny, controller="replay")
    last = loop.stats["anytime"]["points"][-1]
    assert last[3] == pytest.approx(loop.metrics.ee)
    check_curve(loop.stats["anytime"])
