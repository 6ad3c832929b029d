"""`owmm check`: validate a log against the contract, in one streaming pass.

`check_log` raises a `LogError` when the file cannot be read at all (exit 2) and
otherwise returns the list of violations (empty: the file conforms).
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mcap.records import Channel, Schema
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_ros2.decoder import DecoderFactory

from owmm_logs import contract, rosmsg
from owmm_logs.digest import is_sha256_hex, sha256_hex
from owmm_logs.episode import RawMessage
from owmm_logs.errors import CorruptLogError
from owmm_logs.reader import EpisodeReader

_MAX_PER_CODE = 20  # a broken file should not print a million lines


def ros2msg_decoder(name: str, definition: str) -> Callable[[bytes], Any]:
    """mcap_ros2's decoder of the ros2msg `definition` of type `name`, as third-party tools
    decode our files; raises when the definition does not parse."""
    schema = Schema(id=0, name=name, encoding=SchemaEncoding.ROS2, data=definition.encode("utf-8"))
    decoder = DecoderFactory().decoder_for(MessageEncoding.CDR, schema)
    if decoder is None:  # pragma: no cover - a CDR message with a ros2msg schema always has one
        raise ValueError(f"mcap_ros2 has no decoder for {name}")
    return decoder


@dataclass(frozen=True)
class Violation:
    code: str
    message: str

    def __str__(self) -> str:
        return f"[{self.code}] {self.message}"


class _Collector:
    def __init__(self) -> None:
        self.items: list[Violation] = []
        self.counts: dict[str, int] = defaultdict(int)

    def add(self, code: str, message: str) -> None:
        self.counts[code] += 1
        if self.counts[code] <= _MAX_PER_CODE:
            self.items.append(Violation(code, message))
        elif self.counts[code] == _MAX_PER_CODE + 1:
            self.items.append(Violation(code, "… further violations of this kind not listed"))


def check_log(path: str | os.PathLike[str]) -> list[Violation]:
    with EpisodeReader(path, validate_crcs=True) as reader:
        return _check(reader)


def _check(r: EpisodeReader) -> list[Violation]:
    """Every violation of `r` against the contract, in the order `owmm check` lists them."""
    v = _Collector()
    _check_episode_records(v, r)
    for ch in r.summary.channels.values():
        _check_channel(v, ch, r.summary.schemas.get(ch.schema_id))
    has_agent = _check_required_topics(v, r)
    messages = _MessagePass(v, contract.step_required_topics(r.episode.source, has_agent), _allowed_gaps(r))
    for msg in r.iter_raw():
        messages.feed(msg)
    messages.finish()
    foreign = [ch for ch in r.summary.channels.values() if ch.topic not in contract.TOPICS]
    if foreign:  # foreign topics decode with their own schemas
        _check_foreign(v, r, foreign)
    _check_index(v, r, messages.ranges)
    if not messages.ranges:
        v.add("step", "the log has no steps")
    return v.items


def _check_episode_records(v: _Collector, r: EpisodeReader) -> None:
    """The owmm.episode record, the result and record topics, and the summary records."""
    md = r.metadata[contract.EPISODE_METADATA]
    for key in contract.EPISODE_REQUIRED_KEYS:
        if key not in md:
            v.add("episode", f"owmm.episode lacks '{key}'")
    if md.get("schema") != contract.EPISODE_SCHEMA:
        v.add("episode", f"owmm.episode schema is {md.get('schema')!r}, expected {contract.EPISODE_SCHEMA!r}")
    if not contract.is_readable_version(r.episode.contract_version):
        v.add("episode", f"contract version {r.episode.contract_version} is not one this version reads "
                         f"({', '.join(contract.READABLE_VERSIONS)})")
    if contract.RESULT_METADATA not in r.metadata:
        v.add("result", "no owmm.result metadata record (the episode did not finish)")
    _check_record_topics(v, r)
    if r.summary.statistics is None:
        v.add("summary", "no statistics record")
    if not r.summary.chunk_indexes:
        v.add("summary", "no chunk indexes")


def _check_channel(v: _Collector, ch: Channel, schema: Schema | None) -> None:
    """A channel's encodings, contract type, QoS metadata and schema definition."""
    if schema is None:
        v.add("channel", f"{ch.topic}: no schema")
        return
    if ch.message_encoding != contract.MESSAGE_ENCODING:
        v.add("channel", f"{ch.topic}: message encoding {ch.message_encoding!r}, expected 'cdr'")
    if schema.encoding != contract.SCHEMA_ENCODING:
        v.add("channel", f"{ch.topic}: schema encoding {schema.encoding!r}, expected 'ros2msg'")
    spec = contract.TOPICS.get(ch.topic)
    if spec is not None and schema.name != spec.type:
        v.add("channel", f"{ch.topic}: type {schema.name}, the contract says {spec.type}")
    if "offered_qos_profiles" not in ch.metadata:
        v.add("channel", f"{ch.topic}: no offered_qos_profiles in channel metadata")
    _check_schema_definition(v, ch.topic, schema)


