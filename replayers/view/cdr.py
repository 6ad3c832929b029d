"""Zero-copy views into the CDR bytes of the two image messages of the contract.

A view passes image bytes through untouched, so decoding a whole message (which copies
its pixel array) only to hand the same bytes on is wasted work: a 512² episode carries
over a megabyte of image bytes per step. These functions read just the header fields and
return a `memoryview` of the pixel bytes inside the message; they return None for anything
they do not recognise (big-endian CDR, a truncated message), and callers then decode the
message the ordinary way (`owmm_logs.rosmsg`).

Layout (ROS 2 CDR, little-endian, alignment relative to the byte after the 4-byte
encapsulation header): std_msgs/Header (int32 sec, uint32 nanosec, string frame_id), then
CompressedImage: string format, uint8[] data; Image: uint32 height, uint32 width, string
encoding, uint8 is_bigendian, uint32 step, uint8[] data. Strings are a uint32 length
(including the NUL) and the bytes; arrays a uint32 count and the elements.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from owmm_logs.cdr_decode import CDR_LE, CdrReader, compressed_image_fields, image_fields


@dataclass(frozen=True)
class ImageBytes:
    stamp_ns: int
    frame_id: str
    data: memoryview          # the encoded (CompressedImage) or raw (Image) pixel bytes
    format: str = ""          # CompressedImage
    height: int = 0           # Image
    width: int = 0
    encoding: str = ""
    bigendian: bool = False
    step: int = 0


def _read(data: bytes | memoryview, body: Callable[[CdrReader, int, str], ImageBytes]) -> ImageBytes | None:
    """Run `body` on a little-endian CDR message after its header; None if it is not one."""
    buf = memoryview(data).cast("B")
    if bytes(buf[:2]) != CDR_LE:
        return None
    try:
        c = CdrReader(buf)
        sec, nsec = c.time()
        return body(c, sec * 1_000_000_000 + nsec, c.string())
    except (ValueError, struct.error, IndexError, UnicodeDecodeError):
        return None


def compressed_image(data: bytes | memoryview) -> ImageBytes | None:
    """A sensor_msgs/msg/CompressedImage's stamp, frame, format and encoded bytes."""
    def body(c: CdrReader, stamp: int, frame: str) -> ImageBytes:
        fmt, blob = compressed_image_fields(c)
        return ImageBytes(stamp, frame, blob, format=fmt)
    return _read(data, body)


def image(data: bytes | memoryview) -> ImageBytes | None:
    """A sensor_msgs/msg/Image's stamp, frame, geometry, encoding and pixel bytes."""
    def body(c: CdrReader, stamp: int, frame: str) -> ImageBytes:
        height, width, encoding, big, step, blob = image_fields(c)
        return ImageBytes(stamp, frame, blob, height=height, width=width, encoding=encoding,
                          bigendian=bool(big), step=step)
    return _read(data, body)
