"""The planners' control tick: motion is sampled, and simulation time advanced, in whole ticks."""

from __future__ import annotations

DEFAULT_TICK_HZ = 20.0


def tick_ns(tick_hz: float) -> int:
    """The length of one tick at `tick_hz`, in integer nanoseconds."""
    return int(round(1e9 / float(tick_hz)))
