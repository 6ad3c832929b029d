"""`owmm replay --ray` against the process pool on an I/O-bound run (a served model).

The model is a chat-completions server on 127.0.0.1 that answers every request after a
fixed delay, standing in for a GPU server: replay workers only wait on it. The same run
(episodes, steps, --workers, --max-inflight) is timed through the process pool and
through Ray on a cluster already running on this machine (as `--ray ADDRESS` finds one;
starting it is Ray's cost, not the run's). Target: Ray within 10 % of the pool (ratio
pool / Ray ≥ 0.9). Tasks of a served model reserve no CPU, so Ray is not held to one
task per core either.
"""

from __future__ import annotations

import logging
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import report, smoke_or
from owmm_logs.agent.parse import format_answer
from replayers.replay import ReplayOptions, replay
from tests.chat_server import ChatServer, Reply
from tests.replay_support import make_logs

EPISODES, STEPS, WORKERS, DELAY_S = 8, 12, 4, 0.1


def _run(logs: Path, url: str, out: Path, ray: bool, workers: int = WORKERS) -> float:
    t = time.perf_counter()
    result = replay([logs], ReplayOptions(model=f"openai:{url}#owmm-vlm", run_dir=out, progress=False,
                                          workers=workers, max_inflight=workers, ray_address="auto" if ray else None,
                                          model_options={"layout": "interleaved"}))
    wall = time.perf_counter() - t
    assert result.exit_code == 0, result.problems
    return wall


def main() -> list[dict[str, object]]:
    import ray
    # smoke: Ray's own start and stop take ~5 s here, so the run around them is the least that
    # still goes through both paths: 2 episodes (one would run in-process, not in the pool) of
    # 1 step, no warm-up run, one run each
    episodes, steps, workers, delay, repeat = smoke_or((EPISODES, STEPS, WORKERS, DELAY_S, 2), (2, 1, 2, 0.0, 1))
    work = Path(tempfile.mkdtemp(prefix="owmm_bench_ray_"))
    try:
        make_logs(work / "logs", n=episodes, steps=steps, size=smoke_or(64, 32))
        ray.init(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
        try:
            with ChatServer(default=Reply(format_answer("search_scene_frame", frame=1), sleep=delay)) as srv:
                if repeat > 1:
                    _run(work / "logs", srv.url, work / "warm", ray=True, workers=workers)  # Ray's workers started once
                pool = min(_run(work / "logs", srv.url, work / f"pool{i}", ray=False, workers=workers)
                           for i in range(repeat))
                on_ray = min(_run(work / "logs", srv.url, work / f"ray{i}", ray=True, workers=workers)
                             for i in range(repeat))
        finally:
            ray.shutdown()
        n = episodes * steps
        print(f"replay of a served model ({delay * 1e3:.0f} ms a request), {n} steps, {workers} workers: "
              f"pool {pool:.2f} s, Ray {on_ray:.2f} s")
        return [report("replay --ray vs the process pool (served model)", on_ray, pool, "≥ 0.9× the pool's speed",
                       pool / on_ray)]
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
