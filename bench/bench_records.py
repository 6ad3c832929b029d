"""Would msgspec earn its place? Decoding and checking a log's step record and a replay's
summary.json, as our typed records do it (orjson, then the frozen dataclass's `from_json`:
`owmm_logs/records.py`, `replayers/replay/records.py`) and as msgspec does it (one
`msgspec.json.decode` into a `Struct` of the same fields). Prints both and the ratio
(dataclass time / msgspec time); no target: the figure decides a dependency, and msgspec
is measured only where it is installed."""

from __future__ import annotations

import importlib
import sys
import timeit
from functools import partial
from pathlib import Path
from typing import Any

import orjson

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import smoke_or
from owmm_logs.records import StepRecord
from replayers.replay.records import ReplaySummary

STEP = orjson.dumps({"schema": "owmm.step/1", "index": 3, "start_ns": 1_000_000_000, "end_ns": 1_900_000_000,
                     "model": "oracle", "latency_s": 0.25, "outcome": "ok", "scene_order": [2, 1, 3],
                     "ground_truth": {"kind": "nav_to_point", "frame": 2, "box": [10, 20, 300, 400],
                                      "point": [1.0, 2.0, 0.5]}}, option=orjson.OPT_SORT_KEYS)
_GROUP = {"counts": {"steps": 11, "ok": 11, "errors": 0, "scored": 11, "drifted": 0},
          "metrics": {"decision_making": {"rate": 1.0, "count": 11, "ci95": [0.7, 1.0]}}}
SUMMARY = orjson.dumps({"schema": "owmm.replay_summary/1", "model": "oracle", "decoding": {"temperature": 0},
                        "counts": _GROUP["counts"], "metrics": _GROUP["metrics"], "episode_ids": ["e1"],
                        "by_split": {"test": _GROUP}, "by_scene": {"s1": _GROUP}, "drift": {}, "errors": [],
                        "errors_listed": 0, "errors_by_episode": {}, "skipped": []}, option=orjson.OPT_SORT_KEYS)


def _msgspec_decoders() -> tuple[Any, Any] | None:
    """msgspec decoders of the same two records, or None where msgspec is not installed."""
    try:      # untyped on purpose: msgspec is optional here, and not a dependency of the project
        msgspec: Any = importlib.import_module("msgspec")
    except ImportError:
        return None

    class Step(msgspec.Struct):
        schema: str
        index: int
        start_ns: int
        end_ns: int
        model: str | None = None
        latency_s: float | None = None
        outcome: str | None = "ok"
        ground_truth: dict[str, Any] | None = None
        scene_order: list[int] | None = None

    class Summary(msgspec.Struct):
        model: str
        metrics: dict[str, Any]
        counts: dict[str, Any]
        schema: str = ""
        decoding: dict[str, Any] = {}
        episode_ids: list[str] = []
        by_split: dict[str, Any] = {}
        by_scene: dict[str, Any] = {}
        drift: dict[str, int] = {}
        errors: list[Any] = []
        errors_listed: int = 0
        errors_by_episode: dict[str, int] = {}
        skipped: list[Any] = []

    return msgspec.json.Decoder(Step), msgspec.json.Decoder(Summary)


def _typed(from_json: Any, data: bytes) -> object:
    """Our way: orjson, then the typed record's shape check."""
    return from_json(orjson.loads(data))


def _per_call(fn: Any, number: int) -> float:
    """Best of three timings of `number` calls, per call (seconds)."""
    return min(timeit.repeat(fn, number=number, repeat=3)) / number


def main() -> dict[str, object]:
    number = smoke_or(20_000, 200)
    cases = {"step record": (STEP, StepRecord.from_json), "summary": (SUMMARY, ReplaySummary.from_json)}
    decoders = _msgspec_decoders()
    results: dict[str, object] = {"bench": "records", "target": "", "msgspec": decoders is not None}
    for i, (name, (data, typed)) in enumerate(cases.items()):
        ours = _per_call(partial(_typed, typed, data), number)
        line = f"{name}: dataclass {ours * 1e6:.2f} µs"
        entry: dict[str, object] = {"dataclass_s": ours}
        if decoders is not None:
            theirs = _per_call(partial(decoders[i].decode, data), number)
            entry |= {"msgspec_s": theirs, "ratio": ours / theirs}
            line += f" · msgspec {theirs * 1e6:.2f} µs · ratio {ours / theirs:.2f}×"
        else:
            line += " · msgspec not installed"
        print(line + " (no target)")
        results[name] = entry
    return results


if __name__ == "__main__":
    main()
