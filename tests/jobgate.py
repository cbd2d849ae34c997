"""Gates that hold a run-all job at a point the test controls, and see that it is there.

A job looks for its cached solve before it solves (:func:`uavbench.plancache.solve_once`
reads the entry's sidecar JSON). A :class:`Gate` is a FIFO at that sidecar's path, held
open by the test: the job's worker opens it and blocks reading it, in the middle of the
job (its folder under ``runs/`` exists, no record yet), until the test releases it. The
test sees a parked job as a state, not a guess: a worker of the run-all has the FIFO
open (``/proc/<pid>/fd``). Released, the job reads a sidecar that does not parse,
solves, replaces the FIFO by the real entry and finishes as any job; a gate never
released is a job that never finishes. Linux only (``/proc``, FIFO semantics).

:func:`launch` starts a run-all in its own process group with its output in a file (no
pipe to fill), and stops the whole group, workers included, when the test ends however
it ends, so a failing test leaves no parked worker behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from uavbench.jobs import Job

WAIT_S = 240.0
"""How long a test waits for a state it expects (a worker's start-up under load)."""


def gate_path(job: Job, root: Path) -> Path:
    """The plan-cache sidecar path the job reads first when it runs in store ``root``
    (as :func:`uavbench.runner.run_job` and :func:`uavbench.methods.run_method` build it;
    ``test_a_gate_sits_where_the_job_reads_its_cached_solve`` checks it)."""
    from uavbench.methods import make_problem
    from uavbench.plancache import cache_key, entry_paths
    from uavbench.registry import get_method

    spec = get_method(job.method)
    settings = spec.resolve_budget(job.budget, dict(job.config))
    problem = make_problem(
        job.load_scenario(),
        clustering=settings.clustering,
        n_uavs=job.n_uavs,
        work_dir=Path(root) / "policies",
    )
    return entry_paths(problem.work_dir, cache_key(spec, problem, settings, job.seed))[1]


class Gate:
    """A FIFO at a job's plan-cache sidecar path; the test holds it open read-write, so
    the job's ``open`` returns at once and its ``read`` blocks until :meth:`release`."""

    def __init__(self, job: Job, root: Path):
        self.job = job
        self.path = gate_path(job, root)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        os.mkfifo(self.path)
        self.fd: int | None = os.open(self.path, os.O_RDWR)  # (Linux: never blocks)
        st = os.stat(self.path)
        self._inode = (st.st_dev, st.st_ino)

    def holders(self, pids) -> list[int]:
        """Those of ``pids`` that have the gate open (a job parked at it)."""
        found = []
        for pid in pids:
            with contextlib.suppress(OSError):  # a process that ended meanwhile
                for fd in os.listdir(f"/proc/{pid}/fd"):
                    with contextlib.suppress(OSError):
                        st = os.stat(f"/proc/{pid}/fd/{fd}")
                        if (st.st_dev, st.st_ino) == self._inode:
                            found.append(pid)
                            break
        return found

    def release(self) -> None:
        """Let the parked job go on: it reads a sidecar that does not parse and solves."""
        os.write(self.fd, b"released by the test\n")
        self.close()

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def remove(self) -> None:
        """Close and delete the FIFO (a later run then solves this job as usual)."""
        self.close()
        self.path.unlink(missing_ok=True)


def children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def workers(pid: int) -> list[int]:
    """The pool's worker processes of a run-all (not multiprocessing's resource tracker)."""
    found = []
    for child in children(pid):
        with contextlib.suppress(OSError):
            if "spawn_main" in Path(f"/proc/{child}/cmdline").read_text():
                found.append(child)
    return found


def running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class RunAll:
    """A run-all started by :func:`launch`: its process, its output file."""

    def __init__(self, proc: subprocess.Popen, log: Path):
        self.proc, self.log = proc, log

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def until(self, what: str, check, timeout: float = WAIT_S):
        """Poll ``check()`` until it returns something true, and return it; fail (naming
        ``what``, the wait and the output) when the run-all ends first or ``timeout``
        passes. Waits on a state, never on a time: the timeout only bounds a hang."""
        deadline = time.monotonic() + timeout
        while True:
            got = check()
            if got:
                return got
            if self.proc.poll() is not None:
                raise AssertionError(
                    f"run-all ended (exit {self.proc.returncode}) before {what}:\n{self.output()}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(f"not {what} after {timeout:.0f} s:\n{self.output()}")
            time.sleep(0.05)

    def parked(self, gate: Gate, timeout: float = WAIT_S, besides=()) -> int:
        """Wait until a worker (other than ``besides``) is parked at ``gate``; its PID."""

        def check():
            found = [p for p in gate.holders(workers(self.pid)) if p not in besides]
            return found[0] if found else None

        return self.until(f"a worker parked at the gate of {gate.job.key}", check, timeout)

    def wait(self, timeout: float = WAIT_S) -> float:
        """Wait for the run-all to exit; the seconds it took."""
        t0 = time.monotonic()
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"run-all still running {timeout:.0f} s later:\n{self.output()}"
            ) from None
        return time.monotonic() - t0


@contextlib.contextmanager
def launch(args: list[str], tmp_path: Path):
    """Start ``python -m uavbench run-all ARGS`` in a new session (process group = its
    PID), output to ``tmp_path/run-all.log``, cwd ``tmp_path``; on leaving, SIGKILL the
    group (its workers too) if anything of it is left."""
    log = tmp_path / "run-all.log"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "uavbench", "run-all", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=tmp_path,
            start_new_session=True,
        )
    try:
        yield RunAll(proc, log)
    finally:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=30)
