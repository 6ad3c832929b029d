"""The on-disk cache of generated scene assets: ids from specs, files per generator version."""

from __future__ import annotations

from pathlib import Path

import pytest

from recorders.pybullet_fetch.scenes import asset_cache


def test_a_spec_is_written_once_and_read_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    calls = []

    def make() -> bytes:
        calls.append(1)
        return b"pixels"
    a = asset_cache.cached_file("tex", "wood seed=3", ".png", make)
    b = asset_cache.cached_file("tex", "wood seed=3", ".png", make)
    assert a == b and a.read_bytes() == b"pixels" and len(calls) == 1
    assert a.parent == tmp_path / "assets" and not list(a.parent.glob(".tmp-*"))
    c = asset_cache.cached_file("tex", "wood seed=4", ".png", make)
    assert c != a and len(calls) == 2


def test_the_id_names_the_spec_and_the_file_also_the_generators(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    key = asset_cache.asset_key("tex", "tiles seed=1")
    path = asset_cache.asset_path("tex", "tiles seed=1", ".png")
    assert path.name == f"{key}-{asset_cache.generator_digest()}.png"
    # an edited generator: the episode records' id stays, the cached file is a new one
    monkeypatch.setattr(asset_cache, "generator_digest", lambda: "0" * 16)
    assert asset_cache.asset_key("tex", "tiles seed=1") == key
    assert asset_cache.asset_path("tex", "tiles seed=1", ".png") != path


def test_a_failed_generator_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))

    def broken() -> bytes:
        raise RuntimeError("no")
    with pytest.raises(RuntimeError):
        asset_cache.cached_file("mesh", "mug", ".obj", broken)
    assert not (tmp_path / "assets").exists() or not list((tmp_path / "assets").iterdir())
