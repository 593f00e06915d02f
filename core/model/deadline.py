"""One command's time limit, shared by its phases (the growth, the reference surface, the parts):
a check that stops a phase once the limit has passed."""

from __future__ import annotations

import time

from .errors import LimitExceeded


class Deadline:
    """``seconds`` from now (None: no limit); ``announce(doing)`` is told each phase as it starts
    (the command line's progress lines), or None."""

    def __init__(self, seconds: float | None = None, announce=None):
        self.seconds = seconds
        self.end = None if seconds is None else time.perf_counter() + seconds
        self.announce = announce

    def passed(self) -> bool:
        return self.end is not None and time.perf_counter() > self.end

    def check(self, doing: str) -> None:
        """LimitExceeded once the limit has passed, saying what was being done."""
        if self.passed():
            raise LimitExceeded(f"the time limit of {self.seconds:g} s passed while {doing}")

    def phase(self, doing: str) -> None:
        """A phase starts: checked, then announced."""
        self.check(doing)
        if self.announce is not None:
            self.announce(doing)


UNLIMITED = Deadline()
