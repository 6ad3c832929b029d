"""Random access: time to `step(N-1)` vs. `step(0)` on a 1,000-step log (fresh reader
each time, so nothing is cached). Ratio = t(N-1) / t(0). Target ≤ 2×."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of, report, smoke_or, synthetic_log
from owmm_logs.reader import EpisodeReader


def access(path: Path, k: int) -> None:
    with EpisodeReader(path) as r:
        s = r.step(k)
        assert s.rgb is not None and s.depth is not None


def main() -> dict[str, object]:
    # smoke: a 20-step 64² log and one access each, only to show it runs
    steps, size, repeat = smoke_or((1000, 512, 7), (20, 64, 1))
    path = synthetic_log(smoke_or("steps_1000", f"steps_{steps}_{size}"), steps=steps, width=size, height=size)
    with EpisodeReader(path) as r:
        n = len(r)
    assert n == steps
    t_first = best_of(lambda: access(path, 0), repeat=repeat)
    t_last = best_of(lambda: access(path, n - 1), repeat=repeat)
    return report(f"step(N-1) vs step(0), N = {n}", t_last, t_first, "≤ 2×", t_last / t_first)


if __name__ == "__main__":
    main()
