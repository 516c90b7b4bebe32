"""Arm jam: the tentacle's joint has stopped following its sweep.

The arm can be caught behind an obstacle. The joint stalls against the obstacle's near
side (a rubble block at the rim of the arm's reach, a wall the body's turn dragged the
arm along) while the motor keeps driving the sweep toward the front: the encoder then
stays on one side of the commanded sweep for seconds while the command sweeps both ways.
Nothing the arm should sense ahead is swept, so the body guard waits for confirmation
that never comes and only creeps. Traced on the dog-leg (explore defaults, 2026-12-21):
seed 16 ran out of time at (1.84, 1.08) facing north with the joint held at −85° to −95°
by rubble-2 for 68 s of its 240 (the ground ahead never confirmed); of the 12 failures of
seeds 0–39, 10 had such spells (3–95 s), and of the successes traced, the slow ones too.

:class:`JamWatch` tells that from the encoder and the sweep command alone (both exist on
Eleven): jammed when, over the last ``window_s``, every command was a sweep of at least
``min_amplitude_rad``, the encoder spanned less than ``span_frac`` of the commanded
``2·amplitude``, and its mean lay more than ``off_frac·amplitude`` off the sweep centre
(stuck on one side — a sweep narrowed round an obstacle the arm rests on is not a jam).
The stack's release (:meth:`tacplan.stack.Stack._release_arm`) then moves the body along
its axis away from where the arm is caught.

With ``outside_rad`` set (None by default) it is jammed, too, once the encoder has stayed
on one side of every command for ``window_s``, whatever their amplitudes: more than
``outside_rad`` beyond that end of the commanded range (a sweep's ``centre ± amplitude``,
a hold's angle), or off a wide sweep's centre as above. The active sensing aims narrow
sweeps (under ``min_amplitude_rad``, which restart the window) every few ticks, and an arm
held at its stop behind a wall then never builds a window. Traced on room-clutter seed 29
(explore defaults, 2026-12-21): the joint sat at −100° for 3.5 s under sweeps of −64° ±
26° to 0° ± 100°, the watch's verdict came and went with them, and the body turned right
in place toward the wall holding the arm while none was found (``held_wait`` uses it;
measured no better, off: ``docs/explore.md``).

Frames: joint angles relative to body forward (CCW positive), radians; seconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from tacplan.errors import InputError
from tacplan.types import SweepMode, TentacleCommand


@dataclass(frozen=True, slots=True)
class JamParams:
    """Jam watch parameters (module docstring); raises InputError when out of range."""

    window_s: float = 1.0
    min_amplitude_rad: float = math.radians(30.0)
    span_frac: float = 0.25
    off_frac: float = 0.5
    outside_rad: float | None = None

    def __post_init__(self) -> None:
        if self.outside_rad is not None and not (math.isfinite(self.outside_rad) and
                                                 self.outside_rad > 0):
            raise InputError(f"JamParams.outside_rad {self.outside_rad}: must be > 0")
        for name in ("window_s", "min_amplitude_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"JamParams.{name} {v}: must be > 0")
        for name in ("span_frac", "off_frac"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v < 1):
                raise InputError(f"JamParams.{name} {v}: must be in (0, 1)")


class JamWatch:
    """Watches the joint encoder against the sweep command (module docstring). The
    window's span and mean are kept as it slides (monotonic deques for its least and
    greatest reading, a running sum): O(1) a tick on average, as the stack runs it on
    every tick."""

    def __init__(self, params: JamParams | None = None) -> None:
        self.params = params if params is not None else JamParams()
        self._hist: deque[tuple[float, float]] = deque()  # (t, joint)
        self._lo: deque[tuple[int, float]] = deque()  # (seq, joint), joints increasing
        self._hi: deque[tuple[int, float]] = deque()  # (seq, joint), joints decreasing
        self._seq = 0  # readings since the last reset; the oldest kept is seq − len
        self._sum = 0.0
        self._since: float | None = None  # the oldest time of the current sweep command
        self._out_side = 0  # outside_rad: which end of the range the joint is beyond
        self._out_since = math.inf  # ... since when
        self._last_joint = math.nan

    def reset(self) -> None:
        """Forget the history (a jam must then build up a whole window again)."""
        self._reset_window()
        self._out_side = 0
        self._out_since = math.inf

    def _reset_window(self) -> None:
        self._hist.clear()
        self._lo.clear()
        self._hi.clear()
        self._seq = 0
        self._sum = 0.0
        self._since = None

    def update(self, t_s: float, joint_rad: float, command: TentacleCommand) -> bool:
        """Add the encoder reading at ``t_s`` taken under ``command`` (the sweep the motor
        was following); True when the arm is jammed."""
        p = self.params
        amp = abs(command.amplitude_rad)
        if not math.isfinite(joint_rad):
            self.reset()
            return False
        self._last_joint = joint_rad
        outside = p.outside_rad is not None and self._outside(t_s, joint_rad, command)
        if not (command.mode is SweepMode.SWEEP and amp >= p.min_amplitude_rad):
            self._reset_window()
            return outside
        if self._since is None:
            self._since = t_s
        hist, lo, hi = self._hist, self._lo, self._hi
        hist.append((t_s, joint_rad))
        self._sum += joint_rad
        while lo and lo[-1][1] >= joint_rad:
            lo.pop()
        lo.append((self._seq, joint_rad))
        while hi and hi[-1][1] <= joint_rad:
            hi.pop()
        hi.append((self._seq, joint_rad))
        self._seq += 1
        while t_s - hist[0][0] > p.window_s:
            self._sum -= hist.popleft()[1]
        first = self._seq - len(hist)
        while lo[0][0] < first:
            lo.popleft()
        while hi[0][0] < first:
            hi.popleft()
        if t_s - self._since < p.window_s:
            return outside
        span = hi[0][1] - lo[0][1]
        mean = self._sum / len(hist)
        return outside or (span < p.span_frac * 2.0 * amp and
                           abs(mean - command.centre_rad) > p.off_frac * amp)

    def _outside(self, t_s: float, joint_rad: float, command: TentacleCommand) -> bool:
        """``outside_rad``: whether the joint has been held on one side of every command
        for ``window_s`` — more than ``outside_rad`` beyond that end of the commanded range
        (a sweep's ``centre ± amplitude``, a hold's angle), or under a sweep of at least
        ``min_amplitude_rad`` more than ``off_frac·amplitude`` off its centre (a stow
        holds nothing)."""
        p = self.params
        assert p.outside_rad is not None
        side = 0
        if command.mode is not SweepMode.STOW:
            sweep = command.mode is SweepMode.SWEEP
            a = abs(command.amplitude_rad) if sweep else 0.0
            d = joint_rad - command.centre_rad
            if abs(d) > a + p.outside_rad or (sweep and a >= p.min_amplitude_rad and
                                               abs(d) > p.off_frac * a):
                side = 1 if d > 0 else -1
        if side != self._out_side:
            self._out_side = side
            self._out_since = t_s if side else math.inf
        return side != 0 and t_s - self._out_since >= p.window_s

    def joint_mean(self) -> float:
        """The mean encoder angle over the window: where the arm is (the last reading
        when the window is empty, NaN before any)."""
        return self._sum / len(self._hist) if self._hist else self._last_joint
