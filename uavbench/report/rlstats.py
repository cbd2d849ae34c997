"""RL-standard aggregate statistics (Agarwal et al., "Deep RL at the Edge of the
Statistical Precipice", NeurIPS 2021), written on scipy.

Why not the ``rliable`` package: rliable 1.2.0 pins ``arch >= 5.3.1, < 8.0`` (its
setup.py), and arch 7.2 fails to import under pandas 3.1 (a ``deprecate_kwarg``
TypeError, measured when this was chosen), so depending on it would pin pandas below 3
for the whole suite. The three estimators are short on scipy
(``stats.trim_mean``) and numpy, and ``tests/test_rlstats.py`` checks them against
hand-computed values.

Scores come as ``{task: (n_runs,) array}`` per method: a task is a scenario (problem)
and its runs are the seeds. Every interval is a 95 % percentile interval of a
*stratified* bootstrap: each resample draws the runs of every task with replacement,
independently per task, as rliable does.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

N_BOOT = 2000
"""Bootstrap resamples of every interval."""


def iqm(scores: np.ndarray) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle 50 % of the scores (25 % trimmed from
    each end; ``scipy.stats.trim_mean``). A 1-D array gives a float; an (..., n) array
    the IQM of each row of its last axis."""
    scores = np.asarray(scores, dtype=float)
    if scores.ndim <= 1:
        return float(stats.trim_mean(np.ravel(scores), 0.25))
    return stats.trim_mean(scores, 0.25, axis=-1)


def _resample_indices(sizes: list[int], rng: np.random.Generator, n_boot: int) -> list[np.ndarray]:
    """Per task, the (n_boot, n_task) run indices of every resample: resample b draws
    task after task, each with replacement (the order of the draws is that of a loop
    over resamples and then tasks, so one seed gives one set of resamples)."""
    if len(set(sizes)) == 1:  # one call draws the same stream as the loop below
        n = sizes[0]
        block = rng.integers(0, n, (n_boot, len(sizes), n))
        return [block[:, i] for i in range(len(sizes))]
    draws = [[rng.integers(0, n, n) for n in sizes] for _ in range(n_boot)]
    return [np.array([d[i] for d in draws]).reshape(n_boot, n) for i, n in enumerate(sizes)]


def _pooled(tasks: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(x, dtype=float) for x in tasks.values()])


def stratified_ci(tasks: dict[str, np.ndarray], statistic, seed: int = 0, n_boot: int = N_BOOT):
    """(point, low, high): ``statistic`` of the pooled runs and its 95 % stratified
    bootstrap interval.

    ``statistic`` maps runs along the last axis: (n,) -> a value (or (k,) values), and
    (n_boot, n) -> one per row, so every resample is scored in one call."""
    point = statistic(_pooled(tasks))
    rng = np.random.default_rng(seed)
    runs = [np.asarray(x, dtype=float) for x in tasks.values()]
    indices = _resample_indices([len(x) for x in runs], rng, n_boot)
    resampled = np.concatenate([x[i] for x, i in zip(runs, indices, strict=True)], axis=1)
    boots = np.asarray(statistic(resampled))
    low, high = np.percentile(boots, [2.5, 97.5], axis=0)
    return point, low, high


def iqm_ci(tasks: dict[str, np.ndarray], seed: int = 0) -> tuple[float, float, float]:
    """IQM over all runs of all tasks, with its stratified bootstrap interval."""
    return stratified_ci(tasks, iqm, seed)


def performance_profile(tasks: dict[str, np.ndarray], thresholds: np.ndarray, seed: int = 0):
    """(fraction, low, high), each (len(thresholds),): the share of runs whose score
    exceeds each threshold, with stratified bootstrap intervals."""
    tau = np.asarray(thresholds, dtype=float)

    def profile(x):
        return (x[..., :, None] > tau).mean(axis=-2)

    return stratified_ci(tasks, profile, seed)


def _poi_task(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) for one task: the Mann-Whitney U statistic over n m, ties counting half.
    x (..., n) and y (..., m) runs give (...) probabilities."""
    x, y = np.asarray(x, dtype=float)[..., :, None], np.asarray(y, dtype=float)[..., None, :]
    greater = (x > y).sum(axis=(-2, -1)) + 0.5 * (x == y).sum(axis=(-2, -1))
    return greater / (x.shape[-2] * y.shape[-1])


def probability_of_improvement(
    x_tasks: dict[str, np.ndarray], y_tasks: dict[str, np.ndarray], seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y), averaged over the tasks both methods ran, with a stratified bootstrap
    interval (runs of each method resampled per task; X's draws, then Y's, per
    resample). NaN when they share no task."""
    common = sorted(set(x_tasks) & set(y_tasks))
    if not common:
        return (np.nan, np.nan, np.nan)
    xs = [np.asarray(x_tasks[t], dtype=float) for t in common]
    ys = [np.asarray(y_tasks[t], dtype=float) for t in common]
    point = float(np.mean([_poi_task(x, y) for x, y in zip(xs, ys, strict=True)]))
    rng = np.random.default_rng(seed)
    sizes = [len(x) for x in xs] + [len(y) for y in ys]
    indices = _resample_indices(sizes, rng, N_BOOT)
    x_idx, y_idx = indices[: len(xs)], indices[len(xs) :]
    per_task = [_poi_task(x[i], y[j]) for x, y, i, j in zip(xs, ys, x_idx, y_idx, strict=True)]
    boots = np.mean(per_task, axis=0)
    low, high = np.percentile(boots, [2.5, 97.5])
    return point, float(low), float(high)
