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


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % of the scores (25 % trimmed from
    each end; ``scipy.stats.trim_mean``)."""
    return float(stats.trim_mean(np.ravel(scores), 0.25))


def _resample(tasks: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {t: x[rng.integers(0, len(x), len(x))] for t, x in tasks.items()}


def _pooled(tasks: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(x, dtype=float) for x in tasks.values()])


def stratified_ci(tasks: dict[str, np.ndarray], statistic, seed: int = 0, n_boot: int = N_BOOT):
    """(point, low, high): ``statistic`` of the pooled runs and its 95 % stratified
    bootstrap interval."""
    point = statistic(_pooled(tasks))
    rng = np.random.default_rng(seed)
    boots = np.array([statistic(_pooled(_resample(tasks, rng))) for _ in range(n_boot)])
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
        return (x[:, None] > tau[None, :]).mean(axis=0)

    return stratified_ci(tasks, profile, seed)


def _poi_task(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) for one task: the Mann-Whitney U statistic over n m, ties counting half."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    greater = (x[:, None] > y[None, :]).sum() + 0.5 * (x[:, None] == y[None, :]).sum()
    return float(greater / (len(x) * len(y)))


def probability_of_improvement(
    x_tasks: dict[str, np.ndarray], y_tasks: dict[str, np.ndarray], seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y), averaged over the tasks both methods ran, with a stratified bootstrap
    interval (runs of each method resampled per task). NaN when they share no task."""
    common = sorted(set(x_tasks) & set(y_tasks))
    if not common:
        return (np.nan, np.nan, np.nan)

    def mean_poi(xs, ys):
        return float(np.mean([_poi_task(xs[t], ys[t]) for t in common]))

    point = mean_poi(x_tasks, y_tasks)
    rng = np.random.default_rng(seed)
    xs = {t: np.asarray(x_tasks[t], dtype=float) for t in common}
    ys = {t: np.asarray(y_tasks[t], dtype=float) for t in common}
    boots = [mean_poi(_resample(xs, rng), _resample(ys, rng)) for _ in range(N_BOOT)]
    low, high = np.percentile(boots, [2.5, 97.5])
    return point, float(low), float(high)
