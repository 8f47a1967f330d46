import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swim import camera as C


def _rotation(rx, ry, rz):
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


angles = st.floats(-3.1, 3.1)


@settings(max_examples=60, deadline=None)
@given(
    rx=angles, ry=angles, rz=angles,
    t=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    fov=st.floats(30, 100),
    size=st.sampled_from([(64, 64), (128, 128), (456, 256)]),
    u=st.lists(st.floats(0, 1), min_size=5, max_size=5),
    v=st.lists(st.floats(0, 1), min_size=5, max_size=5),
    d=st.lists(st.floats(0.05, 5), min_size=5, max_size=5),
)
def test_pixel_depth_round_trip(rx, ry, rz, t, fov, size, u, v, d):
    intr = C.Intrinsics.from_fovy(fov, *size)
    extr = C.Extrinsics.from_rt(_rotation(rx, ry, rz), t)
    uv = np.stack([u, v], axis=-1)
    pts = C.deproject(uv, np.array(d), intr, extr)
    uv2, d2 = C.project(pts, intr, extr)
    np.testing.assert_allclose(uv2, uv, atol=1e-9)
    np.testing.assert_allclose(d2, d, rtol=1e-9)


def test_centre_pixel_lies_on_the_optical_axis():
    intr = C.Intrinsics.from_fovy(60, 64, 48)
    p = C.deproject(np.array([0.5, 0.5]), np.array(2.0), intr)
    np.testing.assert_allclose(p, [0, 0, 2.0])
    # right of centre is +x, below centre is +y (OpenCV convention)
    q = C.deproject(np.array([0.75, 0.75]), np.array(1.0), intr)
    assert q[0] > 0 and q[1] > 0


def test_batched_shapes_and_pixel_index():
    intr = C.Intrinsics(50, 50, 32, 32, 64, 64)
    pts = C.deproject(np.full((4, 3, 2), 0.5), np.ones((4, 3)), intr)
    assert pts.shape == (4, 3, 3)
    row, col = C.pixel_index(np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.25]]), intr)
    assert row.tolist() == [0, 63, 16] and col.tolist() == [0, 63, 32]


def test_behind_camera_and_bad_parameters():
    intr = C.Intrinsics.from_fovy(45, 64, 64)
    with pytest.raises(C.CameraError, match="behind"):
        C.project(np.array([[0, 0, -1.0]]), intr)
    with pytest.raises(C.CameraError, match="focal"):
        C.Intrinsics(0, 1, 0, 0, 1, 1)
    with pytest.raises(C.CameraError, match="rotation"):
        C.Extrinsics(np.diag([1.0, 1.0, 2.0, 1.0]))


def test_array_forms_round_trip():
    intr = C.Intrinsics.from_fovy(45, 128, 96)
    assert C.Intrinsics.from_array(intr.to_array()) == intr
    assert intr.scaled(64, 48).fx == pytest.approx(intr.fx / 2)
    extr = C.Extrinsics.from_rt(_rotation(0.1, 0.2, 0.3), [1, 2, 3])
    np.testing.assert_allclose(extr.T_cam_base @ extr.T_base_cam, np.eye(4), atol=1e-12)
