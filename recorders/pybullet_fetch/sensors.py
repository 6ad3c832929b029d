"""The head camera: RGB, metric depth and segmentation from PyBullet.

The renderer is chosen by measurement (bench/bench_sim.py times both on the same frames,
wall and CPU): PyBullet's EGL plugin (``eglRenderer``) on a GPU render device beats its CPU
TinyRenderer (``ER_TINY_RENDERER``) at every size. Without one, EGL runs on Mesa's software
rasteriser (llvmpipe), whose cost per frame is mostly fixed: at 512² it takes less CPU than
TinyRenderer (≈ 93 against 156 ms on this 2-core host, 41–45 against 59–62 ms wall when it
was quiet) but at 160² more (≈ 44 against 18 ms); they cross near 300². Speed is not the
only measure, though: the benchmark-validity protocol (tests/test_benchmark_validity.py) is
met on TinyRenderer's episodes, while on llvmpipe's the centre baseline's receptacle
grounding came out 0.823 against its bar of 0.82. So ``renderer="auto"`` loads the EGL
plugin only on a GPU render device, and keeps TinyRenderer otherwise (and when bodies exist
already, or the plugin does not load); software EGL is there to ask for. Choose explicitly
with ``renderer="tiny"`` / ``"egl"`` or the ``OWMM_SIM_RENDERER`` variable. The two give
slightly different pixels (and so different episodes), so the one used is part of a log's
provenance (the episode record's ``renderer``); one machine and one renderer always give
the same pixels.
The EGL renderer only draws bodies loaded after its plugin, so create the camera before the
scene (`Sim` does).

Conventions (ROS): the camera pose is the optical frame (x right, y down, z forward) in the
map; depth is float32 metres of z along the optical axis, 0 where nothing was hit (or beyond
`far`); segmentation holds the PyBullet body id per pixel, -1 for background. The projection
is built from the pinhole intrinsics, so a pixel centre (u, v) = (col + 0.5, row + 0.5) with
depth z back-projects to ``T_map_optical · (z (u − cx)/fx, z (v − cy)/fy, z)``.
"""

from __future__ import annotations

import glob
import importlib.util
import os
from dataclasses import dataclass

import numpy as np
import pybullet as p

from owmm_logs.geometry import Intrinsics, invert
from recorders.choices import RENDERERS, spoken

from .quiet import quiet_fds

DEFAULT_WIDTH = 512
DEFAULT_HEIGHT = 512
DEFAULT_HFOV_DEG = 90.0
DEFAULT_NEAR = 0.05      # m
DEFAULT_FAR = 20.0       # m

#: The light of a camera no scene has set one for.
DEFAULT_LIGHT = {"lightDirection": (0.4, -0.3, 1.0), "lightColor": (1.0, 1.0, 1.0), "lightAmbientCoeff": 0.65,
                 "lightDiffuseCoeff": 0.45, "lightSpecularCoeff": 0.05}

# OpenGL camera (x right, y up, z backward) in the ROS optical frame (x right, y down, z fwd).
_T_OPTICAL_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class CameraImage:
    rgb: np.ndarray      # uint8 H×W×3
    depth: np.ndarray    # float32 H×W, metres, 0 = invalid
    seg: np.ndarray      # int32 H×W, body id, -1 = background


