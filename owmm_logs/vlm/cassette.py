"""Cassettes: recorded model answers, replayed without the model.

A cassette makes a replay evaluation deterministic and offline: record a served
model's answers once (``record-new``), then replay them in CI with no server
(``replay``). Answers are keyed by ``digest.request_key(prompt fingerprint, model id,
decoding)``, so a prompt that drifted, or another model, misses instead of silently
reusing a wrong answer.

Layout of a cassette directory (all JSON pretty-printed with sorted keys, UTF-8, so a
person can read and diff it, and equal answers give equal bytes)::

    <dir>/cassette.json              manifest: schema, model id, decoding
    <dir>/<key[:2]>/<key>.json       one answer: key, input fingerprint, step id,
                                     model id, text, token counts

The manifest fixes the model id and decoding the keys are computed from: in replay
mode there is no inner model to ask, and the keys must not depend on one. A cassette
holds one model's answers; recording another model into it is an error.

Every file is written to a temporary file in the same directory and renamed into
place, so a process killed mid-write leaves either the old file or the new one,
never half an answer.

Modes:

* ``replay`` (default) — a miss raises `CassetteMissError` naming the step and key;
* ``record-new`` — a miss asks the inner model and stores its answer; hits replay;
* ``record-all`` — always ask the inner model and (over)write its answer.

Replayed answers carry ``latency_s=None``: a replay does not measure the model.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any

from owmm_logs import files
from owmm_logs.digest import is_sha256_hex, request_key
from owmm_logs.errors import (
    CassetteMissError,
    ModelError,
    ModelSpecError,
    NotARegularFileError,
)
from owmm_logs.input_files import read_regular
from owmm_logs.vlm.base import ANSWER_META, Model, ModelAnswer, ModelRequest
from owmm_logs.vlm.spec import CASSETTE_MODES, CassetteMode

MANIFEST = "cassette.json"
MANIFEST_SCHEMA = "owmm.cassette/1"
ANSWER_SCHEMA = "owmm.cassette_answer/1"


def _pretty(value: Any) -> bytes:
    return (json.dumps(value, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False)
            + "\n").encode("utf-8")


def write_atomic(path: Path, data: bytes) -> None:
    """Atomic and durable: an answer that was paid for survives a crash."""
    files.write_atomic(path, data, durable=True)


def checked_mode(mode: object) -> CassetteMode:
    """`mode` as a cassette mode, or a one-line `ModelSpecError` naming the known ones."""
    for known in CASSETTE_MODES:
        if mode == known:
            return known
    raise ModelSpecError(f"cassette: mode {mode!r} is not one of {', '.join(CASSETTE_MODES)}")


def check_inner(mode: CassetteMode, has_inner: bool, *, needs_one: str) -> None:
    """A cassette's rule on its inner model: ``replay`` takes none (a replay must not reach
    a model by accident); the recording modes need one to ask. `needs_one` ends the error
    for a missing one: where the caller takes an inner model from."""
    if mode == "replay" and has_inner:
        raise ModelSpecError("cassette: mode=replay takes no inner model "
                             "(use mode=record-new or record-all to record)")
    if mode != "replay" and not has_inner:
        raise ModelSpecError(f"cassette: mode={mode} needs an inner model {needs_one}")


class CassetteModel:
    """`Model` that replays (and optionally records) answers in a cassette directory.

    `inner` is the model to record from; it is required by the recording modes and
    refused by ``replay`` (a replay must not reach a model by accident). The cassette
    takes ownership of `inner` and closes it on `close`. Its ``box_format`` (`load_model`'s
    option) says how the answers it holds are parsed: a cassette keeps texts, not actions.
    """

    box_format: str | None = None

    def __init__(self, directory: str | os.PathLike[str], mode: str = "replay",
                 inner: Model | None = None) -> None:
        self.mode: CassetteMode = checked_mode(mode)
        self.directory = Path(directory)
        self._inner = inner
        self._lock = threading.Lock()
        check_inner(self.mode, inner is not None,
                    needs_one=f"to record from (cassette:<dir>?mode={mode}&model=<spec>)")
        if inner is None:
            manifest = self._read_manifest()
            if manifest is None:
                raise ModelSpecError(f"cassette: {self.directory} is not a cassette (no {MANIFEST})")
        else:
            manifest = self._open_for_recording(inner)
        self._model_id: str = manifest["model"]
        self._decoding: dict[str, Any] = dict(manifest["decoding"])
        self._manifest = manifest

    # --- Model protocol ------------------------------------------------------
    @property
    def model_id(self) -> str:
        """The recorded model's id: a replay stands in for that model."""
        return self._model_id

    @property
    def decoding(self) -> dict[str, Any]:
        return dict(self._decoding)

    def key_for(self, request: ModelRequest) -> str:
        return request_key(request.prompt.fingerprint, self._model_id, self._decoding)

    def path_for(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.json"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        key = self.key_for(request)
        if self.mode != "record-all":
            stored = self._load(key)
            if stored is not None:
                return stored
            if self.mode == "replay":
                raise CassetteMissError(
                    f"cassette {self.directory}: no answer for step {request.step_id} "
                    f"(request key {key}); record it with mode=record-new")
        assert self._inner is not None
        fresh = self._inner.answer(request)
        self._store(key, request, fresh)
        return fresh

    def close(self) -> None:
        if self._inner is not None:
            self._inner.close()

    def __repr__(self) -> str:
        return f"CassetteModel({str(self.directory)!r}, mode={self.mode!r}, model={self._model_id!r})"

    # --- files ---------------------------------------------------------------
    def _read_manifest(self) -> dict[str, Any] | None:
        return read_manifest(self.directory)

    def _open_for_recording(self, inner: Model) -> dict[str, Any]:
        wanted = {"schema": MANIFEST_SCHEMA, "model": inner.model_id, "decoding": dict(inner.decoding)}
        existing = self._read_manifest()
        if existing is None:
            write_atomic(self.directory / MANIFEST, _pretty(wanted))
            return wanted
        if existing["model"] != wanted["model"] or existing["decoding"] != wanted["decoding"]:
            raise ModelSpecError(
                f"cassette: {self.directory} holds answers of {existing['model']} "
                f"{json.dumps(existing['decoding'], sort_keys=True)}, not of {wanted['model']} "
                f"{json.dumps(wanted['decoding'], sort_keys=True)}; record into another directory")
        return existing

    def _pin_served_model(self, answer: ModelAnswer) -> None:
        """The server-reported model of the first recorded answer is kept in the manifest;
        an answer reported by another (a checkpoint swapped behind the same name and
        address) is refused rather than mixed into this cassette."""
        served = answer.extra.get("served_model")
        if not isinstance(served, str):
            return
        with self._lock:
            pinned = self._manifest.get("served_model")
            if pinned is None:
                self._manifest = {**self._manifest, "served_model": served}
                write_atomic(self.directory / MANIFEST, _pretty(self._manifest))
            elif pinned != served:
                raise ModelError(f"cassette: the server reports model {served!r}, but {self.directory} "
                                 f"holds answers of {pinned!r}; record into another directory")

    def _load(self, key: str) -> ModelAnswer | None:
        path = self.path_for(key)
        try:
            raw = read_regular(path, "a cassette answer").decode("utf-8")
        except FileNotFoundError:
            return None
        except NotARegularFileError as exc:          # a FIFO would block the replay for ever
            raise ModelError(f"cassette: {exc}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cassette: cannot read {path}: {exc}") from None
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise ModelError(f"cassette: {path} is not JSON ({exc})") from None
        if (not isinstance(rec, dict) or rec.get("key") != key or not isinstance(rec.get("text"), str)
                or not isinstance(rec.get("model"), str)):
            raise ModelError(f"cassette: {path} is not a {ANSWER_SCHEMA} record for key {key}")
        recorded_meta = rec.get("meta")
        meta: dict[str, Any] = recorded_meta if isinstance(recorded_meta, dict) else {}
        return ModelAnswer(text=rec["text"], model_id=rec["model"], latency_s=None,
                           prompt_tokens=rec.get("prompt_tokens"),
                           completion_tokens=rec.get("completion_tokens"),
                           extra={**{k: meta[k] for k in ANSWER_META if k in meta}, "cassette": "replay"})

    def _store(self, key: str, request: ModelRequest, answer: ModelAnswer) -> None:
        if answer.model_id != self._model_id:
            raise ModelError(f"cassette: inner model answered as {answer.model_id}, "
                             f"but {self.directory} records {self._model_id}")
        assert is_sha256_hex(key)
        self._pin_served_model(answer)
        # what the backend said about the answer is kept with it (`ANSWER_META`), so that a
        # replayed step's record is the recorded one's
        meta = {k: answer.extra[k] for k in ANSWER_META if answer.extra.get(k) is not None}
        record: dict[str, Any] = {
            "schema": ANSWER_SCHEMA,
            "key": key,
            "input_fingerprint": request.prompt.fingerprint,
            "step_id": request.step_id,
            "model": answer.model_id,
            "text": answer.text,
            "prompt_tokens": answer.prompt_tokens,
            "completion_tokens": answer.completion_tokens,
        }
        if meta:
            record["meta"] = meta
        with self._lock:   # one writer per key at a time within this process
            write_atomic(self.path_for(key), _pretty(record))


def read_manifest(directory: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A cassette's manifest, None when there is none; `ModelError` when it is unreadable."""
    path = Path(directory) / MANIFEST
    if not path.exists():
        return None
    try:
        manifest = json.loads(read_regular(path, "a cassette manifest").decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, NotARegularFileError) as exc:
        raise ModelError(f"cassette: cannot read {path}: {exc}") from None
    if (not isinstance(manifest, dict) or manifest.get("schema") != MANIFEST_SCHEMA
            or not isinstance(manifest.get("model"), str)
            or not isinstance(manifest.get("decoding"), dict)):
        raise ModelError(f"cassette: {path} is not an {MANIFEST_SCHEMA} manifest")
    return manifest
