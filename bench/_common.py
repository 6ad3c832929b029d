"""Shared helpers for the benchmarks: cached seeded logs and a timer."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"


def synthetic_log(name: str, steps: int, noise: bool = False, width: int = 512, height: int = 512) -> Path:
    """A seeded synthetic log, generated once and kept in bench/out/."""
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    path = OUT / f"{name}.mcap"
    if not path.exists():
        OUT.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        write_synthetic_episode(tmp, SyntheticSpec(episode_id=name, seed=42, steps=steps, noise=noise,
                                                   width=width, height=height))
        tmp.rename(path)
    return path


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall time of `repeat` runs (the least disturbed by the rest of the machine)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def report(name: str, ours: float, base: float, target: str, ratio: float) -> dict[str, object]:
    print(f"{name}: ours {ours * 1e3:.1f} ms · baseline {base * 1e3:.1f} ms · ratio {ratio:.2f}× (target {target})")
    return {"bench": name, "ours_s": ours, "baseline_s": base, "ratio": ratio, "target": target}
