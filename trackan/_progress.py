"""Progress of long work, one stage at a time, on stderr: what trackan is doing now.

The library says where it is with `stage` ("identifying the drives", "compiling the AITSM
replay kernel (once per install)", …); by default nobody listens (a notebook or a script
sees nothing). The CLI listens for the length of a command (`reporting`):

* on a terminal, one rich line that is replaced as the stages go, with the stage's number,
  the time spent so far and a spinner; it is gone when the command ends;
* otherwise (a pipe, a log file, CI) one plain line per stage, ``trackan: [  3.1 s] …``,
  from the moment the work has taken `QUIET_START_S` (a command that answers at once prints
  nothing);
* with ``quiet``, nothing.

stdout is never written to, so ``--json`` stays clean. A stage may say how many stages the
work has in all (``of``), which the terminal line shows as ``2/6``.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from trackan._text import clean

__all__ = ["QUIET_START_S", "listening", "reporting", "stage"]

_sink: Callable[[str, int | None], None] | None = None


def stage(text: str, of: int | None = None) -> None:
    """Say that the work is now at ``text`` (a short phrase, no trailing dots); ``of``: how
    many stages the work has in all, when known."""
    if _sink is not None:
        _sink(text, of)


#: seconds of work before the plain (non-terminal) lines start: quick commands print nothing
QUIET_START_S = 2.0


def listening() -> bool:
    """Whether a listener (`reporting`) hears `stage` now."""
    return _sink is not None


@contextmanager
def reporting(quiet: bool = False, stream: Any = None, after: float = QUIET_START_S
              ) -> Iterator[None]:
    """Listen to `stage` while the block runs (module docstring). Off a terminal the lines
    start once the work has taken ``after`` seconds (with the stage it is in then), so a
    command that answers at once prints nothing. Nested blocks keep the outer listener."""
    global _sink  # noqa: PLW0603 - one listener per process, the CLI's
    if _sink is not None or quiet:
        yield
        return
    err = stream if stream is not None else sys.stderr
    t0 = time.monotonic()
    lock = threading.Lock()
    state: dict[str, Any] = {"n": 0, "text": None, "of": None, "on": after <= 0, "live": None}

    def write(text: str, n: int) -> None:  # under the lock
        err.write(f"trackan: [{time.monotonic() - t0:6.1f} s] {clean(text)}…\n")
        err.flush()

    def plain(text: str, of: int | None) -> None:
        with lock:
            state["n"] += 1
            state["text"] = text
            if state["on"]:
                write(text, state["n"])

    def wake() -> None:
        with lock:
            state["on"] = True
            if state["text"] is not None:
                write(state["text"], state["n"])

    def rich_line(text: str, of: int | None) -> None:
        state["n"] += 1
        if state["live"] is None:
            from rich.console import Console  # lazy: only on a terminal, when work is long

            status = Console(file=err, stderr=True).status("", spinner="dots")
            status.start()
            state["live"] = status
        from rich.markup import escape  # lazy: as above

        n = f"{state['n']}/{of}" if of else f"{state['n']}"
        state["live"].update(f"[bold]trackan[/bold] [{n}] {escape(clean(text))}… "
                             f"[dim]({time.monotonic() - t0:.1f} s)[/dim]")

    tty = bool(getattr(err, "isatty", lambda: False)())
    timer = None
    if not tty and not state["on"]:
        timer = threading.Timer(after, wake)
        timer.daemon = True
        timer.start()
    _sink = rich_line if tty else plain
    try:
        yield
    finally:
        _sink = None
        if timer is not None:
            timer.cancel()
        if state["live"] is not None:
            state["live"].stop()
