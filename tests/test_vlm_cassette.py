"""Cassettes: record from a real (served or oracle) model, replay offline."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from owmm_logs.agent.types import GroundTruth
from owmm_logs.digest import request_key
from owmm_logs.errors import CassetteMissError, ModelError, ModelSpecError
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.cassette import MANIFEST, CassetteModel, write_atomic
from owmm_logs.vlm.oracle import OracleModel
from tests.chat_server import ChatServer, Reply, make_prompt

FAST = {"backoff_s": 0.01, "max_backoff_s": 0.05}


def requests(n: int, gt: bool = False) -> list[ModelRequest]:
    return [ModelRequest(make_prompt(i), f"ep0:{i}",
                         GroundTruth("search_scene_frame", frame=1 + i % 8) if gt else None)
            for i in range(n)]


def answer_files(d: Path) -> list[Path]:
    return sorted(p for p in d.rglob("*.json") if p.name != MANIFEST)


def test_record_new_then_replay_round_trip(tmp_path: Path) -> None:
    reqs = requests(3)
    with ChatServer([Reply(text=f"answer {i}") for i in range(3)]) as srv:
        spec = f"cassette:{tmp_path}?mode=record-new&model=openai:{srv.url}#owmm-vlm"
        rec = load_model(spec, **FAST)
        recorded = [rec.answer(r) for r in reqs]
        again = [rec.answer(r) for r in reqs]           # hits: not asked again
        rec.close()
        assert srv.chat_count == 3
    assert [a.text for a in recorded] == ["answer 0", "answer 1", "answer 2"]
    assert all(a.latency_s is not None for a in recorded)     # a recording measures
    assert [a.text for a in again] == [a.text for a in recorded]

    # replay with no server at all
    replay = load_model(f"cassette:{tmp_path}")
    assert replay.model_id == f"openai:owmm-vlm@127.0.0.1:{srv.port}"
    assert replay.decoding == {"temperature": 0, "seed": 0, "max_tokens": 1024, "content_layout": "auto"}
    replayed = [replay.answer(r) for r in reqs]
    assert [a.text for a in replayed] == [a.text for a in recorded]
    assert [a.model_id for a in replayed] == [f"openai:owmm-vlm@127.0.0.1:{srv.port}"] * 3
    # what the server said about each answer replays with it
    assert [(a.extra["finish_reason"], a.extra["attempts"], a.extra["layout"]) for a in replayed] == \
        [("stop", 1, "interleaved")] * 3
    assert [(a.prompt_tokens, a.completion_tokens) for a in replayed] == [(11, 7)] * 3
    assert all(a.latency_s is None for a in replayed)


def test_keys_files_and_manifest_are_readable_json(tmp_path: Path) -> None:
    reqs = requests(2, gt=True)
    model = load_model(f"cassette:{tmp_path}", mode="record-new", model="oracle")
    answers = [model.answer(r) for r in reqs]
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert manifest == {"schema": "owmm.cassette/1", "model": "oracle", "decoding": {}}
    files = answer_files(tmp_path)
    assert len(files) == 2
    for req, ans in zip(reqs, answers):
        key = request_key(req.prompt.fingerprint, "oracle", {})
        path = tmp_path / key[:2] / f"{key}.json"
        raw = path.read_text(encoding="utf-8")
        assert raw.startswith("{\n  ") and raw.endswith("}\n")          # pretty-printed
        rec = json.loads(raw)
        assert list(rec) == sorted(rec)                                  # sorted keys
        assert rec["key"] == key and rec["step_id"] == req.step_id
        assert rec["model"] == "oracle" and rec["text"] == ans.text
        assert rec["input_fingerprint"] == req.prompt.fingerprint
        assert {"prompt_tokens", "completion_tokens"} <= set(rec)
    assert not list(tmp_path.rglob("*.tmp"))                             # no temp files left


def test_recording_is_deterministic(tmp_path: Path) -> None:
    reqs = requests(3, gt=True)
    for d in ("a", "b"):
        m = load_model(f"cassette:{tmp_path / d}?mode=record-new&model=oracle")
        for r in reqs:
            m.answer(r)
    a = {p.relative_to(tmp_path / "a"): p.read_bytes() for p in (tmp_path / "a").rglob("*.json")}
    b = {p.relative_to(tmp_path / "b"): p.read_bytes() for p in (tmp_path / "b").rglob("*.json")}
    assert a == b and len(a) == 4


def test_replay_miss_names_step_and_key(tmp_path: Path) -> None:
    rec = load_model(f"cassette:{tmp_path}?mode=record-new&model=oracle")
    rec.answer(requests(1, gt=True)[0])
    replay = load_model(f"cassette:{tmp_path}")
    other = ModelRequest(make_prompt(5, history="I moved."), "ep3:17")
    key = request_key(other.prompt.fingerprint, "oracle", {})
    with pytest.raises(CassetteMissError) as info:
        replay.answer(other)
    assert "ep3:17" in str(info.value) and key in str(info.value)
    assert isinstance(info.value, ModelError)


def test_record_all_overwrites(tmp_path: Path) -> None:
    req = requests(1)[0]
    with ChatServer([Reply(text="first"), Reply(text="second"), Reply(text="third")]) as srv:
        inner = f"openai:{srv.url}#m"
        assert load_model(f"cassette:{tmp_path}?mode=record-new&model={inner}", **FAST).answer(req).text == "first"
        assert load_model(f"cassette:{tmp_path}?mode=record-new&model={inner}", **FAST).answer(req).text == "first"
        assert load_model(f"cassette:{tmp_path}?mode=record-all&model={inner}", **FAST).answer(req).text == "second"
        assert srv.chat_count == 2
    assert load_model(f"cassette:{tmp_path}").answer(req).text == "second"
    assert len(answer_files(tmp_path)) == 1


def test_another_model_cannot_record_into_a_cassette(tmp_path: Path) -> None:
    load_model(f"cassette:{tmp_path}?mode=record-new&model=oracle")
    with ChatServer() as srv:
        with pytest.raises(ModelSpecError, match="holds answers of oracle"):
            load_model(f"cassette:{tmp_path}?mode=record-new&model=openai:{srv.url}#m", **FAST)


def test_inner_model_object_and_corrupt_files(tmp_path: Path) -> None:
    req = requests(1, gt=True)[0]
    model = CassetteModel(tmp_path, mode="record-new", inner=OracleModel())
    model.answer(req)
    path = answer_files(tmp_path)[0]
    path.write_text("{ half an ans", encoding="utf-8")
    with pytest.raises(ModelError, match="not JSON"):
        load_model(f"cassette:{tmp_path}").answer(req)
    (tmp_path / MANIFEST).write_text("[]", encoding="utf-8")
    with pytest.raises(ModelError, match="manifest"):
        load_model(f"cassette:{tmp_path}")


def test_atomic_write_cleans_up_on_error(tmp_path: Path) -> None:
    target = tmp_path / "x" / "a.json"
    write_atomic(target, b"old\n")
    with pytest.raises(TypeError):
        write_atomic(target, "not bytes")  # type: ignore[arg-type]  # fails mid-write
    assert target.read_bytes() == b"old\n"
    assert os.listdir(target.parent) == ["a.json"]


@pytest.mark.faults
def test_killed_writer_leaves_the_old_answer(tmp_path: Path) -> None:
    """A process killed after writing the new bytes but before the rename (SIGKILL at
    the worst moment) leaves the previous answer intact and readable."""
    target = tmp_path / "a.json"
    write_atomic(target, b'{"text": "old"}\n')
    child = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from owmm_logs.vlm import cassette
        def die(*a):
            os.kill(os.getpid(), signal.SIGKILL)
        cassette.os.replace = die
        cassette.write_atomic(Path({str(target)!r}), b'{{"text": "new, much longer"}}\\n')
    """)
    proc = subprocess.run([sys.executable, "-c", child], cwd=Path(__file__).parents[1])
    assert proc.returncode == -signal.SIGKILL
    assert json.loads(target.read_text()) == {"text": "old"}
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "a.json"]
    assert all(n.startswith(".a.json.") and n.endswith(".tmp") for n in leftovers)


