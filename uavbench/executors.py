"""Where the runner's tasks run: a pool of spawned worker processes on this machine, or
Ray tasks. An executor knows nothing of jobs and records: it receives the task function
and the few questions it asks of a task (:class:`TaskHooks`) from
:mod:`uavbench.runner`, which answers them."""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import store


@dataclass(frozen=True)
class TaskHooks:
    """What an executor asks of the tasks it runs."""

    run: Callable[[Any, Path], dict]
    """The task function, ``run(task, root) -> summary``: a module-level function, so that
    spawned workers and Ray import it by name."""
    name: Callable[[Any], str]
    """A task's readable identity (its crash count is kept under it)."""
    started_since: Callable[[Any, Path, float], bool]
    """Whether the task had started in a pool that broke (given the pool's start time)."""
    finished: Callable[[Any, Path], dict | None]
    """The summary of a task whose result was written and verifies, else None."""
    crashed: Callable[[Any, Path, BaseException], dict]
    """Record the task as crashed; returns its summary."""
    group: Callable[[Any], str | None] = lambda task: None
    """The task's group (None: none): no two tasks of one group run at once
    (:class:`GroupQueue`)."""


class GroupQueue:
    """Tasks handed out in order, except that a task waits while another of its group
    (``group(task)``, None: no group) runs: the jobs that share a trained policy or an
    offline solve then load the first one's instead of computing it again beside it (or
    resuming its half-written checkpoint)."""

    def __init__(self, tasks: list, group: Callable[[Any], str | None]):
        self._queued = [(task, group(task)) for task in tasks]
        self._running: dict[int, str] = {}  # id(task) -> its group, while it runs

    @property
    def todo(self) -> list:
        """The tasks not handed out yet, in order."""
        return [task for task, _ in self._queued]

    def take(self):
        """The first task whose group is not running (now marked running), or None."""
        busy = set(self._running.values())
        for i, (task, g) in enumerate(self._queued):
            if g is None or g not in busy:
                del self._queued[i]
                if g is not None:
                    self._running[id(task)] = g
                return task
        return None

    def release(self, task) -> None:
        """``task`` ended: its group may run again."""
        self._running.pop(id(task), None)


def worker_init() -> None:
    """A pool worker's start: Ctrl+C ignored (run-all stops the pool), dies with run-all,
    the code commit noted, progress off, one thread per job."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C is run-all's: it stops the pool
    die_with_parent()
    store.code_commit()  # the code this worker imports now, before any later edit
    os.environ["UAVBENCH_PROGRESS"] = "0"  # the runner's bar counts the jobs
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def die_with_parent() -> None:
    """Linux: have the kernel send this worker SIGTERM when the run-all that started it
    dies (``PR_SET_PDEATHSIG``), so a killed run-all leaves no worker writing into the store
    after its lock is free; elsewhere nothing."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    parent = mp.parent_process()  # (not "ppid == 1": run-all may be PID 1 in a container)
    if parent is not None and os.getppid() != parent.pid:  # it died before prctl took effect
        os._exit(1)


def run_local(tasks: list, root: Path, n_workers: int, on_done, hooks: TaskHooks) -> None:
    """Run the tasks in a pool of spawned workers, in order, two tasks of one group never
    at once (:class:`GroupQueue`). Ctrl+C (or any exception here) cancels
    the tasks not started and stops the workers instead of running every queued task to
    the end. A worker that dies (killed, out of memory) breaks the pool; the tasks not
    done go on in a fresh pool, and a task that was running when a pool broke
    :data:`MAX_CRASHES` times is recorded as crashed (a re-run redoes it). A task whose
    record was written and verifies counts as done, whatever its worker did after."""
    ctx = mp.get_context("spawn")
    crashes: dict[str, int] = {}
    todo = list(tasks)
    while todo:
        todo = _run_pool(todo, root, n_workers, on_done, ctx, crashes, hooks)


MAX_CRASHES = 2
"""How many broken pools a task may be running in before it is recorded as crashed."""


def _run_pool(tasks, root: Path, n_workers: int, on_done, ctx, crashes: dict, hooks) -> list:
    """One pool's run of ``tasks``; returns those to run again after the pool broke."""
    started = time.time()
    pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=worker_init)
    again, charged, broken = [], False, False
    queue, futures = GroupQueue(tasks, hooks.group), {}

    def fill() -> None:  # a task for every idle worker, in order, groups one at a time
        nonlocal broken
        while not broken and len(futures) < n_workers and (task := queue.take()) is not None:
            try:
                futures[pool.submit(hooks.run, task, root)] = task
            except BrokenProcessPool:  # a worker died since the last result came back:
                broken = True  # its running task's future says so; submit nothing more
                queue.release(task)
                again.append(task)

    try:
        fill()
        while futures:
            fut = next(as_completed(futures))
            task = futures.pop(fut)
            queue.release(task)
            try:
                result = fut.result()
            except BrokenProcessPool as exc:  # a worker died: this pool runs nothing more
                broken = True
                result = hooks.finished(task, root)
                if result is None and hooks.started_since(task, root, started):
                    charged = True
                    name = hooks.name(task)
                    crashes[name] = crashes.get(name, 0) + 1
                    if crashes[name] >= MAX_CRASHES:
                        result = hooks.crashed(task, root, exc)
                if result is None:
                    again.append(task)
                    continue
            except Exception as exc:  # the task raised in its worker
                result = hooks.finished(task, root) or hooks.crashed(task, root, exc)
            on_done(result)
            fill()
    except BaseException:
        stop_pool(pool)
        raise
    again += queue.todo  # never submitted: the pool broke first
    pool.shutdown(wait=True)
    if again and not charged:  # broke with no task running (at start-up, say): count it
        for task in again:  # against every task, so a pool that never runs ends
            crashes[hooks.name(task)] = crashes.get(hooks.name(task), 0) + 1
        done = [t for t in again if crashes[hooks.name(t)] >= MAX_CRASHES]
        for task in done:
            on_done(hooks.crashed(task, root, RuntimeError("the worker pool broke at start")))
        again = [t for t in again if t not in done]
    return again


def stop_pool(pool) -> None:
    """Cancel the tasks not started and terminate the workers now (the executor has no
    public way to stop a running task; its worker processes are ``pool._processes``)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        proc.terminate()
    for proc in workers:
        proc.join(timeout=10)


def require_ray():
    """The ray module, or a one-line error naming the extra to install."""
    try:
        import ray  # lazy: ray is an optional extra, slow to import
    except ImportError:
        raise ValueError("--executor ray needs ray: pip install 'uavbench[ray]'") from None
    return ray


def run_ray(
    tasks: list, root: Path, n_workers: int, address: str | None, on_done, hooks: TaskHooks
) -> None:
    """Run the tasks as Ray tasks (one CPU each) on a local Ray or the cluster at
    ``address``; a task that raised is taken as finished when its record verifies, else
    recorded as crashed."""
    ray = require_ray()
    started = False
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": n_workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(hooks.run)
        queue, pending = GroupQueue(tasks, hooks.group), {}
        while True:
            while (task := queue.take()) is not None:  # Ray queues what has no free CPU
                pending[remote.remote(task, str(root))] = task
            if not pending:
                break
            done, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(done[0])
            queue.release(job)
            try:
                result = ray.get(done[0])
            except Exception as exc:
                result = hooks.finished(job, root) or hooks.crashed(job, root, exc)
            on_done(result)
    finally:
        if started:
            ray.shutdown()
