"""Write a dataset folder as samples stream in (see `layout` for the files).

Streaming: samples are appended to the JSONL files episode by episode and images are
written the first time their digest is seen — the folder itself is the dedup index
(a file exists or not), so memory holds one episode whatever the number of logs.
Deterministic: canonical JSON lines, images named by content, meta.json and stats.json
pretty-printed with sorted keys, no time or host anywhere. Crash-safe enough to trust:
images land by rename, and meta.json, the mark of a complete export, is written last.
"""

from __future__ import annotations

import io
import json
import posixpath
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from owmm_logs.agent.parse import BOX_FORMATS
from owmm_logs.agent.types import PromptImage
from owmm_logs.files import json_line, write_atomic
from owmm_logs.vlm.oracle import OracleModel
from replayers.sft.dataset_files import (
    ANNOTATION,
    EPISODE_SCHEMA,
    EPISODES,
    IMAGES,
    META,
    SAMPLE_SCHEMA,
    SAMPLES,
    STATS,
    DatasetError,
    image_relpath,
    sample_id,
)
from replayers.sft.extract import EpisodeInputs, Sample
from replayers.sft.shuffle import shuffle_sample

_ORACLE = OracleModel()        # writes the labels: the ground truth in the paper's answer format


def pretty_json(value: Any) -> bytes:
    """Human-readable, deterministic JSON (meta.json, stats.json)."""
    return (json.dumps(value, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")




def check_output(root: Path) -> None:
    """An export writes a new or empty folder only: left-over files of another export
    would make the folder differ from what these logs give."""
    if root.exists() and not root.is_dir():
        raise DatasetError(root, "exists and is not a folder")
    if root.is_dir() and any(root.iterdir()):
        raise DatasetError(root, "folder is not empty; choose a new folder (an export never mixes "
                                 "with other files)")


@dataclass
class EpisodeLines:
    """One episode's part of the dataset, ready to append: its annotation.jsonl and
    samples.jsonl lines (bytes), and its episodes.jsonl record (offsets added on append)."""
    annotation: bytes
    samples: bytes
    record: dict[str, Any]
    count: int


def write_image(root: Path, img: PromptImage, seen: set[str]) -> str:
    """The image's path in the dataset, written the first time its digest is met (the
    folder is the dedup index; writers in several processes may race on one digest:
    each lands the same bytes by rename)."""
    sha = img.sha256
    rel = image_relpath(sha, img.format)
    if sha not in seen:
        seen.add(sha)
        path = root / rel
        if not path.exists():
            write_atomic(path, img.data)
    return rel


def episode_lines(root: Path, ep: EpisodeInputs, samples: Iterable[Sample], source_log: str, *,
                  shuffle_seed: int | None, box_format: str) -> EpisodeLines:
    """Render one episode's samples (consumed one at a time, in step order) into lines,
    writing their images into root/images: labels with their box in `box_format`, scene
    frames in each sample's own order drawn from `shuffle_seed` (None: the logged order)."""
    info = ep.info
    seen: set[str] = set()          # digests met in this episode: no stat() per scene frame
    ann, side = io.BytesIO(), io.BytesIO()
    n = 0
    for s in samples:
        sid = sample_id(info.episode_id, s.step)
        images, sizes, text, gt = s.prompt.images, s.sizes, s.prompt.text, s.ground_truth
        request: dict[str, Any] = {k: v for k, v in s.request.items() if k != "parts"}
        action, scene_order = s.action, None
        if shuffle_seed is not None:
            mixed = shuffle_sample(s.prompt, sizes, s.ground_truth, shuffle_seed, sid, box_format)
            images, sizes, text, answer, gt = mixed.images, mixed.sizes, mixed.text, mixed.answer, mixed.ground_truth
            request, action, scene_order = mixed.request(s.request), mixed.action(s.action), list(mixed.scene_order)
        else:
            answer = s.answer if box_format == "xyxy" else _ORACLE.text_for(gt, sid, box_format=box_format)
        ann.write(json_line({
            "id": sid, "image": [write_image(root, img, seen) for img in images],
            # `height` / `width` lists as the issue names them, and InternVL's own
            # multi-image names `height_list` / `width_list` (its loader reads these).
            "height": [h for _, h in sizes], "width": [w for w, _ in sizes],
            "width_list": [w for w, _ in sizes], "height_list": [h for _, h in sizes],
            "conversations": [{"from": "human", "value": text}, {"from": "gpt", "value": answer}],
        }))
        side.write(json_line({
            "schema": SAMPLE_SCHEMA, "id": sid, "episode_id": info.episode_id, "step": s.step,
            "split": info.split, "scene": info.scene, "phase": s.phase, "outcome": s.outcome,
            "start_ns": s.start_ns, "end_ns": s.end_ns, "action_ns": s.action_ns,
            "ground_truth": gt.to_json(),             # xyxy, frames numbered as this sample shows them
            "request": request, "action": action,
            "box_format": box_format,                   # how the label (the gpt turn) writes its box
            "scene_order": scene_order,                 # the logged frame shown as Image-1…; None: logged order
        }))
        n += 1
    frames = []
    for img, pose in zip(ep.scene, ep.poses):
        frames.append({"index": img.index, "image": write_image(root, img, seen), "sha256": img.sha256,
                       "format": img.format, "stamp_ns": img.stamp_ns,
                       "pose": None if pose is None else np.asarray(pose).tolist()})
    record = {"schema": EPISODE_SCHEMA, "episode_id": info.episode_id, "episode": info.to_metadata(),
              "source_log": source_log, "scene_frames": frames, "samples": n,
              "box_format": box_format, "shuffle_frames": shuffle_seed}
    return EpisodeLines(ann.getvalue(), side.getvalue(), record, n)


def count_images(root: Path) -> int:
    """The images a dataset folder holds (each digest once)."""
    return sum(1 for sub in (root / IMAGES).iterdir() if sub.is_dir() for f in sub.iterdir() if f.is_file()) \
        if (root / IMAGES).is_dir() else 0


class DatasetWriter:
    """Appends episodes' lines to a dataset folder; `finish` writes stats and meta."""

    def __init__(self, root: Path, name: str, root_prefix: str | None = None, *,
                 shuffle_seed: int | None, box_format: str, arm_workspace: bool = False) -> None:
        check_output(root)
        if box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box_format {box_format!r}")
        self.root, self.name, self.root_prefix = root, name, root_prefix
        self.shuffle_seed = shuffle_seed         # per-sample scene-frame order (None: the logged order)
        self.box_format = box_format             # how the labels write their boxes
        self.image_variant = "arm_workspace_rgb" if arm_workspace else "head_rgb"   # the authors' names
        (root / IMAGES).mkdir(parents=True, exist_ok=True)
        self._files: dict[str, IO[bytes]] = {n: open(root / n, "wb") for n in (ANNOTATION, SAMPLES, EPISODES)}
        self.samples = 0

    @property
    def images(self) -> int:
        return count_images(self.root)

    def close(self) -> None:
        for f in self._files.values():
            f.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def append(self, lines: EpisodeLines) -> None:
        """Append one rendered episode, its record pointing at where its lines start."""
        record = {**lines.record, "annotation_offset": self._files[ANNOTATION].tell(),
                  "samples_offset": self._files[SAMPLES].tell()}
        self._files[ANNOTATION].write(lines.annotation)
        self._files[SAMPLES].write(lines.samples)
        self._files[EPISODES].write(json_line(record))
        self.samples += lines.count

    # --- the end ------------------------------------------------------------------
    def meta(self) -> dict[str, Any]:
        """InternVL's meta file: image root and annotation as the training job sees them,
        and how the samples were written: `box_format` of the labels' boxes, the seed of
        the per-sample frame order (`shuffle_frames`, None: the logged order) and the
        current view's variant (`image_variant`: head_rgb, or arm_workspace_rgb with the
        arm's reachable points drawn). InternVL's
        loader reads its own keys and leaves these."""
        root = self.root_prefix if self.root_prefix else "."
        annotation = posixpath.join(self.root_prefix, ANNOTATION) if self.root_prefix else ANNOTATION
        return {self.name: {"root": root, "annotation": annotation, "data_augment": False,
                            "repeat_time": 1, "length": self.samples, "box_format": self.box_format,
                            "shuffle_frames": self.shuffle_seed, "image_variant": self.image_variant}}

    def finish(self, stats: Mapping[str, Any]) -> None:
        for f in self._files.values():
            f.flush()
        write_atomic(self.root / STATS, pretty_json(stats))
        write_atomic(self.root / META, pretty_json(self.meta()))
