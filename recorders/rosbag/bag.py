"""Open ROS 1 and ROS 2 recordings with rosbags' AnyReader, and read them safely.

Inputs: one or more ROS 1 `.bag` files (the split files of one recording), or ROS 2 bag
directories and bare `.db3` / `.mcap` storage files. Message types come from the
definitions embedded in the bag (so custom types decode); ROS 2 bags without embedded
definitions fall back to the ROS 2 Humble type store.

Every failure inside rosbags — a bad header, a truncated chunk, an undecodable message —
becomes one `BagError` that names the file, so a corrupt bag is one clear line, never a
traceback.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from recorders.rosbag.errors import BagError

_ROS2_SUFFIXES = (".db3", ".mcap")


def _oneline(e: BaseException) -> str:
    text = re.sub(r"\s+", " ", str(e)).strip() or type(e).__name__
    return text[:240]


def bag_kind(path: Path) -> str:
    """"rosbag1" or "rosbag2" for one input path, or a BagError saying what it is not."""
    if not path.exists():
        raise BagError(path, "no such file or directory")
    if path.is_dir():
        if not (path / "metadata.yaml").exists():
            raise BagError(path, "not a ROS 2 bag directory (no metadata.yaml); "
                                 "give its .db3 or .mcap file instead")
        return "rosbag2"
    if path.stat().st_size == 0:
        raise BagError(path, "empty file")
    if path.suffix == ".bag":
        return "rosbag1"
    if path.suffix in _ROS2_SUFFIXES:
        return "rosbag2"
    raise BagError(path, "not a rosbag (expected a ROS 1 .bag file, a ROS 2 bag directory, "
                         "or a .db3 / .mcap storage file)")


@dataclass
class Bag:
    """An open recording: its connections grouped by topic, and guarded readers."""
    paths: tuple[Path, ...]
    kind: str                                  # "rosbag1" | "rosbag2"
    reader: AnyReader
    topics: dict[str, list[Connection]] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """How messages name the recording: its path, or the first of its files."""
        if len(self.paths) == 1:
            return str(self.paths[0])
        return f"{self.paths[0]} (+{len(self.paths) - 1} more)"

    @property
    def ros1(self) -> bool:
        return self.kind == "rosbag1"

    @property
    def start_ns(self) -> int:
        return int(self.reader.start_time)

    @property
    def end_ns(self) -> int:
        return int(self.reader.end_time)

    @property
    def message_count(self) -> int:
        return int(self.reader.message_count)

    def msgtype(self, topic: str) -> str:
        return self.topics[topic][0].msgtype

    def connections(self, topics: Sequence[str | None]) -> list[Connection]:
        return [c for t in topics if t is not None for c in self.topics.get(t, ())]

    def messages(self, connections: Sequence[Connection], start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
        """Messages of `connections` in log-time order; a damaged bag raises BagError."""
        if not connections:
            return
        it = self.reader.messages(connections=connections, start=start, stop=stop)
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except Exception as e:  # noqa: BLE001 - whatever rosbags raises on damaged data
                raise BagError(self.label, f"corrupt or truncated bag ({_oneline(e)})") from None
            yield item

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Decode one message with the bag's own type definitions; ValueError if it does not."""
        try:
            return self.reader.deserialize(raw, msgtype)
        except Exception as e:  # noqa: BLE001 - a damaged message, reported by the caller
            raise ValueError(f"{msgtype} does not decode ({_oneline(e)})") from None


def _check_inputs(paths: Sequence[Path]) -> str:
    if not paths:
        raise BagError("(no input)", "give at least one bag")
    kinds = {p: bag_kind(p) for p in paths}
    if len(set(kinds.values())) > 1:
        raise BagError(paths[0], "cannot mix ROS 1 .bag files and ROS 2 bags in one conversion")
    kind = next(iter(kinds.values()))
    if len(set(p.resolve() for p in paths)) != len(paths):
        raise BagError(paths[0], "the same input is given twice")
    return kind


def _hint(kind: str, e: BaseException) -> str:
    if kind == "rosbag1" and "index" in str(e).lower():
        return "; a bag whose recording was cut off has no index: `rosbag reindex` it first"
    return ""


