"""Run every bench/bench_*.py (or those named), collect what each `main()` returns in
bench/out/results.json, print every figure with its target, and exit 1 when one misses.

A bench that raises is reported (its error, as a missed figure) and the others still run.
``--smoke`` (``make bench-smoke``) runs each on a tiny input (`bench._common.smoke`): it
checks that every bench runs and returns its figures, judges no target, and writes
bench/out/smoke.json instead.

A result's verdict is its own ``ok`` when it gives one, else its ``ratio`` (or ``value``,
``ours``, ``worst_s``) against its ``target`` when that is one comparison ("≤ 2×",
"< 300 MB", "≥ 200 steps/s"); a target that is neither counts as missed (the bench must
say ``ok`` for a target of several conditions); a figure without a target is printed as such.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from bench._common import meets  # noqa: E402 - after the sys.path set-up above

_VALUE_KEYS = ("ratio", "value", "ours", "worst_s")


def verdict(result: dict[str, object]) -> bool | None:
    """True (met), False (missed, or a target that neither the bench nor `meets` can
    check: a figure is never let through unchecked) or None (no target)."""
    ok = result.get("ok")
    if isinstance(ok, bool):
        return ok
    target = result.get("target")
    if not target:
        return None
    for key in _VALUE_KEYS:
        value = result.get(key)
        if isinstance(value, (int, float)) and isinstance(target, str):
            met = meets(float(value), target)
            if met is not None:
                return met
    return False


def summary_line(result: dict[str, object]) -> str:
    value = next((result[k] for k in _VALUE_KEYS if isinstance(result.get(k), (int, float))), None)
    shown = "" if value is None else (f"{value:.3g}" + ("×" if "ratio" in result else f" {result.get('unit', '')}"))
    mark = {True: "ok  ", False: "MISS", None: "--  "}[verdict(result)]
    return f"{mark} {result.get('bench', '?')}: {shown.strip()} (target {result.get('target') or 'none'})"


def run_bench(path: Path) -> list[dict[str, object]]:
    """What bench `path`'s `main()` returns, as a list; a bench that raises gives one result
    naming its error (``ok`` False) instead."""
    t = time.perf_counter()
    try:
        mod = importlib.import_module(f"bench.{path.stem}")
        out = mod.main()
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - one broken bench must not hide the others
        traceback.print_exc()
        return [{"bench": path.stem, "error": f"{type(exc).__name__}: {exc}", "ok": False,
                 "target": "runs"}]
    results = out if isinstance(out, list) else [out]
    print(f"   ({path.stem}: {time.perf_counter() - t:.1f} s)", flush=True)
    return results or [{"bench": path.stem, "error": "returned no figures", "ok": False, "target": "runs"}]


def main(argv: list[str]) -> int:
    smoke = "--smoke" in argv
    names = [a for a in argv if a != "--smoke"]
    if smoke:
        os.environ["OWMM_BENCH_SMOKE"] = "1"        # read by bench._common.smoke(), and by the benches' children
    results: list[dict[str, object]] = []
    t0 = time.perf_counter()
    for path in sorted(HERE.glob("bench_*.py")):
        if names and path.stem not in names and path.stem.removeprefix("bench_") not in names:
            continue
        print(f"== {path.stem}", flush=True)
        results.extend(run_bench(path))
    (HERE / "out").mkdir(exist_ok=True)
    (HERE / "out" / ("smoke.json" if smoke else "results.json")).write_text(
        json.dumps(results, indent=2, default=str) + "\n")
    print("== summary")
    if smoke:
        broken = [r for r in results if "error" in r]
        for r in results:
            print(("MISS " + str(r["error"]) + ": " if "error" in r else "ran  ") + str(r.get("bench", "?")))
        print(f"smoke: {len(results) - len(broken)} figures from {len(results)} results in "
              f"{time.perf_counter() - t0:.1f} s (inputs tiny: no target judged)")
        return 1 if broken else 0
    for r in results:
        print(summary_line(r))
    missed = [r for r in results if verdict(r) is False]
    if missed:
        print(f"{len(missed)} of {len(results)} figures missed their target", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
