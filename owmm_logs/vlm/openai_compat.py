"""OpenAI-compatible chat-completions backend (LMDeploy, vLLM, OpenAI, …).

The authors served OWMM-VLM with LMDeploy's OpenAI-compatible server at temperature 0
(docs/design.md §4); this backend asks such a server the way they did: one user message of
text and ``image_url`` parts, each image a base64 data URL of the exact bytes stored
in the log, no system message. The content layout is `agent.prompt.to_openai_content`'s:
``interleaved`` (the standard OpenAI content parts: text and images in prompt order, as
vLLM, ``transformers serve`` and OpenAI take them, and as the ``hf`` backend feeds a
checkpoint) or ``placeholder`` (the authors' request, one text part with an image token
per image, then the images, which LMDeploy's InternVL template puts in place). The
default, ``auto``, picks by who the server says it is (``/v1/models`` ``owned_by``).

Why it looks the way it does:

* **Bounded retries with exponential backoff** on 429, 5xx, connection errors and
  timeouts, honouring ``Retry-After`` (capped), because a replay of thousands of steps
  against a shared server meets all of them; other 4xx are the caller's mistake and are
  not retried.
* **Bounded concurrency**: a semaphore keeps at most `max_inflight` requests in flight
  across all threads that share one model, so parallel replay workers cannot flood a
  single-GPU server.
* **No secrets anywhere**: the API key is read from the environment, sent only in the
  ``Authorization`` header, and scrubbed from every error text. httpx exceptions (which
  hold the request and its headers) are never chained to our errors.
"""

from __future__ import annotations

import email.utils
import json
import logging
import os
import re
import threading
import time
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import httpx

from owmm_logs.agent.prompt import to_openai_content
from owmm_logs.agent.types import Prompt
from owmm_logs.errors import ModelError, ModelSpecError
from owmm_logs.vlm.base import ModelAnswer, ModelRequest

logger = logging.getLogger(__name__)

DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
RETRY_STATUSES = frozenset({408, 429, 500, 502, 503, 504})
LAYOUTS = ("auto", "interleaved", "placeholder")
_EXCERPT = 200


@dataclass(frozen=True)
class RetryPolicy:
    """How failed attempts are retried: `retries` more attempts after the first, waiting
    ``backoff_s * 2**n`` (at most `max_backoff_s`) or the server's ``Retry-After``
    (at most `max_retry_after_s`)."""
    retries: int = 3
    backoff_s: float = 0.5
    max_backoff_s: float = 8.0
    max_retry_after_s: float = 30.0

    def wait_s(self, failure: int, retry_after: float | None) -> float:
        """Seconds to wait after the `failure`-th failed attempt (0-based)."""
        if retry_after is not None:
            return max(0.0, min(retry_after, self.max_retry_after_s))
        return min(self.backoff_s * (2 ** failure), self.max_backoff_s)


def _content(prompt: Prompt, layout: str) -> list[dict[str, Any]]:
    """The prompt as content parts, images as base64 data URLs of their exact bytes."""
    try:
        return to_openai_content(prompt, layout=layout)
    except (ValueError, IndexError, KeyError) as exc:
        raise ModelError(f"openai: cannot send the prompt: {exc}") from None


def _parse_retry_after(value: str | None) -> float | None:
    """``Retry-After`` as seconds: a number of seconds or an HTTP date."""
    if not value:
        return None
    value = value.strip()
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


# what may stand between a key's characters in an echo: whitespace, backslashes, and the
# JSON / Python escapes of a line break or tab (a wrapped key, encoded again by the server)
_BETWEEN = r"(?:\s|\\[nrt]|\\)*"


def _any_form(c: str) -> str:
    """A regex of character `c` as itself or escaped (see `_Secret`); hex digits match in any
    case under the pattern's IGNORECASE."""
    h = f"{ord(c):02x}"
    return rf"(?:{re.escape(c)}|\\u{ord(c):04x}|\\x{h}|%{h})"


