"""The RL-standard estimators (uavbench/report/rlstats.py) against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from uavbench import store
from uavbench.report import comparisons, rlstats


def test_iqm_by_hand():
    # 1..8: drop the lowest and highest two, mean of 3, 4, 5, 6 = 4.5
    assert rlstats.iqm(np.arange(1, 9)) == 4.5
    assert rlstats.iqm(np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 100.0, 100.0])) == 1.0


def test_probability_of_improvement_by_hand():
    # task a: X = [1, 2], Y = [0, 3]: pairs 1>0, 1<3, 2>0, 2<3 -> 2/4 = 0.5
    # task b: X = [5], Y = [5]: a tie counts half -> 0.5; task c only in X: ignored
    x = {"a": np.array([1.0, 2.0]), "b": np.array([5.0]), "c": np.array([9.0])}
    y = {"a": np.array([0.0, 3.0]), "b": np.array([5.0])}
    point, low, high = rlstats.probability_of_improvement(x, y)
    assert point == 0.5 and low <= point <= high
    p_xy = rlstats.probability_of_improvement({"a": np.array([2.0])}, {"a": np.array([1.0])})
    assert p_xy == (1.0, 1.0, 1.0)
    assert np.isnan(rlstats.probability_of_improvement({"a": x["a"]}, {"z": y["a"]})[0])


def test_performance_profile_by_hand():
    tasks = {"a": np.array([0.8, 0.9, 1.0]), "b": np.array([0.95])}
    frac, low, high = rlstats.performance_profile(tasks, np.array([0.7, 0.85, 0.99, 1.0]))
    np.testing.assert_allclose(frac, [1.0, 0.75, 0.25, 0.0])
    assert (low <= frac).all() and (frac <= high).all()


def test_stratified_bootstrap_keeps_each_task_size_and_is_seeded():
    """Resamples draw within each task: a task of constant scores stays constant, so the
    pooled mean of two constant tasks has a zero-width interval."""
    tasks = {"a": np.full(5, 1.0), "b": np.full(3, 3.0)}
    point, low, high = rlstats.stratified_ci(tasks, lambda x: np.mean(x, axis=-1))
    assert point == low == high == pytest.approx((5 * 1 + 3 * 3) / 8)
    noisy = {"a": np.random.default_rng(1).normal(size=10)}
    assert rlstats.iqm_ci(noisy, seed=3) == rlstats.iqm_ci(noisy, seed=3)
    _, lo, hi = rlstats.iqm_ci(noisy)
    assert lo < hi


def _loop_ci(tasks, statistic, seed):
    """The stratified bootstrap written plainly: resample after resample, task after task."""
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(rlstats.N_BOOT):
        draw = [x[rng.integers(0, len(x), len(x))] for x in tasks.values()]
        boots.append(statistic(np.concatenate(draw)))
    return np.percentile(boots, [2.5, 97.5], axis=0)


def _loop_poi(xs, ys, seed):
    common = sorted(set(xs) & set(ys))
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(rlstats.N_BOOT):
        bx = {t: xs[t][rng.integers(0, len(xs[t]), len(xs[t]))] for t in common}
        by = {t: ys[t][rng.integers(0, len(ys[t]), len(ys[t]))] for t in common}
        boots.append(np.mean([rlstats._poi_task(bx[t], by[t]) for t in common]))
    return np.percentile(boots, [2.5, 97.5])


@pytest.mark.parametrize("sizes", [(5, 5, 5), (3, 1, 4, 2)])
def test_vectorised_bootstrap_is_the_plain_loop(sizes):
    """All resamples are scored in one call; the intervals are bit for bit those of a loop
    over resamples (equal task sizes take one draw call, mixed sizes a loop of draws)."""
    rng = np.random.default_rng(7)
    xs = {f"t{i}": np.round(rng.random(n), 1) for i, n in enumerate(sizes)}
    ys = {f"t{i}": np.round(rng.random(n), 1) for i, n in enumerate(sizes)}
    _, low, high = rlstats.iqm_ci(xs, seed=2)
    np.testing.assert_array_equal([low, high], _loop_ci(xs, rlstats.iqm, 2))
    tau = np.linspace(0.0, 1.0, 6)
    _, low, high = rlstats.performance_profile(xs, tau, seed=2)
    plain = _loop_ci(xs, lambda x: (x[:, None] > tau).mean(axis=0), 2)
    np.testing.assert_array_equal(np.stack([low, high]), plain)
    _, low, high = rlstats.probability_of_improvement(xs, ys, seed=2)
    np.testing.assert_array_equal([low, high], _loop_poi(xs, ys, 2))


def _rec(label, scen, ee, feasible=True, seed=0, experiment="main", method=None):
    job = {
        "label": label,
        "method": method or label,
        "scenario_label": scen,
        "scenario": "paper",
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
        "seed": seed,
        "experiment": experiment,
    }
    return store.Record(
        job=job,
        key=f"{experiment}/{label}{seed}",
        config_hash="h",
        status="ok",
        metrics={"ee": ee, "feasible": feasible},
    )


def test_scores_are_normalised_and_infeasible_runs_score_zero():
    records = [
        _rec("a", "paper", 5.0e6),
        _rec("a", "paper", 4.0e6, seed=1),
        _rec("b", "paper", 9.0e6, feasible=False),
    ]
    scores = comparisons.normalised_scores(records, {})
    assert scores.how == {"paper": "best known"}
    np.testing.assert_allclose(scores.runs["main"]["a"]["paper"], [1.0, 0.8])
    np.testing.assert_array_equal(scores.runs["main"]["b"]["paper"], [0.0])
    iqm = comparisons.iqm_table(scores).set_index("method")
    assert iqm.loc["a", "runs"] == 2 and iqm.loc["b", "tasks"] == 1


def test_each_experiment_is_its_own_comparison():
    """A method run by two experiments on one problem is two comparisons' runs, never
    twice one task's; an experiment with one method compares nothing."""
    records = [
        _rec("loiter", "paper", 5.0e6),
        _rec("nlp", "paper", 5.5e6),
        _rec("loiter", "paper", 5.0e6, experiment="strong"),
        _rec("matd3", "paper", 4.0e6, experiment="strong"),
        _rec("hover", "paper", 4.0e6, experiment="alone"),
    ]
    scores = comparisons.normalised_scores(records, {})
    assert set(scores.compared()) == {"main", "strong"}
    iqm = comparisons.iqm_table(scores)
    loiter = iqm[iqm.method == "loiter"]
    assert list(loiter.experiment) == ["main", "strong"] and list(loiter.runs) == [1, 1]


