"""Pictures of the lift stage for the docs: the scene, the grasp zones, the expert's grasps."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.expert import LiftExpert
from vrdemo.envs.lift.sim import GRASP, LiftBatch
from vrdemo.envs.render import SlotRenderer

TOP_RGBA = (0.2, 0.8, 0.3, 0.35)
SIDE_RGBA = (0.95, 0.8, 0.1, 0.35)


def _add_zone_geoms(scene: mujoco.MjvScene, batch: LiftBatch, index: int, which: tuple[str, ...]) -> None:
    """Translucent markers of both zones round slot `index`'s cylinder (visual only)."""
    z = batch.config.zones
    pos, _ = batch.object_pose()
    c, r, h = pos[index], batch.radius[index], batch.half_length[index]
    band = max(h - z.side_height_margin, 0.01)
    shapes = {
        # top: a disc of radius top_radius between top_gap[0] and top_gap[1] over the top face
        "top": (
            np.array([z.top_radius, (z.top_gap[1] - z.top_gap[0]) / 2, 0]),
            c + [0, 0, h + sum(z.top_gap) / 2],
            TOP_RGBA,
        ),
        # side: a ring from r + side_gap[0] to r + side_gap[1] within the height band (drawn as its outer cylinder)
        "side": (np.array([r + z.side_gap[1], band, 0]), c.copy(), SIDE_RGBA),
    }
    for size, centre, rgba in (shapes[w] for w in which):
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            mujoco.mjtGeom.mjGEOM_CYLINDER,
            size,
            centre,
            np.eye(3).ravel(),
            np.array(rgba, np.float32),
        )
        scene.ngeom += 1


def _render(
    batch: LiftBatch,
    index: int,
    camera: mujoco.MjvCamera | str,
    width: int,
    height: int,
    zones: tuple[str, ...],
) -> np.ndarray:
    data = mujoco.MjData(batch.models[index])
    model = batch.load_into(index, data)
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=camera)
        _add_zone_geoms(renderer.scene, batch, index, zones)
        return renderer.render().copy()


def _close_camera(batch: LiftBatch, index: int, azimuth: float, elevation: float) -> mujoco.MjvCamera:
    pos, _ = batch.object_pose()
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = pos[index] + [0, 0, 0.04]
    cam.distance, cam.azimuth, cam.elevation = 0.75, azimuth, elevation
    return cam


def zones_picture(out: Path, seed: int = 0, width: int = 400, height: int = 320) -> Path:
    """Left: the scene and its spawn area. Middle/right: the expert at activation for
    a top and a side task, with the top zone (green) and side zone (yellow) drawn."""
    from PIL import Image

    config = LiftEnvConfig()
    batch = LiftBatch(config, num_envs=2, nthread=1)
    rng = np.random.default_rng(seed)
    for i, task in enumerate(("top", "side")):
        batch.reset(i, batch.sample_scene(rng, task=task))
    overview = _render(batch, 0, "overview", width, height, zones=("top", "side"))
    expert = LiftExpert(2)
    frozen: dict[int, np.ndarray] = {}
    for _ in range(config.n_pos):
        batch.step(expert.act(batch))
        for i in range(2):
            if i not in frozen and batch.phase[i] == GRASP:
                camera = _close_camera(batch, i, 120 if i == 0 else 150, -20 if i == 0 else -12)
                frozen[i] = _render(batch, i, camera, width, height, zones=(("top", "side")[i],))
        if len(frozen) == 2:
            break
    batch.close()
    panels = [overview] + [frozen.get(i, np.zeros_like(overview)) for i in range(2)]
    Image.fromarray(np.concatenate(panels, axis=1)).save(out)
    return out


def lift_picture(out: Path, seed: int = 0, width: int = 400, height: int = 320) -> Path:
    """The expert's top and side grasps at the end of the lift, before the force test."""
    from PIL import Image

    config = LiftEnvConfig()
    batch = LiftBatch(config, num_envs=2, nthread=1)
    rng = np.random.default_rng(seed)
    for i, task in enumerate(("top", "side")):
        batch.reset(i, batch.sample_scene(rng, task=task))
    expert = LiftExpert(2)
    shots: dict[int, np.ndarray] = {}
    renderer = SlotRenderer(batch, width, height, camera="side")
    for _ in range(config.n_pos + config.n_grasp + config.lift_steps):
        batch.step(expert.act(batch))
        for i in range(2):
            if i not in shots and batch.phase[i] == 3:  # the force test begins
                shots[i] = renderer.render(i, "side")
        if len(shots) == 2:
            break
    renderer.close()
    batch.close()
    Image.fromarray(
        np.concatenate([shots.get(i, np.zeros((height, width, 3), np.uint8)) for i in range(2)], axis=1)
    ).save(out)
    return out


