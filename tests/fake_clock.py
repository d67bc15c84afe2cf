"""A clock that moves only when told to, for tests of real-time behaviour (no wall clock)."""

from __future__ import annotations


class FakeClock:
    """Stands in for the ``time`` module of the code under test: ``perf_counter``,
    ``monotonic`` and ``time`` read the fake time; ``sleep`` records the wait and advances
    the time by it; :meth:`advance` is work that took ``seconds``."""

    def __init__(self, start: float = 1000.0) -> None:
        self.now = start
        self.sleeps: list[float] = []

    def perf_counter(self) -> float:
        return self.now

    monotonic = time = perf_counter

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += max(0.0, seconds)

    def advance(self, seconds: float) -> None:
        self.now += seconds
