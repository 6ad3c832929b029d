"""`owmm replay` memory on many steps: peak RSS replaying 100k logged steps with a cassette,
against the same replay of a tenth of them — memory must be flat in the number of steps.

    python bench/bench_replay_memory.py [--steps 100000] [--steps-per-log 1000]

The replay runs in a fresh process that reads its own peak (VmHWM in /proc/self/status)
after the run. The cassette records the oracle's answers the first time a step is met
(`mode=record-new`), so the run is a cassette replay of every step. Inputs are seeded
synthetic 64² logs, generated once under /tmp/owmm_bench_replay. Bar: peak RSS < 300 MB
on the full count. Exit 0 when met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench._common import smoke, smoke_or  # noqa: E402 - after the sys.path set-up above

DATA = Path("/tmp/owmm_bench_replay")
RSS_BAR_MB = 300.0

CHILD = r"""
import json, sys, time
from pathlib import Path
from replayers.replay import ReplayOptions, replay
logs, run, cassette = [Path(p) for p in sys.argv[1].split(",")], Path(sys.argv[2]), sys.argv[3]
t = time.perf_counter()
r = replay(logs, ReplayOptions(model=f"cassette:{cassette}?mode=record-new&model=oracle", run_dir=run, progress=False))
wall = time.perf_counter() - t
hwm = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")) / 1024
print(json.dumps({"wall_s": wall, "steps": r.summary["counts"]["steps"], "errors": r.summary["counts"]["errors"],
                  "hwm_mb": hwm, "steps_jsonl_mb": (run / "steps.jsonl").stat().st_size / 1e6}))
"""


def logs(total: int, per_log: int) -> list[Path]:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    out = []
    root = DATA / "smoke" if smoke() else DATA      # a smoke run's logs apart from the real ones
    for i in range(max(1, total // per_log)):
        path = root / f"ep{i:05d}_{per_log}.mcap"
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            write_synthetic_episode(tmp, SyntheticSpec(episode_id=f"ep-{i:05d}", seed=3000 + i, steps=per_log,
                                                       width=64, height=64))
            tmp.rename(path)
        out.append(path)
    return out


def run(paths: list[Path]) -> dict[str, float]:
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_mem_"))
    try:
        p = subprocess.run([sys.executable, "-c", CHILD, ",".join(map(str, paths)), str(tmp / "run"),
                            str(tmp / "cassette")], capture_output=True, text=True, cwd=ROOT)
        if p.returncode not in (0, 1):
            raise SystemExit(f"replay failed: {p.stderr.strip()[-500:]}")
        return json.loads(p.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> dict[str, object]:
    """Run the bench (`argv`: its options; none when `bench/run_all.py` calls it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # smoke: 10 logs of 4 steps (the tenth: one log)
    ap.add_argument("--steps", type=int, default=smoke_or(100_000, 40))
    ap.add_argument("--steps-per-log", type=int, default=smoke_or(1000, 4))
    a = ap.parse_args(argv if argv is not None else [])
    paths = logs(a.steps, a.steps_per_log)
    small = run(paths[: max(1, len(paths) // 10)])
    full = run(paths)
    print(f"replay {small['steps']} steps: peak RSS {small['hwm_mb']:.0f} MB · {full['steps']} steps: peak RSS "
          f"{full['hwm_mb']:.0f} MB (bar < {RSS_BAR_MB:.0f} MB; steps.jsonl {full['steps_jsonl_mb']:.0f} MB, "
          f"{full['steps'] / full['wall_s']:.0f} steps/s) · growth ×{full['hwm_mb'] / small['hwm_mb']:.2f} "
          f"for ×{full['steps'] / max(1, small['steps']):.0f} the steps")
    ok = full["hwm_mb"] < RSS_BAR_MB and full["errors"] == 0
    print("PASS" if ok else "FAIL: the bar is not met")
    return {"bench": "replay memory", "steps": full["steps"], "hwm_mb": full["hwm_mb"],
            "hwm_mb_tenth": small["hwm_mb"], "target": "< 300 MB", "ok": bool(ok)}


if __name__ == "__main__":
    sys.exit(0 if main(sys.argv[1:])["ok"] else 1)
