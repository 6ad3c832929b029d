"""Image encodings of the log: the PNG bytes a model sees, and depth in the contract's units.

One encoder for every source (simulator, synthetic episodes, rosbag conversion), since
"what the model saw is what is logged" rests on these bytes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from owmm_logs.contract import RGB_FORMATS

PNG_LEVEL = 3   # zlib level: lossless either way; 3 is about as fast as 1 on camera frames
JPEG_QUALITY = 90

# OpenCV is imported inside each function, on first use: readers that pass image bytes
# through (the viewer) never pay for loading it.


def encode_png(pixels: np.ndarray, rgb: bool = True, level: int = PNG_LEVEL) -> bytes:
    """PNG bytes of an H×W×3 uint8 image (RGB, or BGR with `rgb=False`) or an H×W grey one,
    at zlib `level`."""
    import cv2
    if rgb and pixels.ndim == 3:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", pixels, [cv2.IMWRITE_PNG_COMPRESSION, level])
    if not ok:  # pragma: no cover - opencv fails only on impossible shapes
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def encode_rgb(pixels: np.ndarray, fmt: str = "png") -> bytes:
    """An H×W×3 uint8 RGB image in `fmt` (one of `RGB_FORMATS`); deterministic for one
    OpenCV build."""
    if fmt == "png":
        return encode_png(pixels)
    if fmt != "jpeg":
        raise ValueError(f"image format must be one of {', '.join(RGB_FORMATS)}, not {fmt!r}")
    import cv2
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY, cv2.IMWRITE_JPEG_OPTIMIZE, 1])
    if not ok:  # pragma: no cover - opencv fails only on impossible shapes
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def decode_image(data: bytes, what: str = "image") -> np.ndarray:
    """PNG/JPEG bytes → H×W×3 uint8 RGB."""
    import cv2
    arr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise ValueError(f"{what} does not decode as an image")
    return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)


def depth_to_mm(depth_m: np.ndarray) -> npt.NDArray[np.uint16]:
    """16UC1 millimetres (rounded), as a real Fetch publishes; 0 where invalid or beyond 65 m."""
    d = np.nan_to_num(np.asarray(depth_m), nan=0.0, posinf=0.0, neginf=0.0)
    mm: npt.NDArray[np.floating[Any]] = np.rint(d * 1000.0)   # float32 or float64, as `depth_m`
    mm[(mm <= 0) | (mm > 65535)] = 0
    return mm.astype(np.uint16)