def _check_schema_definition(v: _Collector, topic: str, schema: Schema) -> None:
    """The schema is a complete ros2msg definition that third-party decoders accept."""
    text = schema.data.decode("utf-8", "replace")
    missing = _missing_sections(schema.name, text)
    if missing:
        v.add("schema", f"{topic}: schema {schema.name} is not a complete ros2msg definition "
                        f"(no section for {', '.join(missing)})")
        return
    try:
        ros2msg_decoder(schema.name, text)
    except Exception as e:  # noqa: BLE001 - any failure means an unusable definition
        v.add("schema", f"{topic}: schema {schema.name} is not a valid ros2msg definition ({e})"[:200])


def _check_required_topics(v: _Collector, r: EpisodeReader) -> bool:
    """Report the contract's required topics the log lacks; returns whether it has agent topics."""
    topics = {ch.topic for ch in r.summary.channels.values()}
    has_agent = contract.REQUEST in topics
    for t in contract.required_topics(r.episode.source, has_agent):
        if t not in topics:
            v.add("topic", f"required topic {t} is missing")
    return has_agent


def _allowed_gaps(r: EpisodeReader) -> set[int] | None:
    """The step indexes that may be missing; None: any (a replay layer)."""
    # Step indexes run 0, 1, 2 …; a gap is allowed where the result says steps were lost
    # (`owmm recover` of a damaged file) and in replay layers of a key-step dataset.
    result_extra = (r.result or {}).get("extra") or {}
    allowed = set(result_extra.get("missing_steps") or []) if isinstance(result_extra, dict) else set()
    return None if r.episode.source == "replay" else allowed


_PER_STEP_TOPICS = frozenset(t for t, spec in contract.TOPICS.items() if spec.per_step) - {contract.STEP}
_IMAGE_TOPICS = (contract.RGB, contract.SCENE_IMAGES)


