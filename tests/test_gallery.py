"""The README's gallery: its tiles come from a log's pick step, and the committed PNG is small."""

from __future__ import annotations

import numpy as np
from PIL import Image

from recorders.pybullet_fetch.gallery import CAPTION_H, TILE, _tile, episode_tiles
from tests.conftest import REPO

SAMPLE = REPO / "sample_logs" / "demo_episode.mcap"
GALLERY = REPO / "docs" / "gallery.png"


def test_a_tile_draws_the_box_in_the_thousand_grid_and_a_caption() -> None:
    rgb = np.full((64, 96, 3), 100, np.uint8)
    tile = _tile(rgb, "small striped ceramic mug on the low oak coffee table by the window", (250, 500, 750, 1000))
    assert tile.shape == (TILE + CAPTION_H, TILE, 3)
    green = np.all(tile == (40, 230, 40), axis=2)
    rows, cols = np.nonzero(green)
    assert abs(cols.min() - TILE // 4) <= 2 and abs(cols.max() - 3 * TILE // 4) <= 2
    assert abs(rows.min() - TILE // 2) <= 2                     # the box's top edge at y = 500/1000
    caption = tile[TILE:]
    dark_rows = np.asarray((caption < 128).any(axis=2))
    assert dark_rows[CAPTION_H // 2:].any()  # the long caption wrapped to a second line
    assert not green[TILE:].any()


def test_the_sample_log_gives_a_pick_tile_and_its_scene_frame() -> None:
    tiles = episode_tiles(SAMPLE)
    assert tiles is not None
    ego, scene = tiles
    assert ego.shape == scene.shape == (TILE + CAPTION_H, TILE, 3)
    assert np.all(ego == (40, 230, 40), axis=2).any() and not np.all(scene == (40, 230, 40), axis=2).any()


def test_the_committed_gallery_is_16_tiles_under_300_kB() -> None:
    assert GALLERY.stat().st_size <= 300 * 1024
    with Image.open(GALLERY) as img:
        assert img.size == (4 * TILE, 4 * (TILE + CAPTION_H))
    assert "docs/gallery.png" in (REPO / "README.md").read_text()
