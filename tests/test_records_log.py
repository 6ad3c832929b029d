"""The log's typed records (`owmm_logs/records.py`): every record of a written log reads
into its class and back to the same dict (so to the same bytes), and a malformed record
is refused with a message naming the field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from owmm_logs.digest import dumps
from owmm_logs.reader import EpisodeReader
from owmm_logs.records import (
    MalformedRecordError,
    RequestRecord,
    ResultRecord,
    StepRecord,
)
from tests.replay_support import make_logs


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_logs(tmp_path_factory.mktemp("logs"), n=1, steps=4)[0]


def test_step_and_request_records_round_trip_to_the_logged_bytes(log: Path) -> None:
    with EpisodeReader(log) as r:
        steps = list(r)
        assert steps
        for step in steps:
            assert dumps(step.step_record.to_json()) == dumps(step.record)
            assert step.step_record.index == step.index and step.step_record.end_ns == step.end_ns
            assert step.request is not None and step.request_record is not None
            assert dumps(step.request_record.to_json()) == dumps(step.request)
            assert step.request_record.ego_stamp_ns() == step.rgb_stamp_ns


def test_result_record_round_trips(log: Path) -> None:
    with EpisodeReader(log) as r:
        result = r.result
        assert result is not None
        typed = ResultRecord.from_json(result)
        assert typed.to_json() == result and typed.steps == len(r)


def test_a_step_record_keeps_the_writers_extra_fields() -> None:
    rec = {"schema": "owmm.step/1", "index": 2, "start_ns": 5, "end_ns": 9, "model": None, "latency_s": None,
           "outcome": "ok", "ground_truth": None, "scene_order": [2, 1], "phase": "pick"}
    typed = StepRecord.from_json(rec)
    assert typed.scene_order == [2, 1] and typed.extra == {"scene_order": [2, 1], "phase": "pick"}
    assert typed.to_json() == rec


def _step(**changes: Any) -> dict[str, Any]:
    rec: dict[str, Any] = {"schema": "owmm.step/1", "index": 0, "start_ns": 1, "end_ns": 2, "model": "m",
                           "latency_s": 0.5, "outcome": "ok", "ground_truth": None}
    rec.update(changes)
    return {k: v for k, v in rec.items() if v is not _DROP}


_DROP = object()


@pytest.mark.parametrize(("changes", "field"), [
    ({"index": _DROP}, "'index'"), ({"index": True}, "'index'"), ({"end_ns": "2"}, "'end_ns'"),
    ({"model": 3}, "'model'"), ({"latency_s": "fast"}, "'latency_s'"), ({"ground_truth": [1]}, "'ground_truth'"),
])
def test_a_malformed_step_record_names_its_field(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(MalformedRecordError) as err:
        StepRecord.from_json(_step(**changes), "ep.mcap")
    msg = str(err.value)
    assert field in msg and msg.startswith("ep.mcap: step record") and "\n" not in msg
    assert isinstance(err.value, ValueError)        # the replay's data errors include it


def test_a_malformed_request_record_names_its_field(log: Path) -> None:
    with EpisodeReader(log) as r:
        request = next(iter(r)).request
    assert request is not None
    bad_image = {**request, "images": [{**request["images"][0], "sha256": None}]}
    with pytest.raises(MalformedRecordError, match="request image: field 'sha256'"):
        RequestRecord.from_json(bad_image)
    with pytest.raises(MalformedRecordError, match="request record: no field 'input_fingerprint'"):
        RequestRecord.from_json({k: v for k, v in request.items() if k != "input_fingerprint"})
    with pytest.raises(MalformedRecordError, match="request record is not a JSON object"):
        RequestRecord.from_json([request])


def test_the_readers_typed_result_is_its_result(log: Path) -> None:
    with EpisodeReader(log) as r:
        typed = r.result_record
        assert typed is not None and typed.to_json() == r.result
        assert typed.outcome == (r.result or {}).get("outcome")
