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


class AnswerFacts:
    """Facts about the answers, gathered online as the step records are written (memory
    holds sets and counters, never the records)."""

    def __init__(self) -> None:
        self.layouts: set[str] = set()
        self.finish: Counter[str] = Counter()
        self.served: set[str] = set()
        self.box_formats: set[str] = set()

    def add(self, rec: Mapping[str, Any]) -> None:
        a = rec.get("answer")
        if not isinstance(a, Mapping):
            return
        if isinstance(a.get("layout"), str):
            self.layouts.add(a["layout"])
        if a.get("finish_reason") is not None:
            self.finish[str(a.get("finish_reason"))] += 1
        if isinstance(a.get("served_model"), str):
            self.served.add(a["served_model"])
        if isinstance(a.get("box_format"), str):
            self.box_formats.add(a["box_format"])

    def to_json(self, outcomes: Sequence[EpisodeOutcome]) -> dict[str, Any]:
        """Facts for summary.json: the content layouts the prompts were sent in, how answers
        ended (``length``: cut at max_tokens), the server models that gave them, the box
        conventions they were parsed in (`box_format`: the one, None when several or none,
        `box_formats` lists them), and why the run stopped early (None: it did not)."""
        stopped = next((o.stopped for o in sorted(outcomes, key=lambda o: o.key) if o.stopped), None)
        formats = sorted(self.box_formats)
        return {"layouts": sorted(self.layouts), "finish_reasons": dict(sorted(self.finish.items())),
                "served_models": sorted(self.served), "stopped": stopped,
                "box_format": formats[0] if len(formats) == 1 else None, "box_formats": formats}


def error_problems(summary: Mapping[str, Any], first_error: str | None, expected_steps: int,
                   allow_errors: bool) -> list[str]:
    """One line per reason the run fails on its errors (empty: it does not)."""
    out: list[str] = []
    counts = summary["counts"]
    first_text = f"; the first: {first_error}" if first_error else ""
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
