"""The README's scene gallery: what a model is shown, with the answers it should give.

``python -m recorders.pybullet_fetch.gallery OUT.png`` (``make gallery``) records oracle
episodes of the test split and tiles, per episode, its first pick step's head-camera frame
with its object in view and the ground-truth object box (green), and the scene frame its
search should retrieve, captioned with the object's name. Deterministic: the same options give the same PNG. The image is
quantised to 128 colours so that the committed file stays small.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import textwrap
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from recorders.choices import SPLITS

TILES = 8
"""Episodes shown: the first seeds from 0 whose pick step has its object in view."""
TILE = 224
CAPTION_H = 30
CAPTION_CHARS = 40
COLOURS = 128


def _tile(rgb: np.ndarray, caption: str, box: Sequence[float] | None = None) -> np.ndarray:
    img = cv2.resize(rgb, (TILE, TILE), interpolation=cv2.INTER_AREA)
    if box is not None:
        x1, y1, x2, y2 = (int(round(v * TILE / 1000.0)) for v in box)
        cv2.rectangle(img, (x1, y1), (x2, y2), (40, 230, 40), 2)
    bar = np.full((CAPTION_H, TILE, 3), 255, np.uint8)
    for i, line in enumerate(textwrap.wrap(caption, CAPTION_CHARS)[:2]):
        cv2.putText(bar, line, (3, 12 + 13 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (20, 20, 20), 1, cv2.LINE_AA)
    return np.vstack([img, bar])


def episode_tiles(log: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(ego tile with its box, scene tile) of a log's first pick step whose object point is in
    view, or None without one."""
    from owmm_logs.agent.backproject import project
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(log) as reader:
        info = reader.episode
        frames = {f.index: f for f in reader.scene_frames}
        name = str(info.extra.get("object", ""))
        for step in reader:
            gt = step.ground_truth
            if gt is None or gt.action != "pick" or step.rgb is None:
                continue
            # as the export: a frame whose object point left the view is no sample
            if gt.point is not None and step.intrinsics is not None and step.camera_pose is not None \
                    and project(gt.point, step.intrinsics, step.camera_pose) is None:
                continue
            src = frames.get(int(info.extra.get("source_frame") or 0))
            scene = src.rgb if src is not None else np.zeros_like(step.rgb)
            return (_tile(step.rgb, name, gt.box),
                    _tile(scene, f"scene frame: {info.extra.get('source_receptacle', '')}"))
    return None


def make_gallery(out: Path, count: int = TILES, split: str = "test", first_seed: int = 0) -> Path:
    """Record oracle episodes of `split` from seed `first_seed` on, in a temporary folder, until
    `count` of them have a pick frame with the object in view (at most 3 × `count` tried), and
    write the gallery PNG to `out` (two rows of head-camera frames, two of scene frames)."""
    from PIL import Image

    from owmm_logs.vlm import load_model
    from recorders.pybullet_fetch.agent_loop import record_episode
    ego: list[np.ndarray] = []       # head-camera tiles
    scene: list[np.ndarray] = []     # scene-frame tiles
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(first_seed, first_seed + 3 * count):
            if len(ego) == count:
                break
            log = Path(tmp) / f"{split}-{seed}.mcap"
            model = load_model("oracle")
            try:
                record_episode(split, seed, model, log)
            finally:
                model.close()
            tiles = episode_tiles(log)
            if tiles is not None:
                ego.append(tiles[0])
                scene.append(tiles[1])
    if not ego:
        raise RuntimeError("no episode had a pick step")
    half = (len(ego) + 1) // 2
    blank = np.full_like(ego[0], 255)

    def rows(tiles: list[np.ndarray]) -> list[np.ndarray]:
        tiles = tiles + [blank] * (2 * half - len(tiles))
        return [np.hstack(tiles[:half]), np.hstack(tiles[half:])]
    grid = np.vstack(rows(ego) + rows(scene))
    img = Image.fromarray(grid).quantize(colors=COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out, optimize=True)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the PNG to write (e.g. docs/gallery.png)")
    ap.add_argument("--split", default="test", choices=SPLITS)
    ap.add_argument("--count", type=int, default=TILES, help="episodes to show")
    ap.add_argument("--first-seed", type=int, default=0, help="the first scene seed tried")
    args = ap.parse_args(argv)
    path = make_gallery(args.out, args.count, args.split, args.first_seed)
    print(f"{path}: {path.stat().st_size / 1024:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
