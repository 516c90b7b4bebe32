"""Input watchdogs: silence on an input becomes a stop. Pure logic, the clock injected.

An :class:`InputWatchdog` is fed each time its input delivers something valid (a tactile
sample, an ESP32 STATUS frame, a VESC telemetry reply); :meth:`InputWatchdog.check` reports
it silent once ``timeout_s`` seconds passed since the last feed (or since construction, if
it was never fed). A trip is latched: feeding again makes the input *healthy* but leaves
``tripped`` set until :meth:`InputWatchdog.rearm` (the driver decides whether a dropout may
clear by itself). Defaults on Eleven: tactile 3 sample periods (3/83 s ≈ 36 ms, REFERENCE.md:
"no notification for > 3 periods is sensor loss"), ESP32 status its configured timeout.

:class:`WatchdogSet` checks several at once and returns each trip once, as a
:class:`WatchdogTrip` for the fault log.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

Clock = Callable[[], float]
"""A monotonic clock in seconds (``time.monotonic`` on the robot, a fake in tests)."""


@dataclass(frozen=True, slots=True)
class WatchdogTrip:
    """One input went silent: which, when (clock s), how long it had been silent (s)."""

    name: str
    t_s: float
    silent_s: float
    timeout_s: float


class InputWatchdog:
    """Watches one input for silence longer than ``timeout_s`` on ``clock``.

    Raises ValueError for a timeout that is not a positive finite number.
    """

    def __init__(self, name: str, timeout_s: float, clock: Clock) -> None:
        if not (isinstance(timeout_s, int | float) and math.isfinite(timeout_s)
                and timeout_s > 0):
            raise ValueError(f"watchdog {name}: timeout_s={timeout_s!r} must be > 0")
        self.name = name
        self.timeout_s = float(timeout_s)
        self._clock = clock
        self.last_feed_s = clock()
        self.fed = False
        self.tripped = False
        self.trips = 0
        self.feeds = 0

    def feed(self) -> None:
        """The input delivered something valid now."""
        self.last_feed_s = self._clock()
        self.fed = True
        self.feeds += 1

    def silent_s(self) -> float:
        """Seconds since the last feed (or construction)."""
        return self._clock() - self.last_feed_s

    def healthy(self) -> bool:
        """True while the last feed is within the timeout (no latching involved)."""
        return self.silent_s() <= self.timeout_s

    def check(self) -> WatchdogTrip | None:
        """A trip the first time the input is found silent; None otherwise (also while
        already tripped)."""
        silent = self.silent_s()
        if silent <= self.timeout_s or self.tripped:
            return None
        self.tripped = True
        self.trips += 1
        return WatchdogTrip(self.name, self._clock(), silent, self.timeout_s)

    def rearm(self) -> bool:
        """Clear the latch if the input is healthy again; returns whether it was cleared."""
        if self.tripped and self.healthy():
            self.tripped = False
        return not self.tripped


class WatchdogSet:
    """Several input watchdogs on one clock, checked together."""

    def __init__(self, watchdogs: Iterable[InputWatchdog]) -> None:
        self.watchdogs = {w.name: w for w in watchdogs}

    def __getitem__(self, name: str) -> InputWatchdog:
        return self.watchdogs[name]

    def feed(self, name: str) -> None:
        """Feed the watchdog called ``name``."""
        self.watchdogs[name].feed()

    def check(self) -> list[WatchdogTrip]:
        """The trips that happened since the last check (each reported once)."""
        return [t for w in self.watchdogs.values() if (t := w.check()) is not None]

    @property
    def tripped(self) -> list[str]:
        """Names of the watchdogs currently latched."""
        return [n for n, w in self.watchdogs.items() if w.tripped]

    def healthy(self) -> bool:
        """True when every input is within its timeout and none is latched."""
        return all(w.healthy() and not w.tripped for w in self.watchdogs.values())

    def rearm(self) -> bool:
        """Clear every latch whose input is healthy again; True when none stays latched."""
        return all([w.rearm() for w in self.watchdogs.values()])
