"""Recording: one oracle episode at 512×512 (wall time; target ≤ 60 s on a 2-core machine)
and the recording overhead — the same seeded episode written through EpisodeWriter vs. run
with a sink that skips the writer entirely (`SkippingEpisodeWriter`: every step method
returns before building or serialising a message, so what remains is the source's own
work). Ratio = with writer / skipping sink; target ≤ 1.05×.

The self-describing topics (contract 1.1: /owmm/episode, /owmm/result, /robot_description,
and the decision overlay /owmm/agent/annotations + /owmm/agent/markers built in
`StepWriter.end`) are measured on their own: the same writer with them off
(`PlainEpisodeWriter`), in the same interleaved rounds. Ratio = writer / plain writer;
target ≤ 1.03× (they cost at most 3 % of recording time).

`owmm_logs.writer.NullEpisodeWriter` is not that baseline: its steps still build and
serialise every message and only drop them at the end, which hides most of the writer's
cost (it measured 1.005× where skipping the logging shows ~1.05×).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import recorders.pybullet_fetch.agent_loop as agent_loop  # noqa: E402
from owmm_logs import contract  # noqa: E402
from owmm_logs.reader import EpisodeReader  # noqa: E402
from owmm_logs.vlm import load_model  # noqa: E402
from owmm_logs.writer import EpisodeWriter, NullEpisodeWriter, NullStepWriter, StepWriter  # noqa: E402

SEEDS = (100, 101, 102)
TARGET_RATIO = 1.05
TARGET_EPISODE_S = 60.0
TARGET_EXTRA_RATIO = 1.03
EXTRA_TOPICS = frozenset({contract.EPISODE_TOPIC, contract.RESULT_TOPIC, contract.ROBOT_DESCRIPTION,
                          contract.ANNOTATIONS, contract.MARKERS})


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


class PlainEpisodeWriter(EpisodeWriter):
    """EpisodeWriter with the self-describing topics off (`EXTRA_TOPICS`): no URDF and no
    decision overlay (the writer's own options, so the overlay is not built either), and no
    /owmm/episode or /owmm/result message (their metadata records stay, as before contract
    1.1). `main` checks the files it writes lack exactly those topics."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{**kwargs, "robot_description": False, "decisions": False})
        self._episode_sent = True       # the writer sends /owmm/episode with its first unit otherwise

    def _put_raw(self, pending: Any, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        if topic != contract.RESULT_TOPIC:
            super()._put_raw(pending, topic, stamp_ns, data)


@contextmanager
def plain_writer() -> Iterator[None]:
    """`record_episode(..., output=path)` writes through `PlainEpisodeWriter` meanwhile."""
    saved = agent_loop.EpisodeWriter
    agent_loop.EpisodeWriter = PlainEpisodeWriter      # type: ignore[misc]
    try:
        yield
    finally:
        agent_loop.EpisodeWriter = saved               # type: ignore[misc]


def _topics(path: Path) -> set[str]:
    with EpisodeReader(path) as r:
        return {c.topic for c in r.channels()}


def run(seed: int, output: Path | None) -> float:
    t = time.perf_counter()
    res = agent_loop.record_episode("test", seed, load_model("oracle"), output)
    assert res.outcome == "success", res.reason
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=len(SEEDS), help=f"how many of the seeds {SEEDS} to run")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds per seed (best of each kept)")
    args = ap.parse_args(argv if argv is not None else [])
    seeds = SEEDS[:max(1, args.seeds)]
    assert {"camera", "tf", "joint_state", "request", "response", "action"} <= set(_MESSAGE_METHODS)
    with tempfile.TemporaryDirectory() as d:
        walls, plains, nulls = [], [], []
        for seed in seeds:
            # Interleave the three and keep the best of each, so all see the same machine.
            real, plain = Path(d) / f"{seed}.mcap", Path(d) / f"{seed}-plain.mcap"
            w, p, n = float("inf"), float("inf"), float("inf")
            for _ in range(max(1, args.rounds)):
                w = min(w, run(seed, real))
                with plain_writer():
                    p = min(p, run(seed, plain))
                with skipping_sink():
                    n = min(n, run(seed, None))
            missing = EXTRA_TOPICS - _topics(real)
            assert not missing, f"the writer wrote no {sorted(missing)}: nothing to measure"
            assert _topics(real) - _topics(plain) == EXTRA_TOPICS, "the plain writer must leave out exactly those"
            walls.append(w)
            plains.append(p)
            nulls.append(n)
        t_writer, t_plain, t_null = sum(walls), sum(plains), sum(nulls)
    worst = max(walls)
    print(f"one oracle episode at 512×512: {worst:.2f} s worst of seeds {seeds} "
          f"(mean {t_writer / len(seeds):.2f} s; target ≤ {TARGET_EPISODE_S:.0f} s)")
    ratio = t_writer / t_null
    print(f"recording overhead: with writer {t_writer:.2f} s · skipping sink {t_null:.2f} s · "
          f"ratio {ratio:.3f}× (target ≤ {TARGET_RATIO}×)")
    extra = t_writer / t_plain
    print(f"self-describing topics: with them {t_writer:.2f} s · without {t_plain:.2f} s · "
          f"ratio {extra:.3f}× (target ≤ {TARGET_EXTRA_RATIO}×)")
    return [{"bench": "record: one oracle episode 512², worst seed", "value": worst, "unit": "s",
             "target": f"≤ {TARGET_EPISODE_S:.0f} s", "ok": worst <= TARGET_EPISODE_S},
            {"bench": "record: overhead, writer vs. skipping sink", "writer_s": t_writer, "null_s": t_null,
             "ratio": ratio, "target": f"≤ {TARGET_RATIO}×", "ok": ratio <= TARGET_RATIO},
            {"bench": "record: self-describing topics, writer vs. writer without them", "writer_s": t_writer,
             "plain_s": t_plain, "ratio": extra, "target": f"≤ {TARGET_EXTRA_RATIO}×",
             "ok": extra <= TARGET_EXTRA_RATIO}]


if __name__ == "__main__":
    main(sys.argv[1:])
