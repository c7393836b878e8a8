"""How long the GUI thread's event loop stalls, told apart from time the machine itself lost.

A :class:`TickLog` is fed by a short-interval :class:`~PySide6.QtCore.QTimer` on the GUI thread; the
gap between two ticks is how long the event loop could not answer. On a virtual machine a gap also
holds the time the hypervisor gave the machine's CPUs to someone else (the kernel's *steal* time):
no code of the app causes it and none can avoid it, so gaps during which the machine lost time are
counted apart, as are the gaps that span showing a drape (the OpenGL driver's frame). The GUI
thread's own CPU time in each gap is kept too (where the machine lost no time: the kernel counts
stolen time as the running thread's).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_STAT = "/proc/stat"


def machine_steal_s() -> float:
    """Seconds the hypervisor has taken from this machine's CPUs since boot, summed over the CPUs (the ``steal``
    column of ``/proc/stat``); 0.0 where the kernel does not say (not Linux, or not a virtual machine)."""
    try:
        with open(_STAT, encoding="ascii") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


@dataclass(frozen=True)
class Stalls:
    """The gaps between ticks, in ms.

    Attributes:
        stall: the longest gap that spans no drape shown and during which the machine lost no time.
        p99: the 99th percentile of those gaps.
        stall_any: the longest gap that spans no drape shown, stolen time included.
        gui_cpu: the most CPU time the GUI thread spent within one of the gaps ``stall`` measures (in a gap the
            machine lost time in, the kernel counts the stolen time as the running thread's CPU time too).
        gaps: the gaps measured; stolen: those during which the machine lost time (left out of ``stall``);
        shown: those spanning a drape shown (left out of both stalls).
    """

    stall: float
    p99: float
    stall_any: float
    gui_cpu: float
    gaps: int
    stolen: int
    shown: int

    def describe(self) -> str:
        """One line for a log or a benchmark's printout."""
        measured = self.gaps - self.stolen - self.shown
        return (f"longest event-loop stall {self.stall:.1f} ms (p99 {self.p99:.1f} ms) over {measured} gaps; "
                f"{self.stall_any:.1f} ms with the {self.stolen} gaps the machine lost time in; the GUI thread's "
                f"most CPU in one gap {self.gui_cpu:.1f} ms")


class TickLog:
    """Call :meth:`beat` at each tick of a timer on the GUI thread; :meth:`stalls` measures the gaps."""

    def __init__(self) -> None:
        self._beats: list[tuple[float, float, float]] = []  # (wall s, this thread's CPU s, machine steal s)

    def beat(self) -> None:
        """Record one tick (about 40 us: one read of ``/proc/stat``)."""
        self._beats.append((time.perf_counter(), time.thread_time(), machine_steal_s()))

    def __len__(self) -> int:
        return len(self._beats)

    @property
    def first(self) -> float:
        """``time.perf_counter()`` of the first tick.

        Raises:
            ValueError: no tick yet.
        """
        if not self._beats:
            raise ValueError("no tick recorded yet")
        return self._beats[0][0]

    def stalls(self, shows: Sequence[tuple[float, float]] = ()) -> Stalls:
        """The gaps, with ``shows`` (``time.perf_counter()`` spans of showing a drape) and stolen time told apart.

        Raises:
            ValueError: fewer than two ticks, or no gap left once shows and stolen time are left out.
        """
        if len(self._beats) < 2:
            raise ValueError("a stall needs at least two ticks")
        b = np.asarray(self._beats, dtype=np.float64)
        gaps = np.diff(b[:, 0]) * 1e3
        cpu = np.diff(b[:, 1]) * 1e3
        stolen = np.diff(b[:, 2]) > 0
        shown = np.array([any(s < t1 and e > t0 for s, e in shows)
                          for t0, t1 in zip(b[:-1, 0], b[1:, 0], strict=True)], dtype=bool)
        clean = ~shown & ~stolen
        if not clean.any():
            raise ValueError(f"all {len(gaps)} gaps spanned a drape shown or lost time to the machine: nothing "
                             "measured; tick for longer")
        between = ~shown  # gaps that span no drape shown
        return Stalls(stall=float(gaps[clean].max()), p99=float(np.percentile(gaps[clean], 99)),
                      stall_any=float(gaps[between].max()), gui_cpu=float(cpu[clean].max()), gaps=len(gaps),
                      stolen=int((stolen & between).sum()), shown=int(shown.sum()))