def zone_schematic(out: Path, radius: float = 0.032, half_length: float = 0.08) -> Path:
    """A dimensioned side view of the two zones round a cylinder (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, Rectangle

    z = LiftEnvConfig().zones
    r, h = radius * 100, half_length * 100  # cm
    band = max(half_length - z.side_height_margin, 0.01) * 100
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    ax.add_patch(Rectangle((-r, -h), 2 * r, 2 * h, color=(0.25, 0.55, 0.85), label="cylinder"))
    ax.add_patch(
        Rectangle(
            (-z.top_radius * 100, h + z.top_gap[0] * 100),
            2 * z.top_radius * 100,
            (z.top_gap[1] - z.top_gap[0]) * 100,
            color=TOP_RGBA[:3],
            alpha=0.6,
            label="top zone (palm centre)",
        )
    )
    for sign in (-1, 1):
        x0 = sign * (r + z.side_gap[0] * 100) if sign > 0 else -(r + z.side_gap[1] * 100)
        ax.add_patch(
            Rectangle(
                (x0, -band),
                (z.side_gap[1] - z.side_gap[0]) * 100,
                2 * band,
                color=SIDE_RGBA[:3],
                alpha=0.6,
                label="side zone (palm centre)" if sign > 0 else None,
            )
        )
    ax.add_patch(FancyArrowPatch((0, h + 9), (0, h + 4.2), arrowstyle="-|>", mutation_scale=14, color="k"))
    ax.add_patch(FancyArrowPatch((r + 9, 0), (r + 4.2, 0), arrowstyle="-|>", mutation_scale=14, color="k"))
    ax.text(0.6, h + 7, f"palm normal within {np.degrees(z.max_angle):.0f}° of down", fontsize=8)
    ax.text(
        r + 4.5,
        1.0,
        f"palm normal within {np.degrees(z.max_angle):.0f}°\nof the axis direction;\nfingers close level",
        fontsize=8,
    )
    ax.plot([-12, 12], [-h, -h], color=(0.62, 0.5, 0.38), lw=3)
    ax.text(-11.5, -h - 1.6, "table", fontsize=8)
    ax.annotate(
        f"{z.top_gap[0] * 100:.1f}–{z.top_gap[1] * 100:.1f} cm above the top, ≤ {z.top_radius * 100:.1f} cm off the axis",
        (0, h + z.top_gap[1] * 100),
        (-11.5, h + 11),
        fontsize=8,
        arrowprops={"arrowstyle": "-", "lw": 0.6},
    )
    ax.annotate(
        f"{z.side_gap[0] * 100:.1f}–{z.side_gap[1] * 100:.1f} cm from the surface,\n{z.side_height_margin * 100:.0f} cm inside the faces, any azimuth",
        (-(r + z.side_gap[1] * 100), band * 0.6),
        (-12.2, h * 0.55),
        fontsize=8,
        arrowprops={"arrowstyle": "-", "lw": 0.6},
    )
    ax.set_xlim(-13, 14)
    ax.set_ylim(-h - 3, h + 13)
    ax.set_aspect("equal")
    ax.set_xlabel("cm (a section through the cylinder axis)")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(
        f"Grasp zones (cylinder r = {radius * 100:.1f} cm, height {2 * half_length * 100:.0f} cm)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def lift_pictures(out: Path, seed: int = 0) -> list[Path]:
    """`vrdemo render --stage lift`: the scene and its zones, the expert's grasps, the zones' schematic."""
    return [
        zones_picture(out / "lift_zones.png", seed=seed),
        lift_picture(out / "lift_grasps.png", seed=seed),
        zone_schematic(out / "lift_zone_schematic.png"),
    ]
