"""`owmm export-sft` at scale: peak memory on one ≥ 1 GB log and on 1,000 episodes, and the
speed-up of 2 workers over 1.

    python bench/bench_export.py [--gb 1.0] [--episodes 1000] [--throughput-logs 32]

* peak RSS < 300 MB exporting one log of ≥ GB (512², incompressible pixels) — every
  step with ground truth is exported (--all-steps), so the samples are as many as the steps;
* peak RSS < 300 MB exporting EPISODES small episodes;
* samples/s with --workers 2 ≥ 1.7× --workers 1 on the same logs (whole runs, pool start
  included; on a 2-core machine the whole machine; the two alternate for `--rounds` rounds
  and the best round of each counts).

Every export runs in a fresh process that reads its own peak (VmHWM in /proc/self/status)
after the export: the figure is the measured process's, never a child's. Inputs are
generated once under /tmp/owmm_bench_export (seeded, so a rerun reuses them). Exit 0 when
every bar is met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench._common import smoke_or  # noqa: E402 - after the sys.path set-up above

DATA = Path("/tmp/owmm_bench_export")
RSS_BAR_MB = 300.0
SPEEDUP_BAR = 1.7

CHILD = r"""
import json, sys, time
from pathlib import Path
from replayers.sft import ExportOptions, Rules, export_sft
inputs, out, workers = sys.argv[1].split(","), Path(sys.argv[2]), int(sys.argv[3])
t = time.perf_counter()
r = export_sft(inputs, ExportOptions(output=out, rules=Rules(all_steps=True), workers=workers))
wall = time.perf_counter() - t
hwm = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")) / 1024
print(json.dumps({"wall_s": wall, "samples": r.stats["samples"], "steps": r.stats["steps"], "hwm_mb": hwm}))
"""


def _generate(path: Path, episode_id: str, steps: int, size: int, noise: bool, seed: int = 42) -> Path:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        write_synthetic_episode(tmp, SyntheticSpec(episode_id=episode_id, seed=seed, steps=steps, noise=noise,
                                                   width=size, height=size))
        tmp.rename(path)
    return path


def data() -> Path:
    return smoke_or(DATA, DATA / "smoke")     # a smoke run's tiny logs never stand in for the real ones


def big_log(gb: float, size: int = 512) -> Path:
    """One size² (512²) log of at least `gb` GB (steps estimated from a short probe)."""
    root, tag = data(), "" if size == 512 else f"_{size}"
    short = _generate(root / f"probe4{tag}.mcap", "probe", 4, size, True).stat().st_size
    long = _generate(root / f"probe12{tag}.mcap", "probe", 12, size, True).stat().st_size
    per_step = (long - short) / 8                      # without the preamble (scene frames)
    steps = max(8, math.ceil((gb * 1e9 - (short - 4 * per_step)) / per_step * 1.02))
    return _generate(root / f"big_{steps}{tag}.mcap", f"big-{steps}", steps, size, True)


def many_logs(n: int, steps: int = 8, size: int = 128) -> Path:
    folder = data() / f"many_{n}x{steps}_{size}"
    if not (folder / ".complete").exists():
        for i in range(n):
            _generate(folder / f"ep{i:05d}.mcap", f"ep-{i:05d}", steps, size, False, seed=1000 + i)
        (folder / ".complete").write_text("")
    return folder


def export(inputs: list[Path], workers: int = 1) -> dict[str, float]:
    out = Path(tempfile.mkdtemp(prefix="bench_export_")) / "ds"
    try:
        p = subprocess.run([sys.executable, "-c", CHILD, ",".join(map(str, inputs)), str(out), str(workers)],
                           capture_output=True, text=True, cwd=ROOT, check=True)
        return json.loads(p.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)


def main(argv: list[str] | None = None) -> dict[str, object]:
    """Run the bench (`argv`: its options; none when `bench/run_all.py` calls it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # smoke: tiny defaults (and 64² logs of 4 steps), only to show every export runs
    ap.add_argument("--gb", type=float, default=smoke_or(1.0, 0.0),
                    help="size of the big log (GB); the bar needs >= 1")
    ap.add_argument("--episodes", type=int, default=smoke_or(1000, 3))
    ap.add_argument("--throughput-logs", type=int, default=smoke_or(32, 2),
                    help="512² logs of 30 steps for the speed-up")
    ap.add_argument("--rounds", type=int, default=smoke_or(4, 1),
                    help="alternating rounds of the 1- and 2-worker exports")
    a = ap.parse_args(argv if argv is not None else [])
    size, t_steps = smoke_or((512, 30), (64, 4))
    ok = True
    res: dict[str, object] = {"bench": "export-sft scale"}
    big = big_log(a.gb, size)
    r = export([big])
    size_gb = big.stat().st_size / 1e9
    good = r["hwm_mb"] < RSS_BAR_MB
    print(f"export-sft one {size_gb:.2f} GB log ({r['steps']} steps, {r['samples']} samples): peak RSS "
          f"{r['hwm_mb']:.0f} MB (bar < {RSS_BAR_MB:.0f} MB{'' if size_gb >= 1 else ', input under 1 GB: a quick run'})"
          f" · {r['samples'] / r['wall_s']:.1f} samples/s")
    ok &= good
    res.update(big_log_gb=size_gb, big_log_hwm_mb=r["hwm_mb"])
    many = many_logs(a.episodes, *smoke_or((8, 128), (4, 64)))
    r = export([many])
    good = r["hwm_mb"] < RSS_BAR_MB
    print(f"export-sft {a.episodes} episodes ({r['samples']} samples): peak RSS {r['hwm_mb']:.0f} MB "
          f"(bar < {RSS_BAR_MB:.0f} MB) · {r['samples'] / r['wall_s']:.1f} samples/s")
    ok &= good
    res.update(episodes=a.episodes, episodes_hwm_mb=r["hwm_mb"])
    folder = data() / (f"throughput_{a.throughput_logs}" + smoke_or("", f"x{t_steps}_{size}"))
    for i in range(a.throughput_logs):
        _generate(folder / f"t{i:03d}.mcap", f"t-{i:03d}", t_steps, size, False, seed=2000 + i)
    # 1 and 2 workers alternate, round after round (the machine's drift reaches both alike);
    # the best round of each counts.
    runs: dict[int, list[dict[str, float]]] = {1: [], 2: []}
    for rnd in range(a.rounds):
        for n in ((1, 2) if rnd % 2 == 0 else (2, 1)):
            runs[n].append(export([folder], n))
    one, two = (min(runs[n], key=lambda x: x["wall_s"]) for n in (1, 2))
    speed = (two["samples"] / two["wall_s"]) / (one["samples"] / one["wall_s"])
    print(f"export-sft {one['samples']} samples of {a.throughput_logs} {size}² logs: 1 worker "
          f"{one['samples'] / one['wall_s']:.1f} samples/s · 2 workers {two['samples'] / two['wall_s']:.1f} samples/s"
          f" · speed-up {speed:.2f}× (bar ≥ {SPEEDUP_BAR}×; {len(os.sched_getaffinity(0))} cores)")
    ok &= speed >= SPEEDUP_BAR and one["samples"] == two["samples"]
    print("PASS" if ok else "FAIL: a bar is not met (see above)")
    res.update(speedup_2_workers=speed, target="RSS < 300 MB; ≥ 1.7×", ok=bool(ok))
    return res


if __name__ == "__main__":
    sys.exit(0 if main(sys.argv[1:])["ok"] else 1)
