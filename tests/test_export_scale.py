"""`owmm export-sft` at scale: the same bytes with N workers, shards whose stats add up to
the unsharded run's, image sizes from headers, and memory flat in the length of a log."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from recorders.synthetic import SyntheticSpec, write_synthetic_episode
from replayers.sft import ExportOptions, export_sft, iter_dataset_steps
from replayers.sft.extract import image_size
from tests.conftest import REPO, run_owmm
from tests.export_support import tree_bytes


@pytest.fixture(scope="module")
def serial(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial") / "all"
    export_sft([expert_logs], ExportOptions(output=out))
    return out


def test_workers_give_the_same_dataset_bytes(expert_logs: Path, serial: Path, tmp_path: Path) -> None:
    p = run_owmm("export-sft", str(expert_logs), "-o", str(tmp_path / "two"), "--workers", "2", "--no-progress")
    assert p.returncode == 0, p.stderr
    assert tree_bytes(tmp_path / "two") == tree_bytes(serial)


def test_shards_are_datasets_whose_stats_add_up(expert_logs: Path, serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "sharded"
    result = export_sft([expert_logs], ExportOptions(output=out, shard_size=2, workers=2))
    whole = json.loads((serial / "stats.json").read_text())
    agg = json.loads((out / "stats.json").read_text())
    assert agg == result.stats
    shards = sorted(p for p in out.iterdir() if p.is_dir())
    assert [s.name for s in shards] == ["shard-00000", "shard-00001", "shard-00002"]    # 5 episodes, 2 a shard
    for key in ("samples", "steps", "by_action", "dropped", "dropped_by_action", "episodes", "validity"):
        assert agg[key] == whole[key], key
    assert sum(s["samples"] for s in agg["shards"]) == whole["samples"]
    meta = json.loads((out / "meta.json").read_text())
    assert sorted(meta) == [f"owmm_sft_{s.name}" for s in shards]
    ids = [s.id for shard in shards for s in iter_dataset_steps(shard)]
    assert ids == [s.id for s in iter_dataset_steps(serial)]
    for shard in shards:
        assert json.loads((shard / "meta.json").read_text())["owmm_sft"]["length"] == \
            json.loads((shard / "stats.json").read_text())["samples"]


def test_image_size_reads_the_header_of_png_and_jpeg() -> None:
    img = np.zeros((37, 53, 3), np.uint8)
    for ext in (".png", ".jpg"):
        ok, buf = cv2.imencode(ext, img)
        assert ok and image_size(buf.tobytes()) == (53, 37)
    ok, buf = cv2.imencode(".png", np.random.default_rng(0).integers(0, 255, (300, 400, 3), dtype=np.uint8))
    assert image_size(buf.tobytes()[:64]) == (400, 300)        # the header alone: no pixel is decoded
    assert image_size(b"not an image") is None and image_size(b"") is None


def test_memory_is_flat_in_the_length_of_a_log(tmp_path: Path) -> None:
    """A log 4× as long costs about what a short one does: no step is held past its pass."""
    import tracemalloc

    def peak(steps: int) -> int:
        log = write_synthetic_episode(tmp_path / f"s{steps}.mcap", SyntheticSpec(
            episode_id=f"long-{steps}", steps=steps, width=256, height=256, noise=True))
        tracemalloc.start()
        try:
            export_sft([log], ExportOptions(output=tmp_path / f"out{steps}", rules=_all_steps()))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    short, long = peak(6), peak(24)
    assert long < 1.3 * short + 1_000_000, (short, long)


def _all_steps():
    from replayers.sft import Rules
    return Rules(all_steps=True)


def test_a_dead_export_worker_is_one_error_and_writes_nothing(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import os
    import signal
    import sys

    from replayers.sft import logs_to_dataset
    from replayers.sft.logs_to_dataset import ExportError
    if not sys.platform.startswith("linux"):
        pytest.skip("the workers are forked (they see the patched function) on Linux only")
    for i in (1, 2):
        write_synthetic_episode(tmp_path / "logs" / f"e{i}.mcap", SyntheticSpec(episode_id=f"e-{i}", seed=i, steps=2,
                                                                                width=32, height=32))
    # forked workers inherit the patch (forked whatever this test process has loaded): each
    # is killed as the OOM killer would
    import multiprocessing as mp
    monkeypatch.setattr(logs_to_dataset, "pool_context", lambda: mp.get_context("fork"))
    monkeypatch.setattr(logs_to_dataset, "export_log", lambda *a: os.kill(os.getpid(), signal.SIGKILL))
    out = tmp_path / "out"
    with pytest.raises(ExportError, match=f"a worker process died .*nothing was written to {out}"):
        export_sft([tmp_path / "logs"], ExportOptions(output=out, workers=2))
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]


_FORK_SERVER_EXPORT = r"""
import sys, types
sys.modules["torch"] = types.ModuleType("torch")      # as after loading an `hf` model: no forks
from pathlib import Path
from owmm_logs.parallel import pool_context
from replayers.sft import ExportOptions, export_sft
assert pool_context().get_start_method() == "forkserver"
logs, out = Path(sys.argv[1]), Path(sys.argv[2])
export_sft([logs], ExportOptions(output=out / "w1", shard_size=2))
for run in range(4):       # a pool a shard, 4 times over: a stuck pool shows up in a run or two
    export_sft([logs], ExportOptions(output=out / f"w2-{run}", shard_size=2, workers=2))
"""


def test_a_fork_server_pool_exports_every_shard_the_same(tmp_path: Path) -> None:
    """Workers from a fork server (a process that loaded torch), one pool a shard of short
    logs (a second worker starts late): each pool ends cleanly, none waiting on a stopped
    worker, and the bytes match one worker's."""
    for i in range(5):
        write_synthetic_episode(tmp_path / "logs" / f"e{i}.mcap",
                                SyntheticSpec(episode_id=f"e-{i}", seed=i, steps=4, width=32, height=32))
    p = subprocess.run([sys.executable, "-c", _FORK_SERVER_EXPORT, str(tmp_path / "logs"), str(tmp_path / "out")],
                       cwd=REPO, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-2000:]
    for run in range(4):
        assert tree_bytes(tmp_path / "out" / f"w2-{run}") == tree_bytes(tmp_path / "out" / "w1")
