"""The hand stage's part of the dataset tools: its report figures (the operator's θ against the
robot's target τ per joint; actions, fingertip contacts and the object's distance)."""

from __future__ import annotations

import numpy as np

from vrdemo.dataset.loading import Dataset, stage_frames
from vrdemo.dataset.report import action_raster, png_uri, pyplot, shade_interventions
from vrdemo.dataset.stages import DatasetStage, register
from vrdemo.envs.actions import hand_targets_step
from vrdemo.envs.hand import sim as hand_sim
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.envs.stages import HAND


def hand_limits() -> tuple[np.ndarray, np.ndarray]:
    return BARRETT_HAND.limits()


def hand_tau(ds: Dataset, actions: np.ndarray) -> np.ndarray:
    """The robot's joint targets, rebuilt from the actions with the env's eq. (1) (fingertip coupling included)
    under the dataset's recorded env parameters (the defaults where it records none)."""
    params = ds.env_parameters.get("hand_env", {})
    defaults = HandEnvConfig()
    lo, hi = hand_limits()
    initial = np.asarray(params.get("initial_targets", defaults.initial_targets), float)
    step = float(params.get("joint_speed", defaults.joint_speed)) * float(
        params.get("dt_fixed", defaults.dt_fixed)
    )
    coupling = float(params.get("fingertip_coupling", defaults.fingertip_coupling))
    tau = np.empty((len(actions), 8))
    current = np.clip(initial, lo, hi)
    for k, a in enumerate(actions):
        tau[k] = current  # the target the decision was made against
        current = hand_targets_step(current, a, step, lo, hi, BARRETT_HAND, coupling)
    return tau


def hand_episode_plots(ds: Dataset, episode: int) -> list[tuple[str, str]]:
    plt = pyplot()
    frames = ds.episode_frames(episode)
    read = stage_frames(ds, frames)
    dt = 1 / ds.fps
    actions = read.discrete
    assert actions is not None  # a hand dataset's actions are discrete
    t = np.arange(len(actions)) * dt
    theta = read.continuous
    tau = hand_tau(ds, actions)
    lo, hi = hand_limits()
    names = ds.features[ds.discrete_key].get("names") or [f"joint {i}" for i in range(8)]
    fig, axes = plt.subplots(2, 4, figsize=(11, 4.2), sharex=True)
    for j, ax in enumerate(axes.ravel()):
        ax.plot(t, tau[:, j], label="robot target τ", color="#2b8cbe")
        if theta is not None:
            ax.plot(t, theta[:, j], "--", label="operator θ", color="#e6550d")
        ax.set_title(names[j], fontsize=9)
        ax.set_ylim(lo[j] - 0.05, hi[j] + 0.05)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    shade_interventions(axes, frames, dt)
    driven = (
        " (shaded: the operator held control; elsewhere the policy drove)" if "intervention" in frames else ""
    )
    fig.suptitle(f"operator's retargeted θ vs the robot's target τ (rad){driven}", fontsize=10)
    plots = [("θ vs τ per joint", png_uri(fig))]
    obs = read.observation
    assert obs is not None
    fig, (a1, a2, a3) = plt.subplots(
        3, 1, figsize=(11, 5.2), sharex=True, gridspec_kw={"height_ratios": [2.2, 1, 1.2]}
    )
    action_raster(a1, actions, names, dt)
    contacts = obs[:, hand_sim.CONTACTS]
    for i in range(3):
        a2.step(t, contacts[:, i] + 1.1 * i, where="post", label=f"F{i + 1}")
    a2.set_yticks([0.5, 1.6, 2.7])
    a2.set_yticklabels(["F1", "F2", "F3"], fontsize=7)
    a2.set_title("fingertip contacts", fontsize=9)
    # palm-frame z of the box centre (the palm normal points at it)
    distance = (obs[:, hand_sim.BBOX_P1][:, 2] + obs[:, hand_sim.BBOX_P2][:, 2]) / 2 * hand_sim.POSITION_SCALE
    a3.plot(t, distance * 100, color="#31a354")
    a3.set_ylabel("cm", fontsize=8)
    a3.set_title("object centre in front of the palm (drops in the force test show as jumps)", fontsize=9)
    a3.set_xlabel("time (s)")
    plots.append(("actions, contacts, object", png_uri(fig)))
    return plots


register(HAND.name, DatasetStage(episode_plots=hand_episode_plots))
