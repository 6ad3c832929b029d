"""Helpers for the replay tests (no tests here): seeded logs, edited copies, cassettes."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from owmm_logs import cdr, contract, rosmsg
from owmm_logs.digest import dumps
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter
from recorders.synthetic import SyntheticSpec, write_synthetic_episode

Edit = Callable[[int, str, dict[str, Any]], dict[str, Any]]


def make_logs(folder: Path, n: int = 3, steps: int = 8, size: int = 96) -> list[Path]:
    """`n` seeded synthetic episodes (ids ep-0 …; the last one in the "val" split)."""
    out = []
    for i in range(n):
        out.append(write_synthetic_episode(folder / f"ep{i}.mcap", SyntheticSpec(
            episode_id=f"ep-{i}", seed=100 + i, steps=steps, width=size, height=size,
            split="val" if i == n - 1 and n > 1 else "test")))
    return out


def rewrite_log(src: Path, dst: Path, edit: Edit, episode: Callable[[Any], Any] | None = None) -> Path:
    """Copy a log message by message, passing each request / action / step record
    through `edit(step, topic, record)` — to make logs whose inputs drifted, or that
    lack ground truth. A step record keeps its time range. `episode` may change the
    episode record (an `EpisodeInfo` in, one out)."""
    _static = (contract.SCENE_IMAGES, contract.SCENE_POSES, contract.TF_STATIC)
    with EpisodeReader(src) as r, EpisodeWriter(dst, episode(r.episode) if episode else r.episode) as w:
        preamble: list[tuple[str, int, bytes]] | None = []
        buf: list[tuple[str, int, bytes]] = []
        step = 0
        for m in r.iter_raw():
            if preamble is not None and m.topic in _static:
                preamble.append((m.topic, m.log_time, bytes(m.data)))
                continue
            if preamble is not None:
                w.copy_messages(preamble)
                preamble = None
            data = bytes(m.data)
            if m.topic in (contract.REQUEST, contract.ACTION, contract.STEP):
                rec = json.loads(rosmsg.deserialize(data, "std_msgs/msg/String").data)
                data = bytes(cdr.encode_string(dumps(edit(step, m.topic, rec))))
            buf.append((m.topic, m.log_time, data))
            if m.topic == contract.STEP:
                rec = json.loads(rosmsg.deserialize(m.data, "std_msgs/msg/String").data)
                w.copy_messages(buf, step_range=(rec["start_ns"], rec["end_ns"]))
                buf = []
                step += 1
        w.set_result("success")
    return dst


def cassette_answers(directory: Path) -> dict[str, Path]:
    """step id ("<episode>:<step>") → answer file of a cassette."""
    out = {}
    for p in directory.rglob("*.json"):
        if p.name != "cassette.json":
            out[json.loads(p.read_text())["step_id"]] = p
    return out


def set_cassette_answer(directory: Path, step_id: str, text: str) -> None:
    path = cassette_answers(directory)[step_id]
    rec = json.loads(path.read_text())
    rec["text"] = text
    path.write_text(json.dumps(rec, indent=2, sort_keys=True) + "\n")


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
