"""Camera and skybox conventions of Matterport3D and its simulator (see docs/FORMATS.md).

World frame: z up, metres. Heading 0 looks along world +y and increases turning right
(toward +x); positive elevation looks up. The skybox frame is x right, y down, z forward
("facing skybox 3"); the upper 3x3 of a viewpoint's pose maps it to the world.
"""

from __future__ import annotations

import math

import numpy as np

# (forward, right, down) of each skybox face, in the skybox frame.
FACE_AXES = np.array(
    [
        [[0, -1, 0], [-1, 0, 0], [0, 0, -1]],  # 0: up
        [[0, 0, -1], [-1, 0, 0], [0, 1, 0]],  # 1
        [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],  # 2
        [[0, 0, 1], [1, 0, 0], [0, 1, 0]],  # 3
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]],  # 4
        [[0, 1, 0], [-1, 0, 0], [0, 0, 1]],  # 5: down
    ],
    dtype=np.float64,
)

# R2R discretisation: 12 headings x 3 elevations, 30 degrees apart.
N_VIEWS = 36


def view_angles(ix: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading and elevation (radians) of view index 0..35."""
    ix = np.asarray(ix)
    return np.radians((ix % 12) * 30.0), np.radians((ix // 12 - 1) * 30.0)


def camera_basis(heading: float, elevation: float) -> np.ndarray:
    """Rows: forward, right, up of the simulator camera, in world coordinates."""
    sh, ch, se, ce = math.sin(heading), math.cos(heading), math.sin(elevation), math.cos(elevation)
    return np.array(
        [
            [sh * ce, ch * ce, se],
            [ch, -sh, 0.0],
            [-sh * se, -ch * se, ce],
        ]
    )


def perspective_rays(
    heading: float, elevation: float, width: int, height: int, vfov: float
) -> np.ndarray:
    """World ray directions (H, W, 3), not normalised, of the simulator's pinhole camera.

    vfov is in radians. Pixel centres: x = (2(c+0.5)/W - 1)(W/H)t, y = (1 - 2(r+0.5)/H)t.
    """
    t = math.tan(vfov / 2)
    x = (2 * (np.arange(width) + 0.5) / width - 1) * (width / height) * t
    y = (1 - 2 * (np.arange(height) + 0.5) / height) * t
    f, r, u = camera_basis(heading, elevation)
    return f + x[None, :, None] * r + y[:, None, None] * u


def face_rays(face: int, size: int) -> np.ndarray:
    """Skybox-frame ray directions (size, size, 3) of one face's pixel centres."""
    fwd, right, down = FACE_AXES[face]
    uv = 2 * (np.arange(size) + 0.5) / size - 1
    return fwd + uv[None, :, None] * right + uv[:, None, None] * down


def cube_lookup(dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skybox-frame directions (..., 3) -> (face index, u, v) with u, v in [-1, 1]."""
    dirs = np.asarray(dirs, dtype=np.float64)
    # dot with each face's forward axis; the face whose forward is most aligned wins
    fwd_dot = dirs @ FACE_AXES[:, 0].T  # (..., 6)
    face = np.argmax(fwd_dot, axis=-1)
    axes = FACE_AXES[face]  # (..., 3, 3)
    f = np.einsum("...k,...k->...", dirs, axes[..., 0, :])
    u = np.einsum("...k,...k->...", dirs, axes[..., 1, :]) / f
    v = np.einsum("...k,...k->...", dirs, axes[..., 2, :]) / f
    return face, u, v


def heading_elevation(vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World direction(s) -> simulator heading in [0, 2pi) and elevation (radians)."""
    vec = np.asarray(vec, dtype=np.float64)
    heading = np.mod(np.arctan2(vec[..., 0], vec[..., 1]), 2 * np.pi)
    elevation = np.arctan2(vec[..., 2], np.hypot(vec[..., 0], vec[..., 1]))
    return heading, elevation


def level_skybox_rotation(yaw: float) -> np.ndarray:
    """Pose rotation of an untilted skybox whose face 3 looks at simulator heading `yaw`.

    Columns map the skybox frame's x (right), y (down), z (forward) into the world.
    """
    f, r, u = camera_basis(yaw, 0.0)
    return np.stack([r, -u, f], axis=1)


def tilt_rotation(angle: float, axis_angle: float) -> np.ndarray:
    """Rotation by `angle` about the horizontal world axis at compass angle `axis_angle`."""
    k = np.array([math.sin(axis_angle), math.cos(axis_angle), 0.0])
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


# Equirectangular panoramas: the centre column looks "forward", columns turn right, row 0 is
# straight up. For stitched panoramas the basis is the world (forward = heading 0 = +y); for
# equirect inputs it is the skybox frame (forward = face 3 = +z), so the pose applies as usual.
WORLD_BASIS = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # forward, right, up
SKYBOX_BASIS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def equirect_rays(width: int, height: int, basis: np.ndarray = WORLD_BASIS) -> np.ndarray:
    """Unit directions (H, W, 3) of equirect pixel centres: longitude -pi..pi, latitude pi/2..-pi/2."""
    lon = (np.arange(width) + 0.5) / width * 2 * np.pi - np.pi
    lat = np.pi / 2 - (np.arange(height) + 0.5) / height * np.pi
    lon, lat = np.meshgrid(lon, lat)
    f, r, u = basis
    return (np.cos(lat) * np.cos(lon))[..., None] * f + (np.cos(lat) * np.sin(lon))[..., None] * r \
        + np.sin(lat)[..., None] * u


def equirect_pixel(dirs: np.ndarray, width: int, height: int, basis: np.ndarray = WORLD_BASIS):
    """Directions (..., 3) -> continuous (col, row) in an equirect image (pixel centres at +0.5)."""
    f, r, u = basis
    lon = np.arctan2(dirs @ r, dirs @ f)
    lat = np.arctan2(dirs @ u, np.hypot(dirs @ r, dirs @ f))
    return (lon + np.pi) / (2 * np.pi) * width, (np.pi / 2 - lat) / np.pi * height


def project_to_view(dirs: np.ndarray, heading: float, elevation: float, width: int, height: int,
                    vfov: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World directions (N, 3) -> normalised image coordinates (xn, yn) of a simulator camera
    (both in [-1, 1] inside the image; xn right, yn up) and whether each lands in the image."""
    f, r, u = camera_basis(heading, elevation)
    t = math.tan(vfov / 2)
    z = dirs @ f
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    xn = np.where(front, (dirs @ r) / zs / (width / height * t), 9.0)
    yn = np.where(front, (dirs @ u) / zs / t, 9.0)
    return xn, yn, (np.abs(xn) <= 1) & (np.abs(yn) <= 1)


def normalised_to_pixel(xn: np.ndarray, yn: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(xn, yn) of project_to_view -> (col, row) pixel coordinates, pixel centres at integers."""
    return (xn + 1) / 2 * width - 0.5, (1 - yn) / 2 * height - 0.5
