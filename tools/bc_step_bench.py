"""One BC minibatch step of the lift policy measured alone: what BC over every demonstration costs the lift's loop.

The policy as `policies/lift-many-demos.yaml` builds it (3 x 512 SiLU, shared critic, 36 observations, branches
3,3,3,3,3,2), one step = bc_loss + backward + gradient clipping + the trainer's Adam, at batch 128 (the loop's)
and 512, in fp32 and in two bf16 forms (autocast; oneDNN's bf16 precision for fp32 matmuls), on one thread
(the trainer's). docs/benchmarks.md reads it beside `vrdemo bench train --stage lift`.

    .venv/bin/python tools/bc_step_bench.py [--threads N] [--steps N]
"""

from __future__ import annotations

import argparse
import contextlib
import time

import torch
from torch import nn

from vrdemo.bench.machine import machine_line
from vrdemo.envs.lift.sim import LIFT_BRANCHES
from vrdemo.policies.algorithms import bc_loss
from vrdemo.policies.config import NetworkConfig
from vrdemo.policies.networks import PolicyNet
from vrdemo.policies.trainer import adam

LIFT_OBS = 36
MODES = ("fp32", "bf16 autocast", "bf16 matmul precision")


def step_ms(batch: int, mode: str, steps: int) -> float:
    torch.manual_seed(0)
    network = NetworkConfig(hidden_units=512, num_layers=3, lstm=False, critic="shared", init="torch")
    net = PolicyNet(LIFT_OBS, LIFT_BRANCHES, network, 2)
    optimizer = adam(net.parameters(), 1e-5)
    obs = torch.rand(batch, 1, LIFT_OBS) * 2 - 1
    actions = torch.stack([torch.randint(0, b, (batch, 1)) for b in LIFT_BRANCHES], -1)
    mask = torch.ones(batch, 1, dtype=torch.bool)
    precision = torch.backends.mkldnn.matmul.fp32_precision
    if mode == "bf16 matmul precision":
        torch.backends.mkldnn.matmul.fp32_precision = "bf16"
    context = (
        (lambda: torch.autocast("cpu", dtype=torch.bfloat16))
        if mode == "bf16 autocast"
        else contextlib.nullcontext
    )
    try:
        for i in range(steps + 20):  # 20 warm-up steps
            if i == 20:
                start = time.perf_counter()
            with context():
                loss, _ = bc_loss(net, obs, actions, mask)
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 0.5)
            optimizer.step()
        return (time.perf_counter() - start) / steps * 1e3
    finally:
        torch.backends.mkldnn.matmul.fp32_precision = precision


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for batch in (128, 512):
        for mode in MODES:
            ms = step_ms(batch, mode, args.steps)
            print(f"batch {batch}, {mode}: {ms:.2f} ms a step, {ms * 128 / batch:.2f} ms per 128 decisions")
    print(f"{args.threads} torch thread(s); machine: {machine_line()}")


if __name__ == "__main__":
    main()
