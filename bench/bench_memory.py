"""Peak memory on a ≥ 1 GB log: iterating it with decoded images, and `owmm view --save` of
it (three runs: it must be steady, and not grow with the log). Target < 300 MB peak.

Each measurement runs in a fresh process that reads its own peak resident set (VmHWM in
/proc/self/status) when done. A child's ``ru_maxrss`` is not that: Linux carries the
parent's high-water mark over through fork + exec, so a child of a large parent reports the
parent's peak (a run under `run_all` once read 312 MB where the process itself peaked at
~102 MB).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import smoke_or, synthetic_log

TARGET_MB = 300.0
RUNS = 3

_PEAK = r"""
def peak_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
"""

READ = _PEAK + r"""
import json, sys, time
from owmm_logs.reader import EpisodeReader
t = time.perf_counter()
with EpisodeReader(sys.argv[1]) as r:
    n = 0
    for step in r:
        assert step.rgb is not None and step.depth is not None
        n += 1
print(json.dumps({"steps": n, "peak_mb": peak_mb(), "seconds": time.perf_counter() - t}))
"""

VIEW = _PEAK + r"""
import json, sys, time
from owmm_cli.main import main
t = time.perf_counter()
try:
    main(["view", sys.argv[1], "--save", sys.argv[2]])
    code = 0
except SystemExit as e:
    code = e.code or 0
print(json.dumps({"code": code, "peak_mb": peak_mb(), "seconds": time.perf_counter() - t}))
"""


def measure(script: str, *args: str) -> dict[str, float]:
    """Run `script` in a fresh interpreter; its last stdout line is its JSON report."""
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parent.parent)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> list[dict[str, object]]:
    # Incompressible 512² frames make ≈ 0.8 MB a step: 1,300 steps ≥ 1 GB.
    # (smoke: 10 steps of 64² and one view run, only to show both measurements run)
    steps, side, runs_n = smoke_or((1300, 512, RUNS), (10, 64, 1))
    path = synthetic_log(f"big_{steps}_noise" + smoke_or("", f"_{side}"), steps=steps, noise=True,
                         width=side, height=side)
    size = path.stat().st_size
    results: list[dict[str, object]] = []
    d = measure(READ, str(path))
    print(f"peak RSS iterating {size / 1e9:.2f} GB ({d['steps']} steps, decoded RGB + depth): "
          f"{d['peak_mb']:.0f} MB (target < {TARGET_MB:.0f} MB) in {d['seconds']:.1f} s")
    results.append({"bench": "memory: reader, peak RSS", "log_bytes": size, **d, "value": d["peak_mb"], "unit": "MB",
                    "target": f"< {TARGET_MB:.0f} MB", "ok": d["peak_mb"] < TARGET_MB})
    with tempfile.TemporaryDirectory() as tmp:
        runs = [measure(VIEW, str(path), str(Path(tmp) / "big.rrd")) for _ in range(runs_n)]
    assert all(r["code"] == 0 for r in runs), runs
    peaks = [r["peak_mb"] for r in runs]
    times = " · ".join(f"{r['seconds']:.1f}" for r in runs)
    print(f"peak RSS of owmm view --save on {size / 1e9:.2f} GB, {runs_n} runs: "
          f"{' · '.join(f'{p:.0f}' for p in peaks)} MB (target < {TARGET_MB:.0f} MB every run) "
          f"in {times} s")
    results.append({"bench": f"memory: owmm view --save, peak RSS (worst of {runs_n})", "log_bytes": size,
                    "peaks_mb": peaks, "value": max(peaks), "unit": "MB", "target": f"< {TARGET_MB:.0f} MB",
                    "ok": max(peaks) < TARGET_MB})
    return results


if __name__ == "__main__":
    main()