def _base64_cores(key: bytes) -> list[str]:
    """The base64 characters that encode `key` alone wherever it starts in an encoded string
    (after 0, 1 or 2 bytes of a 3-byte group: "user:KEY" moves it), in both alphabets: the
    characters an encoder writes for those bytes whatever comes before or after them."""
    import base64
    cores = []
    for k in (0, 1, 2):
        enc = base64.b64encode(b"\0" * k + key).decode()
        core = enc[-(-8 * k // 6):(8 * (k + len(key))) // 6]
        cores += [core, core.replace("+", "-").replace("/", "_")]
    return sorted({c for c in cores if len(c) >= 8}, key=len, reverse=True)


class _Secret:
    """Holds the API key so that no repr, str or object dump (a debugger, a traceback
    with locals, ``vars(model)``) can show it; only `reveal` gives it back."""

    __slots__ = ("_value", "_pattern", "_base64")

    def __init__(self, value: str) -> None:
        self._value = value
        self._base64 = re.compile("|".join(re.escape(c) for c in _base64_cores(value.encode())))
        # Any case, whitespace, escaped line breaks or backslashes between its characters, and each
        # character also as an escape (JSON's \u002d, Python's \x2d, a URL's %2D): a server
        # that wraps the key across lines, upper-cases it or escapes it still echoes it.
        self._pattern = re.compile(_BETWEEN.join(_any_form(c) for c in value), re.IGNORECASE)

    def reveal(self) -> str:
        return self._value

    def redact(self, text: str) -> str:
        """`text` with every occurrence of the key (in any of those forms, or base64-encoded
        as in a Basic auth header, at any alignment) as ``***``."""
        return self._base64.sub("***", self._pattern.sub("***", text))

    def __repr__(self) -> str:
        return "<secret>"

    __str__ = __repr__

    def __reduce__(self) -> Any:   # never pickled along with a model
        raise TypeError("an API key is not picklable")


_BEARER = re.compile(r"Bearer\s+[^\s'\"]+")
# An environment variable's name as people write them (upper case, short); anything else
# given as api_key_env may be a pasted key, and is not repeated in an error.
_ENV_NAME = re.compile(r"[A-Z_][A-Z0-9_]{0,63}")


def _key_from_env(name: str) -> _Secret | None:
    """The key in `name`, stripped of surrounding whitespace (a CRLF `.env` leaves a
    trailing \\r). A key that is not printable ASCII cannot go in an HTTP header: refused
    here, without echoing it, rather than failing later in a message that might."""
    value = (os.environ.get(name) or "").strip()
    if not value:
        return None
    if not all(33 <= ord(c) < 127 for c in value):
        raise ModelSpecError(f"the API key in ${name} holds characters an HTTP header cannot carry")
    return _Secret(value)


class _Retryable(Exception):
    """An attempt failed in a way worth retrying; `message` is already scrubbed."""

    def __init__(self, message: str, retry_after: float | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after = retry_after


class _StatusError(ModelError):
    """The server answered an HTTP error status that retrying cannot fix (4xx)."""


def layout_for(owned_by: str | None) -> str:
    """The content layout for a server that names itself `owned_by` in ``/models``:
    LMDeploy's InternVL template wants the authors' placeholder request; every other
    server (vLLM, ``transformers serve``, OpenAI) takes the standard interleaved parts."""
    return "placeholder" if (owned_by or "").strip().lower() == "lmdeploy" else "interleaved"


class OpenAIModel:
    """`Model` backed by an OpenAI-compatible ``/chat/completions`` endpoint.

    `base_url` is the API root (``http://host:port/v1``). With `model` None the
    server's ``/models`` list is asked, and must name exactly one model.
    `api_key_env` names the environment variable holding the key: the default,
    ``OPENAI_API_KEY``, may be unset (local servers need none); a variable named
    explicitly must be set.

    The model id is ``openai:<served name>@<host:port>``: the same name on another
    server is another model, so a cassette or a resumed run refuses its answers.

    `layout` is ``auto`` (default: the server's ``/models`` entry says who serves it, see
    `layout_for`; asked once, at the first answer when the name was given), or
    ``interleaved`` / ``placeholder`` as forced. The layout used is in every answer.

    Failure bounds: `total_timeout_s` caps one logical request (every attempt and wait
    together, less any time queued behind `max_inflight` others; a server that drips a
    byte at a time is cut off there), and
    `max_response_bytes` caps a response body (refused from its Content-Length, or when
    the stream passes it), so neither a hanging nor a flooding server holds a step.
    """

    box_format: str | None = None     # how its answers' boxes are parsed (`load_model`'s option; None: the input's)

    def __init__(self, base_url: str, model: str | None = None, *,
                 api_key_env: str | None = None,
                 seed: int = 0, max_tokens: int = 1024, layout: str = "auto",
                 connect_timeout_s: float = 10.0, read_timeout_s: float = 120.0,
                 total_timeout_s: float = 180.0, max_response_bytes: int = 8 * 1024 * 1024,
                 retries: int = 3, backoff_s: float = 0.5, max_backoff_s: float = 8.0,
                 max_retry_after_s: float = 30.0, max_inflight: int = 4) -> None:
        if max_inflight < 1:
            raise ModelSpecError(f"openai: max_inflight must be ≥ 1, not {max_inflight}")
        if retries < 0:
            raise ModelSpecError(f"openai: retries must be ≥ 0, not {retries}")
        if max_tokens < 1:
            raise ModelSpecError(f"openai: max_tokens must be ≥ 1, not {max_tokens}")
        if layout not in LAYOUTS:
            raise ModelSpecError(f"openai: layout must be one of {', '.join(LAYOUTS)}, not {layout!r}")
        if connect_timeout_s <= 0 or read_timeout_s <= 0 or total_timeout_s <= 0:
            raise ModelSpecError("openai: timeouts must be > 0 seconds")
        if max_response_bytes < 1:
            raise ModelSpecError(f"openai: max_response_bytes must be ≥ 1, not {max_response_bytes}")
        self.base_url = base_url.rstrip("/")
        self._host = (urlsplit(self.base_url).netloc or self.base_url).lower()
        env = api_key_env or DEFAULT_API_KEY_ENV
        self._api_key = _key_from_env(env)   # no plain copy in this frame's locals
        if api_key_env and self._api_key is None:
            # the name is shown only when it looks like one: a key pasted in its place is not echoed
            named = api_key_env if _ENV_NAME.fullmatch(api_key_env) else "named by api_key_env"
            raise ModelSpecError(f"openai: environment variable {named} (api_key_env) is not set "
                                 f"(api_key_env names the variable that holds the key, not the key)")
        self._api_key_env = env
        self._seed = int(seed)
        self._max_tokens = int(max_tokens)
        self._layout = layout
        self._layout_used: str | None = None if layout == "auto" else layout
        self._layout_lock = threading.Lock()
        self._timeouts = (float(connect_timeout_s), float(read_timeout_s), float(total_timeout_s))
        self._max_bytes = int(max_response_bytes)
        self.policy = RetryPolicy(retries=retries, backoff_s=backoff_s, max_backoff_s=max_backoff_s,
                                  max_retry_after_s=max_retry_after_s)
        self.max_inflight = max_inflight
        self._slots = threading.BoundedSemaphore(max_inflight)
        self._client = httpx.Client(
            timeout=httpx.Timeout(connect=connect_timeout_s, read=read_timeout_s,
                                  write=read_timeout_s, pool=None),
            limits=httpx.Limits(max_connections=max_inflight, max_keepalive_connections=max_inflight),
            trust_env=False,    # no proxy settings from the environment: we talk to the server named
        )
        self._closed = False
        self._model: str = model or ""    # "" until the server has named it
        try:
            if not model:
                self._model, owned_by = self._ask_model_name()
                if self._layout_used is None:
                    self._layout_used = layout_for(owned_by)
        except BaseException:
            self._client.close()
            raise

    # --- Model protocol ------------------------------------------------------
    @property
    def model_id(self) -> str:
        return f"openai:{self._model}@{self._host}"

    @property
    def decoding(self) -> dict[str, Any]:
        """Sampling parameters sent with every request. A non-default content layout is
        listed too (as asked: ``auto`` resolves per server, and the server is in the
        model id): it changes what the model sees, so it must change the request key."""
        out: dict[str, Any] = {"temperature": 0, "seed": self._seed, "max_tokens": self._max_tokens}
        if self._layout != "placeholder":
            out["content_layout"] = self._layout
        return out

    @property
    def layout(self) -> str:
        """The content layout requests are sent in (asks the server once under ``auto``)."""
        if self._layout_used is None:
            with self._layout_lock:
                if self._layout_used is None:
                    self._layout_used = self._server_layout()
        return self._layout_used

    def answer(self, request: ModelRequest) -> ModelAnswer:
        layout = self.layout
        body = {"model": self._model,
                "messages": [{"role": "user", "content": _content(request.prompt, layout)}],
                "temperature": 0, "seed": self._seed, "max_tokens": self._max_tokens}
        payload, latency, attempts, waits = self._call("POST", "/chat/completions", body, request.step_id)
        text, finish = self._answer_text(payload, request.step_id)
        if self._api_key is not None:     # an answer that echoes the key is logged without it
            text = self._api_key.redact(text)
        reported = payload.get("usage")
        usage: dict[str, Any] = reported if isinstance(reported, dict) else {}
        extra: dict[str, Any] = {"attempts": attempts, "layout": layout, "finish_reason": finish,
                                 "served_model": _short_str(payload.get("model")),
                                 "system_fingerprint": _short_str(payload.get("system_fingerprint"))}
        if waits:
            extra["retry_waits_s"] = waits
        return ModelAnswer(text=text, model_id=self.model_id, latency_s=latency,
                           prompt_tokens=_int_or_none(usage.get("prompt_tokens")),
                           completion_tokens=_int_or_none(usage.get("completion_tokens")),
                           extra=extra)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._client.close()

    def __enter__(self) -> OpenAIModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        key = f"from ${self._api_key_env}" if self._api_key is not None else "none"
        return f"OpenAIModel(base_url={self.base_url!r}, model={self._model!r}, api_key={key})"

    # --- internals -----------------------------------------------------------
    def _scrub(self, text: str) -> str:
        """One line, bounded, with the API key (if any) blanked out — as given, as its
        repr may show it, and any bearer token whatever its form."""
        if self._api_key is not None:
            text = self._api_key.redact(text)
        text = _BEARER.sub("Bearer ***", text)
        text = " ".join(text.split())
        return text if len(text) <= _EXCERPT else text[:_EXCERPT] + "…"

    def _headers(self) -> dict[str, str]:
        h = {"Accept": "application/json"}
        if self._api_key is not None:
            h["Authorization"] = f"Bearer {self._api_key.reveal()}"
        return h

    def _model_list(self) -> list[dict[str, Any]]:
        payload, _, _, _ = self._call("GET", "/models", None, "model list")
        data = payload.get("data")
        return [m for m in data if isinstance(m, dict) and isinstance(m.get("id"), str) and m["id"]] \
            if isinstance(data, list) else []

    def _ask_model_name(self) -> tuple[str, str | None]:
        models = self._model_list()
        if len(models) == 1:
            owned = models[0].get("owned_by")
            return models[0]["id"], owned if isinstance(owned, str) else None
        if not models:
            raise ModelSpecError(f"openai: {self.base_url}/models names no model; "
                                 f"give one as openai:{self.base_url}#<model>")
        ids = [m["id"] for m in models]
        shown = ", ".join(ids[:10]) + (", …" if len(ids) > 10 else "")
        raise ModelSpecError(f"openai: {self.base_url} serves several models ({shown}); "
                             f"pick one as openai:{self.base_url}#<model>")

    def _server_layout(self) -> str:
        """`layout_for` the server's entry for our model; interleaved for a server with
        no (usable) ``/models``. A server that cannot be reached raises: the step fails,
        and the next one asks again, rather than fixing a layout from no answer."""
        try:
            models = self._model_list()
        except _StatusError:
            return "interleaved"
        owned = next((m.get("owned_by") for m in models if m["id"] == self._model), None)
        return layout_for(owned if isinstance(owned, str) else None)

    def _call(self, method: str, path: str, body: dict[str, Any] | None,
              what: str) -> tuple[dict[str, Any], float, int, list[float]]:
        """One logical request with retries, all within `total_timeout_s`: (JSON payload,
        latency of the successful attempt, attempts made, waits between them)."""
        if self._closed:
            raise ModelError(f"openai: model is closed ({what})")
        url = self.base_url + path
        waits: list[float] = []
        last = ""
        attempts = 1 + self.policy.retries
        total = self._timeouts[2]
        deadline = [time.monotonic() + total]    # pushed back by time queued for a slot (see _attempt)
        made = 0
        for attempt in range(attempts):
            made = attempt + 1
            try:
                payload, latency = self._attempt(method, url, body, what, deadline)
                return payload, latency, made, waits
            except _Retryable as exc:
                last = exc.message
                if attempt + 1 < attempts:
                    wait = self.policy.wait_s(attempt, exc.retry_after)
                    if time.monotonic() + wait >= deadline[0]:
                        break
                    waits.append(wait)
                    logger.info("openai: %s: attempt %d of %d failed (%s); retrying in %.2f s",
                                what, attempt + 1, attempts, last, wait)
                    time.sleep(wait)
        within = f" within total_timeout_s={total:g}" if time.monotonic() >= deadline[0] or made < attempts else ""
        raise ModelError(f"openai: {what}: no answer from {self.base_url}{within} after {made} "
                         f"attempt{'s' if made != 1 else ''}; last: {last}")

    def _attempt(self, method: str, url: str, body: dict[str, Any] | None,
                 what: str, deadline: list[float]) -> tuple[dict[str, Any], float]:
        """One HTTP attempt, streamed so that the deadline and the size cap hold while the
        body arrives. Raises `_Retryable` or `ModelError`, never an httpx error: those
        carry the request (and its Authorization header), so only a scrubbed message of
        ours leaves this function, with no exception chained.

        Time spent waiting for one of the `max_inflight` slots is not the server's: it
        pushes `deadline[0]` back, so a request queued behind others still gets its full
        `total_timeout_s` at the server (and its timeouts are reckoned once it has a slot)."""
        connect_s, read_s, total_s = self._timeouts
        failure: _Retryable | ModelError | None = None
        text, status, headers, overflow, overdue = "", 0, httpx.Headers(), None, False
        queued = time.monotonic()
        with self._slots:
            deadline[0] += time.monotonic() - queued
            left = deadline[0] - time.monotonic()
            if left <= 0:
                raise _Retryable(f"total_timeout_s={total_s:g} passed")
            timeout = httpx.Timeout(connect=min(connect_s, left), read=min(read_s, left),
                                    write=min(read_s, left), pool=left)
            t0 = time.perf_counter()
            try:
                with self._client.stream(method, url, json=body, headers=self._headers(),
                                         timeout=timeout) as response:
                    status, headers = response.status_code, response.headers
                    text, overflow, overdue = self._read_body(response, deadline[0])
                latency = time.perf_counter() - t0
            except httpx.TimeoutException as exc:
                failure = _Retryable(f"{type(exc).__name__} ({self._scrub(str(exc)) or 'timed out'})")
            except httpx.TransportError as exc:
                failure = _Retryable(f"{type(exc).__name__} ({self._scrub(str(exc)) or 'transport error'})")
            except httpx.HTTPError as exc:
                failure = ModelError(f"openai: {what}: {type(exc).__name__} ({self._scrub(str(exc))})")
        if failure is not None:
            raise failure
        if overflow is not None:
            raise ModelError(f"openai: {what}: {self.base_url} sent a response of {overflow} bytes, over "
                             f"max_response_bytes={self._max_bytes}; not read")
        if overdue:
            raise ModelError(f"openai: {what}: {self.base_url} did not finish its response within "
                             f"total_timeout_s={total_s:g} ({len(text)} characters received)")
        if status in RETRY_STATUSES:
            raise _Retryable(f"HTTP {status} ({self._scrub(text)})",
                             _parse_retry_after(headers.get("retry-after")))
        if status >= 400:
            raise _StatusError(f"openai: {what}: HTTP {status} from {self.base_url}: {self._scrub(text)}")
        try:
            payload = json.loads(text)
        except json.JSONDecodeError:
            payload = None
        if not isinstance(payload, dict):
            raise ModelError(f"openai: {what}: {self.base_url} answered HTTP {status} with "
                             f"non-JSON-object body: {self._scrub(text)}")
        return payload, latency

    def _read_body(self, response: httpx.Response, deadline: float) -> tuple[str, str | None, bool]:
        """(the body as text with the API key blanked out, why it was cut: over the size
        cap, past the deadline). The raw bytes live only in this frame, which has returned
        before any error is raised, so no traceback's locals can show a key a server echoed."""
        length = response.headers.get("content-length", "")
        if length.isdigit() and int(length) > self._max_bytes:
            return "", length, False
        data = bytearray()
        overflow, overdue = None, False
        for chunk in response.iter_bytes():
            data += chunk
            if len(data) > self._max_bytes:
                overflow = f"more than {self._max_bytes}"
                break
            if time.monotonic() > deadline:
                overdue = True
                break
        text = bytes(data).decode("utf-8", "replace")
        return (self._api_key.redact(text) if self._api_key is not None else text), overflow, overdue

    def _answer_text(self, payload: dict[str, Any], step_id: str) -> tuple[str, str | None]:
        choices = payload.get("choices")
        if not isinstance(choices, list) or not choices or not isinstance(choices[0], dict):
            raise ModelError(f"openai: step {step_id}: response has no choices")
        message = choices[0].get("message")
        content = message.get("content") if isinstance(message, dict) else None
        if isinstance(content, list):   # some servers answer with content parts
            content = "".join(p.get("text", "") for p in content
                              if isinstance(p, dict) and p.get("type") in ("text", "output_text"))
        if content is None:
            content = ""                # an empty answer is an answer: the parser marks it invalid
        if not isinstance(content, str):
            raise ModelError(f"openai: step {step_id}: response message content is not text")
        finish = choices[0].get("finish_reason")
        return content, finish if isinstance(finish, str) else None


def _short_str(value: Any) -> str | None:
    """A server-reported name as kept in a record: text, bounded."""
    return value[:200] if isinstance(value, str) and value else None


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None
