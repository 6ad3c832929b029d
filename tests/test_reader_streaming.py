"""The reader streams: memory does not grow with the log, and step(k) reads only step k."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest

from owmm_logs.reader import EpisodeReader
from recorders.synthetic import SyntheticSpec, write_synthetic_episode


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    d = tmp_path_factory.mktemp("stream")
    return {n: write_synthetic_episode(d / f"n{n}.mcap", SyntheticSpec(seed=5, steps=n, width=96, height=96, noise=True))
            for n in (10, 100)}


def _peak_while_iterating(path: Path) -> int:
    with EpisodeReader(path) as r:
        tracemalloc.start()
        try:
            for step in r:
                assert step.rgb is not None and step.depth is not None
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()


def test_iteration_memory_does_not_grow_with_the_log(logs: dict[int, Path]) -> None:
    small, big = _peak_while_iterating(logs[10]), _peak_while_iterating(logs[100])
    assert logs[100].stat().st_size > 5 * logs[10].stat().st_size
    assert big < 1.5 * small + 200_000, (small, big)


def _bytes_read() -> int:
    """Bytes this process has read through read(2) and the like (Linux's /proc/self/io)."""
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("rchar:"):
            return int(line.split()[1])
    raise AssertionError("no rchar in /proc/self/io")


@pytest.mark.skipif(not Path("/proc/self/io").is_file(), reason="reads are counted through /proc/self/io")
def test_step_k_reads_only_its_own_chunks(logs: dict[int, Path]) -> None:
    path = logs[100]
    size = path.stat().st_size
    with EpisodeReader(path) as r:
        _ = r.scene_frames          # the preamble is read once, up front
        r.step(0)                   # and whatever a first step loads (decoders, modules)
        before = _bytes_read()
        s = r.step(99)
        read = _bytes_read() - before
        assert s.index == 99 and s.rgb is not None
        per_step = size / 100
        assert read < 2 * per_step, (read, per_step)
