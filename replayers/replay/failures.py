"""How a replay run failed, as facts for summary.json and reasons for its exit code.

A run whose steps errored measured less than it claims: by default it exits 1 naming
how many steps errored and the first reason (``--allow-errors`` accepts errored steps,
though never a run in which every step failed). A run the circuit breaker ended says
why and how many steps were not asked. Answers that came from different server models
(a checkpoint swapped behind the same name and address, a resumed run against another
server) fail the run: its scores would mix two models.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from replayers.replay.episode import EpisodeOutcome


def _answers(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r["answer"] for r in records if isinstance(r.get("answer"), Mapping)]


def failure_facts(records: Sequence[Mapping[str, Any]], outcomes: Sequence[EpisodeOutcome]) -> dict[str, Any]:
    """Facts for summary.json: the content layouts the prompts were sent in, how answers
    ended (``length``: cut at max_tokens), the server models that gave them, and why the
    run stopped early (None: it did not)."""
    answers = _answers(records)
    finish = Counter(str(a.get("finish_reason")) for a in answers if a.get("finish_reason") is not None)
    stopped = next((o.stopped for o in sorted(outcomes, key=lambda o: o.key) if o.stopped), None)
    return {"layouts": sorted({a["layout"] for a in answers if isinstance(a.get("layout"), str)}),
            "finish_reasons": dict(sorted(finish.items())),
            "served_models": sorted({a["served_model"] for a in answers if isinstance(a.get("served_model"), str)}),
            "stopped": stopped}


def error_problems(summary: Mapping[str, Any], records: Sequence[Mapping[str, Any]], expected_steps: int,
                   allow_errors: bool) -> list[str]:
    """One line per reason the run fails on its errors (empty: it does not)."""
    out: list[str] = []
    counts = summary["counts"]
    first = next((r.get("error") for r in records if r.get("error")), None)
    first_text = f"; the first: {first}" if first else ""
    if summary.get("stopped"):
        missing = max(0, expected_steps - counts["steps"])
        out.append(f"stopped: {summary['stopped']} ({missing} step(s) not asked; rerun with --resume "
                   f"once the model answers)")
    if counts["steps"] and counts["errors"] == counts["steps"]:
        out.append(f"every step failed ({counts['steps']} of {counts['steps']}){first_text}")
    elif counts["errors"] and not allow_errors:
        out.append(f"{counts['errors']} of {counts['steps']} step(s) errored{first_text} "
                   f"(--allow-errors accepts errored steps)")
    served = summary.get("served_models") or []
    if len(served) > 1:
        out.append(f"answers came from {len(served)} different server models ({', '.join(served[:5])}); "
                   f"replay one model per run")
    return out
