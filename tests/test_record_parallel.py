"""`owmm record --workers / --ray / --resume` and `owmm synth`: the same bytes whatever the
engine, and a killed run resumes to the same logs and manifest."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TypedDict

import pytest

from owmm_logs.reader import EpisodeReader
from recorders.record import RecordSpec, record_episodes
from tests.conftest import REPO, run_owmm
from tests.pool_support import assert_interrupt_stops_busy_workers


class _Tiny(TypedDict):
    width: int
    height: int
    max_steps: int


TINY: _Tiny = {"width": 96, "height": 96, "max_steps": 8}


def _spec(seed: int = 5, n: int = 3) -> RecordSpec:
    return RecordSpec("oracle", "test", seed, n, **TINY)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.startswith(".")}


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    record_episodes(_spec(), out)
    return out


def test_two_workers_write_the_same_bytes_as_one(serial: Path, tmp_path: Path) -> None:
    table = record_episodes(_spec(), tmp_path, workers=2)
    assert [e["episode_id"] for e in table["episodes"]] == ["test-000005", "test-000006", "test-000007"]
    assert _files(tmp_path) == _files(serial)
    with EpisodeReader(tmp_path / "test-000005.mcap") as r:
        assert r.episode.extra["renderer"] in ("tiny", "egl")     # provenance of the pixels


def test_resume_keeps_valid_logs_and_redoes_the_rest(serial: Path, tmp_path: Path) -> None:
    for name, data in _files(serial).items():
        (tmp_path / name).write_bytes(data)
    kept = tmp_path / "test-000007.mcap"
    before = kept.stat()
    (tmp_path / "test-000006.mcap").unlink()                       # never finished
    (tmp_path / "test-000005.mcap").write_bytes(_files(serial)["test-000005.mcap"][:30_000])   # torn
    (tmp_path / "test-000006.mcap.x1y2.partial").write_bytes(b"\x89MCAP0\r\n")                # a killed writer's
    p = run_owmm("record", "--split", "test", "--scene-seed", "5", "--episodes", "3", "--width", "96",
                 "--height", "96", "--max-steps", "8", "-o", str(tmp_path))
    assert p.returncode == 2 and "--overwrite" in p.stderr and "Traceback" not in p.stderr
    record_episodes(_spec(), tmp_path, resume=True)
    assert _files(tmp_path) == _files(serial)
    after = kept.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)   # not rewritten


@pytest.mark.parametrize("other", [{"width": 64, "height": 64}, {"policy": "baseline:center"}, {"max_steps": 2},
                                   {"renderer": "tiny"}], ids=["camera", "policy", "max_steps", "renderer"])
def test_resume_redoes_a_log_of_other_options(serial: Path, tmp_path: Path, other: dict[str, object]) -> None:
    with EpisodeReader(serial / "test-000005.mcap") as r:
        used = r.episode.extra["renderer"]
    opts = {**TINY, **other}
    policy = str(opts.pop("policy", "oracle"))
    if "renderer" in other:                  # recorded with the other renderer, resumed naming the first
        opts["renderer"] = "egl" if used == "tiny" else "tiny"
    # serial: the model is checked before the run; in a pool by the workers, which load it
    for workers in (1, 2):
        record_episodes(RecordSpec(policy, "test", 5, 2, **opts), tmp_path,  # type: ignore[arg-type]  # the cases give RecordSpec's own fields
                        overwrite=True)
        with EpisodeReader(tmp_path / "test-000005.mcap") as r:
            if r.episode.extra["renderer"] == used and "renderer" in other:
                pytest.skip("the EGL renderer does not load here: both logs are TinyRenderer's")
        record_episodes(replace(_spec(n=2), renderer=used if "renderer" in other else "auto"), tmp_path,
                        resume=True, workers=workers)
        logs = {k: v for k, v in _files(tmp_path).items() if k.endswith(".mcap")}
        assert logs == {k: v for k, v in _files(serial).items() if k in ("test-000005.mcap", "test-000006.mcap")}


def test_resume_keeps_a_log_that_a_new_step_limit_leaves_the_same(tmp_path: Path) -> None:
    def spec(limit: int) -> RecordSpec:
        return RecordSpec("oracle", "test", 6, 1, width=96, height=96, max_steps=limit)
    table = record_episodes(spec(30), tmp_path)
    (ep,) = table["episodes"]
    assert ep["outcome"] == "success" and ep["steps"] < 30, "the test needs an episode that ends by itself"
    log = tmp_path / ep["file"]
    before = log.stat()
    for limit in (ep["steps"], 40):                # the episode ends as it did: kept
        record_episodes(spec(limit), tmp_path, resume=True, workers=2)
        after = log.stat()
        assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    table = record_episodes(spec(ep["steps"] - 1), tmp_path, resume=True)   # cut short: redone
    assert [(e["outcome"], e["steps"]) for e in table["episodes"]] == [("step_limit", ep["steps"] - 1)]


def test_resume_redoes_a_log_of_other_model_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The backend options are the log's (sorted, typed, never the key's variable) and a
    resumed run keeps a log only when they are its own."""
    from tests.chat_server import ChatServer
    monkeypatch.setenv("OWMM_TEST_KEY", "sk-test-not-for-logs")
    with ChatServer(expect_key="sk-test-not-for-logs") as srv:
        def run(resume: bool = True, **options: object) -> Path:
            spec = RecordSpec(f"openai:{srv.url}#owmm-vlm", "test", 5, 1, max_steps=2, width=64, height=64,
                              model_options={"api_key_env": "OWMM_TEST_KEY", "retries": 0, **options})
            record_episodes(spec, tmp_path, resume=resume)
            return tmp_path / "test-000005.mcap"

        def recorded(log: Path) -> object:
            with EpisodeReader(log) as r:
                return r.episode.extra.get("model_options")

        log = run(False, max_tokens=256)
        assert recorded(log) == {"max_tokens": 256, "retries": 0}
        assert b"OWMM_TEST_KEY" not in log.read_bytes() and b"sk-test" not in log.read_bytes()
        before, asked = log.stat(), srv.chat_count
        run(max_tokens=256.0)                                  # the same options, as Python gives them: kept
        after = log.stat()
        assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns) and srv.chat_count == asked
        run(max_tokens=256, retries=2, read_timeout_s=30)      # other timeouts and retries only: kept
        after = log.stat()
        assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns) and srv.chat_count == asked
        run(max_tokens=512)                                    # other options: redone with them
        assert recorded(log) == {"max_tokens": 512, "retries": 0}
        assert srv.chat_count > asked and srv.requests[-1].body["max_tokens"] == 512
        assert srv.errors == []


