"""The files of an exported SFT dataset, and where each one lives.

    DATASET_DIR/meta.json           InternVL meta file: {name: {root, annotation, data_augment,
                                    repeat_time, length}}, and how the samples were written:
                                    box_format (the labels' box: "xywh" [[x, y, w, h]] or "xyxy"
                                    [[x1, y1, x2, y2]]) and shuffle_frames (the seed of the
                                    per-sample scene-frame order, null: the logged order);
                                    written last, so its presence marks a complete export
    DATASET_DIR/annotation.jsonl    one InternVL chat sample per line (id, image, height,
                                    width, height_list, width_list, conversations)
    DATASET_DIR/samples.jsonl       the same samples, same order: what a replay needs and training
                                    does not (ground truth incl. the 3D point — xyxy, its frame as
                                    the sample numbers it —, ids, split, scene, the request record
                                    of the sample's question and the logged action, step times,
                                    box_format, scene_order: the logged frame index shown as
                                    Image-1, Image-2, …, null for the logged order)
    DATASET_DIR/episodes.jsonl      one line per exported episode: its `owmm.episode` record,
                                    scene frames (logged order), where its samples start in the
                                    two files, box_format and shuffle_frames
    DATASET_DIR/stats.json          samples per action, dropped steps per filter reason
    DATASET_DIR/images/<aa>/<sha256>.<ext>   every image once, the exact logged bytes

Samples are in episode-id order, then step order, in both JSONL files; every JSON line is
canonical JSON (sorted keys, compact, UTF-8), so the same logs give the same bytes.
Image paths in the annotation are relative to DATASET_DIR, which `root` names.
"""

from __future__ import annotations

from pathlib import Path

from owmm_logs.errors import LogError

META = "meta.json"
ANNOTATION = "annotation.jsonl"
SAMPLES = "samples.jsonl"
EPISODES = "episodes.jsonl"
STATS = "stats.json"
IMAGES = "images"

SAMPLE_SCHEMA = "owmm.sft_sample/1"
EPISODE_SCHEMA = "owmm.sft_episode/1"
STATS_SCHEMA = "owmm.sft_stats/1"

IMAGE_TOKEN = "<image>"
"""InternVL's image placeholder in the human turn (`Prompt.text` writes the same)."""

_EXTENSIONS = {"png": "png", "jpeg": "jpg", "jpg": "jpg", "webp": "webp", "bmp": "bmp", "gif": "gif"}


class DatasetError(LogError):
    """A dataset folder cannot be read as an owmm SFT export (or written as one).

    A `LogError` so that the replay runner, which skips an unreadable source with its
    reason, treats a damaged dataset episode the way it treats a damaged log."""


def known_image_format(fmt: str) -> bool:
    """Whether a dataset can hold an image of format `fmt` (a log's CompressedImage.format)."""
    return fmt.lower() in _EXTENSIONS


def image_relpath(sha256: str, fmt: str) -> str:
    """Where the image with digest `sha256` lives, relative to DATASET_DIR."""
    ext = _EXTENSIONS.get(fmt.lower())
    if ext is None:
        raise ValueError(f"unsupported image format {fmt!r}")
    return f"{IMAGES}/{sha256[:2]}/{sha256}.{ext}"


def sample_id(episode_id: str, step: int) -> str:
    """A sample's id: the replay's step id ``<episode_id>:<step>``."""
    return f"{episode_id}:{int(step)}"


def dataset_name(split: str | None) -> str:
    """The default dataset name in meta.json."""
    return f"owmm_sft_{split}" if split else "owmm_sft"


def require_dataset(root: Path) -> Path:
    """`root` as an exported dataset folder, or a DatasetError saying what is missing."""
    if not root.exists():
        raise DatasetError(root, "no such dataset folder")
    if not root.is_dir():
        raise DatasetError(root, "is a file, not a dataset folder (made by `owmm export-sft`)")
    for name in (META, ANNOTATION, SAMPLES, EPISODES):
        if not (root / name).is_file():
            hint = "an incomplete export (no meta.json)" if name == META else f"missing {name}"
            raise DatasetError(root, f"not an owmm SFT dataset: {hint}")
    return root
