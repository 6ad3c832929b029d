"""Conversion: `owmm convert` vs. `rosbags-convert --dst-storage mcap` on the same image bag.

The bag (≥ 200 MB: 640×480 raw rgb8 + 16UC1 depth at 15 Hz, camera info, tf, joint
states, odometry) is written once into bench/out/ with rosbags' writers, as ROS 1 and as
ROS 2 (MCAP storage). Both tools run as command lines, best of 3. rosbags-convert only
re-frames bytes; `owmm convert` reads everything once and encodes only what a model will
see (the step and scene frames, as PNG). Ratio = ours / baseline; target ≤ 2.0×.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from dataclasses import replace
from functools import partial
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from bench._common import OUT, best_of, compile_packages, report, smoke, smoke_or  # noqa: E402 - after the sys.path set-up above
from tests.bagmaker import BagSpec, write_bag  # noqa: E402 - after the sys.path set-up above

SPEC = BagSpec(seconds=10.0, fps=15.0, width=640, height=480, rgb="rgb8", depth="16UC1", noise=True)
SMOKE_SPEC = replace(SPEC, seconds=1.0, fps=5.0, width=64, height=48)     # 5 small frames: it only has to run
BIN = Path(sys.executable).parent


def spec() -> BagSpec:
    """The bench bags' contents (their format aside)."""
    return smoke_or(SPEC, SMOKE_SPEC)


def folder() -> Path:
    return smoke_or(OUT, OUT / "smoke")     # a smoke run's tiny bags never stand in for the real ones


def bench_bag(fmt: str) -> Path:
    """The benchmark bag of format `fmt`, written once (≥ 200 MB)."""
    root = folder()
    path = root / ("convert_bench.bag" if fmt == "ros1" else "convert_bench_ros2")
    if not path.exists():
        root.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp" + (".bag" if fmt == "ros1" else ""))
        shutil.rmtree(tmp, ignore_errors=True) if tmp.is_dir() else tmp.unlink(missing_ok=True)
        write_bag(tmp, replace(spec(), fmt=fmt))
        tmp.rename(path)
    return path


def size_of(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size


def ours(bag: Path) -> None:
    out = folder() / "convert_bench_out.mcap"
    subprocess.run([str(BIN / "owmm"), "convert", str(bag), "-o", str(out), "--overwrite"], check=True,
                   capture_output=True)


def baseline(bag: Path) -> None:
    dst = folder() / "convert_bench_rosbags"
    shutil.rmtree(dst, ignore_errors=True)
    subprocess.run([str(BIN / "rosbags-convert"), "--src", str(bag), "--dst", str(dst), "--dst-storage", "mcap"],
                   check=True, capture_output=True)


def main() -> list[dict[str, object]]:
    compile_packages()
    s = spec()
    frames = round(s.seconds * s.fps)
    repeat = smoke_or(3, 1)                   # smoke: one run of each tool
    results = []
    for fmt in ("ros1", "ros2-mcap"):
        bag = bench_bag(fmt)
        mb = size_of(bag) / 1e6
        assert mb >= 200 or smoke(), f"{bag} is only {mb:.0f} MB"
        if not smoke():
            ours(bag)            # warm the page cache for both
        t_ours = best_of(partial(ours, bag), repeat)
        t_base = best_of(partial(baseline, bag), repeat)
        results.append(report(f"convert {fmt} bag, {mb:.0f} MB, {frames} frames {s.width}×{s.height} "
                              f"{s.rgb}+{s.depth}", t_ours, t_base, "≤ 2.0×", t_ours / t_base))
    return results


if __name__ == "__main__":
    main()
