"""Write an .rrd whose bytes depend on its content only.

With the chunk ids made deterministic (`ids.IdSource`), three things in an .rrd written by
rerun-sdk 0.41 still change from run to run:

1. each store-info message carries a TUID taken from the wall clock;
2. the blueprint store gets a random store id (``rec_<32 hex>``), repeated in every
   blueprint message;
3. the footer (the chunk manifest that rerun appends) lists its columns in a hash-map
   order that is random per process, and checksums that order.

The file is therefore written without the footer (rerun reads footer-less files as a
stream, as it reads a file still being written), and `canonicalise_store_ids` rewrites
1 and 2 in place with values derived from the recording id. Both are fixed-width fields
in the uncompressed protobuf headers of the messages; nothing inside a chunk payload is
touched. `rerun rrd compare` sees the same data before and after.
"""

from __future__ import annotations

import hashlib
import os
import struct
from pathlib import Path
from typing import BinaryIO

from replayers.view.errors import RrdLayoutError

_HEADER = 12                   # "RRF2", version, options
_MSG_HEADER = struct.Struct("<QQ")   # kind, payload length
_SET_STORE_INFO = 1
_KINDS_WITH_STORE_ID = (1, 2, 3)     # store info, arrow message, blueprint activation
_END = 0
_HEAD_BYTES = 160              # a message's store id sits in its first few dozen bytes
_BLUEPRINT_KIND = 2            # StoreKind::Blueprint in the StoreId protobuf


def _varint(b: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        if i >= len(b):
            raise RrdLayoutError("truncated protobuf varint")
        c = b[i]
        i += 1
        value |= (c & 0x7F) << shift
        shift += 7
        if c < 0x80:
            return value, i


def _fields(b: bytes) -> list[tuple[int, int, int, int]]:
    """(field number, wire type, value start, value end) of a protobuf message."""
    out = []
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            _, j = _varint(b, i)
        elif wire == 1:
            j = i + 8
        elif wire == 5:
            j = i + 4
        elif wire == 2:
            n, i = _varint(b, i)
            j = i + n
        else:
            raise RrdLayoutError(f"unsupported protobuf wire type {wire}")
        if j > len(b):
            raise RrdLayoutError("protobuf field runs past its message")
        out.append((number, wire, i, j))
        i = j
    return out


def _field(b: bytes, number: int) -> tuple[int, int, int] | None:
    for n, wire, a, z in _fields(b):
        if n == number:
            return wire, a, z
    return None


def _messages(f: BinaryIO) -> list[tuple[int, int, int]]:
    """(kind, payload offset, payload length) of every message, up to the end marker."""
    f.seek(0, os.SEEK_END)
    size = f.tell()
    f.seek(0)
    if f.read(4) != b"RRF2":
        raise RrdLayoutError("not an RRF2 stream")
    out = []
    off = _HEADER
    while off + _MSG_HEADER.size <= size:
        f.seek(off)
        kind, length = _MSG_HEADER.unpack(f.read(_MSG_HEADER.size))
        if kind == _END:
            break
        out.append((kind, off + _MSG_HEADER.size, length))
        off += _MSG_HEADER.size + length
    if off > size:
        raise RrdLayoutError("a message runs past the end of the file")
    return out


def _derived_token(token: bytes, seed: str) -> bytes:
    """A deterministic stand-in for a random id: same length, same non-hex prefix."""
    prefix = token.split(b"_", 1)[0] + b"_" if b"_" in token else b""
    digest = hashlib.sha256(seed.encode("utf-8")).hexdigest().encode("ascii")
    tail = (digest * (1 + len(token) // len(digest)))[: len(token) - len(prefix)]
    return prefix + tail


def canonicalise_store_ids(path: str | os.PathLike[str], recording_id: str) -> None:
    """Rewrite the store-info row ids and the blueprint store id of `path` in place.

    Raises `RrdLayoutError` when the file does not look as expected (a rerun upgrade
    changed the layout): the caller then keeps the file as rerun wrote it.
    """
    time_ns = int.from_bytes(hashlib.sha256(f"{recording_id}/store-info".encode()).digest()[:8], "big") >> 1
    with open(Path(path), "r+b") as f:
        messages = _messages(f)
        token: bytes | None = None
        patches: list[tuple[int, bytes]] = []
        for n, (_kind, off, length) in enumerate(m for m in messages if m[0] == _SET_STORE_INFO):
            f.seek(off)
            payload = f.read(length)
            row = _field(payload, 1)
            info = _field(payload, 2)
            if row is None or info is None:
                raise RrdLayoutError("store info without row id or info")
            tuid = payload[row[1]:row[2]]
            parts = {num: (wire, a, z) for num, wire, a, z in _fields(tuid)}
            if parts.get(1, (0,))[0] != 1 or parts.get(2, (0,))[0] != 1:
                raise RrdLayoutError("store-info row id is not two fixed64 fields")
            patches.append((off + row[1] + parts[1][1], struct.pack("<Q", time_ns)))
            patches.append((off + row[1] + parts[2][1], struct.pack("<Q", n + 1)))
            store = _field(payload[info[1]:info[2]], 2)
            if store is None:
                raise RrdLayoutError("store info without store id")
            sid = payload[info[1] + store[1]: info[1] + store[2]]
            kind_f, rid_f = _field(sid, 1), _field(sid, 2)
            if kind_f is not None and rid_f is not None and _varint(sid, kind_f[1])[0] == _BLUEPRINT_KIND:
                token = sid[rid_f[1]:rid_f[2]]
        if token is not None:
            new = _derived_token(token, f"{recording_id}/blueprint")
            for kind, off, length in messages:
                if kind not in _KINDS_WITH_STORE_ID:
                    continue
                f.seek(off)
                head = f.read(min(length, _HEAD_BYTES))
                at = head.find(token)
                if at >= 0:
                    patches.append((off + at, new))
        for at, data in patches:
            f.seek(at)
            f.write(data)
