"""Recording: one oracle episode at 512×512 (wall time; target ≤ 60 s on a 2-core machine)
and the recording overhead — the same seeded episode written through EpisodeWriter vs. run
with a sink that skips the writer entirely (`SkippingEpisodeWriter`: every step method
returns before building or serialising a message, the step's end builds no decision
overlay, and the source's polling of the simulator's joint states and tf, done only to log
them at ~100 Hz, is skipped too; what remains is the source's own work). Ratio = with
writer / skipping sink; target ≤ 1.05×.

The self-describing topics (contract 1.1: /owmm/episode, /owmm/result, /robot_description,
and the decision overlay /owmm/agent/annotations + /owmm/agent/markers built in
`StepWriter.end`) are measured on their own: the same writer with them off
(`PlainEpisodeWriter`), in the same interleaved rounds. Ratio = writer / plain writer;
target ≤ 1.03× (they cost at most 3 % of recording time).

Each round runs the three in a different order (rotated), so that none always runs first
after the previous round's; the best time of each counts.

``--scenes-against REV`` measures what the scenes cost instead: the same oracle episodes
(test split, 512², written to a log) recorded by this tree and by the tree at git revision
REV (a temporary `git worktree`; default the commit before the textured scenes), each in a
fresh interpreter, alternating, best of `--rounds`; both warmed once first (our generated
textures and meshes are cached on disk after a scene's first build). Ratio = ours / REV's;
target ≤ 1.5×. Wall and CPU time of the episode are both printed.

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
from typing import Any, TypedDict

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import recorders.pybullet_fetch.agent_loop as agent_loop
from bench._common import smoke, smoke_or
from owmm_logs import contract
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from owmm_logs.writer import (
    EpisodeWriter,
    NullEpisodeWriter,
    NullStepWriter,
    StepWriter,
)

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


def _no_state(self: Any, s: StepWriter, t_ns: int) -> None:
    """The agent loop's joint-state and tf logging, skipped (the polling is for the log only)."""


@contextmanager
def skipping_sink() -> Iterator[None]:
    """`record_episode(..., output=None)` runs with `SkippingEpisodeWriter`, and without
    polling the simulator's state for the log, meanwhile."""
    episode = agent_loop._Episode
    assert callable(getattr(episode, "_log_state", None)), "the agent loop logs its state elsewhere now"
    saved, saved_state = agent_loop.NullEpisodeWriter, episode._log_state
    agent_loop.NullEpisodeWriter = SkippingEpisodeWriter      # type: ignore[misc]  # patched for the measurement
    episode._log_state = _no_state                            # type: ignore[method-assign]  # patched for the measurement
    try:
        yield
    finally:
        agent_loop.NullEpisodeWriter = saved                 # type: ignore[misc]  # restoring the patch
        episode._log_state = saved_state                     # type: ignore[method-assign]  # restoring the patch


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
    agent_loop.EpisodeWriter = PlainEpisodeWriter      # type: ignore[misc]  # patched for the measurement
    try:
        yield
    finally:
        agent_loop.EpisodeWriter = saved               # type: ignore[misc]  # restoring the patch


def _topics(path: Path) -> set[str]:
    with EpisodeReader(path) as r:
        return {c.topic for c in r.channels()}


class _Tiny(TypedDict, total=False):
    """`record_episode`'s size arguments a smoke run sets."""
    max_steps: int
    width: int
    height: int


def run(seed: int, output: Path | None) -> tuple[float, float]:
    """Wall time and this process's CPU time of one episode (the simulator renders in process)."""
    # smoke: a 64² camera and 3 steps, too few to succeed (the outcome is not checked then)
    tiny: _Tiny = {"max_steps": 3, "width": 64, "height": 64} if smoke() else {}
    t, c = time.perf_counter(), time.process_time()
    res = agent_loop.record_episode("test", seed, load_model("oracle"), output, **tiny)
    assert res.outcome == "success" or smoke(), res.reason
    return time.perf_counter() - t, time.process_time() - c


