"""A real OpenAI-compatible chat-completions server on 127.0.0.1 for tests.

`ChatServer` runs a `ThreadingHTTPServer` on an ephemeral port in a daemon thread. It
checks every chat request's shape (one user message, image data URLs that decode as
images, temperature 0, a seed, the expected Authorization header) and answers from a
script of `Reply` items, one per request, then with `default`. A request of the wrong
shape is answered 400 and its problem kept in `errors`, so a test can assert there were
none. It counts requests and the most that were in flight at once.

    with ChatServer([Reply(status=500), Reply(text="ok")]) as srv:
        model = OpenAIModel(srv.url, "owmm-vlm", backoff_s=0.01)
"""

from __future__ import annotations

import base64
import hashlib
import json
import socket
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np


@dataclass
class Reply:
    """One scripted answer: wait `sleep` seconds, then send `status` with `text` as
    the assistant message (for 200) or as the error body (otherwise), or `raw` as is."""
    text: str = '{"action": "pick"}'
    status: int = 200
    sleep: float = 0.0
    retry_after: str | None = None
    headers: dict[str, str] = field(default_factory=dict)
    usage: dict[str, int] | None = field(default_factory=lambda: {"prompt_tokens": 11, "completion_tokens": 7})
    raw: str | None = None          # send this body verbatim instead (malformed-response tests)
    finish_reason: str = "stop"     # "length": the answer was cut at max_tokens
    drip_s: float = 0.0             # send the body one byte per drip_s seconds (a dripping server)
    no_length: bool = False         # no Content-Length: the body runs to the connection's close
    pad: int = 0                    # pad the answer's JSON with this many spaces (a huge body)
    system_fingerprint: str | None = None
    model: str | None = None        # the model the answer says gave it (None: the one asked for)


@dataclass
class Seen:
    """What the server saw of one chat request."""
    body: dict[str, Any]
    authorization: str | None
    image_sha256: list[str]


