"""Parsing never stalls on adversarial answers: the best of three parses of each case of
`tests/test_agent_parse.py`'s adversarial inputs (a megabyte of braces, deep nesting, huge
literals …); target < 0.1 s each."""

from __future__ import annotations

import sys
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of, smoke_or
from owmm_logs.agent.parse import parse_action
from tests.test_agent_parse import ADVERSARIAL

TARGET_S = 0.1

CASES = ADVERSARIAL


def main() -> dict[str, object]:
    repeat = smoke_or(3, 1)     # smoke: one parse of each case shows it runs
    times = {name: best_of(partial(parse_action, text), repeat) for name, text in CASES.items()}
    for name, t in times.items():
        print(f"parse {name}: {t * 1e3:.1f} ms (target < {TARGET_S * 1e3:.0f} ms)")
    worst = max(times, key=times.__getitem__)
    print(f"worst: {worst} {times[worst] * 1e3:.1f} ms")
    return {"bench": "parse", "seconds": times, "worst_s": times[worst], "target": f"< {TARGET_S} s each"}


if __name__ == "__main__":
    main()
