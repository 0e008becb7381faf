"""Where a bridge step goes: wall-clock time per phase, one entry per step, for ``timing.json``
and ``platoon bench --only ensemble`` (issue 24's profile).

The phases of a step, in order:

- ``apply``: checking and setting the commanded speeds (and, in a batch, asking SUMO once
  how many vehicles there are);
- ``step``: ``simulationStep`` alone;
- ``events``: what SUMO reports of the step (collisions, teleports, emergency stops,
  arrivals; in a batch asked once for every copy);
- ``read``: the state: positions, speeds, gaps, flags and the departure checks;
- ``channel``: where the bridge runs the channel (ns-3, :mod:`.ns3channel`), the beacon round
  of the step: placing the radios and simulating the round;
- ``encode``: the state (or the batch of states) into its wire message.

The phases before ``encode`` add up to the ``sumo_step`` of ``timing.json``; ``encode`` is part of its
``round_trip``. Only wall-clock figures: nothing here touches what a run computes.
"""

from __future__ import annotations

import time

NAMES = ("apply", "step", "events", "read", "channel", "encode")


class Phases:
    """Per-phase durations [ns], one list per phase, one entry per step. A step may visit a
    phase more than once (a batch sent in parts, ``link._run_batch``): its entry is the sum."""

    def __init__(self) -> None:
        self.ns: dict[str, list[int]] = {name: [] for name in NAMES}
        self._t = 0
        self._open: set[str] = set()  # the phases the current step has an entry for

    def start(self) -> None:
        """A new step, its first phase starting now."""
        self._open.clear()
        self._t = time.perf_counter_ns()

    def resume(self) -> None:
        """The same step, its next phase starting now (the time since the last lap was
        another process's, or waiting)."""
        self._t = time.perf_counter_ns()

    def lap(self, name: str) -> None:
        """Closes phase ``name`` at now (added to the step's entry for it); the next phase
        starts here."""
        t = time.perf_counter_ns()
        if name in self._open:
            self.ns[name][-1] += t - self._t
        else:
            self.ns[name].append(t - self._t)
            self._open.add(name)
        self._t = t

    def total(self) -> int:
        """The current step's time in its phases so far [ns]."""
        return sum(self.ns[name][-1] for name in self._open)

    def to_json(self) -> dict[str, list[int]]:
        return {name: v for name, v in self.ns.items() if v}
