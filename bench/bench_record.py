"""Recording: one oracle episode at 512×512 (wall time; target ≤ 60 s on a 2-core machine)
and the recording overhead — the same seeded episode written through EpisodeWriter vs. run
with a sink that skips the writer entirely (`SkippingEpisodeWriter`: every step method
returns before building or serialising a message, so what remains is the source's own
work). Ratio = with writer / skipping sink; target ≤ 1.05×.

`owmm_logs.writer.NullEpisodeWriter` is not that baseline: its steps still build and
serialise every message and only drop them at the end, which hides most of the writer's
cost (it measured 1.005× where skipping the logging shows ~1.05×).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import recorders.pybullet_fetch.agent_loop as agent_loop  # noqa: E402
from owmm_logs.vlm import load_model  # noqa: E402
from owmm_logs.writer import NullEpisodeWriter, NullStepWriter, StepWriter  # noqa: E402

SEEDS = (100, 101, 102)
TARGET_RATIO = 1.05
TARGET_EPISODE_S = 60.0


def _skip(name: str) -> Callable[..., None]:
    def method(self: NullStepWriter, stamp_ns: int, *_: Any, **__: Any) -> None:
        self.end_ns = max(self.end_ns, int(stamp_ns))     # the step's extent, nothing else
    method.__name__ = name
    return method


# Every message method of a step (the sensors, the agent topics, `write`, and any a newer
# writer adds): found by name, so that a new topic cannot slip back into the baseline.
_MESSAGE_METHODS = sorted(n for n, v in vars(StepWriter).items()
                          if callable(v) and not n.startswith("_") and n not in ("end", "abort"))
SkippingStepWriter = type("SkippingStepWriter", (NullStepWriter,), {n: _skip(n) for n in _MESSAGE_METHODS})


class SkippingEpisodeWriter(NullEpisodeWriter):
    """The EpisodeWriter interface doing no logging work at all (see the module doc)."""

    def begin_step(self, start_ns: int, index: int | None = None) -> NullStepWriter:
        step = super().begin_step(start_ns, index)
        step.__class__ = SkippingStepWriter     # the same step, its message methods skipped
        return step


@contextmanager
def skipping_sink() -> Iterator[None]:
    """`record_episode(..., output=None)` runs with `SkippingEpisodeWriter` meanwhile."""
    saved = agent_loop.NullEpisodeWriter
    agent_loop.NullEpisodeWriter = SkippingEpisodeWriter      # type: ignore[misc]
    try:
        yield
    finally:
        agent_loop.NullEpisodeWriter = saved                 # type: ignore[misc]


def run(seed: int, output: Path | None) -> float:
    t = time.perf_counter()
    res = agent_loop.record_episode("test", seed, load_model("oracle"), output)
    assert res.outcome == "success", res.reason
    return time.perf_counter() - t


def main() -> list[dict[str, object]]:
    assert {"camera", "tf", "joint_state", "request", "response", "action"} <= set(_MESSAGE_METHODS)
    with tempfile.TemporaryDirectory() as d:
        walls, nulls = [], []
        for seed in SEEDS:
            # Alternate and keep the best of three of each, so both see the same machine.
            w, n = float("inf"), float("inf")
            for _ in range(3):
                w = min(w, run(seed, Path(d) / f"{seed}.mcap"))
                with skipping_sink():
                    n = min(n, run(seed, None))
            walls.append(w)
            nulls.append(n)
        t_writer, t_null = sum(walls), sum(nulls)
    worst = max(walls)
    print(f"one oracle episode at 512×512: {worst:.2f} s worst of seeds {SEEDS} "
          f"(mean {t_writer / len(SEEDS):.2f} s; target ≤ {TARGET_EPISODE_S:.0f} s)")
    ratio = t_writer / t_null
    print(f"recording overhead: with writer {t_writer:.2f} s · skipping sink {t_null:.2f} s · "
          f"ratio {ratio:.3f}× (target ≤ {TARGET_RATIO}×)")
    return [{"bench": "record: one oracle episode 512², worst seed", "value": worst, "unit": "s",
             "target": f"≤ {TARGET_EPISODE_S:.0f} s", "ok": worst <= TARGET_EPISODE_S},
            {"bench": "record: overhead, writer vs. skipping sink", "writer_s": t_writer, "null_s": t_null,
             "ratio": ratio, "target": f"≤ {TARGET_RATIO}×", "ok": ratio <= TARGET_RATIO}]


if __name__ == "__main__":
    main()
