"""Progress of long work inside a method: a tqdm bar on a terminal, one line every
``LINE_EVERY_S`` seconds on stderr elsewhere (logs, CI), nothing when the environment
sets ``UAVBENCH_PROGRESS=0`` (the runner's workers do: its own bar counts the jobs)."""

from __future__ import annotations

import contextlib
import os
import sys
import time

LINE_EVERY_S = 10.0


class _Lines:
    """A progress reporter for a non-terminal stderr: one line now and then."""

    def __init__(self, total: int, desc: str, unit: str, initial: int = 0, delay_s: float = 0.0):
        self.total, self.desc, self.unit, self.n = total, desc, unit, initial
        self.delay_s = delay_s
        self.t0 = self.last = time.monotonic()
        self.shown = None
        self.postfix = ""

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self.t0 < self.delay_s:
            return
        if now - self.last >= LINE_EVERY_S or self.n == self.total:
            self._line(now)

    def set_postfix(self, **values) -> None:
        """Extra values shown at the end of the next line (tqdm's ``set_postfix``)."""
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        """A last line when the work ended early (converged) or was never shown (unless it
        ended within the delay)."""
        now = time.monotonic()
        if self.shown != self.n and (self.shown is not None or now - self.t0 >= self.delay_s):
            self._line(now)

    def _line(self, now: float) -> None:
        self.last, self.shown = now, self.n
        print(
            f"{self.desc}: {self.n}/{self.total} {self.unit} ({now - self.t0:.0f} s)"
            + (f" {self.postfix}" if self.postfix else ""),
            file=sys.stderr,
            flush=True,
        )


class _Silent:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **values) -> None:
        pass

    def close(self) -> None:
        pass


_QUIET = [0]


def enabled() -> bool:
    """False when ``UAVBENCH_PROGRESS=0`` or inside :func:`quiet`."""
    return os.environ.get("UAVBENCH_PROGRESS", "1") != "0" and _QUIET[0] == 0


@contextlib.contextmanager
def quiet():
    """No progress bars inside the block (work nested in a task with its own bar, such as
    the closed-loop track's receding-horizon re-solves)."""
    _QUIET[0] += 1
    try:
        yield
    finally:
        _QUIET[0] -= 1


def progress_bar(
    total: int,
    desc: str,
    unit: str = "it",
    initial: int = 0,
    show: bool = True,
    delay_s: float = 0.0,
):
    """An object with ``update(n)`` and ``close()`` reporting progress to stderr; nothing
    is shown of work that ends within ``delay_s`` seconds."""
    if not (show and enabled()):
        return _Silent()
    if sys.stderr.isatty():
        from tqdm.auto import tqdm  # lazy: ~50 ms (asyncio), only on a terminal

        return tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=False, delay=delay_s)
    return _Lines(total, desc, unit, initial, delay_s)