class _MessagePass:
    """The one streaming pass over the messages; each step is checked when its record arrives."""

    def __init__(self, v: _Collector, need: tuple[str, ...], allowed_gaps: set[int] | None) -> None:
        self.v = v
        self.need = need                       # the topics every step must have
        self.allowed_gaps = allowed_gaps
        self.last_log: dict[str, int] = {}
        self.last_stamp: dict[str, int] = {}
        self.image_digests: dict[tuple[str, int], str] = {}
        self.step_topics: set[str] = set()
        self.step_requests: list[dict[str, Any]] = []
        self.expected_index = 0
        self.prev_end: int | None = None
        self.pending_in_step = 0
        self.ranges: list[tuple[int, int]] = []   # each step record's (start_ns, end_ns)

    def feed(self, msg: RawMessage) -> None:
        """Check one message, in file order."""
        topic = msg.topic
        self._check_log_time(topic, msg.log_time)
        decodes, decoded = self._decode(msg)
        if not decodes:
            return
        self._check_stamp(topic, decoded)
        if topic in _IMAGE_TOPICS:
            self.image_digests[(topic, msg.log_time)] = sha256_hex(bytes(decoded.data))
        if topic in contract.JSON_TOPICS:
            payload = self._json_payload(msg, decoded)
            if payload is None:
                return
            if topic == contract.REQUEST:
                self.step_requests.append(payload)
            if topic == contract.STEP:
                self._close_step(payload)
                return
        if topic in _PER_STEP_TOPICS:
            self._note_step_message(topic, msg.log_time)

    def finish(self) -> None:
        """Report the messages after the last step record."""
        if self.pending_in_step:
            self.v.add("step", f"{self.pending_in_step} message(s) after the last step record belong to no "
                               "complete step")

    def _check_log_time(self, topic: str, log_time: int) -> None:
        """A topic's log times never go back."""
        if topic in self.last_log and log_time < self.last_log[topic]:
            self.v.add("time", f"{topic}: log time goes back at {log_time} ns")
        self.last_log[topic] = log_time

    def _decode(self, msg: RawMessage) -> tuple[bool, Any]:
        """(True, the message as its contract type, None for a foreign topic) or (False, None): reported."""
        # A foreign topic is decoded later with its own schema (`_check_foreign`).
        typename = contract.TOPICS[msg.topic].type if msg.topic in contract.TOPICS else None
        if typename is None:
            return True, None
        try:
            return True, rosmsg.deserialize(msg.data, typename)
        except Exception as e:  # noqa: BLE001 - any failure is a message that does not decode
            self.v.add("decode", f"{msg.topic} at {msg.log_time} ns does not decode as {typename} "
                                 f"({type(e).__name__})")
            return False, None

    def _check_stamp(self, topic: str, decoded: Any) -> None:
        """A topic's header stamps never go back."""
        stamp = rosmsg.stamp_of(decoded) if decoded is not None else None
        if stamp is None:
            return
        if topic in self.last_stamp and stamp < self.last_stamp[topic]:
            self.v.add("time", f"{topic}: header.stamp goes back at {stamp} ns")
        self.last_stamp[topic] = stamp

    def _json_payload(self, msg: RawMessage, decoded: Any) -> dict[str, Any] | None:
        """The JSON object a JSON topic carries, or None (reported) when it is not of the topic's schema."""
        try:
            payload = json.loads(decoded.data)
        except ValueError:
            self.v.add("json", f"{msg.topic} at {msg.log_time} ns is not JSON")
            return None
        want = contract.JSON_TOPICS[msg.topic]
        if not isinstance(payload, dict) or payload.get("schema") != want:
            self.v.add("json", f"{msg.topic} at {msg.log_time} ns: schema is not {want!r}")
            return None
        return payload

    def _close_step(self, record: dict[str, Any]) -> None:
        """A step record: check it and the step's requests, and start the next step."""
        self.expected_index, self.prev_end = _check_step_record(
            self.v, record, self.expected_index, self.prev_end, self.step_topics, self.need, self.allowed_gaps)
        try:
            self.ranges.append((int(record["start_ns"]), int(record["end_ns"])))
        except (KeyError, ValueError, TypeError):
            pass   # reported by _check_step_record
        for req in self.step_requests:
            _check_request(self.v, req, self.image_digests, self.expected_index - 1)
        self.step_topics, self.step_requests, self.pending_in_step = set(), [], 0

    def _note_step_message(self, topic: str, log_time: int) -> None:
        """A per-step message: it belongs to the step in progress, after the previous one's end."""
        self.step_topics.add(topic)
        self.pending_in_step += 1
        if self.prev_end is not None and log_time <= self.prev_end:
            self.v.add("step", f"{topic} at {log_time} ns lies inside an ended step")


def _check_index(v: _Collector, r: EpisodeReader, ranges: list[tuple[int, int]]) -> None:
    """The owmm.index record lists exactly the step records' ranges."""
    idx = r.metadata.get(contract.INDEX_METADATA)
    if idx is None:
        # A log whose metadata a ROS tool dropped keeps its facts on the record topics;
        # the index is derived data there, rebuilt from the step records by every reader.
        if r.record_sources.get(contract.EPISODE_METADATA) == "metadata":
            v.add("index", "no owmm.index metadata (random access falls back to scanning)")
        return
    try:
        listed: list[tuple[int, ...]] | None = [tuple(map(int, x)) for x in json.loads(idx["steps"])]
    except (KeyError, ValueError, TypeError):
        listed = None
    if listed != ranges:
        v.add("index", f"owmm.index lists {len(listed) if listed is not None else '?'} step ranges "
                       f"that do not match the {len(ranges)} step records")


def _check_record_topics(v: _Collector, r: EpisodeReader) -> None:
    """Contract 1.1: the latched record topics exist and repeat the metadata records."""
    need = contract.has_record_topics(r.episode.contract_version)
    for name, topic in contract.RECORD_TOPICS.items():
        if r.record_sources.get(name) != "metadata":
            continue     # no record, or the topic is all there is (checked as a JSON topic)
        try:
            on_topic = r.topic_record(name)
        except CorruptLogError:
            continue     # the metadata record stands; the JSON topic check reports the message
        if on_topic is None:
            if need:
                v.add("topic", f"required topic {topic} is missing (contract {r.episode.contract_version} "
                               f"repeats the {name} metadata record there)")
        elif on_topic != r.metadata[name]:
            keys = sorted(k for k in set(on_topic) | set(r.metadata[name])
                          if on_topic.get(k) != r.metadata[name].get(k))
            v.add("episode" if name == contract.EPISODE_METADATA else "result",
                  f"{topic} differs from the {name} metadata record ({', '.join(keys)})")


