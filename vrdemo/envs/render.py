"""Offscreen rendering of simulator slots (MUJOCO_GL=egl renders without a display), and MP4s of
the frames (the dataset report's replays and camera clips, the evaluation's videos)."""

from __future__ import annotations

import io
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from vrdemo.config import ConfigError, field  # noqa: E402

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


@dataclass
class CameraConfig:
    """Cameras a dataset records: MuJoCo cameras of the stage's scene, rendered at every frame
    into LeRobot video features `observation.images.<name>` (docs/datasets.md)."""

    names: list[str] = field(
        factory=list,
        doc="Cameras to render (hand: side, front; lift: overview, side, front, wrist); empty: none, the dataset has no video.",
    )
    width: int = field(128, doc="Image width in pixels (even, 16-640).")
    height: int = field(128, doc="Image height in pixels (even, 16-480).")
    shadows: bool = field(
        False,
        doc="Render shadows: software rendering (Mesa, no GPU) draws a frame about 4x slower with them.",
    )

    def validate(self) -> None:
        # the scenes' offscreen buffers are 640 x 480; yuv420p video needs even sizes
        for what, value, most in (("width", self.width, 640), ("height", self.height, 480)):
            if not 16 <= value <= most or value % 2:
                raise ConfigError(f"cameras.{what} must be even and 16-{most} pixels, got {value}")
        twice = sorted({n for n in self.names if self.names.count(n) > 1})
        if twice:
            raise ConfigError(f"camera {twice[0]!r} is named twice")

    def check_names(self, spec, config=None) -> None:
        """Refuse a camera the stage's scene does not have, naming the ones it has."""
        if not self.names:
            return
        sim = spec.make_sim(1, config, nthread=1)
        try:
            known = list(camera_names(sim.models[0]))
        finally:
            sim.close()
        unknown = [n for n in self.names if n not in known]
        if unknown:
            raise ConfigError(
                f"unknown camera {unknown[0]!r} for the {spec.name} stage; its cameras: {', '.join(known)}"
            )


def camera_names(model: mujoco.MjModel) -> dict[str, str]:
    """The model's cameras by the name vrdemo gives them (the MJCF name without the prefix the
    model's assembly added: "wam/wrist" is "wrist") -> their MuJoCo names."""
    full = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
    return {name.rsplit("/", 1)[-1]: name for name in full if name}


def replay_recorded(sim, scene, actions: np.ndarray, final: bool = False):
    """Slot 0 of `sim` started from `scene` and stepped through the recorded `actions`: yields
    before each decision (what that frame's observation saw) and, with `final`, once more after
    the last. The same scene and actions step the same physics as the batched replay that
    recorded them did (every slot is stepped on its own)."""
    sim.reset(0, scene)
    for action in actions:
        yield
        sim.step(np.asarray(action, np.int64)[None])
    if final:
        yield


class EpisodeCameras:
    """Named cameras of a stage's scene rendered at every frame of recorded episodes: one
    one-slot sim and one renderer for all of them."""

    def __init__(self, spec, cameras: CameraConfig, config=None):
        self.spec = spec
        self.sim = spec.make_sim(1, config, nthread=1)
        names = camera_names(self.sim.models[0])
        self.cameras = {name: names[name] for name in cameras.names}
        self.renderer = SlotRenderer(self.sim, cameras.width, cameras.height, shadows=cameras.shadows)
        self.seconds = 0.0  # spent stepping and rendering, for `vrdemo bench ingest`
        self.frames = 0

    def frames_of(self, scene: dict, actions: np.ndarray, observations: np.ndarray | None = None):
        """Per frame, {camera name: (H, W, 3) uint8 image} of the scene before that decision.

        With the recorded `observations`, each frame's is checked against the one stepped
        again, so that no video shows other physics than its frames' states."""
        mark = time.perf_counter()
        for k, _ in enumerate(replay_recorded(self.sim, self.spec.scene.from_dict(scene), actions)):
            if observations is not None and not np.array_equal(
                self.sim.observe()[0].astype(np.float32), observations[k]
            ):
                raise RuntimeError(
                    f"stepping the episode again from its scene and actions left its recording at frame {k}: "
                    "the env's physics or parameters differ from the replay's"
                )
            images = {name: self.renderer.render(0, camera) for name, camera in self.cameras.items()}
            self.frames += 1
            self.seconds += time.perf_counter() - mark
            yield images
            mark = time.perf_counter()

    def close(self) -> None:
        self.renderer.close()
        self.sim.close()


def label_frame(image: np.ndarray, text: str) -> np.ndarray:
    """`image` with `text` in white on a black band across its top."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, img.width, 18), fill=(0, 0, 0))
    draw.text((6, 3), text, fill=(255, 255, 255))
    return np.asarray(img)


def encode_mp4(frames: list[np.ndarray], fps: int) -> bytes:
    """An H.264 MP4 (PyAV) of (H, W, 3) uint8 frames of one size."""
    import av

    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.width, stream.height = frames[0].shape[1], frames[0].shape[0]
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "28", "preset": "veryfast"}
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return buf.getvalue()
