"""Progress of a long run, stage by stage (starts and pilots, members, Saltelli points), with
the rate and the time left: a rich progress bar on a terminal, a plain line every few seconds
otherwise (a log file or a pipe), nothing when quiet.

The members stage keeps the interface the runners call (``begin`` with the members already
saved, ``update`` with those just finished); any other stage is ``with progress.stage(...) as
advance``.
"""

from __future__ import annotations

import math
import sys
import time
from contextlib import contextmanager
from typing import Callable, Iterator, TextIO

from rich.console import Console
from rich.progress import (
    BarColumn, MofNCompleteColumn, Progress as RichProgress, ProgressColumn, TextColumn,
    TimeElapsedColumn, TimeRemainingColumn,
)
from rich.text import Text

PLAIN_EVERY_S = 10.0  # a plain line at most this often (and at each stage's end)


def clock(seconds: float) -> str:
    """Seconds as '42 s' or '3:07'; '?' when unknown."""
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds >= 60 else f"{seconds} s"


class Progress:
    """The progress of one run. ``total`` is the members stage's size."""

    def __init__(self, total: int, quiet: bool = False, tty: bool | None = None,
                 stream: TextIO | None = None, every_s: float = PLAIN_EVERY_S,
                 write: Callable[[str], None] | None = None):
        self.total = total
        self.done = 0
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.every_s = every_s
        self.write = write or (lambda text: (self.stream.write(text), self.stream.flush()))
        self._description = "members"
        self._bar = None     # the rich Progress while a terminal shows one
        self._task = None
        self._base = 0
        self._start = time.monotonic()
        self._last = -math.inf

    # ------------------------------------------------------------ the members stage
    def begin(self, already: int, description: str = "members") -> None:
        """The members stage starts, ``already`` of them saved by an earlier run."""
        self.done = self._base = already
        self._start, self._last = time.monotonic(), -math.inf
        self._description = description
        if not self.quiet and self.tty:
            self._open_bar(description, self.total, already, "members")

    def update(self, finished: int, final: bool = False) -> None:
        """``finished`` more members are done; ``final`` ends the stage."""
        self.done += finished
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done)
            if final:
                self._close_bar()
            return
        self._plain(self._description, self.done, self.total, "members", final)

    # ------------------------------------------------------------ any other stage
    @contextmanager
    def stage(self, description: str, total: int, unit: str = "members") -> Iterator:
        """A stage of ``total`` units; yields ``advance(n)``."""
        done = 0
        start = time.monotonic()
        if self.quiet:
            yield lambda n=1: None
            return
        if self.tty:
            self._open_bar(description, total, 0, unit)

            def advance(n: int = 1) -> None:
                self._bar.update(self._task, advance=n)
            try:
                yield advance
            finally:
                self._close_bar()
            return
        self._last = time.monotonic()  # the line below says the stage has begun
        self.write(f"{description}: {total} {unit} to do\n")

        def advance(n: int = 1) -> None:
            nonlocal done
            done += n
            self._plain(description, done, total, unit, False, start)
        yield advance
        self._plain(description, done, total, unit, True, start)

    def note(self, text: str) -> None:
        """One line of news between stages (nothing when quiet); safe from another thread."""
        if not self.quiet:
            self.write(f"{text}\n")

    def close(self) -> None:
        """End a bar a failure left open (the terminal gets its line back)."""
        self._close_bar()

    # ------------------------------------------------------------ rendering
    def _plain(self, description: str, done: int, total: int, unit: str, final: bool,
               start: float | None = None) -> None:
        now = time.monotonic()
        if not final and now - self._last < self.every_s:
            return
        self._last = now
        start = self._start if start is None else start
        elapsed = max(now - start, 1e-9)
        counted = done - (self._base if start == self._start else 0)
        rate = counted / elapsed
        left = (total - done) / rate if rate > 0 else math.inf
        when = f"done in {clock(elapsed)}" if final else f"{clock(left)} left"
        self.write(f"{description}: {done}/{total} {unit}, {rate:.3g} {unit}/s, {when}\n")

    def _open_bar(self, description: str, total: int, completed: int, unit: str) -> None:
        self._close_bar()
        self._bar = RichProgress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn(f"{unit}"), RateColumn(unit), TextColumn("elapsed"),
            TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(),
            console=Console(file=self.stream, force_terminal=True), transient=False)
        self._bar.start()
        self._task = self._bar.add_task(description, total=total, completed=completed)

    def _close_bar(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = self._task = None


class RateColumn(ProgressColumn):
    """Units per second of a rich task."""

    def __init__(self, unit: str):
        super().__init__()
        self.unit = unit

    def render(self, task):
        speed = task.speed
        return Text("" if speed is None else f"{speed:.3g} {self.unit}/s")
