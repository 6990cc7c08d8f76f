"""A wall-clock deadline for tests that must not hang (SIGALRM; the main thread only).

pytest-timeout's signal method arms the same timer for the whole test: a deadline takes the
timer over for its block and hands back what is left of the test's own bound after it, so the
test stays bounded after the block too."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def deadline(seconds: int) -> Iterator[None]:
    def boom(signum: int, frame: object) -> None:
        raise TimeoutError(f"took longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, boom)
    outer = signal.alarm(seconds)  # what was left of the test's own bound, 0 if none
    t0 = time.monotonic()
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        if outer:
            signal.alarm(max(1, outer - int(time.monotonic() - t0)))
