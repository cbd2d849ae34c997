"""Every benchmark script still runs against the current API.

Speed is never asserted here (docs/performance.md holds the measurements); these tests
run each script once on its cheapest arguments and check it finishes and prints its
table. Two scripts had broken without anyone noticing: ``bench_pso.py`` and
``bench_sca.py`` read budget keys the ``paper`` budget no longer spells out (it is the
settings' defaults), and ``bench_pso.py --episode`` a stats key that had moved to
``op_counts``. Scripts that take minutes at their smallest are marked slow.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"

FAST = {
    "bench_pso.py": (
        ["--scenario", "tiny", "--budget", "quick", "--calls", "1", "--episode"],
        "episode: dynamics violations",
    ),
    "bench_sca.py": (["--scenario", "tiny", "--budget", "quick"], "final: EE"),
    "bench_nlp.py": (["--scenario", "tiny", "--budgets", "quick"], "| quick  |"),
    "bench_closedloop.py": (["--quick"], "rollout overhead per slot"),
    "bench_evaluator.py": (["--quick"], "PSO swarm, paper"),
    "bench_blocks.py": (["--sizes", "2", "--methods", "sca"], "| sca | 2 |"),
    "bench_learners.py": (
        ["--quick", "--episodes", "1", "--algo", "matd3"],
        "paper-budget training",
    ),
    "bench_quick.py": (
        ["--profile", "../tests/data/tiny-profile.yaml", "--jobs", "1"],
        "first finished job after",
    ),
}
"""script: (its cheapest arguments, a piece of its output), a few seconds each."""

SLOW = {
    "bench_scaling.py": (["--quick", "--figure", "{tmp}/scaling.png"], "figure:"),
    "bench_scale_costs.py": (["--skip-memory"], "takm"),
}
"""Minutes even at their smallest on 2 cores: bench_scaling.py --quick about 10 min,
bench_scale_costs.py --skip-memory about 1 min."""


def _run(script: str, args: list[str], expected: str, tmp_path: Path) -> None:
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args],
        capture_output=True,
        text=True,
        cwd=BENCHMARKS,
        timeout=1800,
    )
    assert proc.returncode == 0, f"{script} failed:\n{proc.stderr[-3000:]}"
    assert expected in proc.stdout, f"{script} printed no {expected!r}:\n{proc.stdout[-3000:]}"


@pytest.mark.parametrize("script", sorted(FAST))
def test_benchmark_runs(script, tmp_path):
    _run(script, *FAST[script], tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SLOW))
def test_slow_benchmark_runs(script, tmp_path):
    _run(script, *SLOW[script], tmp_path)


def test_every_benchmark_is_smoke_tested():
    scripts = {p.name for p in BENCHMARKS.glob("bench_*.py")}
    assert scripts == set(FAST) | set(SLOW)
