"""The lift stage's part of the dataset tools: its report figures (the controller against the IK
target and the palm; actions and the object's height) and its quality score, how far the palm
was from the task's zone when the operator activated the grasp."""

from __future__ import annotations

import numpy as np

from vrdemo.dataset.loading import Dataset, stage_frames
from vrdemo.dataset.report import action_raster, png_uri, pyplot
from vrdemo.dataset.stages import DatasetStage, register
from vrdemo.envs.geometry import quat_to_mat
from vrdemo.envs.lift import sim as lift_sim
from vrdemo.envs.lift.config import ZoneConfig
from vrdemo.envs.lift.geometry import zone_distance
from vrdemo.envs.lift.sim import EE_POS, L_BBOX_P1, L_BBOX_P2, L_OBJECT_QUAT, WORLD_SCALE
from vrdemo.envs.stages import LIFT


def lift_episode_plots(ds: Dataset, episode: int) -> list[tuple[str, str]]:
    plt = pyplot()
    f = ds.episode_frames(episode)
    read = stage_frames(ds, f)
    dt = 1 / ds.fps
    obs, actions, cont = read.observation, read.discrete, read.continuous
    assert obs is not None and actions is not None  # a lift dataset records both
    t = np.arange(len(actions)) * dt
    control = f.get("agent_control", np.ones(len(t), bool)).astype(bool).reshape(-1)
    fig, axes = plt.subplots(1, 4, figsize=(12, 2.8))
    for j, axis in enumerate("xyz"):
        ax = axes[j]
        ax.plot(
            t, obs[:, lift_sim.IK_TARGET][:, j] * lift_sim.WORLD_SCALE, label="IK target", color="#2b8cbe"
        )
        if cont is not None:
            ax.plot(t[control], cont[control, j], "--", label="controller", color="#e6550d")
        ax.plot(t, obs[:, lift_sim.EE_POS][:, j] * lift_sim.WORLD_SCALE, ":", label="palm", color="#444")
        ax.set_title(f"{axis} (m)", fontsize=9)
        _shade_skill(ax, t, control)
    axes[0].legend(fontsize=7)
    axes[3].plot(t, obs[:, lift_sim.WRIST_PITCH] * 90, label="pitch (deg)")
    axes[3].plot(t, obs[:, lift_sim.WRIST_YAW] * 180, label="yaw (deg)")
    axes[3].legend(fontsize=7)
    axes[3].set_title("hand pitch, yaw", fontsize=9)
    _shade_skill(axes[3], t, control)
    fig.suptitle(
        "controller vs IK target (shaded: the grasp skill, lift and force test run)", fontsize=10, y=1.05
    )
    plots = [("controller vs IK target", png_uri(fig))]
    fig, (a1, a2) = plt.subplots(
        2, 1, figsize=(11, 3.8), sharex=True, gridspec_kw={"height_ratios": [1.6, 1]}
    )
    names = ds.features[ds.discrete_key].get("names") or [f"branch {i}" for i in range(actions.shape[1])]
    action_raster(a1, actions, names, dt)
    height = (obs[:, lift_sim.L_BBOX_P1][:, 2] + obs[:, lift_sim.L_BBOX_P2][:, 2]) / 2 * lift_sim.WORLD_SCALE
    a2.plot(t, height * 100, color="#31a354")
    a2.set_ylabel("cm", fontsize=8)
    a2.set_title("object centre's height", fontsize=9)
    a2.set_xlabel("time (s)")
    _shade_skill(a2, t, control)
    plots.append(("actions, object height", png_uri(fig)))
    return plots


def _shade_skill(ax, t, control) -> None:
    if (~control).any():
        start = t[np.argmax(~control)]
        ax.axvspan(start, t[-1], color="#fee391", alpha=0.4, lw=0)


def activation_distance(ds: Dataset, frames: dict, meta: dict) -> float | None:
    """Lift: the palm's distance from the task's zone at the decision that activated the grasp."""
    control = frames.get("agent_control")
    scene = meta.get("scene") or {}
    if control is None or "task" not in scene:
        return None
    control = control.astype(bool).reshape(-1)
    if control.all():
        return None  # never activated
    k = max(int(np.argmax(~control)) - 1, 0)  # the last decision the operator had control of
    observation = stage_frames(ds, frames).observation
    assert observation is not None  # a lift dataset's frames have their observation
    obs = observation[k].astype(float)
    palm = obs[EE_POS] * WORLD_SCALE
    centre = (obs[L_BBOX_P1] + obs[L_BBOX_P2]) / 2 * WORLD_SCALE
    axis = quat_to_mat(obs[L_OBJECT_QUAT][None])[0][:, 2]
    zones = ZoneConfig(**(ds.env_parameters.get("lift_env", {}).get("zones") or {}))
    return zone_distance(
        palm, centre, axis, float(scene["radius"]), float(scene["half_length"]), scene["task"], zones
    )


# The controller's position (x, y, z) leads the lift's command: its path length is the quality score's.
register(
    LIFT.name,
    DatasetStage(
        episode_plots=lift_episode_plots,
        position_command=3,
        scores={"activation_distance": activation_distance},
    ),
)
