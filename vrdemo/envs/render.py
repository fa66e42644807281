"""Offscreen rendering of simulator slots (MUJOCO_GL=egl renders without a display)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from vrdemo.envs.batch import BatchSim


class SlotRenderer:
    """Renders slot `index` of a batched simulator (anything with `load_into`)."""

    def __init__(self, sim, width: int = 480, height: int = 360, camera: str = "side", shadows: bool = True):
        self.sim = sim
        self.width, self.height, self.camera = width, height, camera
        # Software rendering spends most of a frame on the light's shadow map, whatever the image size.
        self.shadows = shadows
        self._data = mujoco.MjData(sim.models[0])
        self._renderers: dict[int, mujoco.Renderer] = {}

    def render(self, index: int = 0, camera: str | None = None) -> np.ndarray:
        """An (H, W, 3) uint8 image of slot `index`."""
        model = self.sim.load_into(index, self._data)
        key = id(model)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(model, self.height, self.width)
            self._renderers[key].scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        renderer = self._renderers[key]
        renderer.update_scene(self._data, camera=camera or self.camera)
        return renderer.render().copy()

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


class SingleSlotRendering:
    """render() and close() of the batch-of-one gymnasium envs (they set sim, render_mode, _camera)."""

    _renderer: SlotRenderer | None = None
    metadata: dict  # gymnasium.Env's, which the env classes also derive from
    sim: BatchSim  # the env's batch of one

    _size: tuple[int, int] = (480, 360)
    _shadows: bool = True

    def _init_rendering(
        self,
        render_mode: str | None,
        camera: str,
        dt_fixed: float,
        size: tuple[int, int] = (480, 360),
        shadows: bool = True,
    ) -> None:
        """`size`: (width, height) of the rendered images."""
        self.render_mode = render_mode
        self._camera = camera
        self._size, self._shadows = size, shadows
        self._renderer = None
        self.metadata = dict(self.metadata, render_fps=int(round(1 / dt_fixed)))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = SlotRenderer(self.sim, *self._size, camera=self._camera, shadows=self._shadows)
        return self._renderer.render(0)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.sim.close()