OLD_SCENES_REV = "76be04d"
"""The last commit with the flat-coloured primitive scenes."""
TARGET_SCENE_RATIO = 1.5
_CHILD = """
import sys, time, tempfile, pathlib
sys.path.insert(0, {root!r})
import recorders.pybullet_fetch.agent_loop as agent_loop
from owmm_logs.vlm import load_model
assert agent_loop.__file__.startswith({root!r}), agent_loop.__file__
with tempfile.TemporaryDirectory() as d:
    t, c = time.perf_counter(), time.process_time()
    res = agent_loop.record_episode("test", {seed}, load_model("oracle"), pathlib.Path(d) / "e.mcap")
    print(time.perf_counter() - t, time.process_time() - c, res.outcome)
"""


def _child_episode(root: Path, seed: int) -> tuple[float, float, str]:
    import subprocess
    out = subprocess.run([sys.executable, "-c", _CHILD.format(root=str(root), seed=seed)], cwd=root,
                         capture_output=True, text=True, check=True).stdout.split()
    return float(out[-3]), float(out[-2]), out[-1]


def scenes_against(rev: str, seeds: tuple[int, ...], rounds: int) -> list[dict[str, object]]:
    """This tree's scenes against revision `rev`'s, episode for episode (see the module doc)."""
    import subprocess
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as d:
        old = Path(d) / "old"
        subprocess.run(["git", "-C", str(here), "worktree", "add", "--detach", "-q", str(old), rev], check=True)
        try:
            rows: list[tuple[int, dict[str, tuple[float, float]], dict[str, str]]] = []
            for seed in seeds:
                for root in (here, old):
                    _child_episode(root, seed)          # warm: the asset cache, the page cache
                best = {"new": (float("inf"), float("inf")), "old": (float("inf"), float("inf"))}
                outcome: dict[str, str] = {}
                for r in range(max(1, rounds)):
                    for kind in (("new", "old") if r % 2 == 0 else ("old", "new")):
                        t, c, o = _child_episode(here if kind == "new" else old, seed)
                        best[kind] = (min(best[kind][0], t), min(best[kind][1], c))
                        outcome[kind] = o
                rows.append((seed, best, outcome))
        finally:
            subprocess.run(["git", "-C", str(here), "worktree", "remove", "--force", str(old)], check=False)
    new_t, old_t = sum(b["new"][0] for _, b, _ in rows), sum(b["old"][0] for _, b, _ in rows)
    new_c, old_c = sum(b["new"][1] for _, b, _ in rows), sum(b["old"][1] for _, b, _ in rows)
    for seed, b, outcomes in rows:
        print(f"  test-{seed}: textured {b['new'][0]:.2f} s ({outcomes['new']}) · {rev} {b['old'][0]:.2f} s "
              f"({outcomes['old']})")
    ratio = new_t / old_t
    print(f"scenes: textured {new_t:.2f} s · flat ({rev}) {old_t:.2f} s · ratio {ratio:.3f}× "
          f"(target ≤ {TARGET_SCENE_RATIO}×); CPU {new_c:.2f} s · {old_c:.2f} s · {new_c / old_c:.3f}×")
    # a ratio of episodes that ended differently compares unlike work: no verdict then
    same = all(o["new"] == o["old"] == "success" for _, _, o in rows)
    if not same:
        print("scenes: an episode did not succeed in both trees; the ratio is not a verdict")
    return [{"bench": f"record: textured scenes vs. {rev}'s", "new_s": new_t, "old_s": old_t, "ratio": ratio,
             "cpu_ratio": new_c / old_c, "target": f"≤ {TARGET_SCENE_RATIO}×",
             "ok": same and ratio <= TARGET_SCENE_RATIO}]


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # smoke: one seed, one round
    ap.add_argument("--seeds", type=int, default=smoke_or(len(SEEDS), 1),
                    help=f"how many of the seeds {SEEDS} to run")
    ap.add_argument("--rounds", type=int, default=smoke_or(3, 1),
                    help="interleaved rounds per seed (best of each kept)")
    ap.add_argument("--scenes-against", metavar="REV", nargs="?", const=OLD_SCENES_REV, default=None,
                    help=f"measure the scenes' cost against git revision REV's (default {OLD_SCENES_REV})")
    args = ap.parse_args(argv if argv is not None else [])
    seeds = SEEDS[:max(1, args.seeds)]
    if args.scenes_against:
        return scenes_against(args.scenes_against, seeds, args.rounds)
    assert {"camera", "tf", "joint_state", "request", "response", "action"} <= set(_MESSAGE_METHODS)
    with tempfile.TemporaryDirectory() as d:
        walls, plains, nulls = [], [], []
        cpus: list[tuple[float, float, float]] = []
        for seed in seeds:
            # Interleave the three and keep the best of each, so all see the same machine.
            real, plain = Path(d) / f"{seed}.mcap", Path(d) / f"{seed}-plain.mcap"
            best = {"writer": float("inf"), "plain": float("inf"), "skip": float("inf")}
            cpu = dict(best)
            for r in range(max(1, args.rounds)):
                order = list(best)[r % 3:] + list(best)[:r % 3]
                for kind in order:
                    if kind == "writer":
                        t, c = run(seed, real)
                    elif kind == "plain":
                        with plain_writer():
                            t, c = run(seed, plain)
                    else:
                        with skipping_sink():
                            t, c = run(seed, None)
                    best[kind], cpu[kind] = min(best[kind], t), min(cpu[kind], c)
            w, p, n = best["writer"], best["plain"], best["skip"]
            missing = EXTRA_TOPICS - _topics(real)
            assert not missing, f"the writer wrote no {sorted(missing)}: nothing to measure"
            assert _topics(real) - _topics(plain) == EXTRA_TOPICS, "the plain writer must leave out exactly those"
            walls.append(w)
            plains.append(p)
            nulls.append(n)
            cpus.append((cpu["writer"], cpu["plain"], cpu["skip"]))
        t_writer, t_plain, t_null = sum(walls), sum(plains), sum(nulls)
        c_writer, c_plain, c_null = (sum(c[i] for c in cpus) for i in range(3))
    worst = max(walls)
    print(f"one oracle episode at 512×512: {worst:.2f} s worst of seeds {seeds} "
          f"(mean {t_writer / len(seeds):.2f} s; target ≤ {TARGET_EPISODE_S:.0f} s)")
    ratio = t_writer / t_null
    print(f"recording overhead: with writer {t_writer:.2f} s · skipping sink {t_null:.2f} s · "
          f"ratio {ratio:.3f}× (target ≤ {TARGET_RATIO}×); CPU {c_writer:.2f} s · {c_null:.2f} s · "
          f"{c_writer / c_null:.3f}×")
    extra = t_writer / t_plain
    print(f"self-describing topics: with them {t_writer:.2f} s · without {t_plain:.2f} s · "
          f"ratio {extra:.3f}× (target ≤ {TARGET_EXTRA_RATIO}×); CPU {c_writer:.2f} s · {c_plain:.2f} s · "
          f"{c_writer / c_plain:.3f}×")
    return [{"bench": "record: one oracle episode 512², worst seed", "value": worst, "unit": "s",
             "target": f"≤ {TARGET_EPISODE_S:.0f} s", "ok": worst <= TARGET_EPISODE_S},
            {"bench": "record: overhead, writer vs. skipping sink", "writer_s": t_writer, "null_s": t_null,
             "cpu_ratio": c_writer / c_null,
             "ratio": ratio, "target": f"≤ {TARGET_RATIO}×", "ok": ratio <= TARGET_RATIO},
            {"bench": "record: self-describing topics, writer vs. writer without them", "writer_s": t_writer,
             "plain_s": t_plain, "cpu_ratio": c_writer / c_plain, "ratio": extra,
             "target": f"≤ {TARGET_EXTRA_RATIO}×", "ok": extra <= TARGET_EXTRA_RATIO}]


if __name__ == "__main__":
    main(sys.argv[1:])
