"""owmm-logs: record, replay, inspect and synthesise data from OWMM agent episodes.

The names below are the library's public core (docs/library.md shows them at work):

* reading — `EpisodeReader`, `ChannelInfo`;
* writing — `EpisodeWriter`, `StepWriter`, `NullEpisodeWriter`, with the geometry a step
  carries, `Intrinsics` and `Transform`;
* the episode model — `EpisodeInfo`, `SceneFrame`, `Step`, `JointSample`, `RawMessage`;
* the log and agent contract (docs/design.md §3, §4) — `CONTRACT_VERSION`, `TOPICS`,
  `TopicSpec`, `ACTIONS`, `BOX_FORMATS`, `Action`, `parse_action`, `format_answer`,
  `Prompt`, `PromptImage`, `GroundTruth`, `build_prompt`, `Target`, `back_project`,
  `request_record`, `action_record`, `action_from_record`, `check_request_drift`;
* the errors — `OwmmError` and its family (`owmm_logs.errors`).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# Not `typing.TYPE_CHECKING`: importing typing would triple the cost of `import owmm_logs`.
# Type checkers treat a name TYPE_CHECKING as true wherever it is defined.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from owmm_logs.agent.backproject import Target, back_project
    from owmm_logs.agent.parse import BOX_FORMATS, Action, format_answer, parse_action
    from owmm_logs.agent.prompt import build_prompt
    from owmm_logs.agent.records import (
        action_from_record,
        action_record,
        check_request_drift,
        request_record,
    )
    from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
    from owmm_logs.contract import ACTIONS, CONTRACT_VERSION, TOPICS, TopicSpec
    from owmm_logs.episode import EpisodeInfo, JointSample, RawMessage, SceneFrame, Step
    from owmm_logs.errors import (
        CassetteMissError,
        CdrError,
        CorruptLogError,
        FolderLockedError,
        LogError,
        LogNotFoundError,
        MessageDecodeError,
        ModelError,
        ModelSpecError,
        NotAnMcapError,
        NotARegularFileError,
        NotRos2ProfileError,
        OutputExistsError,
        OwmmError,
        StepIndexError,
        TruncatedLogError,
        WriterError,
    )
    from owmm_logs.geometry import Intrinsics, Transform
    from owmm_logs.reader import ChannelInfo, EpisodeReader
    from owmm_logs.writer import EpisodeWriter, NullEpisodeWriter, StepWriter


def _homes(module: str, *names: str) -> dict[str, str]:
    return dict.fromkeys(names, module)


# Each name loads with its module on first use (PEP 562), so that `import owmm_logs` (which
# every command, worker process and `from owmm_logs.x import y` pays) loads nothing else:
# the reader, the writer and the episode model bring numpy and mcap with them.
_HOME: dict[str, str] = {
    **_homes("reader", "ChannelInfo", "EpisodeReader"),
    **_homes("writer", "EpisodeWriter", "NullEpisodeWriter", "StepWriter"),
    **_homes("geometry", "Intrinsics", "Transform"),
    **_homes("episode", "EpisodeInfo", "JointSample", "RawMessage", "SceneFrame", "Step"),
    **_homes("contract", "ACTIONS", "CONTRACT_VERSION", "TOPICS", "TopicSpec"),
    **_homes("agent.parse", "BOX_FORMATS", "Action", "format_answer", "parse_action"),
    **_homes("agent.types", "GroundTruth", "Prompt", "PromptImage"),
    **_homes("agent.prompt", "build_prompt"),
    **_homes("agent.backproject", "Target", "back_project"),
    **_homes("agent.records", "action_from_record", "action_record", "check_request_drift",
             "request_record"),
    **_homes("errors", "CassetteMissError", "CdrError", "CorruptLogError", "FolderLockedError",
             "LogError", "LogNotFoundError", "MessageDecodeError", "ModelError", "ModelSpecError",
             "NotARegularFileError", "NotAnMcapError", "NotRos2ProfileError", "OutputExistsError",
             "OwmmError", "StepIndexError", "TruncatedLogError", "WriterError"),
}

__all__ = [
    "ACTIONS", "BOX_FORMATS", "CONTRACT_VERSION", "TOPICS", "Action", "CassetteMissError",
    "CdrError", "ChannelInfo", "CorruptLogError", "EpisodeInfo", "EpisodeReader", "EpisodeWriter",
    "FolderLockedError", "GroundTruth", "Intrinsics", "JointSample", "LogError",
    "LogNotFoundError", "MessageDecodeError", "ModelError", "ModelSpecError",
    "NotARegularFileError", "NotAnMcapError", "NotRos2ProfileError", "NullEpisodeWriter",
    "OutputExistsError", "OwmmError", "Prompt", "PromptImage", "RawMessage", "SceneFrame", "Step",
    "StepIndexError", "StepWriter", "Target", "TopicSpec", "Transform", "TruncatedLogError",
    "WriterError", "action_from_record", "action_record", "back_project", "build_prompt",
    "check_request_drift", "format_answer", "parse_action", "request_record",
]


def __getattr__(name: str) -> object:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOME})
