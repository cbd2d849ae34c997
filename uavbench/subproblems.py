"""Stateful workers for a method's independent subproblems: in process, local processes,
or Ray actors (the SCA's blocks, ``baselines/sca_blocks.py``).

A :class:`SubproblemPool` is made from picklable module-level functions
``build(spec) -> state`` and ``solve(state, params) -> result`` and one spec per
subproblem. Subproblem b lives on worker ``b mod workers`` for the pool's whole life, so
its state (a compiled cvxpy problem) is built once and re-solved with new parameters.
A result depends only on its spec and parameters, never on the number of workers or
the executor: a local pool, Ray actors and the in-process loop give the same numbers
(``tests/test_sca_blocks.py``).

Executors: ``local`` runs ``workers`` spawned processes (one single-process
``ProcessPoolExecutor`` each, so every subproblem keeps its worker); ``workers == 1``
runs in process. ``ray`` runs ``workers`` Ray actors, on the running Ray instance when
there is one (a ``run-all --executor ray`` job, a cluster) and else on a local one it
starts and stops. Ray actors take no CPU while they run (Ray's default), so a pool
inside a Ray job never waits for a CPU its own job holds.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

EXECUTORS = ("local", "ray")

_STATE: dict[int, Any] = {}
"""A worker's subproblem states, by subproblem index (one pool per worker process)."""


def _init_worker() -> None:
    os.environ["UAVBENCH_PROGRESS"] = "0"
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def _build_all(build: Callable, items: list[tuple[int, Any]]) -> None:
    _STATE.clear()
    for b, spec in items:
        _STATE[b] = build(spec)


def _solve_all(solve: Callable, items: list[tuple[int, Any]]) -> list[tuple[int, Any]]:
    return [(b, solve(_STATE[b], params)) for b, params in items]


class _RayWorker:
    """One Ray actor: the states of its subproblems."""

    def __init__(self, build: Callable, items: list[tuple[int, Any]]):
        _init_worker()
        self.state = {b: build(spec) for b, spec in items}

    def solve(self, solve: Callable, items: list[tuple[int, Any]]) -> list[tuple[int, Any]]:
        return [(b, solve(self.state[b], params)) for b, params in items]


class SubproblemPool:
    """Subproblems ``specs`` built once on their workers; :meth:`solve` re-solves them all.

    Use as a context manager (or call :meth:`close`): it stops the workers it started.
    """

    def __init__(
        self,
        build: Callable,
        solve: Callable,
        specs: Sequence,
        workers: int = 1,
        executor: str = "local",
    ):
        if executor not in EXECUTORS:
            raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
        self.solve_fn, self.n = solve, len(specs)
        self.workers = max(1, min(int(workers), self.n))
        self.executor = executor if self.workers > 1 or executor == "ray" else "inline"
        self._pools: list[ProcessPoolExecutor] = []
        self._actors: list = []
        self._ray_started = False
        groups = self._groups(list(enumerate(specs)))
        if self.executor == "inline":
            self._state = {b: build(spec) for b, spec in enumerate(specs)}
        elif self.executor == "local":
            ctx = mp.get_context("spawn")
            self._pools = [
                ProcessPoolExecutor(1, mp_context=ctx, initializer=_init_worker)
                for _ in range(self.workers)
            ]
            for f in [
                p.submit(_build_all, build, g) for p, g in zip(self._pools, groups, strict=True)
            ]:
                f.result()
        else:
            import ray  # lazy: ray is an optional extra, slow to import

            if not ray.is_initialized():
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
                self._ray_started = True
            actor = ray.remote(_RayWorker)
            self._actors = [actor.remote(build, g) for g in groups]

    def _groups(self, items: list[tuple[int, Any]]) -> list[list[tuple[int, Any]]]:
        """Items of subproblem b on worker b mod workers."""
        return [items[w :: self.workers] for w in range(self.workers)]

    def solve(self, params: Sequence) -> list:
        """Re-solve every subproblem b with ``params[b]``; the results in subproblem order."""
        if len(params) != self.n:
            raise ValueError(f"{self.n} subproblems, {len(params)} parameter sets")
        groups = self._groups(list(enumerate(params)))
        if self.executor == "inline":
            done = [(b, self.solve_fn(self._state[b], p)) for b, p in enumerate(params)]
        elif self.executor == "local":
            futures = [
                p.submit(_solve_all, self.solve_fn, g)
                for p, g in zip(self._pools, groups, strict=True)
            ]
            done = [item for f in futures for item in f.result()]
        else:
            import ray  # lazy: ray is an optional extra, slow to import

            refs = [
                a.solve.remote(self.solve_fn, g) for a, g in zip(self._actors, groups, strict=True)
            ]
            done = [item for part in ray.get(refs) for item in part]
        return [result for _, result in sorted(done, key=lambda item: item[0])]

    def close(self) -> None:
        for pool in self._pools:
            pool.shutdown(cancel_futures=True)
        self._pools = []
        if self._actors:
            import ray  # lazy: ray is an optional extra, slow to import

            for a in self._actors:
                ray.kill(a)
            self._actors = []
            if self._ray_started:
                ray.shutdown()
                self._ray_started = False

    def __enter__(self) -> SubproblemPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