def test_learner_and_family_improvement():
    records = [
        _rec("matd3-a", "paper", 4.0e6, method="matd3"),
        _rec("matd3-a", "paper", 4.2e6, seed=1, method="matd3"),
        _rec("maddpg-a", "paper", 3.0e6, method="maddpg"),
        _rec("maddpg-a", "paper", 4.1e6, seed=1, method="maddpg"),
        _rec("nlp", "paper", 5.0e6, method="nlp"),
        _rec("sca", "paper", 5.0e6, method="sca"),
    ]
    scores = comparisons.normalised_scores(records, {})
    learners = comparisons.learner_improvement_table(scores)
    assert len(learners) == 1  # one pair of learners
    row = learners.iloc[0]
    assert (row.X, row.Y) == ("maddpg-a", "matd3-a")
    # maddpg runs 3.0, 4.1 against matd3's 4.0, 4.2: 4.1 > 4.0 only, so 1 of 4 pairs
    assert row["P(X > Y) [95% CI]"].startswith("0.25")
    families = comparisons.family_improvement_table(scores).set_index(["X", "Y"])
    # every MARL run (at most 4.2) loses to every solver run (5.0)
    assert families.loc[("MARL", "whole-horizon solver"), "P(X > Y) [95% CI]"].startswith("0.00")


def test_a_task_without_reference_is_named():
    records = [_rec("a", "paper", 5.0e6, feasible=False), _rec("b", "paper", 4.0e6, feasible=False)]
    scores = comparisons.normalised_scores(records, {})
    assert scores.dropped == ["main/paper"] and not scores.compared()