def test_ray_local_writes_the_same_bytes(serial: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="ray is an optional extra (pip install 'owmm-logs[ray]')")
    p = run_owmm("record", "--split", "test", "--scene-seed", "5", "--episodes", "3", "--width", "96",
                 "--height", "96", "--max-steps", "8", "--ray", "local", "--workers", "2", "-o", str(tmp_path),
                 timeout=300)
    assert p.returncode in (0, 1), p.stderr
    assert _files(tmp_path) == _files(serial)


SPEC = """
[run]
max_steps = 8
shard_size = 2
[camera]
width = 96
height = 96
[[splits]]
name = "test"
seeds = [5, 7]
[[splits]]
name = "train"
seeds = [3, 3]
[export]
all_steps = true
"""


def _synth(spec: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "owmm_cli", "synth", str(spec), "-o", str(out), "--no-progress",
                             *extra], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def test_synth_killed_at_random_points_resumes_to_the_same_manifest(tmp_path: Path, serial: Path) -> None:
    spec = tmp_path / "run.toml"
    spec.write_text(SPEC)
    whole = tmp_path / "whole"
    p = run_owmm("synth", str(spec), "-o", str(whole), "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    manifest = json.loads((whole / "manifest.json").read_text())
    assert [s["name"] for s in manifest["shards"]] == ["shard-00000", "shard-00001", "shard-00002"]
    assert [s["episodes"] for s in manifest["shards"]] == [2, 1, 1] and manifest["episodes"] == 4
    assert (whole / "shard-00000" / "test-000005.mcap").read_bytes() == (serial / "test-000005.mcap").read_bytes()

    cut = tmp_path / "cut"
    rng = random.Random(7)
    for _ in range(3):                         # killed at random points, then resumed
        proc = _synth(spec, cut, "--workers", "2")
        # the point: after a random number of finished logs, while an episode is being written
        target, deadline = rng.randint(0, 3), time.monotonic() + 180
        while proc.poll() is None and time.monotonic() < deadline and not (
                len(list(cut.rglob("*.mcap"))) >= target and any(cut.rglob("*.partial"))):
            time.sleep(0.02)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    p = run_owmm("synth", str(spec), "-o", str(cut), "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    resumed = json.loads((cut / "manifest.json").read_text())
    assert resumed["digest"] == manifest["digest"]
    assert [s["digest"] for s in resumed["shards"]] == [s["digest"] for s in manifest["shards"]]
    assert not list(cut.rglob("*.partial"))

    other = tmp_path / "other.toml"
    other.write_text(SPEC.replace("width = 96", "width = 112"))
    p = run_owmm("synth", str(other), "-o", str(cut), "--no-progress")
    assert p.returncode == 2 and "another spec" in p.stderr
    assert json.loads((cut / "manifest.json").read_text()) == resumed         # the refused run changed nothing

    data = tmp_path / "sft"
    p = run_owmm("export-sft", str(cut / "manifest.json"), "-o", str(data), "--no-progress", "--json")
    assert p.returncode == 0, p.stderr
    stats = json.loads(p.stdout)
    assert stats["episodes"]["read"] == 4
    assert stats["steps"] == manifest["steps"] == stats["samples"] + sum(stats["dropped"].values())


def test_synth_overwrite_leaves_exactly_the_new_manifests_shards(tmp_path: Path, serial: Path) -> None:
    """A run of a spec with fewer shards over a folder of one with more, under --overwrite,
    leaves what its manifest lists (the same manifest and files as a run into a new
    folder); what a run does not write stops it, and nothing is removed."""
    big, small = tmp_path / "big.toml", tmp_path / "small.toml"
    big.write_text(SPEC.split("[[splits]]")[0] + '[[splits]]\nname = "test"\nseeds = [5, 7]\n')
    small.write_text(big.read_text().replace("seeds = [5, 7]", "seeds = [5, 5]"))
    run = tmp_path / "run"
    for shard, names in (("shard-00000", ["test-000005.mcap", "test-000006.mcap"]),
                         ("shard-00001", ["test-000007.mcap"])):
        (run / shard).mkdir(parents=True)
        for name in names:                       # the logs a run of `big` records (same bytes): resumed
            (run / shard / name).write_bytes((serial / name).read_bytes())
    p = run_owmm("synth", str(big), "-o", str(run), "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    assert [s["name"] for s in json.loads((run / "manifest.json").read_text())["shards"]] == ["shard-00000",
                                                                                             "shard-00001"]
    (run / "shard-00001" / "test-000007.mcap.k1ll.partial").write_bytes(b"\x89MCAP0\r\n")   # a killed writer's

    def tree(folder: Path) -> dict[str, bytes]:
        return {str(f.relative_to(folder)): f.read_bytes() for f in sorted(folder.rglob("*"))
                if f.is_file() and f.name != ".owmm.lock"}
    before = tree(run)
    p = run_owmm("synth", str(small), "-o", str(run), "--no-progress")            # no --overwrite: refused
    assert p.returncode == 2 and "another spec" in p.stderr and tree(run) == before
    for foreign, named in (("shard-00001/notes.txt", "shard-00001/notes.txt"), ("notes.txt", "notes.txt"),
                           ("shard-00000/sub/x.mcap", "shard-00000/sub"), ("shard-9/a.mcap", "shard-9")):
        (run / foreign).parent.mkdir(parents=True, exist_ok=True)
        (run / foreign).write_text("mine")
        p = run_owmm("synth", str(small), "-o", str(run), "--overwrite", "--no-progress")
        assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
        assert f"{run / named}: not written by `owmm synth`" in p.stderr
        assert tree(run) == {**before, foreign: b"mine"}                           # nothing removed
        (run / foreign).unlink()
        if named != foreign:
            (run / named).rmdir()

    p = run_owmm("synth", str(small), "-o", str(run), "--overwrite", "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    fresh = tmp_path / "fresh"
    p = run_owmm("synth", str(small), "-o", str(fresh), "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    manifest = json.loads((run / "manifest.json").read_text())
    assert [s["name"] for s in manifest["shards"]] == ["shard-00000"]
    assert manifest == json.loads((fresh / "manifest.json").read_text())
    assert sorted(tree(run)) == ["manifest.json", "shard-00000/episodic.json", "shard-00000/test-000005.mcap",
                                 "spec.json"]
    assert tree(run) == tree(fresh)


def test_synth_spec_mistakes_are_one_line_and_exit_2(tmp_path: Path) -> None:
    spec = tmp_path / "run.toml"
    spec.write_text(SPEC.replace("seeds = [3, 3]", "seeds = [3, 2]"))
    p = run_owmm("synth", str(spec), "-o", str(tmp_path / "out"))
    assert p.returncode == 2 and "splits[1].seeds" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    spec.write_text(SPEC.replace("[camera]", "[camera]\nfps = 3"))
    p = run_owmm("synth", str(spec), "-o", str(tmp_path / "out"))
    assert p.returncode == 2 and "camera.fps" in p.stderr
    spec.write_text(SPEC + "\n[variety]\nobject_kinds = 1\n")
    p = run_owmm("synth", str(spec), "-o", str(tmp_path / "out"))
    assert p.returncode == 2 and "object_kinds" in p.stderr
    spec.write_text("[run\n")
    p = run_owmm("synth", str(spec), "-o", str(tmp_path / "out"))
    assert p.returncode == 2 and "not valid TOML" in p.stderr


SERIAL_THEN_POOL = """
from pathlib import Path
from recorders.record import RecordSpec, record_episodes
def main():
    spec = RecordSpec("oracle", "test", 5, 2, 4, 320, 320, renderer="egl")
    a, b = Path(r"{a}"), Path(r"{b}")
    record_episodes(spec, a)        # a simulator (EGL where it loads) ran in this process
    record_episodes(spec, b, workers=2)
    print(all(p.read_bytes() == (b / p.name).read_bytes() for p in a.glob("*.mcap")), len(list(b.glob("*.mcap"))))
if __name__ == "__main__":
    main()
"""


def test_a_pool_after_a_simulator_ran_in_the_same_process(tmp_path: Path) -> None:
    """Workers never inherit a renderer's state: a pool started after an in-process
    recording (EGL, where it loads) finishes, and writes the same bytes."""
    script = tmp_path / "run.py"
    script.write_text(SERIAL_THEN_POOL.format(a=tmp_path / "a", b=tmp_path / "b"))
    p = subprocess.run([sys.executable, str(script)], cwd=REPO, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["True", "2"]


INTERRUPTED_POOL = """
import sys, threading
from recorders.engines import run_jobs
def stuck(job, model):
    import os                          # one write: two workers that start at once must not interleave
    os.write(1, f"worker {os.getpid()}\\n".encode())
    threading.Event().wait()           # an episode that would never end by itself
def main():
    try:
        for _ in run_jobs([1, 2], stuck, "oracle", workers=2):
            pass
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    sys.stdin.readline()               # stay alive: the workers must be gone before this process is
if __name__ == "__main__":
    main()
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_an_interrupted_pool_stops_its_busy_workers(tmp_path: Path) -> None:
    """Ctrl-C stops the workers at once, while the run's process lives on: a pool that
    waited for their episodes would never return here."""
    script = tmp_path / "run.py"
    script.write_text(INTERRUPTED_POOL)
    assert_interrupt_stops_busy_workers(script)


def _die(job: int, model: object) -> None:
    os.kill(os.getpid(), signal.SIGKILL)       # a worker killed from outside (the OOM killer, say)


def test_a_worker_that_dies_is_one_clear_error() -> None:
    from recorders.engines import EngineError, run_jobs
    with pytest.raises(EngineError, match="a worker process died .*finished episodes are kept: rerun with --resume"):
        list(run_jobs([1, 2], _die, "oracle", workers=2))


_START_METHODS = r"""
import sys, threading, types
import recorders.engines as engines, recorders.pybullet_fetch.sensors as sensors
out = [engines.pool_context().get_start_method()]
stop = threading.Event()
t = threading.Thread(target=stop.wait); t.start()                 # a live thread of ours
out.append(engines.pool_context().get_start_method()); stop.set(); t.join()
sys.modules["torch"] = types.ModuleType("torch")                  # a library a fork cannot carry
out.append(engines.pool_context().get_start_method()); del sys.modules["torch"]
sensors._egl_tried = True                                          # the EGL renderer was loaded here
out.append(engines.pool_context().get_start_method())
from owmm_logs.parallel import pool_context                       # the replay and export pools' choice
out.append(pool_context().get_start_method())                     # (no EGL here: a plain process)
sys.modules["torch"] = types.ModuleType("torch")
out.append(pool_context().get_start_method())
print(" ".join(out))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers fork on Linux only")
def test_record_workers_fork_only_from_a_process_that_can_be_forked() -> None:
    """Workers are forks of a plain process (they start with the simulator imported), and
    come from a fork server once this process has another thread, torch or EGL; replay's
    and export's pools make the same choice (EGL aside, which only the recorder loads)."""
    p = subprocess.run([sys.executable, "-c", _START_METHODS], capture_output=True, text=True, check=True,
                       cwd=REPO)
    assert p.stdout.split() == ["fork", "forkserver", "forkserver", "forkserver", "fork", "forkserver"]
