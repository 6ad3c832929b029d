"""Offline replay throughput: `owmm replay` with a cassette, one worker and two.

* steps/s on one worker over logged 512² steps, with the model's own time (the
  cassette's file reads, measured around every `Model.answer` call) taken out — bar
  ≥ 200 steps/s. Baseline in the same run: the least any replay must do, a hand-written
  loop that reads every step with `EpisodeReader` and parses the logged answer (no
  prompt rebuild, drift check, back-projection, scoring or output). Ratio = ours /
  baseline steps/s.
* the speed-up of 2 workers over 1 on the same ≥ 200 steps (whole runs, pool start
  included) — bar ≥ 1.6×. On a 2-core machine the parent process shares those cores
  with both workers, so this is the worst case for the pool.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import OUT, smoke, smoke_or, synthetic_log
from owmm_logs.agent.parse import parse_action
from owmm_logs.reader import EpisodeReader
from replayers.replay import ReplayOptions, replay

EPISODES, STEPS = 8, 200          # 1,600 steps at 512² in all: long enough that starting
#                                   the worker pool does not dominate the comparison


def sizes() -> tuple[int, int, int]:
    """(episodes, steps, image side) of the logs; smoke: 2 episodes of 5 steps at 64²."""
    return smoke_or((EPISODES, STEPS, 512), (2, 5, 64))


def logs() -> list[Path]:
    episodes, steps, side = sizes()
    return [synthetic_log(f"replay_{steps}_{i}" + smoke_or("", f"_{side}"), steps=steps, width=side, height=side)
            for i in range(episodes)]


def cassette(paths: list[Path]) -> str:
    """A cassette of the oracle's answers to these logs, recorded once."""
    episodes, steps, _ = sizes()
    d = (OUT / "smoke" if smoke() else OUT) / f"replay_cassette_{episodes}x{steps}"
    if not (d / "cassette.json").exists():
        with tempfile.TemporaryDirectory() as tmp:
            replay(paths, ReplayOptions(model=f"cassette:{d}?mode=record-new&model=oracle",
                                        run_dir=Path(tmp) / "run", progress=False))
    return f"cassette:{d}"


def _cpu_busy_s() -> float:
    """Core-seconds the whole machine has been busy (all processes), from /proc/stat."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except OSError:
        return float("nan")
    return (sum(fields[:8]) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def run(paths: list[Path], spec: str, workers: int) -> tuple[float, float, int, float]:
    """(wall s, model s, steps, core-seconds other processes used meanwhile) of one run."""
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    try:
        busy0, own0 = _cpu_busy_s(), _own_cpu_s()
        t = time.perf_counter()
        result = replay(paths, ReplayOptions(model=spec, run_dir=tmp / "run", workers=workers, progress=False))
        wall = time.perf_counter() - t
        others = max(0.0, (_cpu_busy_s() - busy0) - (_own_cpu_s() - own0))
        assert result.summary["counts"]["errors"] == 0
        model_s = sum(json.loads(line)["model_s"] or 0.0 for line in (tmp / "run" / "timings.jsonl").open())
        return wall, model_s, result.summary["counts"]["steps"], others
    finally:
        shutil.rmtree(tmp)


def baseline(paths: list[Path]) -> tuple[float, int]:
    t = time.perf_counter()
    n = 0
    for p in paths:
        with EpisodeReader(p) as r:
            for step in r:
                parse_action(step.response or "")
                n += 1
    return time.perf_counter() - t, n


_Timed = TypeVar("_Timed", bound=tuple[Any, ...])


def best(fn: Callable[[], _Timed], repeat: int = 5) -> _Timed:
    """The run of `fn` (its first value: the wall time) that took the least time."""
    return min((fn() for _ in range(smoke_or(repeat, 1))), key=lambda r: r[0])     # smoke: one run


def main() -> list[dict[str, object]]:
    paths = logs()
    spec = cassette(paths)
    wall1, model1, n, others1 = best(lambda: run(paths, spec, 1))
    base_s, nb = best(lambda: baseline(paths))
    assert n == nb == sizes()[0] * sizes()[1]
    ours_rate = n / (wall1 - model1)
    base_rate = n / base_s
    print(f"replay cassette, 1 worker, {n} steps {sizes()[2]}²: {n / wall1:.0f} steps/s whole run · "
          f"{ours_rate:.0f} steps/s without the model's {model1 * 1e3:.0f} ms · baseline read+parse loop "
          f"{base_rate:.0f} steps/s · ratio {ours_rate / base_rate:.2f}× (bar ≥ 200 steps/s)")
    wall2, _, _, others2 = best(lambda: run(paths, spec, 2))
    print(f"replay cassette, 2 workers vs 1, {n} steps: {wall2 * 1e3:.0f} ms vs {wall1 * 1e3:.0f} ms · "
          f"speed-up {wall1 / wall2:.2f}× (bar ≥ 1.6×; {_cores()} cores; other processes kept "
          f"{others2 / wall2:.2f} / {others1 / wall1:.2f} cores busy during the 2 / 1-worker runs)")
    return [{"bench": "replay steps/s", "ours": ours_rate, "baseline": base_rate, "target": "≥ 200 steps/s"},
            {"bench": "replay 2 workers speed-up", "ours_s": wall2, "baseline_s": wall1,
             "ratio": wall1 / wall2, "target": "≥ 1.6×"}]


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


if __name__ == "__main__":
    main()
