"""The OpenAI-compatible backend against a real HTTP server on 127.0.0.1.

Retries are checked by counting requests at the server and by the waits the model
reports (computed values, not wall-clock), so the tests do not depend on timing.
"""

from __future__ import annotations

import logging
import threading
import traceback
from contextlib import closing
from typing import TypedDict

import pytest

from owmm_logs.errors import ModelError, ModelSpecError
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.openai_compat import OpenAIModel, RetryPolicy, _parse_retry_after
from tests.chat_server import ChatServer, Reply, free_port, make_prompt


class _Backoff(TypedDict):
    """Retry back-offs short enough that a test of retries takes milliseconds."""
    backoff_s: float
    max_backoff_s: float


FAST: _Backoff = {"backoff_s": 0.01, "max_backoff_s": 0.05}
SECRET = "sk-owmm-TOPSECRET-4f9a1c"


def request(seed: int = 0) -> ModelRequest:
    return ModelRequest(prompt=make_prompt(seed), step_id=f"ep0:{seed}")


def with_locals(exc: BaseException) -> str:
    """The traceback as a debugging tool would show it, with the local variables of the
    library's frames (the test's own frames hold the secret on purpose)."""
    tb = traceback.TracebackException.from_exception(exc, capture_locals=True)
    frames = [f for f in tb.stack if "owmm_logs" in f.filename]
    assert frames
    return "".join(traceback.format_exception(exc)) + "".join(
        f"{f.name}: {f.locals}\n" for f in frames)


@pytest.fixture(autouse=True)
def _no_ambient_key(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)


def test_answer_shape_bytes_and_usage() -> None:
    with ChatServer([Reply(text='{"action": "pick"}')]) as srv:
        with closing(load_model(f"openai:{srv.url}#owmm-vlm", **FAST)) as model:
            req = request()
            ans = model.answer(req)
        assert srv.errors == []
        assert ans.text == '{"action": "pick"}'
        # the id names the server too: the same served name elsewhere is another model
        assert ans.model_id == model.model_id == f"openai:owmm-vlm@127.0.0.1:{srv.port}"
        assert ans.prompt_tokens == 11 and ans.completion_tokens == 7
        assert ans.latency_s is not None and ans.latency_s >= 0
        assert ans.extra["attempts"] == 1 and "retry_waits_s" not in ans.extra
        seen = srv.requests[0]
        # the exact logged bytes, in prompt order
        assert seen.image_sha256 == [img.sha256 for img in req.prompt.images]
        assert seen.body["temperature"] == 0 and seen.body["seed"] == 0 and seen.body["max_tokens"] == 1024
        assert seen.body["model"] == "owmm-vlm"
        assert seen.authorization is None   # no key configured: none sent
        assert model.decoding == {"temperature": 0, "seed": 0, "max_tokens": 1024, "content_layout": "auto"}


def test_interleaved_layout_and_decoding_options() -> None:
    with ChatServer() as srv:
        with OpenAIModel(srv.url, "m", seed=7, max_tokens=64, layout="interleaved", **FAST) as model:
            req = request(1)
            model.answer(req)
        assert srv.errors == []
        body = srv.requests[0].body
        kinds = [p["type"] for p in body["messages"][0]["content"]]
        assert kinds.count("image_url") == 9 and kinds[0] == "text" and kinds[1] == "image_url"
        assert (body["seed"], body["max_tokens"]) == (7, 64)
        assert model.decoding == {"temperature": 0, "seed": 7, "max_tokens": 64, "content_layout": "interleaved"}


def test_model_name_from_server() -> None:
    with ChatServer(models=("owmm-vlm",)) as srv:
        with closing(load_model(f"openai:{srv.url}", **FAST)) as model:
            assert model.model_id == f"openai:owmm-vlm@127.0.0.1:{srv.port}"
    with ChatServer(models=("a", "b")) as srv:
        with pytest.raises(ModelSpecError, match="several models"):
            load_model(f"openai:{srv.url}", **FAST)
    with ChatServer(models=()) as srv:
        with pytest.raises(ModelSpecError, match="names no model"):
            load_model(f"openai:{srv.url}", **FAST)


def test_read_timeout_then_success() -> None:
    with ChatServer([Reply(sleep=2.0), Reply(text="late but fine")]) as srv:
        with OpenAIModel(srv.url, "m", read_timeout_s=0.3, **FAST) as model:
            ans = model.answer(request())
        assert ans.text == "late but fine"
        assert ans.extra["attempts"] == 2
        assert srv.chat_count == 2