def _probe(paths: Sequence[Path], typestore: Any) -> None:
    """Open each input alone to name the one that fails (only on the error path)."""
    for p in paths:
        try:
            with AnyReader([p], default_typestore=typestore):
                pass
        except Exception as e:  # noqa: BLE001 - rosbags raises many kinds for a bad file: each names the bag
            raise BagError(p, f"unreadable bag ({_oneline(e)}){_hint(bag_kind(p), e)}") from None


def _storage_files(path: Path) -> list[Path] | None:
    """The storage files of an uncompressed ROS 2 bag directory, from its metadata.yaml;
    None for bare files, compressed bags, or metadata we cannot read (rosbags' directory
    reader then handles them and words any error)."""
    if not path.is_dir():
        return None
    try:
        meta = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        if (meta.get("compression_mode") or "").lower() not in ("", "none"):
            return None
        files = [path / Path(str(f)).name for f in meta["relative_file_paths"]]
    except Exception:  # noqa: BLE001 - any trouble: leave it to rosbags
        return None
    if not files or not all(f.suffix in _ROS2_SUFFIXES and f.is_file() for f in files):
        return None
    return files


def _read_paths(kind: str, paths: Sequence[Path]) -> list[Path]:
    """What AnyReader opens. A ROS 2 directory is read through its storage files: rosbags'
    directory reader matches storage channels to metadata.yaml topics by QoS too, and yields
    nothing for a topic whose recorded QoS differ (older rosbag2 MCAP plugins left them empty)."""
    if kind != "rosbag2":
        return list(paths)
    out: list[Path] = []
    for p in paths:
        out.extend(_storage_files(p) or [p])
    return out


@contextmanager
def open_bag(paths: Sequence[str | Path]) -> Iterator[Bag]:
    """Open the inputs of one recording; BagError (one line, naming the file) on failure."""
    ps = tuple(Path(p) for p in paths)
    kind = _check_inputs(ps)
    typestore = get_typestore(Stores.ROS2_HUMBLE) if kind == "rosbag2" else None
    reader = AnyReader(_read_paths(kind, ps), default_typestore=typestore)
    try:
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises many kinds for a bad file: each names the bag
        if len(ps) > 1:
            _probe(ps, typestore)
        raise BagError(ps[0] if len(ps) == 1 else f"{ps[0]} (+{len(ps) - 1} more)",
                       f"unreadable bag ({_oneline(e)}){_hint(kind, e)}") from None
    try:
        bag = Bag(ps, kind, reader)
        for c in reader.connections:
            bag.topics.setdefault(c.topic, []).append(c)
        if reader.message_count == 0:
            raise BagError(bag.label, "empty bag: it holds no messages")
        yield bag
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - closing a damaged reader must not hide the real error
            pass


_HEADER = struct.Struct("<iII")       # sec, nanosec, frame_id length (after 4 bytes)
_HEADER_BE = struct.Struct(">iII")


def header_of(raw: bytes | memoryview, ros1: bool) -> tuple[int, str]:
    """(header.stamp in ns, header.frame_id) of a message that begins with a std_msgs/Header,
    read straight from its serialised bytes (images are not decoded to learn their stamp).

    ROS 1: seq u32 · sec u32 · nsec u32 · frame_id (u32 length, bytes). CDR: a 4-byte
    encapsulation header · sec i32 · nanosec u32 · frame_id (u32 length incl. NUL, bytes).
    """
    if len(raw) < 16:
        raise ValueError("message too short for a header")
    if ros1:
        fmt = _HEADER
    else:
        fmt = _HEADER if raw[1] == 1 else _HEADER_BE
    sec, nsec, n = fmt.unpack_from(raw, 4)
    if ros1:
        sec &= 0xFFFFFFFF
    if n > len(raw) - 16 or nsec >= 1_000_000_000:
        raise ValueError("malformed header")
    frame = bytes(raw[16:16 + n])
    if not ros1:
        frame = frame.rstrip(b"\x00")
    return sec * 1_000_000_000 + nsec, frame.decode("utf-8", "replace")