def test_record_new_without_a_model_name_needs_no_server_for_recorded_answers(tmp_path: Path) -> None:
    reqs = requests(2)
    with ChatServer([Reply(text="a0"), Reply(text="a1")], owned_by="vllm") as srv:
        spec = f"cassette:{tmp_path}?mode=record-new&model=openai:{srv.url}"      # no #MODEL: asks /models
        rec = load_model(spec, **FAST)
        assert [rec.answer(r).text for r in reqs] == ["a0", "a1"]
        rec.close()
        port = srv.port
    # the server is gone: every answer is recorded, so record-new needs none of it
    again = load_model(spec, **FAST, retries=0)
    assert [again.answer(r).text for r in reqs] == ["a0", "a1"]
    assert again.model_id == f"openai:owmm-vlm@127.0.0.1:{port}"
    # a miss does ask, and says the server is down
    with pytest.raises(ModelError, match="no answer from"):
        again.answer(requests(3)[2])
    # another server (the same served name) is another model: its answers are refused
    with ChatServer(models=("owmm-vlm",)) as other:
        with pytest.raises(ModelSpecError, match="holds answers of"):
            load_model(f"cassette:{tmp_path}?mode=record-new&model=openai:{other.url}", **FAST)


def test_a_different_served_model_behind_the_same_name_is_refused(tmp_path: Path) -> None:
    reqs = requests(2)
    with ChatServer([Reply(text="a0")]) as srv:
        load_model(f"cassette:{tmp_path}?mode=record-new&model=openai:{srv.url}#owmm-vlm",
                   **FAST).answer(reqs[0])
        port = srv.port
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert manifest["served_model"] == "owmm-vlm"
    # the same address and name, but the server now reports another checkpoint
    manifest["served_model"] = "owmm-vlm-old-checkpoint"
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    with ChatServer(port=port) as srv:
        model = load_model(f"cassette:{tmp_path}?mode=record-new&model=openai:{srv.url}#owmm-vlm", **FAST)
        with pytest.raises(ModelError, match="the server reports model 'owmm-vlm'"):
            model.answer(reqs[1])
    assert len(answer_files(tmp_path)) == 1
