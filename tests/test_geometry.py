import math

import numpy as np
import pytest

from panogenpp import geometry as G


def test_view_angles_follow_r2r_discretisation():
    h, e = G.view_angles(np.arange(36))
    assert np.allclose(np.degrees(h[:12]), np.arange(12) * 30)
    assert np.allclose(np.degrees(e[:12]), -30) and np.allclose(np.degrees(e[12:24]), 0)
    assert np.allclose(np.degrees(e[24:]), 30)
    assert np.allclose(h[12:24], h[:12]) and np.allclose(h[24:], h[:12])


@pytest.mark.parametrize("ix", [0, 12, 24])
def test_views_0_12_24_look_along_world_plus_y(ix):
    h, e = G.view_angles(ix)
    f, r, u = G.camera_basis(float(h), float(e))
    assert f[0] == pytest.approx(0, abs=1e-12) and f[1] > 0.8
    assert np.allclose(r, [1, 0, 0])  # heading 0: right is +x


def test_index_order_turns_right():
    # heading 90 degrees (view 15) looks along +x: turning right from +y
    f, _, _ = G.camera_basis(*map(float, G.view_angles(15)))
    assert np.allclose(f, [1, 0, 0], atol=1e-12)


def test_perspective_pixel_formula_hand_computed():
    # 4x2 image, vfov 90: t = 1, aspect 2. Pixel (c=3, r=0): x = (2*3.5/4-1)*2 = 1.5, y = 1-2*0.5/2 = 0.5
    d = G.perspective_rays(0.0, 0.0, 4, 2, math.radians(90))
    assert d.shape == (2, 4, 3)
    assert np.allclose(d[0, 3], [1.5, 1.0, 0.5])
    assert np.allclose(d[1, 0], [-1.5, 1.0, -0.5])


def test_elevation_up_is_positive():
    f, _, u = G.camera_basis(0.0, math.radians(30))
    assert f[2] == pytest.approx(0.5) and u[2] == pytest.approx(math.cos(math.radians(30)))


def test_face_axes_form_the_dice_layout():
    fwd = G.FACE_AXES[:, 0]
    right = G.FACE_AXES[:, 1]
    # faces 1 -> 2 -> 3 -> 4 turn right: each face's right axis is the next face's forward
    for a, b in ((1, 2), (2, 3), (3, 4), (4, 1)):
        assert np.array_equal(right[a], fwd[b])
    # face 0 is attached to the top edge of face 1, face 5 to its bottom edge
    top_of_1 = fwd[1] - G.FACE_AXES[1, 2]
    assert np.allclose(top_of_1, fwd[0] + G.FACE_AXES[0, 2])
    bottom_of_1 = fwd[1] + G.FACE_AXES[1, 2]
    assert np.allclose(bottom_of_1, fwd[5] - G.FACE_AXES[5, 2])
    for f in range(6):  # every face is an upright, unmirrored (right-handed) camera
        assert np.allclose(np.cross(G.FACE_AXES[f, 1], G.FACE_AXES[f, 2]), G.FACE_AXES[f, 0])


def test_cube_lookup_inverts_face_rays():
    for f in range(6):
        d = G.face_rays(f, 8)
        face, u, v = G.cube_lookup(d)
        assert np.all(face == f)
        centres = 2 * (np.arange(8) + 0.5) / 8 - 1
        assert np.allclose(u, centres[None, :]) and np.allclose(v, centres[:, None])


def test_level_skybox_rotation_points_face_3_at_yaw():
    yaw = math.radians(40)
    R = G.level_skybox_rotation(yaw)
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1)
    f3 = R @ G.FACE_AXES[3, 0]
    h, e = G.heading_elevation(f3)
    assert h == pytest.approx(yaw) and e == pytest.approx(0)
    assert np.allclose(R @ G.FACE_AXES[0, 0], [0, 0, 1])  # face 0 is up


def test_tilt_rotation_is_small_rotation():
    T = G.tilt_rotation(math.radians(1), 0.3)
    assert np.allclose(T @ T.T, np.eye(3))
    assert math.degrees(math.acos(T[2, 2])) == pytest.approx(1)