def projection_matrix(k: Intrinsics, near: float, far: float) -> np.ndarray:
    """The OpenGL projection (4×4, row-major) equivalent to pinhole intrinsics `k`."""
    w, h = float(k.width), float(k.height)
    return np.array([
        [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
        [0.0, 2 * k.fy / h, 2 * k.cy / h - 1, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])


def view_matrix(t_world_optical: np.ndarray) -> np.ndarray:
    """The OpenGL view matrix (4×4, row-major) of a camera whose optical frame is at
    `t_world_optical`."""
    return invert(np.asarray(t_world_optical, float) @ _T_OPTICAL_GL)


def depth_from_buffer(zbuf: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth-buffer values in [0, 1] → metric z depth (float32); far plane → 0."""
    z = np.asarray(zbuf, dtype=np.float64)
    depth = far * near / (far - (far - near) * z)
    depth[(z >= 1.0 - 1e-7) | (depth >= far * (1 - 1e-6))] = 0.0
    return depth.astype(np.float32)


def _gpu_render_device() -> bool:
    return bool(glob.glob("/dev/nvidia[0-9]*") or glob.glob("/dev/dri/renderD*"))




_egl_tried = False


def egl_tried() -> bool:
    """Whether this process has tried to load the EGL renderer (its library, its threads
    and its GL state may then live here: a forked child must not inherit them)."""
    return _egl_tried


def _try_load_egl(client: int) -> bool:
    global _egl_tried
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or not spec.origin:
        return False
    _egl_tried = True
    try:
        with quiet_fds():
            pid = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    except Exception:   # noqa: BLE001 - any failure means: no EGL
        return False
    return pid >= 0


def renderer_choice(renderer: str = "auto") -> str:
    """The renderer asked for: ``OWMM_SIM_RENDERER`` when set, else `renderer`; one of
    `recorders.choices.RENDERERS` (ValueError otherwise)."""
    choice = (os.environ.get("OWMM_SIM_RENDERER") or renderer or "auto").lower()
    if choice not in RENDERERS:
        raise ValueError(f"renderer must be {spoken(RENDERERS)}, not {choice!r}")
    return choice


class HeadCamera:
    """Renders the view of an optical-frame pose with fixed intrinsics."""

    def __init__(self, client: int, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 hfov_deg: float = DEFAULT_HFOV_DEG, near: float = DEFAULT_NEAR,
                 far: float = DEFAULT_FAR, renderer: str = "auto", shadows: bool = False) -> None:
        self.client = client
        self.intrinsics = Intrinsics.from_fov(int(width), int(height), float(hfov_deg))
        self.near, self.far = float(near), float(far)
        self.shadows = bool(shadows)
        self._proj = projection_matrix(self.intrinsics, self.near, self.far).T.reshape(-1).tolist()
        choice = renderer_choice(renderer)
        use_egl = False
        # the EGL renderer only draws bodies loaded after the plugin: create the camera first
        empty = p.getNumBodies(physicsClientId=client) == 0
        if choice == "egl" and not empty:
            raise ValueError("with renderer='egl' create the HeadCamera before loading any body")
        if choice == "egl" or (choice == "auto" and empty and _gpu_render_device()):
            use_egl = _try_load_egl(client)
        self.renderer = "egl" if use_egl else "tiny"
        self._renderer_flag = p.ER_BULLET_HARDWARE_OPENGL if use_egl else p.ER_TINY_RENDERER
        self.light = DEFAULT_LIGHT

    def set_light(self, direction: tuple[float, float, float], colour: tuple[float, float, float],
                  ambient: float, diffuse: float, specular: float) -> None:
        """The light frames are drawn with (a scene's, `scenes.Lighting`)."""
        self.light = {"lightDirection": tuple(direction), "lightColor": tuple(colour),
                      "lightAmbientCoeff": float(ambient), "lightDiffuseCoeff": float(diffuse),
                      "lightSpecularCoeff": float(specular)}

    @property
    def width(self) -> int:
        return self.intrinsics.width

    @property
    def height(self) -> int:
        return self.intrinsics.height

    def render(self, t_world_optical: np.ndarray, segmentation: bool = True) -> CameraImage:
        """RGB, depth and segmentation of the view from `t_world_optical`."""
        w, h = self.width, self.height
        view = view_matrix(t_world_optical).T.reshape(-1).tolist()
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        kwargs = dict(viewMatrix=view, projectionMatrix=self._proj, renderer=self._renderer_flag,
                      shadow=1 if self.shadows else 0, **self.light, flags=flags, physicsClientId=self.client)
        if self.renderer == "egl":
            with quiet_fds():   # the plugin prints GL strings on its first frame
                _, _, rgba, zbuf, seg = p.getCameraImage(w, h, **kwargs)
        else:
            _, _, rgba, zbuf, seg = p.getCameraImage(w, h, **kwargs)
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3])
        depth = depth_from_buffer(np.asarray(zbuf, dtype=np.float32).reshape(h, w), self.near, self.far)
        if segmentation:
            seg_arr = np.asarray(seg, dtype=np.int32).reshape(h, w)
        else:
            seg_arr = np.full((h, w), -1, dtype=np.int32)
        return CameraImage(rgb, depth, seg_arr)