def _missing_sections(typename: str, text: str) -> list[str]:
    """Nested types whose `MSG:` section the concatenated definition lacks."""
    try:
        full = rosmsg.message_definition(typename)
    except Exception:  # noqa: BLE001 - a type our store does not know: nothing to compare
        return []
    want = [ln[5:].strip() for ln in full.splitlines() if ln.startswith("MSG: ")]
    have = {ln[5:].strip() for ln in text.splitlines() if ln.startswith("MSG: ")}
    return [t for t in want if t not in have]


def _check_step_record(v: _Collector, rec: dict[str, Any], expected: int, prev_end: int | None,
                       seen: set[str], need: tuple[str, ...], allowed_gaps: set[int] | None) -> tuple[int, int | None]:
    for key in contract.STEP_RECORD_KEYS:
        if key not in rec:
            v.add("step", f"step record {rec.get('index', '?')} lacks '{key}'")
    idx = rec.get("index")
    if not isinstance(idx, int) or isinstance(idx, bool) or idx < expected:
        v.add("step", f"step record index {idx!r}, expected {expected} or more")
    elif idx > expected and allowed_gaps is not None and not set(range(expected, idx)) <= allowed_gaps:
        v.add("step", f"step record index {idx}: steps {expected}…{idx - 1} are missing")
    try:
        start, end = int(rec["start_ns"]), int(rec["end_ns"])
    except (KeyError, ValueError, TypeError):
        return _next_index(idx, expected), prev_end
    if end < start:
        v.add("step", f"step {idx}: ends ({end}) before it starts ({start})")
    if prev_end is not None and start <= prev_end:
        v.add("step", f"step {idx}: starts at {start} ns, not after the previous step's end {prev_end} ns")
    for t in need:
        if t not in seen:
            v.add("step", f"step {idx}: no {t} message")
    return _next_index(idx, expected), end


def _next_index(idx: Any, expected: int) -> int:
    return idx + 1 if isinstance(idx, int) and not isinstance(idx, bool) and idx >= expected else expected + 1


def _check_request(v: _Collector, req: dict[str, Any], digests: dict[tuple[str, int], str], step: int) -> None:
    for key in contract.REQUEST_DIGEST_KEYS:
        if not is_sha256_hex(req.get(key)):
            v.add("digest", f"step {step}: request record lacks a sha256 '{key}'")
    images = req.get("images")
    if not isinstance(images, list) or not images:
        v.add("digest", f"step {step}: request record lists no images")
        return
    for i, im in enumerate(images):
        if not isinstance(im, dict) or not is_sha256_hex(im.get("sha256")):
            v.add("digest", f"step {step}: request image {i + 1} has no sha256")
            continue
        ref: tuple[Any, Any] = (im.get("topic"), im.get("stamp_ns"))   # JSON values: a wrong type finds nothing
        logged = digests.get(ref)
        if logged is None:
            v.add("digest", f"step {step}: request image {i + 1} refers to {ref[0]} at {ref[1]} ns, "
                            "which is not in the log")
        elif logged != im["sha256"]:
            v.add("digest", f"step {step}: request image {i + 1} digest differs from the logged bytes")


def _check_foreign(v: _Collector, r: EpisodeReader, channels: list[Any]) -> None:
    s = r.summary
    decoders = {}
    for ch in channels:
        schema = s.schemas.get(ch.schema_id)
        try:
            decoders[ch.topic] = ros2msg_decoder(schema.name, schema.data.decode())
        except Exception:  # noqa: BLE001 - already reported with the channel checks
            pass
    for msg in r.iter_raw():
        dec = decoders.get(msg.topic)
        if dec is None:
            continue
        try:
            dec(bytes(msg.data))
        except Exception as e:  # noqa: BLE001
            v.add("decode", f"{msg.topic} at {msg.log_time} ns does not decode ({type(e).__name__})")
