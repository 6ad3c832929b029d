"""The replay layer: a replayed episode's actions as an MCAP file a viewer overlays.

One file per episode, written through `EpisodeWriter` so it is an ordinary ROS 2 MCAP
with the contract's replay topics (`owmm_logs.contract.REPLAY_TOPICS`). Its steps keep
the source steps' indexes and time ranges, and its `owmm.episode` record names the
source log and episode, so a viewer puts logged and replayed actions on one timeline.

It is written from the run's step records alone, after the episode's replay, to a
temporary file that is renamed into place: a resumed run rewrites it whole, and the
same records give the same bytes.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

from owmm_logs import contract, rosmsg
from owmm_logs.digest import dumps
from owmm_logs.episode import EpisodeInfo
from owmm_logs.metrics import single_step_metrics
from owmm_logs.writer import EpisodeWriter


def layer_episode(source: EpisodeInfo, log: str, model_id: str) -> EpisodeInfo:
    """The `owmm.episode` record of a replay layer: the source's, marked as a replay."""
    extra = {**source.extra, "source_log": log, "source_episode": source.episode_id, "model": model_id}
    return replace(source, source="replay", extra=extra)


def replay_step_record(rec: dict[str, Any]) -> dict[str, Any]:
    """The ``owmm.replay_step/1`` payload of one step record."""
    return {"schema": contract.REPLAY_STEP_SCHEMA, "index": rec["step"], "start_ns": rec["start_ns"],
            "end_ns": rec["end_ns"], "model": rec.get("model"), "status": rec.get("status"),
            "error": rec.get("error"), "scores": rec.get("scores"), "diff": rec.get("diff"),
            "drift": (rec.get("fingerprint") or {}).get("drift") or [],
            "source_log": rec.get("log"), "source_episode": rec.get("episode_id")}


def write_layer(path: Path, source: EpisodeInfo, log: str, model_id: str,
                records: Iterable[dict[str, Any]]) -> Path:
    """Write the replay layer of one episode from its step records (in step order,
    keeping the source's step indexes — a replay of a key-step dataset has gaps)."""
    tmp = path.with_name(f".{path.name}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    # Streamed: what the result needs is kept, never the records (memory flat in the steps).
    last_step: int | None = None
    written = errors = 0
    scores: list[dict[str, Any]] = []
    with EpisodeWriter(tmp, layer_episode(source, log, model_id)) as w:
        for topic, typename in contract.REPLAY_TOPICS.items():
            w.register_topic(topic, typename)
        for rec in records:
            if last_step is not None and rec["step"] <= last_step:
                break   # records come in step order; anything else is not this episode's
            stamp = min(max(int(rec.get("action_ns", rec["start_ns"])), rec["start_ns"]), rec["end_ns"])
            with w.begin_step(rec["start_ns"], index=rec["step"]) as s:
                answer = rec.get("answer") or {}
                if isinstance(answer.get("text"), str):
                    s.write(contract.REPLAY_RESPONSE, stamp, answer["text"])
                action = rec.get("action")
                if action is not None:
                    s.write(contract.REPLAY_ACTION, stamp, dumps(
                        {"schema": contract.ACTION_SCHEMA, "step": rec["step"], "model": rec.get("model"),
                         **action}))
                    target = action.get("target") or {}
                    if target.get("valid") and target.get("point") is not None:
                        s.write(contract.REPLAY_TARGET, stamp,
                                rosmsg.point_stamped(stamp, contract.MAP_FRAME, target["point"]))
                s.write(contract.REPLAY_STEP, stamp, dumps(replay_step_record(rec)))
                s.end(rec["end_ns"], model=rec.get("model"), outcome=str(rec.get("status") or "error"),
                      ground_truth=rec.get("ground_truth"))
            last_step, written = rec["step"], written + 1
            errors += rec.get("status") != "ok"
            if rec.get("status") == "ok" and rec.get("scores") is not None:
                scores.append(rec["scores"])
        w.set_result("replayed", reason=f"{written} steps replayed by {model_id}, {errors} with errors",
                     metrics=single_step_metrics(scores))
    os.replace(tmp, path)
    return path