def test_500_then_success() -> None:
    with ChatServer([Reply(status=500, text="boom"), Reply(text="ok")]) as srv:
        with OpenAIModel(srv.url, "m", **FAST) as model:
            ans = model.answer(request())
        assert ans.text == "ok" and srv.chat_count == 2
        assert ans.extra["retry_waits_s"] == [0.01]       # backoff_s * 2**0


def test_429_retry_after_is_honoured_and_capped() -> None:
    with ChatServer([Reply(status=429, retry_after="0.2"), Reply(status=429, retry_after="3600"),
                     Reply(text="ok")]) as srv:
        with OpenAIModel(srv.url, "m", max_retry_after_s=0.25, **FAST) as model:
            ans = model.answer(request())
        assert ans.text == "ok" and srv.chat_count == 3
        assert ans.extra["retry_waits_s"] == [0.2, 0.25]


def test_connection_refused_is_a_model_error_after_retries() -> None:
    port = free_port()
    with OpenAIModel(f"http://127.0.0.1:{port}/v1", "m", retries=2, connect_timeout_s=1.0, **FAST) as model:
        with pytest.raises(ModelError, match="after 3 attempts") as info:
            model.answer(request())
    assert "ConnectError" in str(info.value)
    assert info.value.__cause__ is None and info.value.__context__ is None


def test_retries_exhausted() -> None:
    with ChatServer(default=Reply(status=503, text="overloaded")) as srv:
        with OpenAIModel(srv.url, "m", retries=3, **FAST) as model:
            with pytest.raises(ModelError, match="after 4 attempts; last: HTTP 503"):
                model.answer(request())
        assert srv.chat_count == 4


def test_client_errors_are_not_retried() -> None:
    with ChatServer(default=Reply(status=400, text="bad request")) as srv:
        with OpenAIModel(srv.url, "m", **FAST) as model:
            with pytest.raises(ModelError, match="HTTP 400"):
                model.answer(request())
        assert srv.chat_count == 1


def test_api_key_is_sent_but_never_shown(monkeypatch: pytest.MonkeyPatch,
                                         caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG)   # httpx / httpcore debug logs too
    monkeypatch.setenv("OWMM_TEST_KEY", SECRET)
    texts: list[str] = []
    # the server echoes the key in its error body, as some real servers do
    script = [Reply(text="ok"), Reply(status=401, text=f"Incorrect API key provided: {SECRET}"),
              Reply(status=500, text=f"upstream rejected {SECRET}"), Reply(status=500, text=SECRET)]
    with ChatServer(script, expect_key=SECRET) as srv:
        with OpenAIModel(srv.url, "m", api_key_env="OWMM_TEST_KEY", retries=1, **FAST) as model:
            ans = model.answer(request())
            texts += [repr(model), str(model.__dict__), repr(ans), str(ans.extra), str(model.decoding)]
            for _ in range(2):
                with pytest.raises(ModelError) as info:
                    model.answer(request())
                texts += [str(info.value), repr(info.value), with_locals(info.value)]
        assert srv.errors == []
        assert srv.requests[0].authorization == f"Bearer {SECRET}"
    port = free_port()
    with OpenAIModel(f"http://127.0.0.1:{port}/v1", "m", api_key_env="OWMM_TEST_KEY", retries=0) as model:
        with pytest.raises(ModelError) as info:
            model.answer(request())
        texts += [str(info.value), with_locals(info.value)]
    with ChatServer(models=("a", "b"), expect_key=SECRET) as srv:   # failing construction
        with pytest.raises(ModelSpecError) as spec_info:
            OpenAIModel(srv.url, api_key_env="OWMM_TEST_KEY")
        texts.append(with_locals(spec_info.value))
    texts.append(caplog.text)
    assert "HTTP Request" in caplog.text
    assert any("HTTP 401" in t for t in texts) and any("***" in t for t in texts)
    for t in texts:
        assert SECRET not in t


def test_default_key_env_and_missing_named_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    with ChatServer(expect_key=SECRET) as srv:
        with OpenAIModel(srv.url, "m", **FAST) as model:
            model.answer(request())
            assert SECRET not in repr(model)
        assert srv.errors == []
    monkeypatch.delenv("OWMM_MISSING_KEY", raising=False)
    with pytest.raises(ModelSpecError, match="OWMM_MISSING_KEY"):
        OpenAIModel("http://127.0.0.1:1/v1", "m", api_key_env="OWMM_MISSING_KEY")


