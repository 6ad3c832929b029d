"""Property tests of the geometry and the tf buffer: quaternion ↔ matrix round trips,
interpolation end points, and look-ups against a plain chain of matrix products."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from owmm_logs.geometry import (
    Transform,
    invert,
    make_transform,
    matrix_to_quat,
    quat_to_matrix,
)
from owmm_logs.tf import TfBuffer, interpolate

unit = st.floats(-1.0, 1.0, allow_nan=False)
quaternions = st.tuples(unit, unit, unit, unit).filter(lambda q: math.sqrt(sum(v * v for v in q)) > 0.1)
translations = st.tuples(*(st.floats(-50.0, 50.0, allow_nan=False),) * 3)
poses = st.builds(make_transform, translations, quaternions)


def _normalised(q: tuple[float, ...]) -> np.ndarray:
    v = np.array(q, dtype=float)
    return v / np.linalg.norm(v)


@settings(max_examples=200, deadline=None)
@given(quaternions)
def test_a_quaternion_survives_the_matrix_and_back_up_to_sign(q: tuple[float, float, float, float]) -> None:
    r = quat_to_matrix(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and math.isclose(np.linalg.det(r), 1.0, abs_tol=1e-9)
    back = np.array(matrix_to_quat(r))
    assert back[3] >= 0.0
    expected = _normalised(q)
    assert np.allclose(back, expected, atol=1e-7) or np.allclose(back, -expected, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_a_rotation_matrix_survives_the_quaternion_and_back(t: np.ndarray) -> None:
    assert np.allclose(quat_to_matrix(matrix_to_quat(t[:3, :3])), t[:3, :3], atol=1e-9)
    assert np.allclose(invert(t) @ t, np.eye(4), atol=1e-9)
    assert np.allclose(t @ invert(t), np.eye(4), atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(poses, poses)
def test_interpolation_starts_and_ends_at_its_poses(t0: np.ndarray, t1: np.ndarray) -> None:
    assert np.allclose(interpolate(t0, t1, 0.0), t0, atol=1e-7)
    assert np.allclose(interpolate(t0, t1, 1.0), t1, atol=1e-7)
    mid = interpolate(t0, t1, 0.5)
    assert np.allclose(mid[:3, 3], (t0[:3, 3] + t1[:3, 3]) / 2, atol=1e-9)
    r = mid[:3, :3]
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)


@st.composite
def chains(draw: st.DrawFn) -> tuple[list[str], list[np.ndarray], list[bool]]:
    """Frames f0 → f1 → … → fn, the transform T_{i-1,i} of each edge, and whether it is static."""
    n = draw(st.integers(1, 6))
    frames = [f"f{i}" for i in range(n + 1)]
    edges = [draw(poses) for _ in range(n)]
    static = [draw(st.booleans()) for _ in range(n)]
    return frames, edges, static


def _chain_product(edges: list[np.ndarray], i: int, j: int) -> np.ndarray:
    """T_{f_i, f_j} for i ≤ j: the product of the edge matrices between them."""
    out = np.eye(4)
    for t in edges[i:j]:
        out = out @ t
    return out


@settings(max_examples=150, deadline=None)
@given(chains(), st.data())
def test_a_lookup_is_the_product_of_the_chain(chain: tuple[list[str], list[np.ndarray], list[bool]],
                                              data: st.DataObject) -> None:
    frames, edges, static = chain
    buf = TfBuffer()
    for k, (t, is_static) in enumerate(zip(edges, static, strict=True)):
        buf.add(1_000, Transform(frames[k], frames[k + 1], t), static=is_static)
    i = data.draw(st.integers(0, len(frames) - 1))
    j = data.draw(st.integers(0, len(frames) - 1))
    got = buf.lookup(frames[i], frames[j], 1_000)
    expected = _chain_product(edges, i, j) if i <= j else invert(_chain_product(edges, j, i))
    assert got is not None
    scale = max(1.0, float(np.abs(expected).max()))
    assert np.allclose(got, expected, atol=1e-7 * scale)
    assert buf.lookup(frames[i], "elsewhere", 1_000) is None


@settings(max_examples=100, deadline=None)
@given(poses, poses, st.integers(1, 10**9), st.integers(1, 10**9))
def test_a_dynamic_edge_is_its_samples_at_their_stamps_and_clamped_outside(
        t0: np.ndarray, t1: np.ndarray, s0: int, gap: int) -> None:
    s1 = s0 + gap
    buf = TfBuffer()
    buf.add(s0, Transform("map", "base", t0))
    buf.add(s1, Transform("map", "base", t1))
    for stamp, want in ((s0, t0), (s1, t1), (s0 - 5, t0), (s1 + 5, t1)):
        got = buf.lookup("map", "base", stamp)
        assert got is not None and np.allclose(got, want, atol=1e-9)
    mid = buf.lookup("map", "base", s0 + gap // 2)
    assert mid is not None
    a = (gap // 2) / gap
    assert np.allclose(mid, interpolate(t0, t1, a), atol=1e-9)
