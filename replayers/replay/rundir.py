"""The files of a replay run directory, and how they are written safely.

    RUN_DIR/run.json              what was run: model id, decoding, spec, options (for --resume)
    RUN_DIR/parts/<ep>.jsonl      one episode's step records, appended and flushed step by step
    RUN_DIR/parts/<ep>.timings.jsonl   that episode's timings (wall clock: kept apart)
    RUN_DIR/steps.jsonl           every step record, merged in (episode id, step) order
    RUN_DIR/summary.json          the single-step metrics, overall / per split / per scene
    RUN_DIR/timings.jsonl         every step's timings, same order
    RUN_DIR/regression.json       the comparison with --baseline, when given
    RUN_DIR/report.md · junit.xml the human and CI views of the above
    RUN_DIR/replay/<ep>.mcap      the replay layer, one per episode (see owmm_logs.contract)

Part files are the crash-safe state: a process killed at any moment leaves every line
it finished, and at most one incomplete last line, which `read_jsonl` drops and
`JsonlAppender` cuts off before appending. Merged files are written whole to a
temporary file and renamed, so they are either the old version or the new one.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import orjson

from owmm_logs.errors import OwmmError
from owmm_logs.files import LOCK_NAME, json_line, named_errors, write_atomic
from owmm_logs.reader import EpisodeReader

RUN_SCHEMA = "owmm.replay_run/1"
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,120}$")


def episode_key(episode_id: str) -> str:
    """A file name for an episode id: the id itself when it is a plain name, else a
    cleaned form with a digest suffix (so two odd ids never share a file)."""
    if _SAFE.match(episode_id):
        return episode_id
    clean = re.sub(r"[^A-Za-z0-9._-]", "_", episode_id)[:80].lstrip(".") or "episode"
    return f"{clean}-{hashlib.sha256(episode_id.encode('utf-8')).hexdigest()[:10]}"


class RunDir:
    """Paths of one run directory."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    @property
    def run_json(self) -> Path:
        return self.root / "run.json"

    @property
    def parts(self) -> Path:
        return self.root / "parts"

    @property
    def steps(self) -> Path:
        return self.root / "steps.jsonl"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

    @property
    def timings(self) -> Path:
        return self.root / "timings.jsonl"

    @property
    def regression(self) -> Path:
        return self.root / "regression.json"

    @property
    def report(self) -> Path:
        return self.root / "report.md"

    @property
    def junit(self) -> Path:
        return self.root / "junit.xml"

    @property
    def layers(self) -> Path:
        return self.root / "replay"

    def part(self, key: str) -> Path:
        return self.parts / f"{key}.jsonl"

    def part_timings(self, key: str) -> Path:
        return self.parts / f"{key}.timings.jsonl"

    def layer(self, key: str) -> Path:
        return self.layers / f"{key}.mcap"

    def find_layer(self, episode_id: str) -> Path | None:
        """The replay layer of `episode_id`: the file under its key, else the one whose
        record names it as its source episode (a layer renamed or copied); None without."""
        path = self.layer(episode_key(episode_id))
        if path.exists():
            return path
        for other in sorted(self.layers.glob("*.mcap")):
            try:
                with EpisodeReader(other) as r:
                    if r.episode.extra.get("source_episode") == episode_id:
                        return other
            except OwmmError:
                continue
        return None

    def is_empty(self) -> bool:
        return not self.root.exists() or not any(p.name != LOCK_NAME for p in self.root.iterdir())


def write_json(path: Path, value: Any) -> None:
    """Pretty, sorted, deterministic JSON (what a person diffs between runs)."""
    write_atomic(path, (json.dumps(value, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False)
                        + "\n").encode("utf-8"))


def _complete_length(data: bytes) -> int:
    """Bytes up to and including the last newline."""
    end = data.rfind(b"\n")
    return end + 1 if end >= 0 else 0


def read_jsonl(path: Path) -> Iterator[dict[str, Any]]:
    """The complete JSON lines of a file (a missing file has none); an incomplete or
    undecodable line — a write cut short — is skipped."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return
    for line in data[:_complete_length(data)].splitlines():
        if not line.strip():
            continue
        try:
            value = orjson.loads(line)      # a run directory holds a line per step: orjson reads ~4× faster
        except orjson.JSONDecodeError:
            continue
        if isinstance(value, dict):
            yield value


class JsonlAppender:
    """Appends JSON lines to a file, flushing each to the OS as it is written."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f: IO[bytes] = open(path, "ab+")
        self._f.seek(0)
        keep = _complete_length(self._f.read())
        self._f.truncate(keep)    # cut off a line a killed process left half-written
        self._f.seek(keep)

    def write(self, value: Any) -> None:
        with named_errors(self.path):
            self._f.write(json_line(value))
            self._f.flush()

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> JsonlAppender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def latest_by_step(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per step, the last written winning (a retried step supersedes its
    earlier error), in step order."""
    by_step: dict[int, dict[str, Any]] = {}
    for rec in records:
        step = rec.get("step")
        if isinstance(step, int):
            by_step[step] = rec
    return [by_step[k] for k in sorted(by_step)]


def iter_latest_by_step(path: Path) -> Iterator[dict[str, Any]]:
    """`rundir.latest_by_step(read_jsonl(path))` without holding the records: one pass
    notes where each step's last complete line starts (a retried step supersedes its
    earlier error; a line a killed writer cut short is not a record), a second reads
    those lines in step order. Memory: one offset per step."""
    where: dict[int, int] = {}
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        return
    with f:
        pos = 0
        for line in f:
            start, pos = pos, pos + len(line)
            if not line.endswith(b"\n") or not line.strip():
                continue
            try:
                value = orjson.loads(line)
            except orjson.JSONDecodeError:
                continue
            if isinstance(value, dict) and isinstance(value.get("step"), int):
                where[value["step"]] = start
        for step in sorted(where):
            f.seek(where[step])
            yield orjson.loads(f.readline())