def free_port() -> int:
    """A port on 127.0.0.1 with nothing listening on it (just released by the OS)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ChatServer:
    def __init__(self, script: list[Reply] | None = None, *, default: Reply | None = None,
                 models: tuple[str, ...] = ("owmm-vlm",), expect_key: str | None = None,
                 port: int = 0, owned_by: str | None = None,
                 respond: Callable[[dict[str, Any]], Reply] | None = None,
                 gate: int = 0, gate_timeout_s: float = 30.0) -> None:
        self.script: deque[Reply] = deque(script or [])
        self.default = default or Reply()
        self.models = models
        self.expect_key = expect_key
        self.requests: list[Seen] = []      # chat requests, in arrival order
        self.errors: list[str] = []         # shape problems found
        self.chat_count = 0
        self.models_count = 0               # GET /v1/models requests
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        # gate: hold every chat request until `gate` of them have been in flight at once (or
        # `gate_timeout_s` passed): a concurrency test then proves its width by the requests
        # themselves, whatever the machine's speed, instead of hoping they overlap in a sleep
        self.gate, self.gate_timeout_s = gate, gate_timeout_s
        self._gate_open = threading.Condition(self._lock)
        self._stop = threading.Event()
        self.respond = respond              # a reply computed from the request (a fake of a model)
        self.owned_by = owned_by            # what /v1/models says serves the models (None: not said)
        # port: 0 for any free one; a fixed one to stand in for the same server again
        # (the model id names the server, so a resumed run must find it where it was)
        self._httpd = ThreadingHTTPServer(("127.0.0.1", port), self._handler_class())
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05},
                                        daemon=True)

    @property
    def port(self) -> int:
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    def __enter__(self) -> ChatServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()          # wakes handlers that sleep
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    # --- request handling ---------------------------------------------------------
    def _next(self) -> Reply:
        with self._lock:
            return self.script.popleft() if self.script else self.default

    def check_chat(self, body: Any, authorization: str | None) -> tuple[list[str], list[str]]:
        """(problems, sha256 of each decoded image) of one chat request."""
        problems: list[str] = []
        digests: list[str] = []
        if not isinstance(body, dict):
            return ["body is not a JSON object"], digests
        if self.expect_key is not None and authorization != f"Bearer {self.expect_key}":
            problems.append("missing or wrong Authorization header")
        if body.get("temperature") != 0:
            problems.append(f"temperature is {body.get('temperature')!r}, not 0")
        if not isinstance(body.get("seed"), int):
            problems.append("no integer seed")
        if not isinstance(body.get("max_tokens"), int):
            problems.append("no integer max_tokens")
        if not isinstance(body.get("model"), str) or not body["model"]:
            problems.append("no model name")
        messages = body.get("messages")
        if not isinstance(messages, list) or len(messages) != 1 or messages[0].get("role") != "user":
            problems.append("messages is not exactly one user message")
            return problems, digests
        content = messages[0].get("content")
        if not isinstance(content, list) or not content:
            return problems + ["user content is not a list of parts"], digests
        for part in content:
            kind = part.get("type")
            if kind == "text":
                if not isinstance(part.get("text"), str):
                    problems.append("text part without text")
            elif kind == "image_url":
                url = (part.get("image_url") or {}).get("url", "")
                head, _, data = url.partition(",")
                if not (head.startswith("data:image/") and head.endswith(";base64")):
                    problems.append(f"image_url is not a base64 data URL: {head[:40]!r}")
                    continue
                raw = base64.b64decode(data, validate=True)
                if cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED) is None:
                    problems.append("image_url data does not decode as an image")
                digests.append(hashlib.sha256(raw).hexdigest())
            else:
                problems.append(f"content part of unknown type {kind!r}")
        return problems, digests

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:   # quiet
                pass

            def _send(self, status: int, payload: Any, headers: dict[str, str] | None = None,
                      reply: Reply | None = None) -> None:
                data = (payload if isinstance(payload, str) else json.dumps(payload)).encode("utf-8")
                if reply is not None and reply.pad:
                    data = data[:-1] + b" " * reply.pad + data[-1:]
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    if reply is not None and reply.no_length:
                        self.send_header("Connection", "close")
                        self.close_connection = True
                    else:
                        self.send_header("Content-Length", str(len(data)))
                    for k, v in (headers or {}).items():
                        self.send_header(k, v)
                    self.end_headers()
                    if reply is not None and reply.drip_s:
                        for i in range(len(data)):
                            if server._stop.wait(reply.drip_s):
                                return
                            self.wfile.write(data[i:i + 1])
                            self.wfile.flush()
                    elif reply is not None and reply.no_length:
                        for i in range(0, len(data), 1 << 16):   # streamed: the client may stop reading
                            self.wfile.write(data[i:i + (1 << 16)])
                    else:
                        self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass   # the client gave up (a timeout test)

            def do_GET(self) -> None:
                if self.path.rstrip("/") == "/v1/models":
                    entry = {"object": "model"} if server.owned_by is None else {"object": "model",
                                                                                   "owned_by": server.owned_by}
                    with server._lock:
                        server.models_count += 1
                    self._send(200, {"object": "list", "data": [{"id": m, **entry} for m in server.models]})
                else:
                    self._send(404, {"error": "not found"})

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length)
                if self.path.rstrip("/") != "/v1/chat/completions":
                    self._send(404, {"error": "not found"})
                    return
                with server._lock:
                    server.chat_count += 1
                    server.in_flight += 1
                    server.max_in_flight = max(server.max_in_flight, server.in_flight)
                    server._gate_open.notify_all()
                    if server.gate:
                        server._gate_open.wait_for(lambda: server.max_in_flight >= server.gate,
                                                   timeout=server.gate_timeout_s)
                try:
                    self._chat(raw)
                finally:
                    with server._lock:
                        server.in_flight -= 1

            def _chat(self, raw: bytes) -> None:
                try:
                    body = json.loads(raw)
                except json.JSONDecodeError:
                    body = None
                auth = self.headers.get("Authorization")
                problems, digests = server.check_chat(body, auth)
                with server._lock:
                    server.requests.append(Seen(body if isinstance(body, dict) else {}, auth, digests))
                    server.errors.extend(problems)
                if problems:
                    self._send(400, {"error": {"message": "; ".join(problems)}})
                    return
                reply = server.respond(body) if server.respond is not None else server._next()
                if reply.sleep:
                    server._stop.wait(reply.sleep)
                headers = dict(reply.headers)
                if reply.retry_after is not None:
                    headers["Retry-After"] = reply.retry_after
                if reply.raw is not None:
                    self._send(reply.status, reply.raw, headers, reply)
                    return
                if reply.status != 200:
                    self._send(reply.status, {"error": {"message": reply.text}}, headers)
                    return
                payload: dict[str, Any] = {
                    "id": f"chatcmpl-{server.chat_count}", "object": "chat.completion",
                    "model": reply.model or body["model"],
                    "choices": [{"index": 0, "finish_reason": reply.finish_reason,
                                 "message": {"role": "assistant", "content": reply.text}}],
                }
                if reply.system_fingerprint is not None:
                    payload["system_fingerprint"] = reply.system_fingerprint
                if reply.usage is not None:
                    payload["usage"] = dict(reply.usage, total_tokens=sum(reply.usage.values()))
                self._send(200, payload, headers, reply)

        return Handler


# --- prompts for model tests -------------------------------------------------------
def png(seed: int, size: int = 16) -> bytes:
    """A small, distinct PNG (encoded by cv2, as the recorder does)."""
    rng = np.random.default_rng(seed)
    ok, buf = cv2.imencode(".png", rng.integers(0, 256, (size, size, 3), dtype=np.uint8))
    assert ok
    return buf.tobytes()


def make_prompt(seed: int = 0, history: str = "", task: str = "Move the cup from the table to the sofa."):
    """A real 8 + 1 image prompt built by `agent.prompt.build_prompt`."""
    from owmm_logs.agent.prompt import build_prompt
    from owmm_logs.agent.types import PromptImage

    scene = [PromptImage(png(seed * 100 + i), "png", "scene", i, topic="/owmm/scene_frames/compressed")
             for i in range(1, 9)]
    ego = PromptImage(png(seed * 100 + 99), "png", "ego", 9, topic="/head_camera/rgb/image_raw/compressed")
    return build_prompt(task, scene, ego, history)
