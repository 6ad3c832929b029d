"""Shared helpers for the benchmarks: cached seeded logs and a timer."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"
DATA = Path(os.environ.get("OWMM_BENCH_DATA") or OUT)
"""Where the generated logs are kept (``OWMM_BENCH_DATA``: e.g. a scratch disk for the 1 GB one)."""
def smoke() -> bool:
    """Smoke mode (``run_all.py --smoke``, ``make bench-smoke``, env ``OWMM_BENCH_SMOKE=1``):
    every bench on a tiny input, to show that it runs and prints its figures; its figures
    then mean nothing and no target is judged. A bench shrinks its inputs with `smoke_or`."""
    return os.environ.get("OWMM_BENCH_SMOKE") == "1"


def smoke_or(full, tiny):
    """`tiny` in smoke mode, else `full`."""
    return tiny if smoke() else full


def synthetic_log(name: str, steps: int, noise: bool = False, width: int = 512, height: int = 512) -> Path:
    """A seeded synthetic log, generated once and kept in `DATA`."""
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    root = DATA / "smoke" if smoke() else DATA      # a smoke run's tiny logs never stand in for the real ones
    path = root / f"{name}.mcap"
    if not path.exists():
        root.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        write_synthetic_episode(tmp, SyntheticSpec(episode_id=name, seed=42, steps=steps, noise=noise,
                                                   width=width, height=height))
        tmp.rename(path)
    return path


PACKAGES = ("owmm_logs", "owmm_cli", "recorders", "replayers")
"""Our packages (pyproject's ``packages.find``)."""


def compile_packages() -> None:
    """Compile our packages' bytecode, as installing a wheel does and as `make` does after
    its editable install: a bench that times the `owmm` command then measures the command
    as installed, not Python compiling the checkout's sources on every run (which it does
    where the environment sets ``PYTHONDONTWRITEBYTECODE``: ~0.1 s of an `owmm view`)."""
    import compileall
    root = Path(__file__).resolve().parent.parent
    for pkg in PACKAGES:
        compileall.compile_dir(root / pkg, quiet=1)


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall time of `repeat` runs (the least disturbed by the rest of the machine)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


_TARGET = re.compile(r"^\s*(≤|<=|<|≥|>=|>)\s*([0-9.]+)")


def meets(value: float, target: str) -> bool | None:
    """Whether `value` meets a target written as "≤ 2×", "< 300 MB", "≥ 200 steps/s" …
    (None when the target is not one comparison: nothing to check)."""
    m = _TARGET.match(target or "")
    if m is None or " or " in target or "," in target:    # several conditions: the bench decides
        return None
    op, bound = m.group(1), float(m.group(2))
    return {"≤": value <= bound, "<=": value <= bound, "<": value < bound,
            "≥": value >= bound, ">=": value >= bound, ">": value > bound}[op]


def report(name: str, ours: float, base: float, target: str, ratio: float) -> dict[str, object]:
    """Print one ratio with its target (empty: shown for information only) and return it."""
    shown = f" (target {target})" if target else " (no target)"
    print(f"{name}: ours {ours * 1e3:.1f} ms · baseline {base * 1e3:.1f} ms · ratio {ratio:.2f}×{shown}")
    return {"bench": name, "ours_s": ours, "baseline_s": base, "ratio": ratio, "target": target,
            "ok": meets(ratio, target)}
