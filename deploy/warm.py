"""Build-time warm-up (the Dockerfile runs it as the service's user): compile the numba kernels
(``app/core/compiled.py``, ``cache=True``) into ``NUMBA_CACHE_DIR`` so a container's start only loads them.

It runs the service's own start-up path (load the default model from the store, then its warm-up detection), then
what a request adds: the decoding of an uploaded PNG (RGB, and 16-bit depth) and a full-size detection of a seeded
synthetic 640×480 Kinect scene, with and without a gripper. Exits non-zero when the model does not load: an image
that cannot serve is not built.
"""

from __future__ import annotations

import sys
import time

import cv2
import numpy as np

from app.api.reload import load_service_state
from app.config import Settings
from app.core.decode import decode_depth, decode_rgb
from app.core.gripper import Gripper
from app.core.rgbd import CameraIntrinsics, RGBDFrame
from app.datasets.synthetic import generate_scene
from app.errors import NoObjectFound


def main() -> int:
    start = time.perf_counter()
    state = load_service_state(Settings())
    if state.model is None or state.detector is None:
        print(f"warm-up: the default model did not load: {state.not_ready_reason}", file=sys.stderr)
        return 1
    kinect = CameraIntrinsics.preset("kinect_v1")
    scene = generate_scene(np.random.default_rng(0), intrinsics=kinect, n_objects=2).sample.frame
    # Through PNG bytes, as an upload arrives (the PNG fast path, app/core/png.py, is compiled too).
    depth_mm = np.nan_to_num(scene.depth_m * 1000.0).astype(np.uint16)
    rgb = decode_rgb(cv2.imencode(".png", np.ascontiguousarray(scene.rgb[..., ::-1]))[1].tobytes())
    depth = decode_depth(cv2.imencode(".png", depth_mm)[1].tobytes(), depth_scale=0.001)
    frame = RGBDFrame(rgb=rgb, depth_m=depth, intrinsics=kinect)
    for gripper in (None, Gripper.preset("robotiq_2f85")):
        try:
            state.detector.detect(frame, top_k=3, gripper=gripper)
        except NoObjectFound as error:
            print(f"warm-up: synthetic scene, gripper {gripper}: {error}", file=sys.stderr)
    print(f"warm-up: {state.model.name} {state.model.version}, kernels compiled in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
