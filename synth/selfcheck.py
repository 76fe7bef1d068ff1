"""``python -m synth.selfcheck [--seed S] [--frames N]``: does the rendered camera agree with the geometry the labels
are computed from? One JSON line per frame, for ``tests/synth`` (which cannot import MuJoCo):

* ``table_error_m`` — over pixels that see the table, the 95th percentile of |rendered z − z of the pixel's ray
  meeting the plane z = 0|, with the frame's own intrinsics and pose (a camera half a pixel off its ``cx`` misses
  by ~0.5 mm at 1 m and 30° of tilt; a right one by float32 rounding);
* ``table_fraction`` — the share of pixels within 5 mm of that plane (the rest see objects);
* ``hidden_surface_fraction`` — of points sampled on the objects' surfaces in world that face the camera (within
  60° of it), the share whose pixel's rendered z lies more than 3 mm *beyond* them: impossible for a surface
  where the renderer drew it, but for the rounding to a pixel at silhouettes (measured: 0–1 %; with ``cx`` one
  pixel off 1–4 %, two pixels 3–13 %);
* ``intrinsics``, ``size``, ``preset`` of the frame.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from synth.frame import FrameEngine
from synth.settings import EngineSettings


def check_frame(engine: FrameEngine, index: int) -> dict[str, object]:
    """Frame ``index``'s first attempt, measured (see the module docstring)."""
    scene = engine.scene(index, 0)
    camera = scene.camera
    _, z = engine.renderer.render(scene.model, scene.data, camera.width, camera.height)
    rows, cols = np.mgrid[0 : camera.height, 0 : camera.width]
    rays = np.stack([(cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy, np.ones(z.shape)], axis=-1)
    world_rays = rays @ camera.rotation.T  # each pixel's ray in world, per unit of camera z
    plane_z = -camera.position[2] / world_rays[..., 2]  # the camera z at which it meets the table
    error = np.abs(z - plane_z)
    table = np.isfinite(error) & (error < 0.005)
    rng = np.random.default_rng(index)
    samples = [m.sample_surface(rng, 2000) for m in scene.surfaces]
    points, normals = np.concatenate([p for p, _ in samples]), np.concatenate([n for _, n in samples])
    view = points - camera.position
    facing = np.einsum("nk,nk->n", normals, view) < -0.5 * np.linalg.norm(view, axis=1)
    projected = camera.project(points)
    u, v = np.rint(projected[:, 0]).astype(int), np.rint(projected[:, 1]).astype(int)
    inside = facing & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    beyond = z[v[inside], u[inside]] > projected[inside, 2] + 0.003
    return {
        "index": index,
        "preset": camera.preset.name,
        "size": [camera.width, camera.height],
        "intrinsics": list(camera.intrinsics),
        "table_fraction": round(float(table.mean()), 4),
        "table_error_m": float(np.percentile(error[table], 95)),
        "hidden_surface_fraction": round(float(beyond.mean()), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m synth.selfcheck", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=4)
    args = parser.parse_args()
    engine = FrameEngine(EngineSettings(seed=args.seed))
    for index in range(args.frames):
        print(json.dumps(check_frame(engine, index)), flush=True)
    engine.close()


if __name__ == "__main__":
    main()
