"""The replay layer of a run: what a replayed model answered at each step of an episode.

`owmm replay` writes ``RUN_DIR/replay/<episode_id>.mcap``, an episode log whose steps keep
the source steps' indexes and time ranges and carry the `contract.REPLAY_*` topics. The
file is small (text and points, no images), so it is read whole and indexed by step.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from owmm_logs import contract, rosmsg
from owmm_logs.episode import Step
from owmm_logs.errors import MessageDecodeError
from owmm_logs.reader import EpisodeReader
from replayers.replay.rundir import RunDir, episode_key
from replayers.view.errors import ReplayMismatchError, ReplayNotFoundError


@dataclass(frozen=True)
class ReplayStep:
    index: int
    model: str
    action: dict[str, Any] | None      # owmm.action/1 (+ "model")
    response: str | None
    target: tuple[float, float, float] | None
    record: dict[str, Any] | None      # owmm.replay_step/1: status, scores, diff …


@dataclass(frozen=True)
class ReplayLog:
    path: Path
    model: str
    steps: dict[int, ReplayStep]


def replay_path(run: Path, episode_id: str) -> Path:
    """The replay file of `episode_id` in a run directory (or `run` itself if a file);
    the path it would have when there is none (for the error that says so)."""
    if run.is_file():
        return run
    rundir = RunDir(run)
    found = rundir.find_layer(episode_id) if rundir.layers.is_dir() else None
    return found or rundir.layer(episode_key(episode_id))


def _decode(step: Step, topic: str) -> Any | None:
    """The step's first message on `topic`; None without one, or when it does not decode
    (a damaged replay record is shown as none)."""
    msgs = step.topic_messages(topic)
    try:
        return rosmsg.deserialize(msgs[0].data, contract.REPLAY_TOPICS[topic]) if msgs else None
    except MessageDecodeError:
        return None


def _json(step: Step, topic: str) -> dict[str, Any] | None:
    msg = _decode(step, topic)
    if msg is None:
        return None
    try:
        value = json.loads(msg.data)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _replay_step(step: Step, default_model: str) -> ReplayStep:
    action = _json(step, contract.REPLAY_ACTION)
    record = _json(step, contract.REPLAY_STEP)
    response = _decode(step, contract.REPLAY_RESPONSE)
    target = _decode(step, contract.REPLAY_TARGET)
    model = next((str(d["model"]) for d in (action, record) if d and d.get("model")), default_model)
    index = record.get("index") if record else None
    return ReplayStep(index=int(index) if isinstance(index, int) else step.index, model=model, action=action,
                      response=None if response is None else str(response.data),
                      target=None if target is None else (float(target.point.x), float(target.point.y),
                                                          float(target.point.z)),
                      record=record)


def load_replay(run: Path, episode_id: str) -> ReplayLog:
    """Read the replay of `episode_id` from run directory `run`.

    Raises `ReplayNotFoundError` when the run has no replay of this episode and
    `ReplayMismatchError` when the file replays another episode.
    """
    path = replay_path(run, episode_id)
    if not path.exists():
        where = f"{run}: no replay of episode {episode_id!r} (expected {path})"
        raise ReplayNotFoundError(where if run.exists() else f"{run}: no such replay run directory")
    with EpisodeReader(path) as r:     # an unreadable file raises the reader's own LogError
        extra = r.episode.extra
        source = extra.get("source_episode", r.episode.episode_id)
        if source != episode_id:
            raise ReplayMismatchError(f"{path}: replays episode {source!r}, not {episode_id!r}")
        default_model = str(extra.get("model") or "replay")
        steps = [_replay_step(s, default_model) for s in r]
    models = sorted({s.model for s in steps}) or [default_model]
    return ReplayLog(path, " + ".join(models), {s.index: s for s in steps})
