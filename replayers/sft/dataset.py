"""Read an exported dataset back: its samples as questions and labels, and as replayable steps.

Each sample's question is rebuilt from the dataset alone — the human turn's text split
at its ``<image>`` placeholders, and the image files in the order the sample lists them
— so its fingerprint is computed over exactly what training sees. It equals the input
fingerprint of the sample's request record for every sample of a faithful export: the
logged one (the export checks that before it writes a sample), or for a frame-shuffled
sample that of its own question (the logged one kept as ``logged_input_fingerprint``);
a mismatch says the dataset's text or images changed.

`DatasetEpisode` presents one exported episode the way `owmm replay` reads a log (its
`owmm.episode` record, scene frames, and steps as `owmm_logs.episode.Step` objects with
the head-camera image, the logged request and action, and the step record), so a replay
scores a dataset through the very code that scores logs. Its steps carry no depth: a
replay of a dataset scores answers (the paper's single-step metrics) but does not
back-project them.

Labels are read in the dataset's box convention (`DatasetSample.box_format`: the sample's
record, else its episode's, else meta.json's, else ``xyxy`` for exports made before it
was recorded): `DatasetSample.label` is the gpt turn parsed with it, its box back in xyxy
as the ground truth holds it. A frame-shuffled sample's record names its scene order
(``scene_order``), which its `Step` carries so that a replay asks the question in it.

Everything streams: episodes.jsonl says where each episode's lines start, and a sample
is read, with its images, when it is reached.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import IO, Any

import numpy as np

from owmm_logs import cdr, contract, rosmsg
from owmm_logs.agent.parse import BOX_FORMATS, Action, parse_action
from owmm_logs.agent.prompt import fingerprint_of
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.digest import dumps
from owmm_logs.episode import EpisodeInfo, RawMessage, SceneFrame, Step
from owmm_logs.errors import NotARegularFileError
from owmm_logs.input_files import inside, read_regular
from replayers.sft.dataset_files import (
    ANNOTATION,
    EPISODE_SCHEMA,
    EPISODES,
    IMAGE_TOKEN,
    META,
    SAMPLE_SCHEMA,
    SAMPLES,
    DatasetError,
    require_dataset,
)


@dataclass(frozen=True)
class DatasetSample:
    """One sample: its ids, the rebuilt question, the label, and the logged records."""
    id: str
    episode_id: str
    step: int
    split: str
    scene: str
    phase: str | None
    prompt: Prompt
    ground_truth: GroundTruth
    answer: str                              # the gpt turn: the label as training sees it
    request: dict[str, Any]                  # the logged owmm.request/1 record (parts rebuilt)
    action: dict[str, Any] | None            # the logged owmm.action/1 record
    outcome: str | None
    start_ns: int
    end_ns: int
    action_ns: int
    box_format: str = "xyxy"                 # how `answer` writes its box (xywh: [[x, y, w, h]])
    scene_order: tuple[int, ...] | None = None   # logged frame index shown as Image-1, …; None: logged order

    @property
    def logged_fingerprint(self) -> str | None:
        """The fingerprint of the question this sample stands for (a shuffled sample's own)."""
        return self.request.get("input_fingerprint")

    @property
    def label(self) -> Action:
        """The label (the gpt turn) parsed in the dataset's box convention: box in xyxy."""
        n = sum(1 for img in self.prompt.images if img.role == "scene") or 8
        return parse_action(self.answer, num_frames=n, box_format=self.box_format)


@dataclass(frozen=True)
class EpisodeEntry:
    """One line of episodes.jsonl, as a replay lists it."""
    episode_id: str
    split: str
    scene: str
    samples: int


def _json_lines(f: IO[bytes], where: Path) -> Iterator[dict[str, Any]]:
    for n, line in enumerate(f, start=1):
        try:
            value = json.loads(line)
        except ValueError:
            raise DatasetError(where, f"line {n} is not JSON") from None
        if not isinstance(value, dict):
            raise DatasetError(where, f"line {n} is not a JSON object")
        yield value


def _episode_lines(root: Path) -> Iterator[dict[str, Any]]:
    path = require_dataset(root) / EPISODES
    with open(path, "rb") as f:
        for rec in _json_lines(f, path):
            if rec.get("schema") != EPISODE_SCHEMA:
                raise DatasetError(path, f"unknown episode record schema {rec.get('schema')!r}")
            yield rec


@lru_cache(maxsize=8)
def _episode_offsets(path: str, size: int, mtime_ns: int) -> dict[str, int]:
    """episode id → byte offset of its line in episodes.jsonl (cached per file version,
    so a replay worker opening episode after episode scans the file once)."""
    out: dict[str, int] = {}
    offset = 0
    with open(path, "rb") as f:
        for rec_line in f:
            try:
                eid = json.loads(rec_line).get("episode_id")
            except (ValueError, AttributeError):
                raise DatasetError(path, f"unreadable line at byte {offset}") from None
            out.setdefault(str(eid), offset)
            offset += len(rec_line)
    return out


def _episode_record(root: Path, episode_id: str) -> dict[str, Any]:
    path = require_dataset(root) / EPISODES
    st = path.stat()
    offset = _episode_offsets(str(path.resolve()), st.st_size, st.st_mtime_ns).get(episode_id)
    if offset is None:
        raise DatasetError(root, f"has no episode {episode_id!r}")
    with open(path, "rb") as f:
        f.seek(offset)
        rec = next(_json_lines(f, path))
    if rec.get("schema") != EPISODE_SCHEMA:
        raise DatasetError(path, f"unknown episode record schema {rec.get('schema')!r}")
    return rec


def dataset_episodes(root: str | Path) -> list[EpisodeEntry]:
    """The episodes of a dataset, in the dataset's (episode id) order."""
    out = []
    for rec in _episode_lines(Path(root)):
        md = rec.get("episode") or {}
        out.append(EpisodeEntry(str(rec["episode_id"]), str(md.get("split", "")), str(md.get("scene", "")),
                                int(rec.get("samples", 0))))
    return out


def _box_format(value: Any, where: Path) -> str | None:
    if value is None:
        return None
    if value not in BOX_FORMATS:
        raise DatasetError(where, f"unknown box_format {value!r:.40} (expected one of {', '.join(BOX_FORMATS)})")
    return str(value)


def dataset_box_format(root: str | Path) -> str:
    """The box convention of a dataset's labels, from its meta.json (every entry's must
    agree; ``xyxy`` for an export made before meta.json recorded it)."""
    path = require_dataset(Path(root)) / META
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        raise DatasetError(path, "unreadable meta.json") from None
    entries = meta.values() if isinstance(meta, dict) else ()
    found = {f for e in entries if isinstance(e, dict) if (f := _box_format(e.get("box_format"), path)) is not None}
    if len(found) > 1:
        raise DatasetError(path, f"its entries' labels are in different box formats ({', '.join(sorted(found))})")
    return found.pop() if found else "xyxy"


def split_prompt_text(text: str, n_images: int) -> list[dict[str, Any]] | None:
    """Prompt parts from a human turn: text pieces between ``<image>`` placeholders, the
    k-th placeholder standing for image k. None when the placeholders are not `n_images`."""
    pieces = text.split(IMAGE_TOKEN)
    if len(pieces) != n_images + 1:
        return None
    parts: list[dict[str, Any]] = []
    for i, piece in enumerate(pieces):
        if piece:
            parts.append({"type": "text", "text": piece})
        if i < n_images:
            parts.append({"type": "image", "image": i})
    return parts


class DatasetEpisode:
    """One exported episode, read like a log by `owmm replay` (see the module docstring)."""

    def __init__(self, root: str | Path, episode_id: str, record: Mapping[str, Any] | None = None) -> None:
        self.root = Path(root)
        rec = dict(record) if record is not None else _episode_record(self.root, episode_id)
        if rec.get("episode_id") != episode_id:
            raise DatasetError(self.root / EPISODES, f"record of {rec.get('episode_id')!r} given for {episode_id!r}")
        self._rec = rec
        self._cache: dict[str, bytes] = {}
        try:
            self.episode = EpisodeInfo.from_metadata(rec["episode"])
            self.scene_frames = [self._scene_frame(f) for f in rec.get("scene_frames") or []]
        except (KeyError, ValueError, TypeError) as e:
            raise DatasetError(self.root / EPISODES, f"episode {episode_id}: malformed record "
                                                     f"({type(e).__name__}: {e})"[:300]) from None
        # how this episode's labels write their boxes: a replay parses answers in it by default
        self.box_format = (_box_format(rec.get("box_format"), self.root / EPISODES)
                           or dataset_box_format(self.root))
        self._files = {n: open(self.root / n, "rb") for n in (ANNOTATION, SAMPLES)}

    def close(self) -> None:
        for f in self._files.values():
            f.close()

    def __enter__(self) -> DatasetEpisode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return int(self._rec.get("samples", 0))

    def _bytes(self, rel: str) -> bytes:
        """An image file's bytes. A path that leads outside the dataset folder is never
        read: its image is empty, so that the sample shows as drifted input."""
        data = self._cache.get(rel)
        if data is None:
            path = inside(self.root, rel)
            if path is None:
                return b""
            try:
                data = read_regular(path, "an image file")
            except (OSError, NotARegularFileError):
                raise DatasetError(path, "image file missing or unreadable") from None
        return data

    def _scene_frame(self, f: Mapping[str, Any]) -> SceneFrame:
        rel = str(f["image"])
        self._cache[rel] = data = self._bytes(rel)
        pose = np.asarray(f["pose"], dtype=float) if f.get("pose") is not None else np.eye(4)
        return SceneFrame(int(f["index"]), data, str(f.get("format") or "png"), pose, int(f.get("stamp_ns") or 0))

    # --- samples ------------------------------------------------------------------
    def samples(self) -> Iterator[DatasetSample]:
        """The episode's samples in step order, each read when reached."""
        ann, side = self._files[ANNOTATION], self._files[SAMPLES]
        ann.seek(int(self._rec["annotation_offset"]))
        side.seek(int(self._rec["samples_offset"]))
        for _ in range(len(self)):
            a, s = ann.readline(), side.readline()
            if not a or not s:
                raise DatasetError(self.root, f"episode {self.episode.episode_id}: the files end before its "
                                              f"{len(self)} samples")
            try:
                sample = self._sample(json.loads(a), json.loads(s))
            except (ValueError, KeyError, TypeError, IndexError) as e:
                raise DatasetError(self.root, f"episode {self.episode.episode_id}: malformed sample "
                                              f"({type(e).__name__}: {e})"[:300]) from None
            yield sample

    def _sample(self, ann: dict[str, Any], side: dict[str, Any]) -> DatasetSample:
        if side.get("schema") != SAMPLE_SCHEMA or ann.get("id") != side.get("id"):
            raise DatasetError(self.root, f"annotation and samples disagree at {ann.get('id')!r}")
        request = dict(side["request"])
        images = self._images(ann, request)
        human, gpt = ann["conversations"][0], ann["conversations"][1]
        prompt = self._prompt(ann, request, human["value"], images)
        gt = GroundTruth.from_json(side["ground_truth"])
        if gt is None:
            raise DatasetError(self.root, f"sample {ann['id']}: no ground truth")
        order = self._scene_order(ann, side)
        return DatasetSample(id=str(ann["id"]), episode_id=str(side["episode_id"]), step=int(side["step"]),
                             split=str(side["split"]), scene=str(side["scene"]), phase=side.get("phase"),
                             prompt=prompt, ground_truth=gt, answer=str(gpt["value"]), request=request,
                             action=side.get("action"), outcome=side.get("outcome"),
                             start_ns=int(side["start_ns"]), end_ns=int(side["end_ns"]),
                             action_ns=int(side["action_ns"]),
                             box_format=_box_format(side.get("box_format"), self.root / SAMPLES) or self.box_format,
                             scene_order=tuple(int(i) for i in order) if order is not None else None)

    def _images(self, ann: dict[str, Any], request: dict[str, Any]) -> tuple[PromptImage, ...]:
        """The sample's images: the dataset's files, described by the request's image records."""
        refs = request.get("images") or []
        paths = ann["image"]
        if len(refs) != len(paths):
            raise DatasetError(self.root, f"sample {ann['id']}: {len(paths)} images but the request names "
                                          f"{len(refs)}")
        return tuple(PromptImage(self._bytes(p), str(r.get("format") or "png"), str(r["role"]), int(r["index"]),
                                 str(r.get("topic") or ""), int(r.get("stamp_ns") or 0))
                     for p, r in zip(paths, refs))

    def _prompt(self, ann: dict[str, Any], request: dict[str, Any], text: str,
                images: tuple[PromptImage, ...]) -> Prompt:
        """The question as asked: the human turn's `text` around the images (its parts go
        into `request`)."""
        parts = split_prompt_text(text, len(images))
        if parts is None:
            raise DatasetError(self.root, f"sample {ann['id']}: the human turn does not hold one {IMAGE_TOKEN} "
                                          f"per image")
        request["parts"] = parts
        version = str(request.get("prompt_version") or "")
        return Prompt(version=version, task=str(request.get("task") or ""),
                      history=str(request.get("history") or ""), parts=tuple(parts), images=images,
                      fingerprint=fingerprint_of(version, parts, images))

    def _scene_order(self, ann: dict[str, Any], side: dict[str, Any]) -> list[Any] | None:
        """The sample's scene_order (the episode's frame shown as Image-1, …), if it has one."""
        order = side.get("scene_order")
        if order is not None and (not isinstance(order, list) or sorted(order) != sorted(f.index for f in self.scene_frames)):
            raise DatasetError(self.root, f"sample {ann['id']}: scene_order is not an order of the episode's "
                                          f"scene frames")
        return order

    # --- as a log, for `owmm replay` ----------------------------------------------------
    def replay_steps(self) -> Iterator[tuple[Step, str]]:
        """Each sample as a logged `Step`, with the history its question was asked with."""
        for s in self.samples():
            yield sample_step(s), s.prompt.history


def scored_truth(s: DatasetSample) -> GroundTruth:
    """What a replay of the dataset scores against: the label as written (its box read back
    in the dataset's convention, so rounded as training sees it — the authors' scorer reads
    the same), with the sample's ground truth for everything else."""
    gt = s.ground_truth
    label = s.label
    if gt.box is not None and label.valid and label.kind == gt.action and label.box is not None:
        x1, y1, x2, y2 = label.box
        return replace(gt, box=(float(x1), float(y1), float(x2), float(y2)))
    return gt


def sample_step(s: DatasetSample) -> Step:
    """A sample as the `Step` a log would hold: head-camera image, request, action, record."""
    ego = s.prompt.images[-1]
    rgb = rosmsg.compressed_image(ego.stamp_ns, contract.CAMERA_FRAME, ego.format, ego.data)
    messages = [RawMessage(contract.RGB, ego.stamp_ns,
                           bytes(rosmsg.serialize(rgb, contract.TOPICS[contract.RGB].type))),
                RawMessage(contract.REQUEST, s.start_ns, cdr.encode_string(dumps(s.request)))]
    if s.action is not None:
        messages.append(RawMessage(contract.ACTION, s.action_ns, cdr.encode_string(dumps(s.action))))
    record = {"schema": contract.STEP_SCHEMA, "index": s.step, "start_ns": s.start_ns, "end_ns": s.end_ns,
              "model": s.request.get("model"), "latency_s": None, "outcome": s.outcome,
              "ground_truth": scored_truth(s).to_json(), "phase": s.phase}
    if s.scene_order is not None:           # a shuffled sample: its question shows the frames in this order
        record["scene_order"] = list(s.scene_order)
    return Step(record, messages)


def iter_dataset_steps(root: str | Path) -> Iterator[DatasetSample]:
    """Every sample of a dataset, in its order (episode id, then step), streaming."""
    for rec in _episode_lines(Path(root)):
        with DatasetEpisode(root, str(rec["episode_id"]), rec) as ep:
            yield from ep.samples()
