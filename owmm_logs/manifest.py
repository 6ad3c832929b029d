"""A synthesis run's manifest (DIR/manifest.json, written by `owmm synth`): its shards,
their counts and digests, the logs each holds, and the export rules of its spec.

Read here, below the simulator, so that consumers (`owmm export-sft`) take a manifest as
their input without loading any source.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from owmm_logs.errors import OwmmError

MANIFEST = "manifest.json"
MANIFEST_SCHEMA = "owmm.synth_manifest/1"


class ManifestError(OwmmError):
    """Not a complete synthesis manifest, or a log it lists is missing."""


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def is_manifest(path: Path) -> bool:
    """Whether `path` is a manifest file, or a folder that holds one."""
    return (path.is_file() and path.name == MANIFEST) or (path.is_dir() and (path / MANIFEST).is_file())


def read_manifest(path: Path) -> tuple[list[Path], dict[str, Any]]:
    """The logs a manifest lists (shard by shard, sorted within each) and its export rules."""
    if path.is_dir():
        path = path / MANIFEST
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ManifestError(f"{path}: no manifest (an unfinished synthesis run? rerun `owmm synth`)") from None
    except (OSError, ValueError) as e:
        raise ManifestError(f"{path}: unreadable manifest ({e})") from None
    if not isinstance(m, dict) or m.get("schema") != MANIFEST_SCHEMA:
        raise ManifestError(f"{path}: not an owmm synthesis manifest")
    logs = []
    for shard in m.get("shards", []):
        for name in sorted(shard.get("logs", {})):
            p = path.parent / str(shard["name"]) / str(name)
            if not p.is_file():
                raise ManifestError(f"{path}: lists {p}, which is missing")
            logs.append(p)
    return logs, dict((m.get("spec") or {}).get("export") or {})
