"""Generated scene assets (texture PNGs, mesh OBJs) cached on disk by what they are made of.

PyBullet loads textures and meshes from files only, so a procedural asset is written once per
spec and reused: the file name is a hash of the spec's canonical text (`asset_key`, the id
episode records name) and of the generators' source (`asset_path`), so equal specs share one
file, a file never changes once written, and an edited generator writes new files. Writes go to a temporary file in
the same folder and `os.replace` it into place, so parallel recorders that make the same asset
at once each see a whole file.

The folder is ``$OWMM_CACHE_DIR/assets`` when that variable is set, else
``$XDG_CACHE_HOME/owmm-logs/assets`` (``~/.cache/owmm-logs/assets``).
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

#: Bumped when a generator's output changes for the same spec, so stale files are not reused.
ASSET_VERSION = 1
#: The modules whose code makes the assets: their source is part of every key too, so an
#: edited generator never reads a file its older self wrote.
GENERATORS = ("textures.py", "meshes.py")


@functools.lru_cache(maxsize=1)
def generator_digest() -> str:
    """A digest of the generators' source (see `GENERATORS`)."""
    h = hashlib.sha256()
    for name in GENERATORS:
        h.update(Path(__file__).with_name(name).read_bytes())
    return h.hexdigest()[:16]


def cache_root() -> Path:
    """The folder generated assets are kept in (see the module docstring)."""
    base = os.environ.get("OWMM_CACHE_DIR")
    if base:
        return Path(base) / "assets"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "owmm-logs" / "assets"


def asset_key(kind: str, spec: str) -> str:
    """A stable id of asset `kind` made from canonical text `spec` (what episode records name;
    independent of the generators' code, so an edit that renders the same keeps the ids)."""
    digest = hashlib.sha256(f"{ASSET_VERSION}\0{kind}\0{spec}".encode()).hexdigest()[:24]
    return f"{kind}-{digest}"


def asset_path(kind: str, spec: str, suffix: str) -> Path:
    """Where the asset of (`kind`, `spec`) is cached: its id and the generators' digest."""
    return cache_root() / f"{asset_key(kind, spec)}-{generator_digest()}{suffix}"


def cached_file(kind: str, spec: str, suffix: str, make: Callable[[], bytes]) -> Path:
    """The path of the asset made by `make` for (`kind`, `spec`), writing it on first use."""
    path = asset_path(kind, spec, suffix)
    root = path.parent
    if path.is_file():
        return path
    data = make()
    root.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=root, prefix=".tmp-", suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
