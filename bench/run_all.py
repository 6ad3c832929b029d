"""Run every bench/bench_*.py (or those named), collect what each `main()` returns in
bench/out/results.json, print every figure with its target, and exit 1 when one misses.

A result's verdict is its own ``ok`` when it gives one, else its ``ratio`` (or ``value``,
``ours``, ``worst_s``) against its ``target`` when that is one comparison ("≤ 2×",
"< 300 MB", "≥ 200 steps/s"); a target that is neither counts as missed (the bench must
say ``ok`` for a target of several conditions); a figure without a target is printed as such.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from bench._common import meets  # noqa: E402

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


def main(names: list[str]) -> int:
    results: list[dict[str, object]] = []
    for path in sorted(HERE.glob("bench_*.py")):
        if names and path.stem not in names and path.stem.removeprefix("bench_") not in names:
            continue
        print(f"== {path.stem}", flush=True)
        mod = importlib.import_module(f"bench.{path.stem}")
        out = mod.main()
        results.extend(out if isinstance(out, list) else [out])
    (HERE / "out").mkdir(exist_ok=True)
    (HERE / "out" / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    print("== summary")
    for r in results:
        print(summary_line(r))
    missed = [r for r in results if verdict(r) is False]
    if missed:
        print(f"{len(missed)} of {len(results)} figures missed their target", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
