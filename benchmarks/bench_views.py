"""Slicing throughput and accuracy: panogenpp's Slicer against py360convert, same input and output.

One core, 640x480 views at 60 degrees from 1024x1024 skybox faces of a world viewpoint with a
level pose (py360convert cannot apply Matterport3D's tilt). py360convert has no cube -> perspective
function, so its path is c2e (faces -> 4096x2048 equirect) then e2p per view. Accuracy: PSNR of
both against the world renderer's direct (2x supersampled) render of the same views.

Run: OMP_NUM_THREADS=1 python benchmarks/bench_views.py   (pip install -r benchmarks/requirements.txt)
"""
import math
import time

import numpy as np
import py360convert

from panogenpp import geometry as G
from panogenpp.views import Slicer
from panogenpp.world.layout import generate_house
from panogenpp.world.render import Renderer

W, H, VFOV, S = 640, 480, 60.0, 1024
CHECK = (3, 12, 17, 29)  # views compared for accuracy (down, horizon, horizon, up)


def psnr(a, b):
    return 10 * np.log10(255 ** 2 / np.mean((a.astype(float) - b.astype(float)) ** 2))


def main():
    house = generate_house(0, "train", 0, "warm",
                           {"viewpoints": [12, 24], "two_floor_prob": 0.0, "room_finishes": False})
    vp = 3
    yaw = 0.7
    house.viewpoints[vp].rotation = G.level_skybox_rotation(yaw)
    r = Renderer(house)
    faces = np.stack(r.skybox(vp, S))
    direct = {}
    for ix in CHECK:
        he, el = G.view_angles(ix)
        direct[ix], _, _ = r.perspective(vp, float(he), float(el), W, H, math.radians(VFOV), supersample=2)

    t = time.perf_counter()
    slicer = Slicer(W, H, VFOV)  # once per job: the 36 views' ray directions
    t_init = time.perf_counter() - t
    t_ours = 1e9
    for _ in range(3):  # per viewpoint: rotate the rays, look up and sample the faces
        t = time.perf_counter()
        ours = slicer.from_cube(faces, house.viewpoints[vp].rotation)
        t_ours = min(t_ours, time.perf_counter() - t)

    # py360convert's cube list order is F R B L U D; our face 3 looks at heading `yaw`, and its
    # up/down faces are ours turned by 180 degrees (found by best PSNR over all 16 turns)
    cube = [faces[3], faces[4], faces[1], faces[2], np.rot90(faces[0], 2), np.rot90(faces[5], 2)]
    hfov = math.degrees(2 * math.atan(math.tan(math.radians(VFOV) / 2) * W / H))
    t = time.perf_counter()
    equi = py360convert.c2e(cube, h=2 * S, w=4 * S, mode="bilinear", cube_format="list")
    theirs = []
    for ix in range(36):
        he, el = G.view_angles(ix)
        u = (math.degrees(float(he) - yaw) + 180) % 360 - 180
        theirs.append(py360convert.e2p(equi, (hfov, VFOV), u, math.degrees(float(el)), (H, W), mode="bilinear"))
    t_theirs = time.perf_counter() - t

    p_ours = [psnr(ours[ix], direct[ix]) for ix in CHECK]
    p_theirs = [psnr(theirs[ix], direct[ix]) for ix in CHECK]
    print(f"panogenpp Slicer: {t_ours:.2f} s per viewpoint (36 views) = {36 / t_ours:.1f} views/s, "
          f"plus {t_init:.2f} s once per job; PSNR {np.round(p_ours, 1)}")
    print(f"py360convert c2e+e2p: {t_theirs:.2f} s = {36 / t_theirs:.1f} views/s; PSNR {np.round(p_theirs, 1)}")
    print(f"speed-up per viewpoint {t_theirs / t_ours:.1f}x (first viewpoint of a job, init included: "
          f"{t_theirs / (t_ours + t_init):.1f}x); mean PSNR {np.mean(p_ours):.1f} vs {np.mean(p_theirs):.1f} dB")


if __name__ == "__main__":
    main()