def test_bounded_concurrency() -> None:
    with ChatServer(default=Reply(sleep=0.05)) as srv:
        with OpenAIModel(srv.url, "m", max_inflight=3, **FAST) as model:
            failures: list[BaseException] = []

            def work(i: int) -> None:
                try:
                    for k in range(2):
                        model.answer(request(i * 2 + k))
                except BaseException as exc:   # noqa: BLE001 - reported below
                    failures.append(exc)

            threads = [threading.Thread(target=work, args=(i,)) for i in range(12)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        assert failures == []
        assert srv.chat_count == 24
        assert 2 <= srv.max_in_flight <= 3


def test_malformed_responses_are_model_errors() -> None:
    script = [Reply(raw="<html>gateway</html>"), Reply(raw='{"choices": []}'),
              Reply(raw='{"choices": [{"message": {"content": 5}}]}'),
              Reply(raw='{"choices": [{"message": {"content": null}}]}')]
    with ChatServer(script) as srv:
        with OpenAIModel(srv.url, "m", **FAST) as model:
            with pytest.raises(ModelError, match="non-JSON"):
                model.answer(request())
            with pytest.raises(ModelError, match="no choices"):
                model.answer(request())
            with pytest.raises(ModelError, match="not text"):
                model.answer(request())
            empty = model.answer(request())     # an empty answer is still an answer
            assert empty.text == "" and empty.prompt_tokens is None
            model.close()
            with pytest.raises(ModelError, match="closed"):
                model.answer(request())
        assert srv.chat_count == 4          # none of these was retried


def test_retry_policy_and_retry_after_parsing() -> None:
    p = RetryPolicy(retries=3, backoff_s=0.5, max_backoff_s=1.5, max_retry_after_s=10)
    assert [p.wait_s(n, None) for n in range(4)] == [0.5, 1.0, 1.5, 1.5]
    assert p.wait_s(0, 20.0) == 10 and p.wait_s(0, 2.0) == 2.0
    assert _parse_retry_after("7") == 7.0 and _parse_retry_after(None) is None
    assert _parse_retry_after("soon") is None
    assert _parse_retry_after("Wed, 21 Oct 2015 07:28:00 GMT") == 0.0   # in the past


@pytest.mark.parametrize("kw", [{"max_inflight": 0}, {"retries": -1}, {"max_tokens": 0},
                                {"read_timeout_s": 0}, {"layout": "sideways"}])
def test_bad_options(kw: dict) -> None:
    with pytest.raises(ModelSpecError):
        OpenAIModel("http://127.0.0.1:1/v1", "m", **kw)


def test_key_with_a_crlf_tail_is_stripped(monkeypatch: pytest.MonkeyPatch) -> None:
    """A key read from a CRLF .env file still authenticates, and never shows."""
    monkeypatch.setenv("OPENAI_API_KEY", "sk-crlf-7c1e9d\r\n")
    with ChatServer([Reply(text='{"action": "pick"}')], expect_key="sk-crlf-7c1e9d") as srv:
        with OpenAIModel(srv.url, "m", **FAST) as model:
            assert model.answer(request()).text == '{"action": "pick"}'
        assert srv.errors == []


def test_key_an_http_header_cannot_carry_is_refused_without_echo(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-ünïcode-5f2a")
    with pytest.raises(ModelSpecError) as e:
        OpenAIModel("http://127.0.0.1:9/v1", "m", **FAST)
    assert "5f2a" not in str(e.value) and "OPENAI_API_KEY" in str(e.value)


def test_bearer_tokens_are_scrubbed_from_error_text() -> None:
    with OpenAIModel("http://127.0.0.1:9/v1", "m", **FAST) as model:
        assert "sk-x" not in model._scrub("Illegal header value b'Bearer sk-x\\n'")


def test_a_key_given_as_api_key_env_is_not_echoed(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("sk-pasted0123456789abcdef", raising=False)
    with pytest.raises(ModelSpecError) as err:
        OpenAIModel("http://127.0.0.1:1/v1", "m", api_key_env="sk-pasted0123456789abcdef")
    assert "pasted" not in str(err.value) and "names the variable that holds the key" in str(err.value)
    with pytest.raises(ModelSpecError, match="OWMM_MISSING_KEY"):       # a variable's name is still named
        OpenAIModel("http://127.0.0.1:1/v1", "m", api_key_env="OWMM_MISSING_KEY")
