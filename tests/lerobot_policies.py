"""Small LeRobot policies for the tests, saved as lerobot-train saves a `pretrained_model` folder."""

from __future__ import annotations

from pathlib import Path

from vrdemo.envs.lerobot_env import lerobot_features


def save_act_policy(folder: Path, stage: str, action_mean: list[float] | None = None) -> Path:
    """An untrained ACT policy (a small one) with the stage's features, its weights, config and
    processors in `folder`. The normalisation statistics are mean 0, std 1, except that with
    `action_mean` the action is that (std 0.001): the untrained net's output barely moves it."""
    import torch
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    torch.manual_seed(0)
    named = {
        name: PolicyFeature(FeatureType[kind], tuple(shape))
        for name, (kind, shape) in lerobot_features(stage).items()
    }
    config = ACTConfig(
        input_features={k: f for k, f in named.items() if f.type is not FeatureType.ACTION},
        output_features={k: f for k, f in named.items() if f.type is FeatureType.ACTION},
        device="cpu",
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        chunk_size=10,
        n_action_steps=10,
        use_vae=False,
    )
    policy = ACTPolicy(config)
    stats = {k: {"mean": torch.zeros(f.shape), "std": torch.ones(f.shape)} for k, f in named.items()}
    if action_mean is not None:
        stats["action"] = {"mean": torch.tensor(action_mean), "std": torch.full((len(action_mean),), 1e-3)}
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)
    policy.save_pretrained(folder)
    preprocessor.save_pretrained(folder)
    postprocessor.save_pretrained(folder)
    return folder
