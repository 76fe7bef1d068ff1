"""One offscreen renderer per process, reused for every scene it renders (STYLE.md item 17).

``mujoco.Renderer`` binds its GPU buffers (meshes, textures) to the one model it was made with, and every scene is a
new model (new meshes), so this class keeps what is costly and model-independent — the EGL context, made once
(``MUJOCO_GL=egl`` renders headless here) — and rebuilds only the model's ``MjrContext`` when the model changes
(~10 ms at the engine's shadow-map size, against ~100 ms for a whole ``mujoco.Renderer``). Rendering follows
``mujoco.Renderer.render``: the colour and depth buffers of one pass, flipped to rows top-down, the depth buffer
turned into camera z in metres with the model's near and far planes (OpenGL depth is planar, so it is z, not a
range along the ray).
"""

from __future__ import annotations

import atexit
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
from numpy.typing import NDArray

from synth.scene import BUFFER_PX, CAMERA


class FrameRenderer:
    """Renders camera ``sensor`` of any model at any size up to the models' offscreen buffer
    (:data:`synth.scene.BUFFER_PX`); ``close()`` frees it."""

    def __init__(self) -> None:
        self._gl = mujoco.GLContext(*BUFFER_PX)
        self._gl.make_current()
        atexit.register(self.close)  # before the interpreter tears EGL down (else GLContext.__del__ complains)
        self._model: mujoco.MjModel | None = None
        self._context: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED

    def _bind(self, model: mujoco.MjModel) -> None:
        if model is self._model:
            return
        self._gl.make_current()
        if self._context is not None:
            self._context.free()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=1000)
        self._camera.fixedcamid = model.camera(CAMERA).id
        self._model = model

    def render(
        self, model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """The camera's colour (H, W, 3) uint8 and camera z (H, W) float32 metres (NaN where nothing is within the
        far plane)."""
        if width > BUFFER_PX[0] or height > BUFFER_PX[1]:
            raise ValueError(f"{width}x{height} exceeds the offscreen buffer {BUFFER_PX[0]}x{BUFFER_PX[1]}")
        self._bind(model)
        assert self._scene is not None and self._context is not None
        self._gl.make_current()
        mujoco.mjv_updateScene(model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, self._scene, self._context)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        depth = np.empty((height, width), dtype=np.float32)
        mujoco.mjr_readPixels(rgb, depth, rect, self._context)
        near = np.float64(model.vis.map.znear * model.stat.extent)
        far = np.float64(model.vis.map.zfar * model.stat.extent)
        # mujoco.Renderer's conversion of the depth buffer to metres, in float64.
        c_coef = 0.5 * (far + near) / (far - near) - 0.5
        d_coef = far * near / (far - near)
        z = d_coef / (depth.astype(np.float64) + c_coef)
        z[~(z < far * 0.999)] = np.nan
        return np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(z[::-1], dtype=np.float32)

    def close(self) -> None:
        if self._context is not None:
            self._context.free()
            self._context = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None  # type: ignore[assignment]
        self._model = None

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
